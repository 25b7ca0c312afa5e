//! The gateway's HTTP face tested in its own crate, request by request
//! through `Router::oneshot` (no listener, no browser): the page and its
//! assets, the host and origin guard, logins and roles, and the errors it
//! answers itself. Its orchestrator is an address nothing listens on, so
//! every answer here is the gateway's own (a call that needs the
//! orchestrator is a 503 saying so).

use axum::Router;
use axum::body::Body;
use axum::http::header::{CONTENT_TYPE, COOKIE, HOST, ORIGIN, SET_COOKIE};
use axum::http::{Request, StatusCode};
use http_body_util::BodyExt;
use serde_json::Value;
use tandem_gateway::guard::Access;
use tandem_gateway::{Gateway, GatewayOptions};
use tandem_serving::auth::{Bearer, Guard, Role, add_token, authed};
use tempfile::TempDir;
use tonic::transport::Endpoint;
use tower::ServiceExt;

/// A gateway with `options` in front of an orchestrator that is not there.
fn router(options: GatewayOptions) -> Router {
    let nowhere = Endpoint::from_static("http://127.0.0.1:9").connect_lazy();
    Gateway::with_options(authed(nowhere, Bearer::default()), None, options).router()
}

/// One request from a page on the gateway's own origin (`127.0.0.1:8080`).
fn get(path: &str) -> axum::http::request::Builder {
    Request::get(path).header(HOST, "127.0.0.1:8080")
}

fn post_json(path: &str, body: &str) -> Request<Body> {
    Request::post(path)
        .header(HOST, "127.0.0.1:8080")
        .header(ORIGIN, "http://127.0.0.1:8080")
        .header(CONTENT_TYPE, "application/json")
        .body(Body::from(body.to_owned()))
        .unwrap()
}

/// The status, the headers and the body of one request's answer.
async fn send(
    app: &Router,
    request: Request<Body>,
) -> (StatusCode, axum::http::HeaderMap, Vec<u8>) {
    let response = app.clone().oneshot(request).await.unwrap();
    let (parts, body) = response.into_parts();
    let bytes = body.collect().await.unwrap().to_bytes().to_vec();
    (parts.status, parts.headers, bytes)
}

/// The `{"error": {"status", "message"}}` body of an error answer.
fn error_of(status: StatusCode, body: &[u8]) -> String {
    let v: Value = serde_json::from_slice(body).unwrap_or_else(|e| {
        panic!(
            "error body is JSON ({e}): {}",
            String::from_utf8_lossy(body)
        )
    });
    assert_eq!(v["error"]["status"], status.as_u16(), "{v}");
    v["error"]["message"].as_str().unwrap().to_owned()
}

#[tokio::test]
async fn the_page_and_its_assets_are_served_and_anything_else_is_a_json_404() {
    let app = router(GatewayOptions::default());
    let (status, headers, body) = send(&app, get("/").body(Body::empty()).unwrap()).await;
    assert_eq!(status, StatusCode::OK);
    assert!(
        headers[CONTENT_TYPE]
            .to_str()
            .unwrap()
            .starts_with("text/html")
    );
    assert!(String::from_utf8(body).unwrap().contains("<script"));
    let (status, headers, body) =
        send(&app, get("/assets/play.js").body(Body::empty()).unwrap()).await;
    assert_eq!(status, StatusCode::OK);
    assert!(
        headers[CONTENT_TYPE]
            .to_str()
            .unwrap()
            .contains("javascript")
    );
    assert!(
        String::from_utf8(body)
            .unwrap()
            .contains("export const Play")
    );
    for (path, says) in [
        ("/assets/secret.js", "no asset \"secret.js\""),
        ("/api/v1/nothing", "no such page or API"),
    ] {
        let (status, _, body) = send(&app, get(path).body(Body::empty()).unwrap()).await;
        assert_eq!(status, StatusCode::NOT_FOUND, "{path}");
        assert_eq!(error_of(status, &body), says);
    }
}

