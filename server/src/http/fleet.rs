//! Robots from the caregiver's side: `GET /api/v1/robots` (queue state per
//! robot), `POST /api/v1/robots` (admin; the token is in this answer only),
//! `POST /api/v1/robots/{id}/stop` (any signed-in user: stopping must never
//! wait for the right account) and `POST /api/v1/robots/{id}/resume` (caregiver).

use super::AppState;
use super::auth::SignedIn;
use super::error::AppError;
use super::json::{ApiJson, ApiPath};
use axum::extract::State;
use axum::http::StatusCode;
use axum::routing::{get, post};
use axum::{Json, Router};
use mars_storage::profiles::ProfileKind;
use mars_storage::robots::{RobotId, RobotInfo};
use mars_storage::users::Role;
use serde::{Deserialize, Serialize};

/// The routes under `/api/v1/robots`.
pub fn routes() -> Router<AppState> {
    Router::new()
        .route("/", get(list).post(register))
        .route("/{id}/stop", post(stop))
        .route("/{id}/resume", post(resume))
}

/// A robot to register.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NewRobot {
    /// Unique name.
    pub name: String,
    /// Its robot profile (capabilities); plans made for another are refused.
    #[serde(default)]
    pub profile_id: Option<i64>,
}

/// A registered robot and its token, shown this once.
#[derive(Debug, Serialize, Deserialize)]
pub struct Registered {
    /// Id.
    pub id: i64,
    /// Name.
    pub name: String,
    /// The bearer token for the robot API; only its hash is stored.
    pub token: String,
}

async fn list(
    State(state): State<AppState>,
    _who: SignedIn,
) -> Result<Json<Vec<RobotInfo>>, AppError> {
    Ok(Json(state.store.robots().await?))
}

async fn register(
    State(state): State<AppState>,
    who: SignedIn,
    ApiJson(req): ApiJson<NewRobot>,
) -> Result<(StatusCode, Json<Registered>), AppError> {
    let admin = who.require(Role::Admin, "registering a robot")?;
    let name = req.name.trim();
    if name.is_empty() || name.len() > 100 {
        return Err(AppError::Unprocessable(
            "a robot name is 1-100 characters".into(),
        ));
    }
    if let Some(p) = req.profile_id
        && state.store.latest_profile(p).await?.kind != ProfileKind::Robot
    {
        return Err(AppError::Unprocessable(format!(
            "profile {p} is not a robot profile"
        )));
    }
    // Names are unique in the table; a taken one is a conflict, not a failure.
    let (id, token) = match state
        .store
        .register_robot_with(name, req.profile_id, &admin.actor())
        .await
    {
        Err(mars_storage::StoreError::Db(sqlx::Error::Database(d))) if d.is_unique_violation() => {
            return Err(AppError::Conflict(format!(
                "a robot named {name:?} exists already"
            )));
        }
        other => other?,
    };
    Ok((
        StatusCode::CREATED,
        Json(Registered {
            id: id.0,
            name: name.into(),
            token: token.expose().into(),
        }),
    ))
}

async fn stop(
    State(state): State<AppState>,
    who: SignedIn,
    ApiPath(id): ApiPath<i64>,
) -> Result<Json<serde_json::Value>, AppError> {
    if !state
        .store
        .emergency_stop(RobotId(id), &who.user.actor())
        .await?
    {
        return Err(AppError::NotFound(format!("robot {id} not found")));
    }
    Ok(Json(serde_json::json!({ "stopped": id })))
}

async fn resume(
    State(state): State<AppState>,
    who: SignedIn,
    ApiPath(id): ApiPath<i64>,
) -> Result<Json<serde_json::Value>, AppError> {
    let user = who.require(Role::Caregiver, "resuming a robot")?;
    if !state.store.resume_robot(RobotId(id), &user.actor()).await? {
        return Err(AppError::NotFound(format!("robot {id} not found")));
    }
    state.wakers.wake(id);
    Ok(Json(serde_json::json!({ "resumed": id })))
}
