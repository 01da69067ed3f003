//! The robot API, version 1: a robot authenticates with its bearer token,
//! long-polls for its next command, extends the lease with heartbeats and
//! acks the outcome. A robot only ever sees its own commands.

use super::json::{ApiJson, ApiPath};
use super::openapi::{
    BadRequest, Conflict, Invalid, Locked, NotFound, PollsTooFast, TooLarge, Unauthorized,
    WrongType,
};
use crate::error::{AppError, MAX_COMMENT_CHARS, bounded};
use crate::state::AppState;
use axum::Json;
use axum::extract::{FromRequestParts, Query, State};
use axum::http::StatusCode;
use axum::http::request::Parts;
use axum::response::{IntoResponse, Response};
use mars_storage::queue::{Acked, Outcome};
use mars_storage::robots::{Presented, RobotId, Token};
use mars_wire::{
    AckAnswer, AckOutcome, AckRequest, Change, HeartbeatRequest, Lease, LeaseExtended, LeaseQuery,
    Recorded, StateAnswer, StateReport,
};
use std::time::Duration;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

/// Longest long poll, seconds.
pub const MAX_WAIT_S: u64 = 30;

/// The routes under `/api/v1/robot`.
pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(lease))
        .routes(routes!(heartbeat))
        .routes(routes!(ack))
        .routes(routes!(report_state))
}

/// The robot behind the request's bearer token, looked up.
pub struct AuthRobot(pub RobotId);

/// The bearer token, or 401.
fn bearer(parts: &Parts) -> Result<Token, AppError> {
    parts
        .headers
        .get(axum::http::header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "))
        .map(|t| Token::from_presented(t.trim()))
        .ok_or_else(|| AppError::Unauthorized("missing or invalid robot token".into()))
}

impl FromRequestParts<AppState> for AuthRobot {
    type Rejection = AppError;

    async fn from_request_parts(parts: &mut Parts, state: &AppState) -> Result<Self, AppError> {
        let robot = state
            .store
            .robots()
            .authenticate_robot(&bearer(parts)?)
            .await?
            .ok_or_else(|| AppError::Unauthorized("missing or invalid robot token".into()))?;
        Ok(AuthRobot(robot))
    }
}

/// The robot a queue request's bearer token names, for the queue's
/// statements to check again as they work (lease, heartbeat, ack): a token
/// seen before costs no look-up of its own.
pub struct QueueRobot(pub Presented);

impl FromRequestParts<AppState> for QueueRobot {
    type Rejection = AppError;

    async fn from_request_parts(parts: &mut Parts, state: &AppState) -> Result<Self, AppError> {
        let who = state
            .store
            .robots()
            .present_robot_token(&bearer(parts)?)
            .await?
            .ok_or_else(|| AppError::Unauthorized("missing or invalid robot token".into()))?;
        Ok(QueueRobot(who))
    }
}

/// Report this robot's state (mode, battery) at least every
/// `report_within_s` seconds; silent longer, it shows "connection lost" and
/// the caregiver is alerted. Mode `offline` signs off.
#[utoipa::path(post, path = "/state", tag = "robot", security(("robotToken" = [])),
    request_body = StateReport,
    responses((status = 200, description = "recorded", body = StateAnswer),
        (status = 400, response = BadRequest), (status = 401, response = Unauthorized),
        (status = 415, response = WrongType), (status = 422, response = Invalid)))]
async fn report_state(
    State(state): State<AppState>,
    AuthRobot(robot): AuthRobot,
    ApiJson(req): ApiJson<StateReport>,
) -> Result<Json<StateAnswer>, AppError> {
    if req.battery_pct.is_some_and(|b| b > 100) {
        return Err(AppError::Unprocessable(
            "battery_pct is a percentage, 0-100".into(),
        ));
    }
    let (out_of_service, stopped) = state
        .store
        .robots()
        .report_state(robot, req.mode, req.battery_pct)
        .await?
        .ok_or_else(|| AppError::Unauthorized("missing or invalid robot token".into()))?;
    state.changes.publish(Change::Robot { id: robot.0 });
    Ok(Json(StateAnswer {
        report_within_s: (state.settings.heartbeat_limit_ms / 1000).max(1) as u64,
        out_of_service,
        stopped,
    }))
}

/// Long-poll (?wait_s=0..30) for this robot's next command; 204 when none came in time.
#[utoipa::path(post, path = "/lease", tag = "robot", security(("robotToken" = [])), params(LeaseQuery),
    responses((status = 200, description = "the next command, leased", body = Lease),
        (status = 204, description = "no command came in time"),
        (status = 400, response = BadRequest), (status = 401, response = Unauthorized),
        (status = 423, response = Locked), (status = 429, response = PollsTooFast)))]