#[tokio::test]
async fn another_host_name_or_a_cross_site_request_is_refused_unless_allowed() {
    let app = router(GatewayOptions::default());
    // DNS rebinding: a page on evil.example whose name points here.
    let rebound = Request::get("/healthz")
        .header(HOST, "evil.example:8080")
        .body(Body::empty())
        .unwrap();
    let (status, _, body) = send(&app, rebound).await;
    assert_eq!(status, StatusCode::FORBIDDEN);
    assert!(error_of(status, &body).contains("--allowed-host"));
    // A cross-site POST from another origin.
    let mut cross = post_json("/api/v1/login", r#"{"token": "x"}"#);
    cross
        .headers_mut()
        .insert(ORIGIN, "http://evil.example".parse().unwrap());
    let (status, _, body) = send(&app, cross).await;
    assert_eq!(status, StatusCode::FORBIDDEN);
    assert!(error_of(status, &body).contains("cross-origin"));
    // The same requests pass where the lab allows them.
    let lab = router(GatewayOptions {
        access: Access {
            allowed_hosts: vec!["evil.example".into()],
            allowed_origins: vec!["http://evil.example".into()],
        },
        ..GatewayOptions::default()
    });
    let rebound = Request::get("/healthz")
        .header(HOST, "evil.example:8080")
        .body(Body::empty())
        .unwrap();
    assert_eq!(send(&lab, rebound).await.0, StatusCode::OK);
    let mut cross = post_json("/api/v1/login", r#"{"token": "x"}"#);
    cross
        .headers_mut()
        .insert(ORIGIN, "http://evil.example".parse().unwrap());
    // Past the guard: this open gateway has no logins to log in to.
    let (status, _, body) = send(&lab, cross).await;
    assert_eq!(status, StatusCode::NOT_FOUND);
    assert!(error_of(status, &body).contains("no logins"));
}

#[tokio::test]
async fn with_logins_every_call_needs_a_session_and_its_route_the_role() {
    let dir = TempDir::new().unwrap();
    let file = dir.path().join("tokens.json");
    let ada = add_token(&file, "ada", Role::Operator).unwrap();
    let rex = add_token(&file, "rex", Role::Researcher).unwrap();
    let app = router(GatewayOptions {
        logins: Some(Guard::from_file(&file, &[]).unwrap()),
        ..GatewayOptions::default()
    });
    // The page itself is public; the API is not.
    assert_eq!(
        send(&app, get("/").body(Body::empty()).unwrap()).await.0,
        StatusCode::OK
    );
    let (status, _, body) = send(&app, get("/api/v1/trials").body(Body::empty()).unwrap()).await;
    assert_eq!(status, StatusCode::UNAUTHORIZED);
    assert!(error_of(status, &body).contains("log in first"));
    // A token the file does not hold logs nobody in.
    let (status, headers, body) =
        send(&app, post_json("/api/v1/login", r#"{"token": "guess"}"#)).await;
    assert_eq!(status, StatusCode::UNAUTHORIZED);
    assert!(headers.get(SET_COOKIE).is_none());
    assert!(error_of(status, &body).contains("not one this gateway knows"));
    // A body that is not a login is a clear 4xx, not a panic.
    let (status, _, body) = send(&app, post_json("/api/v1/login", r#"{"tok"#)).await;
    assert!(status.is_client_error(), "{status}");
    assert!(!error_of(status, &body).is_empty());

    let login = |token: &str| post_json("/api/v1/login", &format!(r#"{{"token": "{token}"}}"#));
    let cookie_of = |headers: &axum::http::HeaderMap| {
        let set = headers[SET_COOKIE].to_str().unwrap().to_owned();
        assert!(
            set.contains("HttpOnly") && set.contains("SameSite=Strict"),
            "{set}"
        );
        set.split(';').next().unwrap().to_owned()
    };
    let (status, headers, body) = send(&app, login(&ada)).await;
    assert_eq!(status, StatusCode::OK);
    let me: Value = serde_json::from_slice(&body).unwrap();
    assert_eq!(
        (me["name"].as_str(), me["role"].as_str()),
        (Some("ada"), Some("operator"))
    );
    let ada_cookie = cookie_of(&headers);
    let with = |path: &str, cookie: &str| {
        get(path)
            .header(COOKIE, format!("other=1; {cookie}"))
            .body(Body::empty())
            .unwrap()
    };
    let (status, _, body) = send(&app, with("/api/v1/me", &ada_cookie)).await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(
        serde_json::from_slice::<Value>(&body).unwrap()["name"],
        "ada"
    );
    // An operator may not list jobs or models: a researcher's routes.
    for path in ["/api/v1/jobs", "/api/v1/models", "/api/v1/studies"] {
        let (status, _, body) = send(&app, with(path, &ada_cookie)).await;
        assert_eq!(status, StatusCode::FORBIDDEN, "{path}");
        assert!(
            error_of(status, &body).contains("needs the researcher role"),
            "{path}"
        );
    }
    // A researcher passes the role check; this gateway then has no trainer
    // to ask, and says so.
    let (_, headers, _) = send(&app, login(&rex)).await;
    let rex_cookie = cookie_of(&headers);
    let (status, _, body) = send(&app, with("/api/v1/jobs", &rex_cookie)).await;
    assert_eq!(status, StatusCode::SERVICE_UNAVAILABLE);
    assert!(error_of(status, &body).contains("no trainer"));
    // Promoting a model is an admin's.
    let mut promote = post_json("/api/v1/models/shared/promote", "{}");
    promote
        .headers_mut()
        .insert(COOKIE, rex_cookie.parse().unwrap());
    let (status, _, body) = send(&app, promote).await;
    assert_eq!(status, StatusCode::FORBIDDEN);
    assert!(error_of(status, &body).contains("needs the admin role"));

    // Logging out ends the session: the cookie is cleared and no longer
    // names anyone.
    let mut logout = post_json("/api/v1/logout", "");
    logout
        .headers_mut()
        .insert(COOKIE, ada_cookie.parse().unwrap());
    let (status, headers, _) = send(&app, logout).await;
    assert_eq!(status, StatusCode::NO_CONTENT);
    assert!(headers[SET_COOKIE].to_str().unwrap().contains("Max-Age=0"));
    let (_, _, body) = send(&app, with("/api/v1/me", &ada_cookie)).await;
    assert_eq!(
        serde_json::from_slice::<Value>(&body).unwrap()["name"],
        Value::Null
    );
    let (status, _, _) = send(&app, with("/api/v1/trials", &ada_cookie)).await;
    assert_eq!(status, StatusCode::UNAUTHORIZED);
}

#[tokio::test]
async fn a_request_the_orchestrator_must_answer_is_a_503_while_it_is_away() {
    let app = router(GatewayOptions::default());
    let (status, _, body) = send(&app, get("/api/v1/trials").body(Body::empty()).unwrap()).await;
    assert_eq!(status, StatusCode::SERVICE_UNAVAILABLE);
    assert!(!error_of(status, &body).is_empty());
    // A start the gateway itself can refuse never reaches it.
    let (status, _, body) = send(&app, post_json("/api/v1/trials", r#"{"mode": "flying"}"#)).await;
    assert!(status.is_client_error(), "{status}");
    assert!(error_of(status, &body).contains("flying"));
}
