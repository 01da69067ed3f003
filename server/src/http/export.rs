//! `GET /api/v1/export` (administrators): the home's data in one archive,
//! downloaded ([`crate::service::export`] says what it holds).

use super::auth::SignedIn;
use super::openapi::{Forbidden, Unauthorized};
use crate::service::export;
use crate::state::AppState;
use axum::extract::State;
use axum::http::header;
use axum::response::{IntoResponse, Response};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

/// The route.
pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new().routes(routes!(download))
}

/// The home's data for the person it belongs to: `home.json` (rooms,
/// profiles, analyses, alerts, robots without tokens, accounts without
/// passwords, the audit log) and every photo still kept, as one tar,
/// written as it is sent (no length ahead; a download that stops part-way
/// ends in an error). Audited as `export`, or `export_stopped` with why.
#[utoipa::path(get, path = "/export", tag = "caregiver", security(("session" = [])),
    responses((status = 200, description = "the archive, written as it is sent", content((Vec<u8> = "application/x-tar"))),
        (status = 401, response = Unauthorized), (status = 403, response = Forbidden)))]
async fn download(State(state): State<AppState>, who: SignedIn) -> Response {
    let body = export::stream(
        state.store.clone(),
        state.settings.heartbeat_limit_ms,
        who.user.actor(),
    );
    (
        [
            (header::CONTENT_TYPE, "application/x-tar"),
            (
                header::CONTENT_DISPOSITION,
                "attachment; filename=\"mars-home.tar\"",
            ),
            (header::CACHE_CONTROL, "no-store"),
        ],
        axum::body::Body::from_stream(body),
    )
        .into_response()
}
