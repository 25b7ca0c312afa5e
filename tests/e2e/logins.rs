//! The web UI's logins (issue 13: the gateway maps a logged-in operator, or
//! a participant link, to its own trials only), over real HTTP and a real
//! WebSocket against `tandem up --tokens`: nothing without a login, an
//! operator sees, starts, claims, watches and stops only its own trials and
//! has no research page, a researcher has it all, a participant link's
//! token logs in, and a logout ends the session.

use serde_json::{Value, json};
use tandem_serving::auth::{Role, add_token};
use tempfile::TempDir;

use crate::support::{InProcess, e2e};
use crate::web::{hear, http_full, say, try_socket};

/// A logged-in page: its cookie.
struct Page {
    web: String,
    cookie: String,
}

impl Page {
    /// Logs in with `token`.
    async fn login(web: &str, token: &str) -> Self {
        let (status, headers, body) = http_full(
            web,
            "POST",
            "/api/v1/login",
            &[],
            Some(json!({ "token": token })),
        )
        .await;
        assert_eq!(status, 200, "{body}");
        let set = headers["set-cookie"].to_str().unwrap().to_owned();
        assert!(
            set.contains("HttpOnly") && set.contains("SameSite=Strict"),
            "{set}"
        );
        let cookie = set.split(';').next().unwrap().to_owned();
        Self {
            web: web.to_owned(),
            cookie,
        }
    }

    async fn call(&self, method: &str, path: &str, body: Option<Value>) -> (u16, Value) {
        let (status, _, body) =
            http_full(&self.web, method, path, &[("cookie", &self.cookie)], body).await;
        (status, body)
    }
}

fn trial_ids(listed: &Value) -> Vec<String> {
    listed["trials"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["id"].as_str().unwrap().to_owned())
        .collect()
}

