//! Everything `mars serve` answers: the API, the dashboard's pages
//! (server-rendered by `mars-app`, hydrated by its wasm from the site
//! folder), the form adapters under `/ui`, and the static files.

use super::{AppState, api, call_in_process, forms, no_endpoint, outer};
use axum::Router;
use axum::body::Body;
use axum::routing::any;
use leptos::prelude::{LeptosOptions, provide_context};
use leptos_axum::{
    AxumRouteListing, LeptosRoutes, file_and_error_handler_with_context, generate_route_list,
};
use mars_app::api::{Api, ApiFuture};
use std::path::Path;
use std::sync::{Arc, OnceLock};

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

/// The whole site.
pub fn site(state: AppState, site_root: &Path) -> Router {
    let settings = state.settings.clone();
    let api_routes = api(state);
    let api_fn = in_process(api_routes.clone());
    let options = options(site_root);
    let context = move || provide_context(api_fn.clone());
    let shell = {
        let o = options.clone();
        move || mars_app::shell(o.clone())
    };
    let pages = Router::<LeptosOptions>::new()
        .leptos_routes_with_context(&options, routes(), context.clone(), shell)
        .fallback(file_and_error_handler_with_context(
            context,
            mars_app::shell,
        ))
        .with_state(options)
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
