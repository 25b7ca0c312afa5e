//! The web UI's logins: with a token file (the one the gRPC services check),
//! a page logs in with a token (`POST /api/v1/login`) and gets a session
//! cookie (`HttpOnly`, `SameSite=Strict`); every other API call and the
//! WebSocket need it. An **operator** then sees, starts, claims, plays,
//! watches and stops only trials in its own name; the research page's
//! trials, jobs and models need a **researcher**, promoting and rolling back
//! a model an **admin**. A participant link is an
//! operator's token in the page's URL fragment (`/#/login/TOKEN`, made by
//! `tandem token add NAME --role operator --link URL`), which the browser
//! never sends to a server: the page logs in with it and drops it from the
//! address bar.
//!
//! Without a token file the web UI is open (on loopback only, see
//! `tandem up --open-web`), and every handler sees no caller.

use axum::Json;
use axum::extract::rejection::JsonRejection;
use axum::extract::{Request, State};
use axum::http::header::{COOKIE, SET_COOKIE};
use axum::http::{HeaderMap, HeaderValue, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};
use tandem_serving::auth::{Caller, Role};

use crate::Gateway;
use crate::error::ApiError;
use crate::logins::LoginsFull;

/// The session cookie's name.
pub const COOKIE_NAME: &str = "tandem_session";

/// The session id in a request's cookies.
fn session_id(headers: &HeaderMap) -> Option<&str> {
    headers
        .get_all(COOKIE)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(';'))
        .filter_map(|pair| pair.trim().split_once('='))
        .find(|(name, _)| *name == COOKIE_NAME)
        .map(|(_, value)| value)
}

/// The routes a page may call before logging in.
fn public(path: &str) -> bool {
    !path.starts_with("/api/")
        || path == "/api/v1/login"
        || path == "/api/v1/me"
        // A participant's link is their credential.
        || path.starts_with("/api/v1/participants/")
}

/// A study participant's page on a gateway with logins: the WebSocket
/// opened with `?participant=CODE` (a code the studies know) plays with the
/// tokens its episodes gave and watches only the participant's own trials.
#[derive(Debug, Clone)]
pub struct ParticipantPage(pub String);

/// The participant code a WebSocket request names, if it names one.
fn participant_code(uri: &axum::http::Uri) -> Option<String> {
    if uri.path() != "/api/v1/ws" {
        return None;
    }
    uri.query()?
        .split('&')
        .find_map(|kv| kv.strip_prefix("participant="))
        .map(str::to_owned)
}

/// Whether the studies know participant `code`.
async fn known(gw: &Gateway, code: &str) -> bool {
    gw.studies()
        .get_participant(tandem_proto::v1::GetParticipantRequest {
            code: code.to_owned(),
        })
        .await
        .is_ok()
}

/// The role a route needs beyond being logged in.
fn needs(path: &str) -> Role {
    let models = path.starts_with("/api/v1/models/");
    if (models && (path.ends_with("/promote") || path.ends_with("/rollback")))
        || (path.starts_with("/api/v1/studies/") && path.ends_with("/delete"))
    {
        Role::Admin
    } else if path.starts_with("/api/v1/jobs")
        || path.starts_with("/api/v1/models")
        || path.starts_with("/api/v1/studies")
    {
        Role::Researcher
    } else {
        Role::Operator
    }
}

/// The middleware: with logins, every API call but logging in needs a
/// session (401) and the route's role (403); the caller goes into the
/// request's extensions.
pub async fn check(State(gw): State<Gateway>, mut request: Request, next: Next) -> Response {
    let Some(logins) = gw.logins() else {
        return next.run(request).await;
    };
    let path = request.uri().path().to_owned();
    if let Some(caller) = session_id(request.headers()).and_then(|id| logins.session(id)) {
        if caller.role < needs(&path) {
            return ApiError::new(
                StatusCode::FORBIDDEN,
                format!(
                    "{path} needs the {} role; {} is {}",
                    needs(&path),
                    caller.name,
                    caller.role
                ),
            )
            .into_response();
        }
        request.extensions_mut().insert(caller);
    } else if let Some(code) = participant_code(request.uri()) {
        // A code guessed here is charged like one on the participant API.
        let guesses = gw.guesses();
        let client = match guesses.admit(&request) {
            Ok(client) => client,
            Err(refused) => return refused,
        };
        if !known(&gw, &code).await {
            guesses.not_found(client);
            return ApiError::new(
                StatusCode::UNAUTHORIZED,
                "log in first (POST /api/v1/login)",
            )
            .into_response();
        }
        request.extensions_mut().insert(ParticipantPage(code));
    } else if !public(&path) {
        return ApiError::new(
            StatusCode::UNAUTHORIZED,
            "log in first (POST /api/v1/login)",
        )
        .into_response();
    }
    next.run(request).await
}

/// An operator may act only in trials in its own name; other roles, and
/// everyone on a gateway without logins, in any.
///
/// # Errors
/// 403 for another operator's trial.
pub fn may_act(caller: Option<&Caller>, operator: &str, what: &str) -> Result<(), ApiError> {
    match caller {
        Some(c) if c.role == Role::Operator && c.name != operator => Err(ApiError::new(
            StatusCode::FORBIDDEN,
            format!("operator {:?} may {what} only its own trials", c.name),
        )),
        _ => Ok(()),
    }
}

