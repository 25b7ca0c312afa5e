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

/// Participant codes cannot be guessed fast (issue 33, finding 6): each
/// client address may try [`BURST`] codes that do not exist, on the API or
/// on the WebSocket alike, then it is answered 429 with `Retry-After`, its
/// known codes too; another address is not slowed. Behind a trusted proxy
/// the client is the one `X-Forwarded-For` names. A wrong code and a
/// malformed one get the same answer.
#[test]
fn participant_code_guesses_are_throttled_per_client_address() {
    use tandem_gateway::throttle::BURST;
    e2e(async move {
        let data = tempfile::TempDir::new().unwrap();
        let tokens = data.path().join("tokens.json");
        let rex = tandem_serving::auth::add_token(&tokens, "rex", Role::Researcher).unwrap();
        let mut config = tandem::AppConfig::local(&data.path().join("platform"));
        config.guard.tokens = Some(tokens);
        // The test's requests come from 127.0.0.1: a proxy in front.
        config.web.trusted_proxies = vec!["127.0.0.1".parse().unwrap()];
        let up = crate::support::InProcess::start(&config).await;
        let web = up.web().to_owned();
        let cookie = login_cookie(&web, &rex).await;
        let study = json!({"name": "guarded", "blocks": [
            {"name": "see", "mode": "watch", "agent": "planner", "seeds": [5]}]});
        let (status, _, body) = http_full(
            &web,
            "POST",
            "/api/v1/studies",
            &[("cookie", &cookie)],
            Some(study),
        )
        .await;
        assert_eq!(status, 201, "{body}");
        let (status, _, made) = http_full(
            &web,
            "POST",
            "/api/v1/studies/guarded/participants",
            &[("cookie", &cookie)],
            Some(json!({"count": 1})),
        )
        .await;
        assert_eq!(status, 201, "{made}");
        let code = made["participants"][0]["code"].as_str().unwrap().to_owned();
        let from = |ip: &'static str| [("x-forwarded-for", ip)];
        let get = |code: String, ip: &'static str| {
            let web = web.clone();
            async move {
                http_full(
                    &web,
                    "GET",
                    &format!("/api/v1/participants/{code}"),
                    &from(ip),
                    None,
                )
                .await
            }
        };

        // A wrong code and a malformed one: the same answer, the code not
        // echoed.
        let (s1, _, wrong) = get("ZZZZZZZZZZZZ".into(), "198.51.100.1").await;
        let (s2, _, junk) = get("x".into(), "198.51.100.1").await;
        assert_eq!((s1, s2), (404, 404), "{wrong} {junk}");
        assert_eq!(wrong, junk);
        assert!(!wrong.to_string().contains("ZZZZ"), "{wrong}");
        for k in 2..BURST as usize {
            let (status, _, _) = get(format!("WRONG{k}"), "198.51.100.1").await;
            assert_eq!(status, 404, "guess {k} is still answered");
        }
        let (status, headers, body) = get("ONEMORE".into(), "198.51.100.1").await;
        assert_eq!(status, 429, "{body}");
        let retry: u64 = headers["retry-after"].to_str().unwrap().parse().unwrap();
        assert!((1..=3).contains(&retry), "{retry}");
        let (status, _, _) = get(code.clone(), "198.51.100.1").await;
        assert_eq!(
            status, 429,
            "a throttled address waits, even for a real code"
        );

        // Another client behind the same proxy is not slowed.
        let (status, _, view) = get(code.clone(), "198.51.100.2").await;
        assert_eq!(status, 200, "{view}");

        // The WebSocket's participant check is charged the same way.
        let ip = [("x-forwarded-for", "198.51.100.3")];
        for _ in 0..BURST as usize {
            assert_eq!(
                try_socket_with(&web, "?participant=nobody", &ip)
                    .await
                    .err(),
                Some(401)
            );
        }
        assert_eq!(
            try_socket_with(&web, &format!("?participant={code}"), &ip)
                .await
                .err(),
            Some(429)
        );
        drop(up);
    });
}
