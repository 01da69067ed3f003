//! The API's routes under `/api/v1` (the caregiver API, the photo upload
//! and the robot API, each with its body limit), the guard, timeout and
//! tracing around them, and `/api/v1/status`.

use super::{
    accounts, ack, alert_settings, analyses, auth, export, fleet, guard, live, observations,
    openapi, plans, profiles, records, robot_api, rooms, watches,
};
use crate::error::AppError;
use crate::state::{AppState, Settings};
use axum::extract::DefaultBodyLimit;
use axum::{Json, Router};
use mars_wire::{LlmStatus, Status};
use serde_json::Value;
use std::sync::Arc;
use std::sync::OnceLock;
use std::time::Duration;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

/// Largest JSON request body, bytes (a scene of 1000 objects fits).
pub const MAX_BODY_BYTES: usize = 4 * 1024 * 1024;
/// Largest robot API body, bytes.
pub const MAX_ROBOT_BODY_BYTES: usize = 16 * 1024;
/// Longest request, long polls included.
pub const REQUEST_TIMEOUT: Duration = Duration::from_secs(40);

fn limit(bytes: usize) -> tower_http::limit::RequestBodyLimitLayer {
    tower_http::limit::RequestBodyLimitLayer::new(bytes)
}

/// The API's routes under `/api/v1`, documented as they are routed: what
/// [`openapi::spec`] is generated from, and (with state) what is served.
pub(crate) fn api_routes() -> OpenApiRouter<AppState> {
    let caregiver = OpenApiRouter::new()
        .nest("/auth", auth::routes())
        .nest("/users", accounts::routes())
        .nest("/invitations", accounts::invitation_routes())
        .nest("/plans", plans::routes())
        .nest("/robots", fleet::routes())
        .merge(profiles::routes())
        .merge(analyses::routes())
        .merge(rooms::routes())
        .merge(watches::routes())
        .merge(records::routes())
        .merge(alert_settings::routes())
        .merge(export::routes())
        .routes(routes!(document))
        .routes(routes!(status))
        .routes(routes!(live::events))
        .layer(DefaultBodyLimit::disable())
        .layer(limit(MAX_BODY_BYTES));
    let photos = analyses::photo_routes()
        .layer(DefaultBodyLimit::disable())
        .layer(limit(mars_perception::image_input::MAX_BYTES + 1024));
    let robot = robot_api::routes()
        .layer(DefaultBodyLimit::disable())
        .layer(limit(MAX_ROBOT_BODY_BYTES))
        .merge(
            OpenApiRouter::new()
                .routes(routes!(observations::observe))
                .layer(DefaultBodyLimit::disable())
                .layer(limit(
                    2 * mars_perception::image_input::MAX_BYTES
                        + observations::MAX_OBSERVATION_BYTES
                        + 4096,
                )),
        );
    OpenApiRouter::new().nest("/api/v1", caregiver.merge(photos).nest("/robot", robot))
}

/// The API's routes, without a fallback or outer layers.
pub(crate) fn api(state: AppState) -> Router {
    let (routes, _doc) = api_routes().split_for_parts();
    routes
        .layer(axum::middleware::from_fn_with_state(
            state.clone(),
            super::gate::gate,
        ))
        .merge(ack::routes().layer(limit(MAX_ROBOT_BODY_BYTES)))
        .with_state(state)
}

/// One request through the API router in-process (no socket): the answer's
/// head, and its body unless it could not be read whole (over
/// [`MAX_BODY_BYTES`]). Used by server-side rendering and the form adapters.
pub(crate) async fn call_in_process(
    api: &Router,
    req: axum::http::Request<axum::body::Body>,
) -> (axum::http::response::Parts, Option<axum::body::Bytes>) {
    use tower::ServiceExt;
    let resp = match api.clone().oneshot(req).await {
        Ok(r) => r,
        Err(never) => match never {},
    };
    let (head, body) = resp.into_parts();
    (head, axum::body::to_bytes(body, MAX_BODY_BYTES).await.ok())
}

pub(crate) async fn no_endpoint() -> AppError {
    AppError::NotFound("no such endpoint: see /api/v1/openapi.json".into())
}

/// The guard (host, origin, security headers), the timeout and request
/// tracing around everything served.
pub(crate) fn outer(r: Router, settings: Arc<Settings>) -> Router {
    r.layer(axum::middleware::from_fn_with_state(settings, guard::guard))
        .layer(tower_http::timeout::TimeoutLayer::with_status_code(
            axum::http::StatusCode::REQUEST_TIMEOUT,
            REQUEST_TIMEOUT,
        ))
        .layer(tower_http::trace::TraceLayer::new_for_http())
}

/// The API alone (every unknown path is a JSON 404): what robots and API
/// clients need, and what the API tests drive.
pub fn router(state: AppState) -> Router {
    let settings = state.settings.clone();
    outer(api(state).fallback(no_endpoint), settings)
}

/// What this server can do, and where data goes. Without a session it
/// says whether perception runs and whether photos leave the machine, but
/// no paths, model names or endpoints.
#[utoipa::path(get, path = "/status", tag = "meta", security(()),
    responses((status = 200, description = "perception, the language model, the privacy line", body = Status)))]
async fn status(
    axum::extract::State(state): axum::extract::State<AppState>,
    headers: axum::http::HeaderMap,
) -> axum::Json<Status> {
    let signed_in = auth::has_session(&state, &headers).await;
    let llm = state.analyzer.llm();
    let privacy = match llm {
        Some(l) if l.sends_away() => {
            let how = if l.endpoint.blur_people {
                "people pixelated first"
            } else {
                "people not blurred"
            };
            if signed_in {
                format!(
                    "scene data and photos are sent to {} ({how})",
                    l.endpoint.base_url
                )
            } else {
                format!(
                    "scene data and photos are sent to a model service outside this machine ({how})"
                )
            }
        }
        _ => Status::LOCAL.into(),
    };
    let llm = llm.filter(|_| signed_in).map(|l| LlmStatus {
        endpoint: l.endpoint.base_url.clone(),
        model: l.endpoint.model.clone(),
        local: l.endpoint.is_local(),
        people_blurred: l.endpoint.blur_people,
        agents: l.backends,
    });
    axum::Json(Status {
        perception: state.analyzer.has_perception(),
        models: if signed_in {
            state.analyzer.perception_note()
        } else {
            String::new()
        },
        llm,
        privacy,
    })
}

/// The document, built once from the routes.
pub fn spec() -> &'static Value {
    static DOC: OnceLock<Value> = OnceLock::new();
    DOC.get_or_init(|| {
        let generated = api_routes().into_openapi();
        openapi::complete(serde_json::to_value(generated).unwrap_or(Value::Null))
    })
}

/// This document.
#[utoipa::path(get, path = "/openapi.json", tag = "meta", security(()),
    responses((status = 200, description = "the OpenAPI 3.1 document", body = Object)))]
pub async fn document() -> Json<Value> {
    Json(spec().clone())
}