#[test]
fn a_logged_in_operator_reaches_only_its_own_trials() {
    e2e(async move {
        let data = TempDir::new().unwrap();
        let tokens = data.path().join("tokens.json");
        let ada = add_token(&tokens, "ada", Role::Operator).unwrap();
        let rex = add_token(&tokens, "rex", Role::Researcher).unwrap();
        // A participant link, made before the server reads the file.
        let link = tandem_link(&tokens, "p17", "http://lab.example:8080/").await;
        let mut config = tandem::AppConfig::local(&data.path().join("platform"));
        config.guard.tokens = Some(tokens.clone());
        let up = InProcess::start(&config).await;
        let web = up.web().to_owned();

        // Nothing without a login but the page, logging in and `me`.
        let (status, _, body) = http_full(&web, "GET", "/api/v1/trials", &[], None).await;
        assert_eq!(status, 401, "{body}");
        let (status, _, me) = http_full(&web, "GET", "/api/v1/me", &[], None).await;
        assert_eq!(
            (status, &me["logins"], &me["name"]),
            (200, &json!(true), &Value::Null)
        );
        let (status, _, page) = http_full(&web, "GET", "/", &[], None).await;
        assert_eq!(status, 200, "{page}");
        assert!(
            try_socket(&web, &[]).await.is_err(),
            "a WebSocket without a login"
        );
        let bad = json!({"token": "tdm_not-a-token"});
        let (status, _, body) = http_full(&web, "POST", "/api/v1/login", &[], Some(bad)).await;
        assert_eq!(status, 401, "{body}");

        let researcher = Page::login(&web, &rex).await;
        let operator = Page::login(&web, &ada).await;
        let (_, me) = operator.call("GET", "/api/v1/me", None).await;
        assert_eq!(
            (me["name"].as_str(), me["role"].as_str()),
            (Some("ada"), Some("operator"))
        );

        // An operator starts only trials it plays itself.
        let manual = |name: &str| Some(json!({"mode": "manual", "operator": name}));
        let (status, body) = operator.call("POST", "/api/v1/trials", manual("eve")).await;
        assert_eq!(status, 403, "{body}");
        let (status, body) = operator
            .call("POST", "/api/v1/trials", Some(json!({"mode": "simulated"})))
            .await;
        assert_eq!(status, 403, "{body}");
        let (status, own) = operator.call("POST", "/api/v1/trials", manual("ada")).await;
        assert_eq!(status, 201, "{own}");
        let own = own["trial"]["id"].as_str().unwrap().to_owned();
        // A researcher starts eve's and a simulated one.
        let (status, eves) = researcher
            .call("POST", "/api/v1/trials", manual("eve"))
            .await;
        assert_eq!(status, 201, "{eves}");
        let eves = eves["trial"]["id"].as_str().unwrap().to_owned();

        // The operator sees its own trial only; the researcher sees both.
        let (_, listed) = operator.call("GET", "/api/v1/trials", None).await;
        assert_eq!(trial_ids(&listed), std::slice::from_ref(&own));
        let (_, listed) = researcher.call("GET", "/api/v1/trials", None).await;
        let all = trial_ids(&listed);
        assert!(all.contains(&own) && all.contains(&eves), "{all:?}");
        let theirs = format!("/api/v1/trials/{eves}");
        for (method, path, body) in [
            ("GET", theirs.clone(), None),
            (
                "POST",
                format!("{theirs}/claim"),
                Some(json!({"operator": "ada"})),
            ),
            (
                "POST",
                format!("{theirs}/claim"),
                Some(json!({"operator": "eve"})),
            ),
            ("POST", format!("{theirs}/stop"), Some(json!({}))),
            ("GET", "/api/v1/jobs".to_owned(), None),
            ("GET", "/api/v1/models".to_owned(), None),
        ] {
            let (status, said) = operator.call(method, &path, body).await;
            assert_eq!(status, 403, "{method} {path}: {said}");
        }
        for path in ["/api/v1/jobs", "/api/v1/models", &theirs] {
            let (status, said) = researcher.call("GET", path, None).await;
            assert_eq!(status, 200, "{path}: {said}");
        }

        // The WebSocket: the operator may watch its own trial, not eve's.
        let mut ws = try_socket(&web, &[("cookie", &operator.cookie)])
            .await
            .unwrap();
        say(&mut ws, json!({"v": 1, "type": "watch", "trial": eves})).await;
        let refused = hear(&mut ws).await;
        assert_eq!(
            (refused["type"].as_str(), refused["code"].as_str()),
            (Some("error"), Some("not_your_trial")),
            "{refused}"
        );
        say(&mut ws, json!({"v": 1, "type": "watch", "trial": own})).await;
        let first = hear(&mut ws).await;
        assert_ne!(first["type"], "error", "{first}");
        drop(ws);

        // A participant link carries an operator's token in its fragment,
        // which logs in as that operator.
        let token = link
            .strip_prefix("http://lab.example:8080/#/login/")
            .unwrap_or_else(|| panic!("a link with the token in its fragment: {link}"));
        let participant = Page::login(&web, token).await;
        let (status, body) = participant
            .call("POST", "/api/v1/trials", manual("p17"))
            .await;
        assert_eq!(status, 201, "{body}");
        let (_, listed) = participant.call("GET", "/api/v1/trials", None).await;
        assert_eq!(trial_ids(&listed).len(), 1, "{listed}");

        // Logging out ends the session.
        let (status, _) = operator.call("POST", "/api/v1/logout", None).await;
        assert_eq!(status, 204);
        let (status, body) = operator.call("GET", "/api/v1/trials", None).await;
        assert_eq!(status, 401, "{body}");
        up.stop().await;
    });
}

/// `tandem token add NAME --role operator --link URL`'s output.
async fn tandem_link(tokens: &std::path::Path, name: &str, url: &str) -> String {
    let mut command = std::process::Command::new(env!("CARGO_BIN_EXE_tandem"));
    command.args(["token", "add", name, "--role", "operator", "--file"]);
    command.arg(tokens).args(["--link", url]);
    let out = tokio::task::spawn_blocking(move || command.output().unwrap())
        .await
        .unwrap();
    assert!(out.status.success(), "{out:?}");
    String::from_utf8(out.stdout).unwrap().trim().to_owned()
}
