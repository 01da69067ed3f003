//! Accounts, managed by an admin: `POST /api/v1/users`.

use super::AppState;
use super::auth::SignedIn;
use super::error::AppError;
use super::json::ApiJson;
use axum::extract::State;
use axum::http::StatusCode;
use axum::routing::post;
use axum::{Json, Router};
use mars_storage::users::{Role, User};
use serde::Deserialize;

/// The routes under `/api/v1/users`.
pub fn routes() -> Router<AppState> {
    Router::new().route("/", post(create))
}

/// A new account.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NewUser {
    /// 1-64 letters, digits or . _ - @.
    pub username: String,
    /// At least 10 characters; stored as an argon2id hash.
    pub password: String,
    /// caregiver and/or admin.
    pub roles: Vec<Role>,
}

async fn create(
    State(state): State<AppState>,
    who: SignedIn,
    ApiJson(body): ApiJson<NewUser>,
) -> Result<(StatusCode, Json<User>), AppError> {
    let admin = who.require(Role::Admin, "creating accounts")?;
    let user = state
        .store
        .create_user(&body.username, &body.password, &body.roles, &admin.actor())
        .await?;
    Ok((StatusCode::CREATED, Json(user)))
}
