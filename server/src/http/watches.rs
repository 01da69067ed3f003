//! Watches: `GET /api/v1/watches`, `GET/POST /api/v1/rooms/{id}/watches`,
//! `POST /api/v1/watches/{id}/look` (look now) and
//! `POST /api/v1/watches/{id}/remove`. A camera's secret is sealed and
//! never shown again; making a robot watch approves its route once.

use super::auth::SignedIn;
use super::json::{ApiJson, ApiPath};
use super::openapi::{BadRequest, Forbidden, Invalid, NotFound, Unauthorized, WrongType};
use crate::error::AppError;
use crate::service::watches;
use crate::state::AppState;
use crate::watching::setup::WatchError;
use axum::Json;
use axum::extract::State;
use axum::http::StatusCode;
use mars_wire::{NewWatch, WatchView};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

/// The routes under `/api/v1`.
pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(all))
        .routes(routes!(of_room, add))
        .routes(routes!(look))
        .routes(routes!(remove))
}

impl From<WatchError> for AppError {
    fn from(e: WatchError) -> Self {
        match e {
            WatchError::Invalid(m) => AppError::Unprocessable(m),
            WatchError::NotFound(m) => AppError::NotFound(m),
            WatchError::NoKey => AppError::Unavailable(e.to_string()),
            WatchError::Store(s) => s.into(),
        }
    }
}

/// Every watch in force, oldest first.
#[utoipa::path(get, path = "/watches", tag = "caregiver", security(("session" = [])),
    responses((status = 200, description = "the watches", body = Vec<WatchView>),
        (status = 401, response = Unauthorized)))]
async fn all(
    State(state): State<AppState>,
    _who: SignedIn,
) -> Result<Json<Vec<WatchView>>, AppError> {
    Ok(Json(state.store.watches().list(None).await?))
}

/// A room's watches.
#[utoipa::path(get, path = "/rooms/{id}/watches", tag = "caregiver", security(("session" = [])),
    params(("id" = i64, Path, description = "the room")),
    responses((status = 200, description = "its watches", body = Vec<WatchView>),
        (status = 400, response = BadRequest), (status = 401, response = Unauthorized)))]
async fn of_room(
    State(state): State<AppState>,
    _who: SignedIn,
    ApiPath(id): ApiPath<i64>,
) -> Result<Json<Vec<WatchView>>, AppError> {
    Ok(Json(state.store.watches().list(Some(id)).await?))
}

/// Watch a room: by a camera's snapshot URL (its secret sealed, never shown
/// again), or by a robot sent to a viewpoint (this approves its route:
/// its `observe` commands are queued without another approval). It looks
/// at once, then on its schedule.
#[utoipa::path(post, path = "/rooms/{id}/watches", tag = "caregiver", security(("session" = [], "csrf" = [])),
    params(("id" = i64, Path, description = "the room")), request_body = NewWatch,
    responses((status = 201, description = "made, due now", body = WatchView),
        (status = 400, response = BadRequest), (status = 401, response = Unauthorized),
        (status = 403, response = Forbidden), (status = 404, response = NotFound),
        (status = 415, response = WrongType), (status = 422, response = Invalid)))]
async fn add(
    State(state): State<AppState>,
    who: SignedIn,
    ApiPath(id): ApiPath<i64>,
    ApiJson(req): ApiJson<NewWatch>,
) -> Result<(StatusCode, Json<WatchView>), AppError> {
    let user = &who.user;
    let w = watches::add(&state, id, &req, &user.actor()).await?;
    Ok((StatusCode::CREATED, Json(w)))
}

/// Look now, out of schedule.
#[utoipa::path(post, path = "/watches/{id}/look", tag = "caregiver", security(("session" = [], "csrf" = [])),
    params(("id" = i64, Path, description = "the watch")),
    responses((status = 200, description = "due now", body = WatchView),
        (status = 400, response = BadRequest), (status = 401, response = Unauthorized),
        (status = 403, response = Forbidden), (status = 404, response = NotFound)))]
async fn look(
    State(state): State<AppState>,
    who: SignedIn,
    ApiPath(id): ApiPath<i64>,
) -> Result<Json<WatchView>, AppError> {
    let user = &who.user;
    Ok(Json(watches::look(&state, id, &user.actor()).await?))
}

/// End a watch.
#[utoipa::path(post, path = "/watches/{id}/remove", tag = "caregiver", security(("session" = [], "csrf" = [])),
    params(("id" = i64, Path, description = "the watch")),
    responses((status = 204, description = "ended"),
        (status = 400, response = BadRequest), (status = 401, response = Unauthorized),
        (status = 403, response = Forbidden), (status = 404, response = NotFound)))]
async fn remove(
    State(state): State<AppState>,
    who: SignedIn,
    ApiPath(id): ApiPath<i64>,
) -> Result<StatusCode, AppError> {
    let user = &who.user;
    watches::remove(&state, id, &user.actor()).await?;
    Ok(StatusCode::NO_CONTENT)
}
