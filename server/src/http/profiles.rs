//! Profiles: `GET/POST /api/v1/profiles`, `GET/PUT /api/v1/profiles/{id}`
//! (a PUT saves a new version; old versions stay), and
//! `GET /api/v1/profile-versions/{id}`.

use super::AppState;
use super::auth::SignedIn;
use super::error::AppError;
use super::json::ApiJson;
use super::json::ApiPath;
use axum::extract::State;
use axum::http::StatusCode;
use axum::routing::get;
use axum::{Json, Router};
use mars_storage::profiles::{ProfileBody, ProfileKind, ProfileVersion};
use mars_storage::users::Role;
use serde::Deserialize;

/// The routes under `/api/v1`.
pub fn routes() -> Router<AppState> {
    Router::new()
        .route("/profiles", get(list).post(create))
        .route("/profiles/{id}", get(history).put(update))
        .route("/profile-versions/{id}", get(version))
}

/// A new profile.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NewProfile {
    /// Unique per kind.
    pub name: String,
    /// person or robot.
    pub kind: ProfileKind,
    /// A person profile (thresholds of SPEC) or robot capabilities; missing
    /// person fields take SPEC defaults.
    pub body: serde_json::Value,
}

/// A new version of a profile.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProfileUpdate {
    /// The whole new body.
    pub body: serde_json::Value,
}

async fn list(
    State(state): State<AppState>,
    _who: SignedIn,
) -> Result<Json<Vec<ProfileVersion>>, AppError> {
    Ok(Json(state.store.profiles().await?))
}

async fn create(
    State(state): State<AppState>,
    who: SignedIn,
    ApiJson(p): ApiJson<NewProfile>,
) -> Result<(StatusCode, Json<ProfileVersion>), AppError> {
    let user = who.require(Role::Caregiver, "creating a profile")?;
    let body = ProfileBody::parse(p.kind, &p.body)
        .map_err(|e| AppError::Unprocessable(format!("invalid profile body: {e}")))?;
    let v = state
        .store
        .create_profile(&p.name, &body, &user.actor())
        .await?;
    Ok((StatusCode::CREATED, Json(v)))
}

async fn history(
    State(state): State<AppState>,
    _who: SignedIn,
    ApiPath(id): ApiPath<i64>,
) -> Result<Json<Vec<ProfileVersion>>, AppError> {
    Ok(Json(state.store.profile_history(id).await?))
}

async fn update(
    State(state): State<AppState>,
    who: SignedIn,
    ApiPath(id): ApiPath<i64>,
    ApiJson(p): ApiJson<ProfileUpdate>,
) -> Result<Json<ProfileVersion>, AppError> {
    let user = who.require(Role::Caregiver, "changing a profile")?;
    let kind = state.store.latest_profile(id).await?.kind;
    let body = ProfileBody::parse(kind, &p.body)
        .map_err(|e| AppError::Unprocessable(format!("invalid profile body: {e}")))?;
    Ok(Json(
        state.store.update_profile(id, &body, &user.actor()).await?,
    ))
}

async fn version(
    State(state): State<AppState>,
    _who: SignedIn,
    ApiPath(id): ApiPath<i64>,
) -> Result<Json<ProfileVersion>, AppError> {
    Ok(Json(state.store.profile_version(id).await?))
}
