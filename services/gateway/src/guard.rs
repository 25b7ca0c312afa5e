//! Who may reach the gateway from a browser: every request's `Host` must
//! name this gateway, and a request a page sends from another origin is
//! refused.
//!
//! - **Host** (DNS rebinding): a page on `evil.example`, whose name an
//!   attacker points at 127.0.0.1, reaches a gateway on loopback with
//!   `Host: evil.example`. By default only IP literals and `localhost`
//!   names are accepted; a lab that serves the UI under a name lists it
//!   (`--allowed-host lab.example`, or `*` for any).
//! - **Origin** (cross-site requests and WebSocket hijacking): browsers send
//!   `Origin` with every WebSocket handshake and cross-origin `POST`; it must
//!   be the gateway's own origin (the same host and port as `Host`) or one
//!   listed (`--allowed-origin https://ui.lab.example`). Requests without
//!   `Origin` (a navigation, curl, a probe) are not a browser's cross-site
//!   request and pass.

use std::net::IpAddr;

use axum::extract::{Request, State};
use axum::http::header::{HOST, ORIGIN};
use axum::http::{StatusCode, Uri};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};

use crate::error::ApiError;

/// The names and origins a gateway accepts beyond its defaults.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Access {
    /// Host names accepted besides IP literals and `localhost`; `*`: any.
    pub allowed_hosts: Vec<String>,
    /// Origins (`scheme://host[:port]`) accepted besides the gateway's own.
    pub allowed_origins: Vec<String>,
}

impl Access {
    fn host_allowed(&self, authority: &str) -> bool {
        let Ok(authority) = authority.parse::<axum::http::uri::Authority>() else {
            return false;
        };
        let host = authority
            .host()
            .trim_start_matches('[')
            .trim_end_matches(']');
        let host = host.to_ascii_lowercase();
        host.parse::<IpAddr>().is_ok()
            || host == "localhost"
            || host.ends_with(".localhost")
            || self
                .allowed_hosts
                .iter()
                .any(|h| h == "*" || h.eq_ignore_ascii_case(&host))
    }

    fn origin_allowed(&self, origin: &str, host: &str) -> bool {
        if self.allowed_origins.iter().any(|o| o == origin) {
            return true;
        }
        origin
            .parse::<Uri>()
            .ok()
            .and_then(|u| u.authority().map(|a| a.as_str().to_ascii_lowercase()))
            .is_some_and(|a| a == host.to_ascii_lowercase())
    }

    /// Why a request with these headers is refused, if it is.
    fn refusal(&self, host: Option<&str>, origin: Option<&str>) -> Option<&'static str> {
        let Some(host) = host else {
            return Some("the request names no host");
        };
        if !self.host_allowed(host) {
            return Some(
                "this gateway does not serve that host name (a lab's name is allowed with --allowed-host)",
            );
        }
        match origin {
            Some(origin) if !self.origin_allowed(origin, host) => Some(
                "cross-origin request refused (another origin is allowed with --allowed-origin)",
            ),
            _ => None,
        }
    }
}

/// The middleware: refuses with 403 and a JSON error, else passes on.
pub async fn check(
    State(access): State<std::sync::Arc<Access>>,
    req: Request,
    next: Next,
) -> Response {
    let host = req
        .headers()
        .get(HOST)
        .and_then(|h| h.to_str().ok())
        .map(str::to_owned)
        .or_else(|| req.uri().authority().map(|a| a.as_str().to_owned()));
    let origin = req
        .headers()
        .get(ORIGIN)
        .map(|o| o.to_str().unwrap_or("null"));
    if let Some(why) = access.refusal(host.as_deref(), origin) {
        tracing::debug!(host = ?host, origin = ?origin, why, "request refused");
        return ApiError::new(StatusCode::FORBIDDEN, why).into_response();
    }
    next.run(req).await
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn loopback_and_ip_hosts_pass_and_other_names_need_listing() {
        let open = Access::default();
        for host in [
            "127.0.0.1:8080",
            "localhost:8080",
            "[::1]:8080",
            "10.1.2.3",
            "ui.localhost",
        ] {
            assert_eq!(open.refusal(Some(host), None), None, "{host}");
        }
        for host in ["evil.example:8080", "localhost.evil.example", "", "a b"] {
            assert!(open.refusal(Some(host), None).is_some(), "{host}");
        }
        assert!(open.refusal(None, None).is_some());
        let lab = Access {
            allowed_hosts: vec!["Lab.Example".into()],
            ..Access::default()
        };
        assert_eq!(lab.refusal(Some("lab.example:443"), None), None);
        let any = Access {
            allowed_hosts: vec!["*".into()],
            ..Access::default()
        };
        assert_eq!(any.refusal(Some("whatever.example"), None), None);
    }

    #[test]
    fn only_the_gateways_own_origin_or_a_listed_one_passes() {
        let open = Access::default();
        let host = Some("127.0.0.1:8080");
        assert_eq!(open.refusal(host, Some("http://127.0.0.1:8080")), None);
        for origin in [
            "http://evil.example",
            "http://127.0.0.1:9999",
            "http://localhost:8080",
            "null",
        ] {
            assert!(open.refusal(host, Some(origin)).is_some(), "{origin}");
        }
        let listed = Access {
            allowed_origins: vec!["https://ui.lab.example".into()],
            ..Access::default()
        };
        assert_eq!(listed.refusal(host, Some("https://ui.lab.example")), None);
    }
}
