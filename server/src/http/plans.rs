//! Plan decisions: `GET /api/v1/plans/{id}` (with its commands' states),
//! `POST .../approve` (caregiver; queues the commands for a robot),
//! `POST .../reject` (caregiver, with a comment), `POST .../cancel`, and for
//! a plan whose command failed `POST .../retry` or `.../skip`.

use super::auth::SignedIn;
use super::json::{ApiJson, ApiPath};
use super::openapi::{BadRequest, Conflict, Forbidden, Invalid, NotFound, Unauthorized, WrongType};
use crate::error::AppError;
use crate::service::plans::{self as service, view};
use crate::state::AppState;
use axum::Json;
use axum::extract::State;
use mars_wire::{ApproveRequest, PlanView, RejectRequest};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

/// The routes under `/api/v1/plans`.
pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(one))
        .routes(routes!(approve))
        .routes(routes!(reject))
        .routes(routes!(cancel))
        .routes(routes!(retry))
        .routes(routes!(skip))
}

/// A plan, its decision and its commands' states.
#[utoipa::path(get, path = "/{id}", tag = "caregiver", security(("session" = [])),
    params(("id" = String, Path, description = "plan-<analysis id>")),
    responses((status = 200, description = "the plan", body = PlanView),
        (status = 401, response = Unauthorized), (status = 404, response = NotFound)))]
async fn one(
    State(state): State<AppState>,
    _who: SignedIn,
    ApiPath(id): ApiPath<String>,
) -> Result<Json<PlanView>, AppError> {
    Ok(Json(view(&state, &id).await?))
}

/// Approve a draft plan for a robot (caregiver); queues its commands in the
/// same transaction, with the `request_human` checks the caregiver chose.
#[utoipa::path(post, path = "/{id}/approve", tag = "caregiver", security(("session" = [], "csrf" = [])),
    params(("id" = String, Path, description = "plan-<analysis id>")), request_body = ApproveRequest,
    responses((status = 200, description = "approved and queued", body = PlanView),
        (status = 400, response = BadRequest), (status = 401, response = Unauthorized),
        (status = 403, response = Forbidden), (status = 404, response = NotFound),
        (status = 409, response = Conflict), (status = 415, response = WrongType),
        (status = 422, response = Invalid)))]
async fn approve(
    State(state): State<AppState>,
    who: SignedIn,
    ApiPath(id): ApiPath<String>,
    ApiJson(req): ApiJson<ApproveRequest>,
) -> Result<Json<PlanView>, AppError> {
    let user = &who.user;
    service::approve(&state, &id, &req, &user.actor()).await?;
    Ok(Json(view(&state, &id).await?))
}

/// Reject a draft plan with a comment (caregiver); nothing reaches a robot.
#[utoipa::path(post, path = "/{id}/reject", tag = "caregiver", security(("session" = [], "csrf" = [])),
    params(("id" = String, Path, description = "plan-<analysis id>")), request_body = RejectRequest,
    responses((status = 200, description = "rejected", body = PlanView),
        (status = 400, response = BadRequest), (status = 401, response = Unauthorized),
        (status = 403, response = Forbidden), (status = 404, response = NotFound),
        (status = 409, response = Conflict), (status = 415, response = WrongType),
        (status = 422, response = Invalid)))]
async fn reject(
    State(state): State<AppState>,
    who: SignedIn,
    ApiPath(id): ApiPath<String>,
    ApiJson(req): ApiJson<RejectRequest>,
) -> Result<Json<PlanView>, AppError> {
    let user = &who.user;
    service::reject(&state, &id, &req.comment, &user.actor()).await?;
    Ok(Json(view(&state, &id).await?))
}

/// Cancel a queued or running plan, or the rest of one whose command failed (caregiver).
#[utoipa::path(post, path = "/{id}/cancel", tag = "caregiver", security(("session" = [], "csrf" = [])),
    params(("id" = String, Path, description = "plan-<analysis id>")),
    responses((status = 200, description = "cancelled", body = PlanView),
        (status = 401, response = Unauthorized), (status = 403, response = Forbidden),
        (status = 404, response = NotFound), (status = 409, response = Conflict)))]
async fn cancel(
    State(state): State<AppState>,
    who: SignedIn,
    ApiPath(id): ApiPath<String>,
) -> Result<Json<PlanView>, AppError> {
    let user = &who.user;
    service::cancel(&state, &id, &user.actor()).await?;
    Ok(Json(view(&state, &id).await?))
}

/// Retry the failed command of a plan waiting on it (caregiver): it is
/// delivered again, with fresh attempts.
#[utoipa::path(post, path = "/{id}/retry", tag = "caregiver", security(("session" = [], "csrf" = [])),
    params(("id" = String, Path, description = "plan-<analysis id>")),
    responses((status = 200, description = "the failed command is queued again", body = PlanView),
        (status = 401, response = Unauthorized), (status = 403, response = Forbidden),
        (status = 404, response = NotFound), (status = 409, response = Conflict)))]
async fn retry(
    State(state): State<AppState>,
    who: SignedIn,
    ApiPath(id): ApiPath<String>,
) -> Result<Json<PlanView>, AppError> {
    resolve(&state, &who, &id, true).await
}

/// Skip the failed command of a plan waiting on it (caregiver): the plan
/// goes on with its next command.
#[utoipa::path(post, path = "/{id}/skip", tag = "caregiver", security(("session" = [], "csrf" = [])),
    params(("id" = String, Path, description = "plan-<analysis id>")),
    responses((status = 200, description = "skipped; the plan goes on", body = PlanView),
        (status = 401, response = Unauthorized), (status = 403, response = Forbidden),
        (status = 404, response = NotFound), (status = 409, response = Conflict)))]
async fn skip(
    State(state): State<AppState>,
    who: SignedIn,
    ApiPath(id): ApiPath<String>,
) -> Result<Json<PlanView>, AppError> {
    resolve(&state, &who, &id, false).await
}

async fn resolve(
    state: &AppState,
    who: &SignedIn,
    id: &str,
    retry: bool,
) -> Result<Json<PlanView>, AppError> {
    let user = &who.user;
    service::resolve(state, id, retry, &user.actor()).await?;
    Ok(Json(view(state, id).await?))
}
