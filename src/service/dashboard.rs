//! The job dashboard at `GET /`: one HTML page, its style sheet and a module of JavaScript,
//! built into the binary (no front-end build step). The page reads only this service's own
//! API, with the token the user pastes (kept in the browser tab's session storage), and its
//! content security policy forbids loading anything from elsewhere.

use axum::http::{HeaderName, header};
use axum::response::{IntoResponse, Response};

/// The page (`GET /`).
pub const PAGE: &str = include_str!("dashboard/index.html");
/// Its script (`GET /dashboard.js`, a JavaScript module).
pub const SCRIPT: &str = include_str!("dashboard/dashboard.js");
/// Its style sheet (`GET /dashboard.css`).
pub const STYLE: &str = include_str!("dashboard/dashboard.css");
/// Its icon (`GET /favicon.svg`).
pub const ICON: &str = include_str!("dashboard/favicon.svg");

/// The content security policy of the three (CSP Level 3): scripts, styles, images and
/// connections from this origin only (a sweep's plot is shown from a `blob:` URL); no frames,
/// no plugins, no form posts anywhere.
pub const POLICY: &str = "default-src 'none'; script-src 'self'; style-src 'self'; \
     img-src 'self' blob:; connect-src 'self'; form-action 'none'; frame-ancestors 'none'; \
     base-uri 'none'";

fn asset(media: &'static str, body: &'static str) -> Response {
    (
        [
            (header::CONTENT_TYPE, media),
            (header::CACHE_CONTROL, "no-cache"),
            (header::CONTENT_SECURITY_POLICY, POLICY),
            (header::X_CONTENT_TYPE_OPTIONS, "nosniff"),
            (HeaderName::from_static("referrer-policy"), "no-referrer"),
        ],
        body,
    )
        .into_response()
}

/// `GET /`.
pub async fn page() -> Response {
    asset("text/html; charset=utf-8", PAGE)
}

/// `GET /dashboard.js`.
pub async fn script() -> Response {
    asset("text/javascript; charset=utf-8", SCRIPT)
}

/// `GET /dashboard.css`.
pub async fn style() -> Response {
    asset("text/css; charset=utf-8", STYLE)
}

/// `GET /favicon.svg`.
pub async fn icon() -> Response {
    asset("image/svg+xml", ICON)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every URL the page and its script name is this origin's (a path) or a link the user
    /// follows (a viewer's address comes from the API, not from these files).
    #[test]
    fn the_assets_load_nothing_from_elsewhere() {
        for (name, text) in [
            ("index.html", PAGE),
            ("dashboard.js", SCRIPT),
            ("dashboard.css", STYLE),
            ("favicon.svg", ICON),
        ] {
            for attr in ["src=\"", "href=\"", "url(", "import ", "fetch(\"", "@import"] {
                for (at, _) in text.match_indices(attr) {
                    let rest = &text[at + attr.len()..];
                    assert!(
                        !rest.starts_with("http") && !rest.starts_with("//"),
                        "{name} loads {}",
                        &rest[..rest.len().min(60)]
                    );
                }
            }
        }
        assert!(PAGE.contains("src=\"/dashboard.js\"") && PAGE.contains("href=\"/dashboard.css\""));
    }

    #[test]
    fn the_policy_allows_this_origin_only() {
        for d in POLICY.split(';').map(str::trim) {
            let (name, sources) = d.split_once(' ').expect("directive and sources");
            for s in sources.split(' ') {
                assert!(["'self'", "'none'", "blob:"].contains(&s), "{name} allows {s}");
            }
        }
    }
}