async fn lease(
    State(state): State<AppState>,
    QueueRobot(who): QueueRobot,
    q: Result<Query<LeaseQuery>, axum::extract::rejection::QueryRejection>,
) -> Result<Response, AppError> {
    let Query(q) = q.map_err(|e| AppError::BadRequest(e.body_text()))?;
    let robot = who.robot;
    let waker = state.wakers.of(robot.0);
    // One poll of a robot starts at most every POLL_FLOOR; more wait their
    // turn, or are refused when it is far off.
    let Some(turn) = waker.turn(tokio::time::Instant::now()) else {
        return Err(AppError::TooManyRequests {
            message: "this robot polls faster than the server answers: poll again after a second"
                .into(),
            retry_after_s: 1,
        });
    };
    tokio::time::sleep_until(turn).await;
    // A place among the waiting polls (ending this robot's older poll); when
    // all are taken, this poll looks once and answers.
    let slot = (q.wait_s > 0)
        .then(|| state.wakers.wait_slot(robot.0))
        .flatten();
    let wait = match &slot {
        Some(_) => Duration::from_secs(q.wait_s.min(MAX_WAIT_S)),
        None => Duration::ZERO,
    };
    let deadline = tokio::time::Instant::now() + wait;
    loop {
        // Listening before looking, so an approval between the look and the
        // wait still wakes this poll.
        let woken = waker.notify.notified();
        if let Some(l) = state
            .store
            .queue()
            .lease_as(
                &who,
                state.settings.lease_ms,
                state.settings.max_plan_age_ms,
            )
            .await?
        {
            state.changes.publish(Change::Robot { id: robot.0 });
            state.changes.publish(Change::Plan {
                id: l.plan_id.clone(),
            });
            return Ok(Json(Lease {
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
        // Asleep until woken (an approval, a resume, a retry, a robot put
        // back in service: on every instance) or until a lease of this
        // robot's ends with attempts left, when its command is due again.
        // An idle robot's poll asks the database nothing more until then.
        let mut until = deadline;
        if let Some(due) = state.store.queue().next_redelivery_ms(robot).await? {
            let now = mars_storage::now_ms();
            let wait = Duration::from_millis(u64::try_from(due - now).unwrap_or(0));
            until = until.min(tokio::time::Instant::now() + wait);
        }
        tokio::select! {
            () = tokio::time::sleep_until(until) => {}
            () = woken => {}
        }
        if slot
            .as_ref()
            .is_some_and(|s| s.generation != waker.generation())
        {
            // A newer poll of this robot took over.
            return Ok(StatusCode::NO_CONTENT.into_response());
        }
    }
}

/// Extend a live lease.
#[utoipa::path(post, path = "/commands/{id}/heartbeat", tag = "robot", security(("robotToken" = [])),
    params(("id" = i64, Path, description = "the command's queue id")), request_body = HeartbeatRequest,
    responses((status = 200, description = "extended", body = LeaseExtended),
        (status = 400, response = BadRequest), (status = 401, response = Unauthorized),
        (status = 404, response = NotFound), (status = 409, response = Conflict),
        (status = 413, response = TooLarge), (status = 415, response = WrongType),
        (status = 422, response = Invalid)))]
async fn heartbeat(
    State(state): State<AppState>,
    QueueRobot(who): QueueRobot,
    ApiPath(id): ApiPath<i64>,
    ApiJson(body): ApiJson<HeartbeatRequest>,
) -> Result<Json<LeaseExtended>, AppError> {
    if let Some(why) = body
        .feedback
        .as_ref()
        .and_then(mars_wire::Feedback::invalid)
    {
        return Err(AppError::Unprocessable(format!("feedback: {why}")));
    }
    let until = state
        .store
        .queue()
        .heartbeat_as(
            &who,
            id,
            &body.lease_token,
            state.settings.lease_ms,
            body.feedback.as_ref(),
        )
        .await?;
    state.changes.publish(Change::Robot { id: who.robot.0 });
    Ok(Json(LeaseExtended {
        lease_until_ms: until,
    }))
}

/// Report success or failure (with a reason); repeating the same ack changes nothing.
#[utoipa::path(post, path = "/commands/{id}/ack", tag = "robot", security(("robotToken" = [])),
    params(("id" = i64, Path, description = "the command's queue id")), request_body = AckRequest,
    responses((status = 200, description = "recorded now or before", body = AckAnswer),
        (status = 400, response = BadRequest), (status = 401, response = Unauthorized),
        (status = 404, response = NotFound), (status = 409, response = Conflict),
        (status = 413, response = TooLarge), (status = 415, response = WrongType),
        (status = 422, response = Invalid)))]
async fn ack(
    State(state): State<AppState>,
    QueueRobot(who): QueueRobot,
    ApiPath(id): ApiPath<i64>,
    ApiJson(body): ApiJson<AckRequest>,
) -> Result<Json<AckAnswer>, AppError> {
    bounded(
        "reason",
        body.reason.as_deref().unwrap_or(""),
        MAX_COMMENT_CHARS,
    )?;
    let outcome = match (body.outcome, body.reason) {
        (AckOutcome::Succeeded, _) => Outcome::Succeeded,
        (AckOutcome::Failed, Some(r)) if !r.trim().is_empty() => Outcome::Failed(r),
        (AckOutcome::Failed, _) => {
            return Err(AppError::BadRequest("a failed ack needs a reason".into()));
        }
        (AckOutcome::Canceled, _) => Outcome::Canceled,
    };
    bounded(
        "answer",
        body.answer.as_deref().unwrap_or(""),
        MAX_COMMENT_CHARS,
    )?;
    let recorded = state
        .store
        .queue()
        .ack_as(&who, id, &body.lease_token, &outcome)
        .await?;
    state.changes.publish(Change::Robot { id: who.robot.0 });
    if recorded == Acked::Recorded
        && outcome == Outcome::Succeeded
        && let Some(command) = state.store.watches().command_payload(id).await?
    {
        // A question to the person: their answer, or none, moves the alert.
        crate::watching::answered(&state, who.robot.0, &command, body.answer.as_deref()).await?;
    }
    Ok(Json(AckAnswer {
        recorded: match recorded {
            Acked::Recorded => Recorded::Now,
            Acked::AlreadyRecorded => Recorded::Before,
        },
    }))
}
