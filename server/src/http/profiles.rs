//! Profiles: `GET/POST /api/v1/profiles`, `GET/PUT /api/v1/profiles/{id}`
//! (a PUT saves a new version; old versions stay), and
//! `GET /api/v1/profile-versions/{id}`.

use super::auth::SignedIn;
use super::json::ApiJson;
use super::json::ApiPath;
use super::openapi::{BadRequest, Conflict, Forbidden, Invalid, NotFound, Unauthorized, WrongType};
use crate::error::{AppError, MAX_NAME_CHARS, bounded};
use crate::state::AppState;
use axum::Json;
use axum::extract::State;
use axum::http::StatusCode;
use mars_wire::{NewProfile, ProfileBody, ProfileUpdate, ProfileVersion};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

/// The routes under `/api/v1`.
pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(list, create))
        .routes(routes!(history, update))
        .routes(routes!(version))
}

/// The latest version of every person and robot profile.
#[utoipa::path(get, path = "/profiles", tag = "caregiver", security(("session" = [])),
    responses((status = 200, description = "one line a profile", body = Vec<ProfileVersion>),
        (status = 401, response = Unauthorized)))]
async fn list(
    State(state): State<AppState>,
    _who: SignedIn,
) -> Result<Json<Vec<ProfileVersion>>, AppError> {
    Ok(Json(state.store.profiles().list().await?))
}

/// Create a profile (version 1); person bodies take the defaults of behaviour.md §2 for missing fields.
#[utoipa::path(post, path = "/profiles", tag = "caregiver", security(("session" = [], "csrf" = [])),
    request_body = NewProfile,
    responses((status = 201, description = "created", body = ProfileVersion),
        (status = 400, response = BadRequest), (status = 401, response = Unauthorized),
        (status = 403, response = Forbidden), (status = 409, response = Conflict),
        (status = 415, response = WrongType), (status = 422, response = Invalid)))]
async fn create(
    State(state): State<AppState>,
    who: SignedIn,
    ApiJson(p): ApiJson<NewProfile>,
) -> Result<(StatusCode, Json<ProfileVersion>), AppError> {
    let user = &who.user;
    bounded("name", &p.name, MAX_NAME_CHARS)?;
    let body = ProfileBody::parse(p.kind, &p.body)
        .map_err(|e| AppError::Unprocessable(format!("invalid profile body: {e}")))?;
    let v = state
        .store
        .profiles()
        .create_profile(&p.name, &body, &user.actor())
        .await?;
    Ok((StatusCode::CREATED, Json(v)))
}

/// Every version of a profile.
#[utoipa::path(get, path = "/profiles/{id}", tag = "caregiver", security(("session" = [])),
    params(("id" = i64, Path, description = "the profile")),
    responses((status = 200, description = "oldest first", body = Vec<ProfileVersion>),
        (status = 400, response = BadRequest), (status = 401, response = Unauthorized),
        (status = 404, response = NotFound)))]
async fn history(
    State(state): State<AppState>,
    _who: SignedIn,
    ApiPath(id): ApiPath<i64>,
) -> Result<Json<Vec<ProfileVersion>>, AppError> {
    Ok(Json(state.store.profiles().profile_history(id).await?))
}

/// Save a new version; old versions and the analyses that used them stay.
#[utoipa::path(put, path = "/profiles/{id}", tag = "caregiver", security(("session" = [], "csrf" = [])),
    params(("id" = i64, Path, description = "the profile")), request_body = ProfileUpdate,
    responses((status = 200, description = "the new version", body = ProfileVersion),
        (status = 400, response = BadRequest), (status = 401, response = Unauthorized),
        (status = 403, response = Forbidden), (status = 404, response = NotFound),
        (status = 415, response = WrongType), (status = 422, response = Invalid)))]
async fn update(
    State(state): State<AppState>,
    who: SignedIn,
    ApiPath(id): ApiPath<i64>,
    ApiJson(p): ApiJson<ProfileUpdate>,
) -> Result<Json<ProfileVersion>, AppError> {
    let user = &who.user;
    let kind = state.store.profiles().latest_profile(id).await?.kind;
    let body = ProfileBody::parse(kind, &p.body)
        .map_err(|e| AppError::Unprocessable(format!("invalid profile body: {e}")))?;
    Ok(Json(
        state
            .store
            .profiles()
            .update_profile(id, &body, &user.actor())
            .await?,
    ))
}

/// One exact profile version.
#[utoipa::path(get, path = "/profile-versions/{id}", tag = "caregiver", security(("session" = [])),
    params(("id" = i64, Path, description = "the version")),
    responses((status = 200, description = "the version", body = ProfileVersion),
        (status = 400, response = BadRequest), (status = 401, response = Unauthorized),
        (status = 404, response = NotFound)))]
async fn version(
    State(state): State<AppState>,
    _who: SignedIn,
    ApiPath(id): ApiPath<i64>,
) -> Result<Json<ProfileVersion>, AppError> {
    Ok(Json(state.store.profiles().profile_version(id).await?))
}
