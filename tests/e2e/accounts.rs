//! What the login and promotion tests share: a platform with a token file,
//! a page's session cookie, and an untrained policy published to the
//! registry.

use serde_json::json;
use tandem_env::GridConfig;
use tandem_models::{ActorCritic, ActorCriticSpec, Features, save_policy};
use tempfile::TempDir;

use tandem_serving::auth::{Role, add_token};

use crate::support::{InProcess, cli};
use crate::web::http_full;

/// Every service of `tandem up` in this process with a token file of
/// `callers` (name, role): its data directory (keep it while the platform
/// runs), the platform, and each caller's token, in order.
pub async fn with_tokens<const N: usize>(
    callers: [(&str, Role); N],
) -> (TempDir, InProcess, [String; N]) {
    let data = TempDir::new().unwrap();
    let tokens = data.path().join("tokens.json");
    let issued = callers.map(|(name, role)| add_token(&tokens, name, role).unwrap());
    let mut config = tandem::AppConfig::local(&data.path().join("platform"));
    config.guard.tokens = Some(tokens);
    let up = InProcess::start(&config).await;
    (data, up, issued)
}

/// Logs in to the web UI at `web` with `token`; the session cookie
/// (`NAME=VALUE`) for the requests that follow.
pub async fn login_cookie(web: &str, token: &str) -> String {
    let login = json!({ "token": token });
    let (status, headers, body) = http_full(web, "POST", "/api/v1/login", &[], Some(login)).await;
    assert_eq!(status, 200, "{body}");
    let cookie = headers["set-cookie"].to_str().unwrap();
    cookie.split(';').next().unwrap().to_owned()
}

/// Publishes an untrained Stage I net (seed 7) as the next `pretrain`
/// version, with an admin's `token`, made live when `promote` (forced: it
/// would not pass the gate).
pub async fn publish_untrained(addr: &str, token: &str, promote: bool) {
    let untrained = TempDir::new().unwrap();
    let net = ActorCritic::new(
        ActorCriticSpec::paper(GridConfig::default().feature_len()),
        &mut <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(7),
    );
    let features = Features::grid(GridConfig::default());
    save_policy(
        untrained.path(),
        &net,
        features,
        json!({}),
        Default::default(),
    )
    .unwrap();
    let dir = untrained.path().to_str().unwrap();
    let mut args = vec!["model", "publish", "pretrain", dir, "--token", token];
    if promote {
        args.extend(["--promote", "--force"]);
    }
    let out = cli(addr, &args).await;
    assert!(out.status.success(), "{out:?}");
}
