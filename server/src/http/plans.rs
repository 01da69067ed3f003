//! Plan decisions: `GET /api/v1/plans/{id}` (with its commands' states),
//! `POST .../approve` (caregiver; queues the commands for a robot),
//! `POST .../reject` (caregiver, with a comment), `POST .../cancel`.

use super::AppState;
use super::auth::SignedIn;
use super::error::AppError;
use super::json::{ApiJson, ApiPath};
use axum::extract::State;
use axum::routing::{get, post};
use axum::{Json, Router};
use mars_storage::plans::PlanRecord;
use mars_storage::robots::RobotId;
use mars_storage::users::Role;
use serde::{Deserialize, Serialize};

/// The routes under `/api/v1/plans`.
pub fn routes() -> Router<AppState> {
    Router::new()
        .route("/{id}", get(one))
        .route("/{id}/approve", post(approve))
        .route("/{id}/reject", post(reject))
        .route("/{id}/cancel", post(cancel))
}

/// A command's state in the queue.
#[derive(Debug, Serialize, Deserialize)]
pub struct CommandState {
    /// Position in the plan.
    pub seq: u32,
    /// Where it is in the queue.
    pub status: mars_storage::queue::CommandStatus,
    /// Deliveries so far.
    pub attempts: u32,
}

/// A plan with its queue.
#[derive(Debug, Serialize)]
pub struct PlanView {
    /// The plan and its decision.
    #[serde(flatten)]
    pub record: PlanRecord,
    /// Its commands, once approved.
    pub commands: Vec<CommandState>,
}

async fn view(state: &AppState, id: &str) -> Result<PlanView, AppError> {
    let record = state.store.plan(id).await?;
    let commands = state
        .store
        .plan_status(id)
        .await?
        .into_iter()
        .map(|(seq, status, attempts)| CommandState {
            seq,
            status,
            attempts,
        })
        .collect();
    Ok(PlanView { record, commands })
}

async fn one(
    State(state): State<AppState>,
    _who: SignedIn,
    ApiPath(id): ApiPath<String>,
) -> Result<Json<PlanView>, AppError> {
    Ok(Json(view(&state, &id).await?))
}

/// An approval.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ApproveRequest {
    /// The robot that will carry it out.
    pub robot_id: i64,
    /// Optional words for the record.
    #[serde(default)]
    pub comment: Option<String>,
}

/// A rejection.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RejectRequest {
    /// Why (required).
    pub comment: String,
}

async fn approve(
    State(state): State<AppState>,
    who: SignedIn,
    ApiPath(id): ApiPath<String>,
    ApiJson(req): ApiJson<ApproveRequest>,
) -> Result<Json<PlanView>, AppError> {
    let user = who.require(Role::Caregiver, "approving a plan")?;
    state
        .store
        .approve(
            &id,
            RobotId(req.robot_id),
            req.comment.as_deref(),
            &user.actor(),
            state.settings.max_attempts,
        )
        .await?;
    state.wakers.wake(req.robot_id);
    Ok(Json(view(&state, &id).await?))
}

async fn reject(
    State(state): State<AppState>,
    who: SignedIn,
    ApiPath(id): ApiPath<String>,
    ApiJson(req): ApiJson<RejectRequest>,
) -> Result<Json<PlanView>, AppError> {
    let user = who.require(Role::Caregiver, "rejecting a plan")?;
    state.store.reject(&id, &req.comment, &user.actor()).await?;
    Ok(Json(view(&state, &id).await?))
}

async fn cancel(
    State(state): State<AppState>,
    who: SignedIn,
    ApiPath(id): ApiPath<String>,
) -> Result<Json<PlanView>, AppError> {
    let user = who.require(Role::Caregiver, "cancelling a plan")?;
    state.store.cancel_plan(&id, &user.actor()).await?;
    Ok(Json(view(&state, &id).await?))
}
