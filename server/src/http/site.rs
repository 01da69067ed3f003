//! Everything `mars serve` answers: the API, the dashboard's pages
//! (server-rendered by `mars-app`, hydrated by its wasm from the site
//! folder), the form adapters under `/ui`, and the static files.

use super::forms;
use super::routes::{api, call_in_process, no_endpoint, outer};
use crate::state::AppState;
use axum::Router;
use axum::body::Body;
use axum::routing::any;
use leptos::prelude::{LeptosOptions, provide_context};
use leptos_axum::{
    AxumRouteListing, LeptosRoutes, file_and_error_handler_with_context, generate_route_list,
};
use mars_app::api::{Api, ApiFuture};
use std::path::{Path, PathBuf};
use std::sync::{Arc, OnceLock};

/// The dashboard's files attached to this executable (by `mars
/// attach-site`, which `cargo xtask release` runs; see [`crate::bundle`]):
/// each path under the site root with its bytes, read once; empty when it
/// carries none, or they cannot be read (then said in the log).
fn attached() -> &'static [(String, Vec<u8>)] {
    static FILES: OnceLock<Vec<(String, Vec<u8>)>> = OnceLock::new();
    FILES.get_or_init(|| {
        let read = std::env::current_exe()
            .map_err(|e| e.to_string())
            .and_then(|exe| crate::bundle::read(&exe).map_err(|e| e.to_string()));
        read.unwrap_or_else(|e| {
            tracing::warn!(error = %e, "the dashboard's files attached to this binary cannot be read");
            Vec::new()
        })
    })
}

/// The folder a build without embedded files reads the site from by default.
pub const DEFAULT_SITE: &str = "target/site";

/// Where the dashboard's built browser files come from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SiteFiles {
    /// A folder on disk: `--site` (`LEPTOS_SITE_ROOT`), or [`DEFAULT_SITE`]
    /// when this binary embeds none.
    Folder(PathBuf),
    /// The files attached to this binary.
    Embedded,
}

impl SiteFiles {
    /// A folder given on the command line wins; else the embedded files,
    /// when this binary has them; else [`DEFAULT_SITE`].
    pub fn choose(given: Option<&Path>) -> Self {
        match given {
            Some(dir) => SiteFiles::Folder(dir.to_path_buf()),
            None if !attached().is_empty() => SiteFiles::Embedded,
            None => SiteFiles::Folder(PathBuf::from(DEFAULT_SITE)),
        }
    }

    /// Whether the browser half of the dashboard is there; without it pages
    /// still render and forms still work, without live updates.
    pub fn has_browser_code(&self) -> bool {
        match self {
            SiteFiles::Folder(dir) => has_browser_code(dir),
            SiteFiles::Embedded => embedded("pkg/mars.wasm").is_some(),
        }
    }

    /// Where they are, in words.
    pub fn describe(&self) -> String {
        match self {
            SiteFiles::Folder(dir) => dir.display().to_string(),
            SiteFiles::Embedded => format!("this binary ({} embedded files)", attached().len()),
        }
    }
}

/// An embedded file by its path under the site root.
fn embedded(path: &str) -> Option<&'static [u8]> {
    attached()
        .iter()
        .find(|(p, _)| p == path)
        .map(|(_, b)| b.as_slice())
}

/// The media type of a site file, by its extension.
fn media_type(path: &str) -> &'static str {
    match path.rsplit('.').next() {
        Some("js") => "text/javascript",
        Some("wasm") => "application/wasm",
        Some("css") => "text/css",
        Some("svg") => "image/svg+xml",
        Some("png") => "image/png",
        Some("ico") => "image/x-icon",
        Some("html") => "text/html; charset=utf-8",
        _ => "application/octet-stream",
    }
}

/// An embedded file as a response, for GET and HEAD.
fn embedded_response(uri: &http::Uri, method: &http::Method) -> Option<axum::response::Response> {
    if method != http::Method::GET && method != http::Method::HEAD {
        return None;
    }
    let path = uri.path().trim_start_matches('/');
    let bytes = embedded(path)?;
    let body = if method == http::Method::HEAD {
        Body::empty()
    } else {
        Body::from(bytes)
    };
    axum::response::Response::builder()
        .header(http::header::CONTENT_TYPE, media_type(path))
        .header(http::header::CONTENT_LENGTH, bytes.len())
        .body(body)
        .ok()
}