/// What a page logs in with.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Login {
    /// A token of the token file.
    pub token: String,
}

/// Who is logged in.
#[derive(Debug, Serialize, PartialEq, Eq)]
pub struct Me {
    /// Whether this gateway has logins at all.
    pub logins: bool,
    /// The token's name (an operator's name is its trials' human).
    pub name: Option<String>,
    /// Its role.
    pub role: Option<Role>,
}

fn cookie(value: &str, max_age: Option<u32>, secure: bool) -> HeaderValue {
    let mut c = format!("{COOKIE_NAME}={value}; HttpOnly; SameSite=Strict; Path=/");
    if let Some(age) = max_age {
        c.push_str(&format!("; Max-Age={age}"));
    }
    if secure {
        c.push_str("; Secure");
    }
    HeaderValue::from_str(&c).unwrap_or_else(|_| unreachable!("the cookie is ASCII"))
}

/// `POST /api/v1/login`: a session for a known token.
pub async fn login(
    State(gw): State<Gateway>,
    body: Result<Json<Login>, JsonRejection>,
) -> Result<Response, ApiError> {
    let Json(req) = body?;
    let logins = gw.logins().ok_or_else(|| {
        ApiError::new(
            StatusCode::NOT_FOUND,
            "this gateway has no logins (it runs without --tokens)",
        )
    })?;
    let caller = logins.caller(&req.token).ok_or_else(|| {
        ApiError::new(
            StatusCode::UNAUTHORIZED,
            "the token is not one this gateway knows",
        )
    })?;
    let id = format!(
        "{:032x}{:032x}",
        rand::random::<u128>(),
        rand::random::<u128>()
    );
    logins
        .insert(id.clone(), caller.clone())
        .map_err(|LoginsFull(max)| {
            ApiError::new(
                StatusCode::SERVICE_UNAVAILABLE,
                format!("{max} sessions are logged in; try again later"),
            )
        })?;
    tracing::info!(name = %caller.name, role = %caller.role, "logged in to the web UI");
    let me = Me {
        logins: true,
        name: Some(caller.name),
        role: Some(caller.role),
    };
    Ok(([(SET_COOKIE, cookie(&id, None, gw.secure()))], Json(me)).into_response())
}

/// `POST /api/v1/logout`: ends the session.
pub async fn logout(State(gw): State<Gateway>, headers: HeaderMap) -> Response {
    if let (Some(logins), Some(id)) = (gw.logins(), session_id(&headers)) {
        logins.remove(id);
    }
    (
        [(SET_COOKIE, cookie("", Some(0), gw.secure()))],
        StatusCode::NO_CONTENT,
    )
        .into_response()
}

/// `GET /api/v1/me`: whether the gateway has logins, and who this page is.
pub async fn me(State(gw): State<Gateway>, headers: HeaderMap) -> Json<Me> {
    let Some(logins) = gw.logins() else {
        return Json(Me {
            logins: false,
            name: None,
            role: None,
        });
    };
    let caller = session_id(&headers).and_then(|id| logins.session(id));
    Json(Me {
        logins: true,
        name: caller.as_ref().map(|c| c.name.clone()),
        role: caller.map(|c| c.role),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_session_cookie_is_found_among_others() {
        let mut headers = HeaderMap::new();
        headers.insert(
            COOKIE,
            HeaderValue::from_static("a=1; tandem_session=abc; b=2"),
        );
        assert_eq!(session_id(&headers), Some("abc"));
        headers.insert(COOKIE, HeaderValue::from_static("tandem_sessionx=1"));
        assert_eq!(session_id(&headers), None);
    }

    #[test]
    fn routes_need_their_roles() {
        assert!(public("/") && public("/assets/main.js") && public("/api/v1/login"));
        assert!(!public("/api/v1/trials") && !public("/api/v1/studies"));
        assert!(public("/api/v1/participants/abc/episode") && !public("/api/v1/ws"));
        assert_eq!(needs("/api/v1/studies/s/export"), Role::Researcher);
        assert_eq!(needs("/api/v1/jobs/x/cancel"), Role::Researcher);
        assert_eq!(needs("/api/v1/models"), Role::Researcher);
        assert_eq!(needs("/api/v1/models/shared/promote"), Role::Admin);
        assert_eq!(needs("/api/v1/models/shared/rollback"), Role::Admin);
        assert_eq!(needs("/api/v1/studies/s/delete"), Role::Admin);
        assert_eq!(needs("/api/v1/studies/s/participants"), Role::Researcher);
        assert_eq!(needs("/api/v1/trials"), Role::Operator);
        let ada = Caller {
            name: "ada".into(),
            role: Role::Operator,
        };
        assert!(may_act(Some(&ada), "ada", "play").is_ok());
        assert_eq!(
            may_act(Some(&ada), "eve", "play").unwrap_err().status,
            StatusCode::FORBIDDEN
        );
        let rex = Caller {
            name: "rex".into(),
            role: Role::Researcher,
        };
        assert!(may_act(Some(&rex), "eve", "play").is_ok());
        assert!(may_act(None, "eve", "play").is_ok());
    }
}
