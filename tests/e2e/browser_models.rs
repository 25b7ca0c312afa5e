//! The research page's models in headless Chromium, with logins (issue 15,
//! defect 8): an admin promotes a candidate from the page and rolls it
//! back; a researcher sees the same table without the buttons, and the
//! gateway refuses the call. A promotion passes the gate (issue 33,
//! finding 4): the page's Promote of a worse model is refused with the
//! verdict, and Force makes it live with the admin's name in its history.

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

        // An admin's Promote: the untrained net does not beat the shipped
        // one, so the gate refuses it and the row's history says so.
        b.click("logout").await;
        b.until("!document.getElementById('view-login').hidden")
            .await;
        research_as(&b, &web, &root).await;
        press(&b, "2", "Promote").await;
        b.until(&format!(
            "{}.querySelector('.history').textContent.startsWith('refused by root via ')",
            row("2")
        ))
        .await;
        let verdict = b
            .eval(&format!(
                "{}.querySelector('.verdict').textContent",
                row("2")
            ))
            .await;
        assert!(
            verdict
                .as_str()
                .unwrap()
                .contains("does not beat pretrain:1"),
            "{verdict}"
        );
        assert_eq!(live(&mut registry).await, 1);
        // Force makes it live, recorded as the admin's; then (live) the
        // row's button rolls the name back.
        press(&b, "2", "Force").await;
        b.until(&format!("{}.classList.contains('live')", row("2")))
            .await;
        assert_eq!(live(&mut registry).await, 2);
        let history = b
            .eval(&format!(
                "{}.querySelector('.history').textContent",
                row("2")
            ))
            .await;
        assert!(
            history.as_str().unwrap().starts_with("forced by root via "),
            "{history}"
        );
        b.screenshot("models-promoted").await;
        press(&b, "2", "Roll back to v1").await;
        b.until(&format!("{}.classList.contains('live')", row("1")))
            .await;
        assert_eq!(live(&mut registry).await, 1);
        b.close().await;
        up.stop().await;
    });
}

/// The model table's row of `pretrain:VERSION`.
fn row(version: &str) -> String {
    format!("document.querySelector('#model-table tr[data-version=\"pretrain:{version}\"]')")
}

/// Clicks the button labelled `label` in `version`'s row.
async fn press(b: &Browser, version: &str, label: &str) {
    b.until(&format!(
        "[...{}.querySelectorAll('button')].some((x) => x.textContent === '{label}')",
        row(version)
    ))
    .await;
    b.eval(&format!(
        "([...{}.querySelectorAll('button')].find((x) => x.textContent === '{label}').click(), true)",
        row(version)
    ))
    .await;
}
