//! Accounts, managed by an admin: `/api/v1/users`, and the one-time links
//! (`/api/v1/invitations`) through which an account's owner chooses the
//! password: an invitation, or a reset.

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
use mars_storage::users::{Link, Reset, SetDisabled};
use mars_wire::{
    AcceptInvitation, Accepted, Account, AccountState, Invitation, NewInvitation, NewRoles,
    NewUser, User,
};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

/// The routes under `/api/v1/users`.
pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(create))
        .routes(routes!(disable))
        .routes(routes!(enable))
        .routes(routes!(list))
        .routes(routes!(reset))
        .routes(routes!(set_roles))
}

/// The routes under `/api/v1/invitations`.
pub fn invitation_routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(invite))
        .routes(routes!(accept))
}

/// The link as the API gives it: its path on this site.
fn invitation(link: Link) -> Invitation {
    Invitation {
        path: format!("/invite/{}", link.token),
        user: link.user,
        expires_ms: link.expires_ms,
    }
}

/// Every account, with its roles, state and when it was last used (admin).
#[utoipa::path(get, path = "", tag = "caregiver", security(("session" = [])),
    responses((status = 200, description = "the accounts, by name", body = [Account]),
        (status = 401, response = Unauthorized), (status = 403, response = Forbidden)))]
async fn list(State(state): State<AppState>) -> Result<Json<Vec<Account>>, AppError> {
    Ok(Json(state.store.users().accounts().await?))
}

/// Reset an account's password (admin): the old one stops working, its
/// sessions end, and the link returned (shown once) lets its owner choose
/// a new one. Your own password you change on your account page instead.
#[utoipa::path(post, path = "/{id}/reset", tag = "caregiver", security(("session" = [], "csrf" = [])),
    params(("id" = i64, Path, description = "the account")),
    responses((status = 200, description = "reset: the link to choose a new password", body = Invitation),
        (status = 401, response = Unauthorized), (status = 403, response = Forbidden),
        (status = 404, response = NotFound), (status = 422, response = Invalid)))]
async fn reset(
    State(state): State<AppState>,
    who: SignedIn,
    ApiPath(id): ApiPath<i64>,
) -> Result<Json<Invitation>, AppError> {
    if who.user.id == id {
        return Err(AppError::Unprocessable(
            "change your own password on your account page, with the one you have".into(),
        ));
    }
    match state
        .store
        .users()
        .reset_password(id, &who.user.actor())
        .await?
    {
        Reset::Done(link) => {
            state
                .changes
                .publish(mars_wire::Change::SessionsEnded { user: id });
            Ok(Json(invitation(link)))
        }
        Reset::NoSuchAccount => Err(AppError::NotFound(format!("user {id} not found"))),
    }
}

/// Invite someone (admin): their account, with its roles, and a one-time
/// link (shown once, working for 7 days) through which they choose their
/// password. Until then the account cannot sign in.
#[utoipa::path(post, path = "", tag = "caregiver", security(("session" = [], "csrf" = [])),
    request_body = NewInvitation,
    responses((status = 201, description = "invited: the link to hand over", body = Invitation),
        (status = 400, response = BadRequest), (status = 401, response = Unauthorized),
        (status = 403, response = Forbidden), (status = 409, response = Conflict),
        (status = 415, response = WrongType), (status = 422, response = Invalid)))]
async fn invite(
    State(state): State<AppState>,
    who: SignedIn,
    ApiJson(body): ApiJson<NewInvitation>,
) -> Result<(StatusCode, Json<Invitation>), AppError> {
    let link = state
        .store
        .users()
        .invite(&body.username, &body.roles, &who.user.actor())
        .await?;
    Ok((StatusCode::CREATED, Json(invitation(link))))
}

/// Choose the password through an invitation or reset link (no session
/// needed: the link's token is the proof). The link works once.
#[utoipa::path(post, path = "/accept", tag = "caregiver", security(()),
    request_body = AcceptInvitation,
    responses((status = 200, description = "chosen: sign in with it", body = Accepted),
        (status = 400, response = BadRequest), (status = 404, response = NotFound),
        (status = 415, response = WrongType), (status = 422, response = Invalid)))]
async fn accept(
    State(state): State<AppState>,
    ApiJson(body): ApiJson<AcceptInvitation>,
) -> Result<Json<Accepted>, AppError> {
    match state
        .store
        .users()
        .accept_invitation(&body.token, &body.password)
        .await?
    {
        Some(user) => Ok(Json(Accepted {
            username: user.username,
        })),
        None => Err(AppError::NotFound(
            "this link was used already, has run out, or its account is disabled: ask an administrator for a new one".into(),
        )),
    }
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

/// Set an account's roles (admin), in force from its next request; the
/// account keeps its password and sessions. Not your own account.
#[utoipa::path(post, path = "/{id}/roles", tag = "caregiver", security(("session" = [], "csrf" = [])),
    params(("id" = i64, Path, description = "the account")),
    request_body = NewRoles,
    responses((status = 200, description = "set", body = Account),
        (status = 400, response = BadRequest), (status = 401, response = Unauthorized),
        (status = 403, response = Forbidden), (status = 404, response = NotFound),
        (status = 409, response = Conflict), (status = 415, response = WrongType),
        (status = 422, response = Invalid)))]
async fn set_roles(
    State(state): State<AppState>,
    who: SignedIn,
    ApiPath(id): ApiPath<i64>,
    ApiJson(body): ApiJson<NewRoles>,
) -> Result<Json<Account>, AppError> {
    crate::service::accounts::set_roles(&state.store, &who.user, id, &body.roles).await?;
    let account = state
        .store
        .users()
        .accounts()
        .await?
        .into_iter()
        .find(|a| a.id == id)
        .ok_or_else(|| AppError::NotFound(format!("user {id} not found")))?;
    Ok(Json(account))
}