/// The caregiver API as a function for server-side rendering: a request
/// through the router in-process, no socket.
fn in_process(api: Router) -> Api {
    Api(Arc::new(move |req: http::Request<String>| -> ApiFuture {
        let api = api.clone();
        Box::pin(async move {
            let (head, body) = call_in_process(&api, req.map(Body::from)).await;
            match body {
                Some(b) => (
                    head.status.as_u16(),
                    String::from_utf8_lossy(&b).into_owned(),
                ),
                None => (
                    500,
                    serde_json::json!({ "error": "the answer could not be read" }).to_string(),
                ),
            }
        })
    }))
}

/// Where the dashboard's files are and what they are called.
pub fn options(site_root: &Path) -> LeptosOptions {
    LeptosOptions::builder()
        .output_name("mars")
        .site_root(site_root.to_string_lossy().into_owned())
        .site_pkg_dir("pkg")
        .build()
}

/// Whether the browser half of the dashboard was built into `site_root`;
/// without it pages still render and forms still work, without live updates.
pub fn has_browser_code(site_root: &Path) -> bool {
    site_root.join("pkg").join("mars.wasm").is_file()
}

/// The dashboard's routes, listed once per process. Listing them renders
/// the app in a mode that stalls a page rendering at the same time on
/// another thread (now and then, forever), so a second site in the same
/// process (tests, or one per listener) reuses the first listing.
fn routes() -> Vec<AxumRouteListing> {
    static ROUTES: OnceLock<Vec<AxumRouteListing>> = OnceLock::new();
    ROUTES
        .get_or_init(|| generate_route_list(mars_app::App))
        .clone()
}

/// The nonce of one page's own inline scripts, made fresh per request by
/// [`page_policy`] and handed to leptos, which puts it on the scripts that
/// start hydration and carry the page's data.
#[derive(Clone)]
struct PageNonce(String);

/// Gives each page request a fresh nonce and its answer the
/// Content-Security-Policy naming it, so no other inline script runs.
async fn page_policy(
    mut req: http::Request<Body>,
    next: axum::middleware::Next,
) -> axum::response::Response {
    use base64::Engine as _;
    let nonce = base64::engine::general_purpose::URL_SAFE_NO_PAD.encode(rand::random::<[u8; 16]>());
    let policy = http::HeaderValue::from_str(&super::guard::csp(Some(&nonce)));
    req.extensions_mut().insert(PageNonce(nonce));
    let mut res = next.run(req).await;
    if let Ok(policy) = policy {
        res.headers_mut()
            .insert(http::header::CONTENT_SECURITY_POLICY, policy);
    }
    res
}

/// Puts the request's [`PageNonce`] where leptos looks for it.
fn provide_page_nonce() {
    if let Some(nonce) = leptos::prelude::use_context::<http::request::Parts>()
        .and_then(|p| p.extensions.get::<PageNonce>().cloned())
    {
        provide_context(leptos::nonce::Nonce::from_value(nonce.0));
    }
}

/// The whole site, its browser files read from `site_root`.
pub fn site(state: AppState, site_root: &Path) -> Router {
    site_from(state, &SiteFiles::Folder(site_root.to_path_buf()))
}

/// The whole site, its browser files from a folder or from this binary.
pub fn site_from(state: AppState, files: &SiteFiles) -> Router {
    let settings = state.settings.clone();
    let api_routes = api(state);
    let api_fn = in_process(api_routes.clone());
    let options = match files {
        SiteFiles::Folder(dir) => options(dir),
        // No folder: the file handler below finds nothing on disk and the
        // embedded files answer first.
        SiteFiles::Embedded => options(Path::new("/nonexistent-mars-site")),
    };
    let context = move || {
        provide_context(api_fn.clone());
        provide_page_nonce();
    };
    let shell = {
        let o = options.clone();
        move || mars_app::shell(o.clone())
    };
    let from_disk = file_and_error_handler_with_context(context.clone(), mars_app::shell);
    let use_embedded = *files == SiteFiles::Embedded;
    let fallback = move |uri: http::Uri,
                         state: axum::extract::State<LeptosOptions>,
                         req: http::Request<Body>| {
        let from_disk = from_disk.clone();
        async move {
            if use_embedded && let Some(res) = embedded_response(&uri, req.method()) {
                return res;
            }
            from_disk(uri, state, req).await
        }
    };
    let pages = Router::<LeptosOptions>::new()
        .leptos_routes_with_context(&options, routes(), context.clone(), shell)
        .fallback(fallback)
        .with_state(options)
        .layer(axum::middleware::from_fn(page_policy))
        // The wasm is 1.7 MB, 0.65 MB gzipped.
        .layer(tower_http::compression::CompressionLayer::new());
    outer(
        api_routes
            .clone()
            .route("/api/{*rest}", any(no_endpoint))
            .merge(forms::routes(api_routes))
            .merge(pages),
        settings,
    )
}
