//! Accounts, managed by an admin: `POST /api/v1/users`.

use super::AppState;
use super::auth::SignedIn;
use super::error::AppError;
use super::json::ApiJson;
use super::openapi::{BadRequest, Conflict, Forbidden, Invalid, Unauthorized, WrongType};
use axum::Json;
use axum::extract::State;
use axum::http::StatusCode;
use mars_wire::{NewUser, Role, User};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

/// The routes under `/api/v1/users`.
pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new().routes(routes!(create))
}

/// Create an account (admin).
#[utoipa::path(post, path = "", tag = "caregiver", security(("session" = [], "csrf" = [])),
    request_body = NewUser,
    responses((status = 201, description = "created", body = User),
        (status = 400, response = BadRequest), (status = 401, response = Unauthorized),
        (status = 403, response = Forbidden), (status = 409, response = Conflict),
        (status = 415, response = WrongType), (status = 422, response = Invalid)))]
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
