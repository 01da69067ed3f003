//! What every answer of `mars serve` passes through: the Host check (DNS
//! rebinding), the same-origin check on every state-changing request from a
//! browser (login CSRF and forged forms), and the security headers.
//!
//! - Host: a request naming a host outside [`Settings::allowed_hosts`] is
//!   refused (421), so a page on `evil.example` that re-points its name at
//!   this machine reaches nothing. `mars serve` always knows its names
//!   (`crate::config::default_hosts`); an empty list (in-process tests)
//!   turns the check off.
//! - Origin: a POST, PUT, PATCH or DELETE whose `Sec-Fetch-Site` says it
//!   came from another site, or whose `Origin` is not this host and one of
//!   the allowed names, is refused
//!   (403) before anything runs, forms included. Requests that carry
//!   neither are not from a browser page (robots, scripts) and pass; they
//!   still need their token or session and CSRF header. The robot API is
//!   bearer-token only and is not checked for an origin.
//! - Headers: a Content-Security-Policy that allows only this origin, no
//!   inline script but a page's own under its nonce (and no framing), `nosniff`, no referrer to other sites, and `Cache-Control: no-store` on
//!   everything that does not say otherwise (pages, API answers); the
//!   dashboard's own code and style under `/pkg` stay cacheable.

use crate::state::Settings;
use axum::extract::{Request, State};
use axum::http::{HeaderMap, HeaderValue, Method, StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use std::sync::Arc;

/// The Content-Security-Policy of an answer: scripts from this origin
/// only, and inline ones only with `nonce` (a page's, which leptos puts on
/// the scripts that start hydration and carry its data); the wasm needs
/// `wasm-unsafe-eval`. Styles may be inline (the overlay's positions).
/// Everything else is this origin only.
pub fn csp(nonce: Option<&str>) -> String {
    let inline = nonce.map(|n| format!(" 'nonce-{n}'")).unwrap_or_default();
    format!(
        "default-src 'self'; script-src 'self'{inline} 'wasm-unsafe-eval'; \
         style-src 'self' 'unsafe-inline'; img-src 'self' data: blob:; connect-src 'self'; \
         object-src 'none'; base-uri 'none'; form-action 'self'; frame-ancestors 'none'"
    )
}

/// The policy of every answer that is not a page: no inline script at all.
static NO_INLINE: std::sync::LazyLock<HeaderValue> = std::sync::LazyLock::new(|| {
    HeaderValue::from_str(&csp(None)).unwrap_or(HeaderValue::from_static("default-src 'none'"))
});

/// The host name of a `Host` header or an origin's authority, lower case,
/// without port or brackets.
fn host_name(authority: &str) -> String {
    let a = authority.trim().to_ascii_lowercase();
    if let Some(rest) = a.strip_prefix('[') {
        return rest.split(']').next().unwrap_or("").to_owned();
    }
    a.rsplit_once(':')
        .filter(|(_, port)| port.chars().all(|c| c.is_ascii_digit()))
        .map_or(a.clone(), |(h, _)| h.to_owned())
}

/// The authority (host and port) of an `Origin` header, if it is one.
fn origin_authority(origin: &str) -> Option<&str> {
    let rest = origin
        .strip_prefix("http://")
        .or_else(|| origin.strip_prefix("https://"))?;
    Some(rest.split('/').next().unwrap_or(rest))
}

/// Why a request is refused before it runs, if it is.
fn refusal(
    settings: &Settings,
    method: &Method,
    path: &str,
    headers: &HeaderMap,
) -> Option<(StatusCode, &'static str)> {
    let host = headers.get(header::HOST).and_then(|v| v.to_str().ok());
    if let Some(h) = host
        && !settings.allowed_hosts.is_empty()
        && !settings
            .allowed_hosts
            .iter()
            .any(|a| a.eq_ignore_ascii_case(&host_name(h)))
    {
        return Some((
            StatusCode::MISDIRECTED_REQUEST,
            "this server does not answer to that host name (see allowed_hosts)",
        ));
    }
    let changes = !matches!(*method, Method::GET | Method::HEAD | Method::OPTIONS);
    if !changes || path.starts_with("/api/v1/robot/") {
        return None;
    }
    let text = |name: &str| headers.get(name).and_then(|v| v.to_str().ok());
    // Browsers that send Sec-Fetch-Site say it plainly; trust it first
    // (an Origin of `null` comes with some same-origin form posts).
    if let Some(site) = text("sec-fetch-site") {
        if matches!(site, "same-origin" | "none") {
            return None;
        }
        return Some((
            StatusCode::FORBIDDEN,
            "refused: the request came from another site",
        ));
    }
    if let Some(origin) = text("origin") {
        // The Origin must be this very authority (Host, port included) and
        // one of the allowed names: a rebound name fails the second even
        // when its Host and Origin agree.
        let same = match (origin_authority(origin), host) {
            (Some(o), Some(h)) => {
                o.eq_ignore_ascii_case(h.trim())
                    && (settings.allowed_hosts.is_empty()
                        || settings
                            .allowed_hosts
                            .iter()
                            .any(|a| a.eq_ignore_ascii_case(&host_name(o))))
            }
            _ => false,
        };
        if !same {
            return Some((
                StatusCode::FORBIDDEN,
                "refused: the request came from another origin",
            ));
        }
    }
    None
}

/// The middleware: refuse what [`refusal`] names, then add the headers.
pub async fn guard(State(settings): State<Arc<Settings>>, req: Request, next: Next) -> Response {
    let path = req.uri().path().to_owned();
    let mut res = match refusal(&settings, req.method(), &path, req.headers()) {
        Some((status, why)) => {
            tracing::warn!(path, %status, why, "request refused by the guard");
            (
                status,
                axum::Json(mars_wire::ErrorBody { error: why.into() }),
            )
                .into_response()
        }
        None => next.run(req).await,
    };
    let h = res.headers_mut();
    // A page brings its own, with its nonce.
    if !h.contains_key(header::CONTENT_SECURITY_POLICY) {
        h.insert(header::CONTENT_SECURITY_POLICY, NO_INLINE.clone());
    }
    h.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    h.insert(header::X_FRAME_OPTIONS, HeaderValue::from_static("DENY"));
    h.insert(
        header::REFERRER_POLICY,
        HeaderValue::from_static("same-origin"),
    );
    if !h.contains_key(header::CACHE_CONTROL) && !path.starts_with("/pkg/") {
        h.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    }
    res
}

#[cfg(test)]
mod tests {
    use super::*;

    fn headers(pairs: &[(&'static str, &str)]) -> HeaderMap {
        let mut h = HeaderMap::new();
        for (k, v) in pairs {
            h.insert(*k, HeaderValue::from_str(v).expect("value"));
        }
        h
    }

    #[test]
    fn host_names_lose_port_and_brackets() {
        assert_eq!(host_name("LocalHost:8080"), "localhost");
        assert_eq!(host_name("[::1]:8080"), "::1");
        assert_eq!(host_name("127.0.0.1"), "127.0.0.1");
    }

    #[test]
    fn cross_site_changes_are_refused_and_same_site_ones_pass() {
        let s = Settings {
            allowed_hosts: vec!["localhost".into(), "127.0.0.1".into()],
            ..Settings::default()
        };
        let post = Method::POST;
        let here = [("host", "127.0.0.1:8080")];
        assert!(refusal(&s, &post, "/ui/auth/login", &headers(&here)).is_none());
        let same = [
            ("host", "127.0.0.1:8080"),
            ("origin", "http://127.0.0.1:8080"),
        ];
        assert!(refusal(&s, &post, "/ui/auth/login", &headers(&same)).is_none());
        let evil = [
            ("host", "127.0.0.1:8080"),
            ("origin", "http://evil.example"),
        ];
        assert_eq!(
            refusal(&s, &post, "/ui/auth/login", &headers(&evil)).map(|r| r.0),
            Some(StatusCode::FORBIDDEN)
        );
        // Chromium posts some same-origin forms with `Origin: null`.
        let null = [
            ("host", "127.0.0.1:8080"),
            ("origin", "null"),
            ("sec-fetch-site", "same-origin"),
        ];
        assert!(refusal(&s, &post, "/ui/auth/login", &headers(&null)).is_none());
        let fetch = [("host", "127.0.0.1:8080"), ("sec-fetch-site", "cross-site")];
        assert!(refusal(&s, &post, "/api/v1/plans/plan-1/approve", &headers(&fetch)).is_some());
        // Reading is not refused for its origin; robots carry no origin check.
        assert!(refusal(&s, &Method::GET, "/", &headers(&evil)).is_none());
        assert!(refusal(&s, &post, "/api/v1/robot/lease", &headers(&evil)).is_none());
        // DNS rebinding: another name for this address.
        let rebound = [("host", "evil.example:8080")];
        assert_eq!(
            refusal(&s, &Method::GET, "/", &headers(&rebound)).map(|r| r.0),
            Some(StatusCode::MISDIRECTED_REQUEST)
        );
        // Another port of an allowed name is another origin.
        let other_port = [
            ("host", "127.0.0.1:8080"),
            ("origin", "http://127.0.0.1:3000"),
        ];
        assert!(refusal(&s, &post, "/ui/auth/login", &headers(&other_port)).is_some());
    }

    /// Listening on every address (the real-robot setup): a JSON sign-in
    /// through a rebound name, its Host and Origin agreeing, is refused.
    #[test]
    fn a_rebound_name_is_refused_when_listening_on_every_address() {
        let s = Settings {
            allowed_hosts: crate::config::default_hosts(Some("0.0.0.0:8080")),
            ..Settings::default()
        };
        let rebound = [
            ("host", "rebind.example:8080"),
            ("origin", "http://rebind.example:8080"),
            ("content-type", "application/json"),
        ];
        assert_eq!(
            refusal(&s, &Method::POST, "/api/v1/auth/login", &headers(&rebound)).map(|r| r.0),
            Some(StatusCode::MISDIRECTED_REQUEST)
        );
        // An allowed Host with a rebound Origin is another origin.
        let mixed = [
            ("host", "localhost:8080"),
            ("origin", "http://rebind.example:8080"),
        ];
        assert_eq!(
            refusal(&s, &Method::POST, "/api/v1/auth/login", &headers(&mixed)).map(|r| r.0),
            Some(StatusCode::FORBIDDEN)
        );
        let local = [
            ("host", "localhost:8080"),
            ("origin", "http://localhost:8080"),
        ];
        assert!(refusal(&s, &Method::POST, "/api/v1/auth/login", &headers(&local)).is_none());
    }
}
