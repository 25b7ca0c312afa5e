//! Studies on a gateway with logins: the research page's study routes need
//! a researcher, a participant's link needs no login (its code is the
//! credential), and a participant's WebSocket (`?participant=CODE`) watches
//! that participant's own trials only; a socket with neither a login nor a
//! known code is still refused.

use serde_json::{Value, json};
use tandem_serving::auth::Role;

use crate::accounts::{login_cookie, with_tokens};
use crate::support::e2e;
use crate::web::{hear, http_full, say, try_socket, try_socket_with};

#[test]
fn participants_need_no_login_and_reach_only_their_own_trials() {
    e2e(async move {
        let (_data, up, [rex]) = with_tokens([("rex", Role::Researcher)]).await;
        let web = up.web().to_owned();
        let cookie = login_cookie(&web, &rex).await;
        let rex_page = [("cookie", cookie.as_str())];
        let call = |method: &'static str,
                    path: String,
                    headers: &'static [(&'static str, &'static str)],
                    body: Option<Value>| {
            let web = web.clone();
            async move {
                let (status, _, body) = http_full(&web, method, &path, headers, body).await;
                (status, body)
            }
        };

        let study = json!({"name": "locked", "blocks": [
            {"name": "see", "mode": "watch", "agent": "planner", "seeds": [5]}]});
        let (status, _, body) =
            http_full(&web, "POST", "/api/v1/studies", &rex_page, Some(study)).await;
        assert_eq!(status, 201, "{body}");
        let (status, body) = call("GET", "/api/v1/studies".into(), &[], None).await;
        assert_eq!(status, 401, "studies need a login: {body}");
        let add = Some(json!({"count": 2}));
        let (status, _, made) = http_full(
            &web,
            "POST",
            "/api/v1/studies/locked/participants",
            &rex_page,
            add,
        )
        .await;
        assert_eq!(status, 201, "{made}");
        let codes: Vec<String> = made["participants"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| p["code"].as_str().unwrap().to_owned())
            .collect();

        // Each participant, with no login: consent, then their episode.
        let mut trials = Vec::new();
        for code in &codes {
            let base = format!("/api/v1/participants/{code}");
            let (status, view) = call("GET", base.clone(), &[], None).await;
            assert_eq!(
                (status, view["stage"].as_str()),
                (200, Some("consent")),
                "{view}"
            );
            let (status, view) =
                call("POST", format!("{base}/consent"), &[], Some(json!({}))).await;
            assert_eq!(status, 200, "{view}");
            let (status, episode) = call("POST", format!("{base}/episode"), &[], None).await;
            assert_eq!(status, 200, "{episode}");
            assert!(episode["token"].is_null(), "a watch block has no token");
            trials.push(episode["trial"]["id"].as_str().unwrap().to_owned());
        }
        let (status, body) = call("GET", "/api/v1/participants/nobody".into(), &[], None).await;
        assert_eq!(status, 404, "{body}");

        assert_eq!(
            try_socket(&web, &[]).await.err(),
            Some(401),
            "no login, no code"
        );
        assert_eq!(
            try_socket_with(&web, "?participant=nobody", &[])
                .await
                .err(),
            Some(401)
        );
        let mut ws = try_socket_with(&web, &format!("?participant={}", codes[0]), &[])
            .await
            .unwrap();
        say(
            &mut ws,
            json!({"v": 1, "type": "watch", "trial": trials[1]}),
        )
        .await;
        let refused = hear(&mut ws).await;
        assert_eq!(refused["code"], "not_your_trial", "{refused}");
        say(
            &mut ws,
            json!({"v": 1, "type": "watch", "trial": trials[0]}),
        )
        .await;
        let welcome = hear(&mut ws).await;
        assert_eq!(
            (welcome["type"].as_str(), welcome["role"].as_str()),
            (Some("welcome"), Some("watcher")),
            "{welcome}"
        );
        drop(ws);
        up.stop().await;
    });
}
