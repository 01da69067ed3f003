//! Plan decisions: `GET /api/v1/plans/{id}` (with its commands' states),
//! `POST .../approve` (caregiver; queues the commands for a robot),
//! `POST .../reject` (caregiver, with a comment), `POST .../cancel`, and for
//! a plan whose command failed `POST .../retry` or `.../skip`.

use super::auth::SignedIn;
use super::json::{ApiJson, ApiPath};
use super::openapi::{BadRequest, Conflict, Forbidden, Invalid, NotFound, Unauthorized, WrongType};
use crate::error::{AppError, MAX_COMMENT_CHARS, bounded};
use crate::state::AppState;
use axum::Json;
use axum::extract::State;
use mars_storage::robots::RobotId;
use mars_wire::{ApproveRequest, Change, PlanView, RejectRequest, Role};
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

async fn view(state: &AppState, id: &str) -> Result<PlanView, AppError> {
    let record = state.store.plan(id).await?;
    let commands = state.store.plan_commands(id).await?;
    Ok(PlanView { record, commands })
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

/// At most this many checks can be named in one approval.
const MAX_CHECKS: usize = 256;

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
    let user = who.require(Role::Caregiver, "approving a plan")?;
    bounded(
        "comment",
        req.comment.as_deref().unwrap_or(""),
        MAX_COMMENT_CHARS,
    )?;
    if let Some(checks) = &req.checks {
        if checks.len() > MAX_CHECKS {
            return Err(AppError::Unprocessable(format!(
                "at most {MAX_CHECKS} checks can be named"
            )));
        }
        for c in checks {
            bounded("check", c, MAX_COMMENT_CHARS)?;
        }
    }
    state
        .store
        .approve_with(
            &id,
            RobotId(req.robot_id),
            req.comment.as_deref(),
            &user.actor(),
            state.settings.max_attempts,
            req.checks.as_deref(),
        )
        .await?;
    state.wakers.wake(req.robot_id);
    state.changes.publish(Change::Plan { id: id.clone() });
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
    let user = who.require(Role::Caregiver, "rejecting a plan")?;
    bounded("comment", &req.comment, MAX_COMMENT_CHARS)?;
    state.store.reject(&id, &req.comment, &user.actor()).await?;
    state.changes.publish(Change::Plan { id: id.clone() });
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
    let user = who.require(Role::Caregiver, "cancelling a plan")?;
    let plan = state.store.cancel_plan(&id, &user.actor()).await?;
    if let Some(robot) = plan.robot_id {
        state.wakers.wake(robot);
    }
    state.changes.publish(Change::Plan { id: id.clone() });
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
    let user = who.require(
        Role::Caregiver,
        if retry {
            "retrying a failed command"
        } else {
            "skipping a failed command"
        },
    )?;
    let plan = state.store.resolve_failed(id, retry, &user.actor()).await?;
    if let Some(robot) = plan.robot_id {
        state.wakers.wake(robot);
    }
    state.changes.publish(Change::Plan { id: id.to_owned() });
    Ok(Json(view(state, id).await?))
}
