//! The page (`web/`), embedded at build time so the binary serves it with no
//! files beside it.

use axum::extract::Path;
use axum::http::{StatusCode, header};
use axum::response::{Html, IntoResponse, Response};

use crate::api::ApiError;

const INDEX: &str = include_str!("../../../web/index.html");

/// A module of `web/js/`, served flat under `/assets/` (the modules import
/// each other as `./NAME.js`).
macro_rules! js {
    ($name:literal) => {
        (
            concat!($name, ".js"),
            "text/javascript; charset=utf-8",
            include_str!(concat!("../../../web/js/", $name, ".js")),
        )
    };
}

/// The page's other files: name, content type, body.
const FILES: &[(&str, &str, &str)] = &[
    js!("api"),
    js!("crane"),
    js!("grid"),
    js!("lobby"),
    js!("main"),
    js!("play"),
    js!("replay"),
    js!("research"),
    js!("router"),
    js!("studies"),
    js!("study"),
    js!("util"),
    (
        "style.css",
        "text/css; charset=utf-8",
        include_str!("../../../web/style.css"),
    ),
    (
        "favicon.svg",
        "image/svg+xml",
        include_str!("../../../web/favicon.svg"),
    ),
];

/// `GET /`.
pub async fn index() -> Html<&'static str> {
    Html(INDEX)
}

/// `GET /assets/{file}`.
pub async fn file(Path(name): Path<String>) -> Response {
    match FILES.iter().find(|(n, _, _)| *n == name) {
        Some((_, kind, body)) => (
            [
                (header::CONTENT_TYPE, *kind),
                (header::CACHE_CONTROL, "no-cache"),
            ],
            *body,
        )
            .into_response(),
        None => ApiError::new(StatusCode::NOT_FOUND, format!("no asset {name:?}")).into_response(),
    }
}

#[cfg(test)]
mod tests {
    use super::FILES;

    #[test]
    fn every_module_a_module_imports_is_served() {
        let served: Vec<&str> = FILES.iter().map(|(name, _, _)| *name).collect();
        for (name, _, body) in FILES {
            for line in body.lines().filter(|l| l.starts_with("import ")) {
                let target = line
                    .split("from \"./")
                    .nth(1)
                    .and_then(|rest| rest.split('"').next())
                    .unwrap_or_else(|| panic!("{name}: an import not of ./NAME.js: {line}"));
                assert!(
                    served.contains(&target),
                    "{name} imports {target}, which is not served"
                );
            }
        }
        assert!(served.contains(&"main.js"));
    }
}
