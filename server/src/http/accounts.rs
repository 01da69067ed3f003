//! Accounts, managed by an admin: `POST /api/v1/users`.

use super::auth::SignedIn;
use super::json::ApiJson;
use super::json::ApiPath;
use super::openapi::NotFound;
use super::openapi::{BadRequest, Conflict, Forbidden, Invalid, Unauthorized, WrongType};
use crate::error::AppError;
use crate::state::AppState;
use axum::Json;
use axum::extract::State;
use axum::http::StatusCode;
use mars_storage::users::SetDisabled;
use mars_wire::{AccountState, NewUser, User};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

/// The routes under `/api/v1/users`.
pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(create))
        .routes(routes!(disable))
        .routes(routes!(enable))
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
    let admin = &who.user;
    let user = state
        .store
        .users()
        .create_user(&body.username, &body.password, &body.roles, &admin.actor())
        .await?;
    Ok((StatusCode::CREATED, Json(user)))
}

async fn set_disabled(
    state: &AppState,
    who: &SignedIn,
    id: i64,
    disabled: bool,
) -> Result<Json<AccountState>, AppError> {
    let admin = &who.user;
    if disabled && admin.id == id {
        return Err(AppError::Unprocessable(
            "an administrator cannot disable their own account".into(),
        ));
    }
    match state
        .store
        .users()
        .set_disabled(id, disabled, &admin.actor())
        .await?
    {
        SetDisabled::Done => {}
        SetDisabled::NoSuchAccount => {
            return Err(AppError::NotFound(format!("user {id} not found")));
        }
        SetDisabled::LastAdmin => {
            return Err(AppError::Conflict(format!(
                "user {id} is the last enabled administrator: enable or make another one first"
            )));
        }
    }
    if disabled {
        state
            .changes
            .publish(mars_wire::Change::SessionsEnded { user: id });
    }
    Ok(Json(AccountState { id, disabled }))
}

/// Disable an account (admin): it cannot sign in, and its sessions end.
#[utoipa::path(post, path = "/{id}/disable", tag = "caregiver", security(("session" = [], "csrf" = [])),
    params(("id" = i64, Path, description = "the account")),
    responses((status = 200, description = "disabled", body = AccountState),
        (status = 400, response = BadRequest), (status = 401, response = Unauthorized),
        (status = 403, response = Forbidden), (status = 404, response = NotFound),
        (status = 409, response = Conflict), (status = 422, response = Invalid)))]
async fn disable(
    State(state): State<AppState>,
    who: SignedIn,
    ApiPath(id): ApiPath<i64>,
) -> Result<Json<AccountState>, AppError> {
    set_disabled(&state, &who, id, true).await
}

/// Enable a disabled account again (admin).
#[utoipa::path(post, path = "/{id}/enable", tag = "caregiver", security(("session" = [], "csrf" = [])),
    params(("id" = i64, Path, description = "the account")),
    responses((status = 200, description = "enabled", body = AccountState),
        (status = 400, response = BadRequest), (status = 401, response = Unauthorized),
        (status = 403, response = Forbidden), (status = 404, response = NotFound)))]
async fn enable(
    State(state): State<AppState>,
    who: SignedIn,
    ApiPath(id): ApiPath<i64>,
) -> Result<Json<AccountState>, AppError> {
    set_disabled(&state, &who, id, false).await
}
