//! The robot API, version 1: a robot authenticates with its bearer token,
//! long-polls for its next command, extends the lease with heartbeats and
//! acks the outcome. A robot only ever sees its own commands.

use super::AppState;
use super::error::AppError;
use super::json::{ApiJson, ApiPath};
use axum::extract::{FromRequestParts, Query, State};
use axum::http::StatusCode;
use axum::http::request::Parts;
use axum::response::{IntoResponse, Response};
use axum::routing::post;
use axum::{Json, Router};
use mars_core::command::Command;
use mars_storage::queue::{Acked, Outcome};
use mars_storage::robots::{RobotId, Token};
use serde::{Deserialize, Serialize};
use std::time::Duration;

/// Longest long poll, seconds.
pub const MAX_WAIT_S: u64 = 30;
/// How often a long poll looks again when nothing in this process woke it
/// (commands approved on another instance, expired leases).
const POLL_EVERY: Duration = Duration::from_millis(200);

/// The routes under `/api/v1/robot`.
pub fn routes() -> Router<AppState> {
    Router::new()
        .route("/lease", post(lease))
        .route("/commands/{id}/heartbeat", post(heartbeat))
        .route("/commands/{id}/ack", post(ack))
}

/// The robot behind the request's bearer token.
pub struct AuthRobot(pub RobotId);

impl FromRequestParts<AppState> for AuthRobot {
    type Rejection = AppError;

    async fn from_request_parts(parts: &mut Parts, state: &AppState) -> Result<Self, AppError> {
        let token = parts
            .headers
            .get(axum::http::header::AUTHORIZATION)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.strip_prefix("Bearer "))
            .ok_or_else(|| AppError::Unauthorized("missing or invalid robot token".into()))?;
        let robot = state
            .store
            .authenticate_robot(&Token::from_presented(token.trim()))
            .await?
            .ok_or_else(|| AppError::Unauthorized("missing or invalid robot token".into()))?;
        Ok(AuthRobot(robot))
    }
}

/// `?wait_s=N`: how long to wait for a command.
#[derive(Debug, Deserialize)]
pub struct LeaseQuery {
    /// Seconds, at most [`MAX_WAIT_S`]; 0 answers at once.
    #[serde(default)]
    pub wait_s: u64,
}

/// A leased command as the robot receives it.
#[derive(Debug, Serialize, Deserialize)]
pub struct LeaseResponse {
    /// Queue id, for heartbeat and ack.
    pub id: i64,
    /// The plan it belongs to.
    pub plan_id: String,
    /// Which delivery this is, from 1.
    pub attempt: u32,
    /// Proof of the lease.
    pub lease_token: String,
    /// When the lease ends unless extended, ms since the epoch.
    pub lease_until_ms: i64,
    /// What to do.
    pub command: Command,
}

async fn lease(
    State(state): State<AppState>,
    AuthRobot(robot): AuthRobot,
    q: Result<Query<LeaseQuery>, axum::extract::rejection::QueryRejection>,
) -> Result<Response, AppError> {
    let Query(q) = q.map_err(|e| AppError::BadRequest(e.body_text()))?;
    let deadline = tokio::time::Instant::now() + Duration::from_secs(q.wait_s.min(MAX_WAIT_S));
    let waker = state.wakers.of(robot.0);
    loop {
        // Listening before looking, so an approval between the look and the
        // wait still wakes this poll.
        let woken = waker.notified();
        if let Some(l) = state.store.lease(robot, state.settings.lease_ms).await? {
            return Ok(Json(LeaseResponse {
                id: l.id,
                plan_id: l.plan_id,
                attempt: l.attempt,
                lease_token: l.lease_token,
                lease_until_ms: l.lease_until_ms,
                command: l.command,
            })
            .into_response());
        }
        if tokio::time::Instant::now() >= deadline {
            return Ok(StatusCode::NO_CONTENT.into_response());
        }
        tokio::select! {
            () = tokio::time::sleep(POLL_EVERY) => {}
            () = woken => {}
        }
    }
}

/// A heartbeat or ack names the lease it holds.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HeartbeatRequest {
    /// From the lease.
    pub lease_token: String,
}

async fn heartbeat(
    State(state): State<AppState>,
    AuthRobot(robot): AuthRobot,
    ApiPath(id): ApiPath<i64>,
    ApiJson(body): ApiJson<HeartbeatRequest>,
) -> Result<Json<serde_json::Value>, AppError> {
    let until = state
        .store
        .heartbeat(robot, id, &body.lease_token, state.settings.lease_ms)
        .await?;
    Ok(Json(serde_json::json!({ "lease_until_ms": until })))
}

/// How a command went.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AckOutcome {
    /// Done.
    Succeeded,
    /// Not done; say why in `reason`.
    Failed,
}

/// An ack.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AckRequest {
    /// From the lease.
    pub lease_token: String,
    /// Succeeded or failed.
    pub outcome: AckOutcome,
    /// Why it failed.
    #[serde(default)]
    pub reason: Option<String>,
}

async fn ack(
    State(state): State<AppState>,
    AuthRobot(robot): AuthRobot,
    ApiPath(id): ApiPath<i64>,
    ApiJson(body): ApiJson<AckRequest>,
) -> Result<Json<serde_json::Value>, AppError> {
    let outcome = match (body.outcome, body.reason) {
        (AckOutcome::Succeeded, _) => Outcome::Succeeded,
        (AckOutcome::Failed, Some(r)) if !r.trim().is_empty() => Outcome::Failed(r),
        (AckOutcome::Failed, _) => {
            return Err(AppError::BadRequest("a failed ack needs a reason".into()));
        }
    };
    let recorded = state
        .store
        .ack(robot, id, &body.lease_token, &outcome)
        .await?;
    Ok(Json(serde_json::json!({
        "recorded": match recorded { Acked::Recorded => "now", Acked::AlreadyRecorded => "before" }
    })))
}
