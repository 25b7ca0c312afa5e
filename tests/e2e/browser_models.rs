//! The research page's models in headless Chromium, with logins (issue 15,
//! defect 8): an admin promotes a candidate from the page and rolls it
//! back; a researcher sees the same table without the buttons, and the
//! gateway refuses the call.

use serde_json::json;
use tandem_proto::v1;
use tandem_proto::v1::model_registry_client::ModelRegistryClient;
use tandem_serving::auth::{Bearer, Role, authed};

use crate::accounts::{login_cookie, publish_untrained, with_tokens};
use crate::browser_support::Browser;
use crate::support::e2e;
use crate::web::http_full;

/// Which `pretrain` version the registry has live.
async fn live(registry: &mut ModelRegistryClient<tandem_serving::auth::AuthChannel>) -> u32 {
    let versions = registry
        .list(v1::ListModelsRequest::default())
        .await
        .unwrap()
        .into_inner()
        .versions;
    let live = versions.iter().find(|v| v.name == "pretrain" && v.live);
    live.expect("a live pretrain").version
}

/// Logs the page in with `token` (a link) and opens the research page at
/// its models.
async fn research_as(b: &Browser, web: &str, token: &str) {
    b.log_in(web, token).await;
    b.open(web, "research").await;
    b.until("document.querySelector('#model-table tr[data-version=\"pretrain:2\"]')")
        .await;
}

#[test]
fn an_admin_promotes_and_rolls_back_a_model_from_the_research_page() {
    e2e(async move {
        let (_data, up, [rex, root]) =
            with_tokens([("rex", Role::Researcher), ("root", Role::Admin)]).await;
        let web = up.web().to_owned();
        let mut registry = ModelRegistryClient::new(authed(
            up.channel().await,
            Bearer::new(Some(&root)).unwrap(),
        ));

        // A candidate: an untrained net published as `pretrain`, not promoted.
        publish_untrained(&up.addr, &root, false).await;
        assert_eq!(live(&mut registry).await, 1);

        // A researcher sees the candidate and no buttons; the call is refused.
        let b = Browser::start().await;
        research_as(&b, &web, &rex).await;
        assert_eq!(
            b.eval("document.querySelectorAll('#model-table button').length")
                .await,
            0
        );
        let cookie = login_cookie(&web, &rex).await;
        let (status, _, body) = http_full(
            &web,
            "POST",
            "/api/v1/models/pretrain/promote",
            &[("cookie", &cookie)],
            Some(json!({"version": 2})),
        )
        .await;
        assert_eq!(status, 403, "{body}");
        assert_eq!(live(&mut registry).await, 1);

        // An admin promotes it from the page, then rolls it back.
        b.click("logout").await;
        b.until("!document.getElementById('view-login').hidden")
            .await;
        research_as(&b, &web, &root).await;
        // Row 2's button promotes it, then (live) rolls the name back.
        press_row(&b, "2", "2").await;
        assert_eq!(live(&mut registry).await, 2);
        b.screenshot("models-promoted").await;
        press_row(&b, "2", "1").await;
        assert_eq!(live(&mut registry).await, 1);
        b.close().await;
        up.stop().await;
    });
}

/// The model table's row of `pretrain:VERSION`.
fn row(version: &str) -> String {
    format!("document.querySelector('#model-table tr[data-version=\"pretrain:{version}\"]')")
}

/// Clicks the button of `version`'s row and waits until `then_live`'s row
/// is the live one.
async fn press_row(b: &Browser, version: &str, then_live: &str) {
    b.eval(&format!(
        "({}.querySelector('button').click(), true)",
        row(version)
    ))
    .await;
    b.until(&format!("{}.classList.contains('live')", row(then_live)))
        .await;
}
