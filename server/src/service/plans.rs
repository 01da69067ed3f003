//! Plan decisions: approval (the plan's commands made here and handed to
//! one storage transaction), rejection, cancellation, and the retry or
//! skip of a failed command. Each wakes the robot it concerns and
//! announces the change to the open pages.

use crate::error::{AppError, MAX_COMMENT_CHARS, bounded};
use crate::state::AppState;
use mars_storage::Store;
use mars_storage::plans::{PlanError, PlanRecord};
use mars_storage::robots::RobotId;
use mars_wire::Actor;
use mars_wire::{ApproveRequest, Change, PlanView};

/// At most this many checks can be named in one approval.
pub const MAX_CHECKS: usize = 256;

/// A plan, its decision and its commands' states.
pub async fn view(state: &AppState, id: &str) -> Result<PlanView, AppError> {
    let record = state.store.plans().plan(id).await?;
    let commands = state.store.queue().plan_commands(id).await?;
    Ok(PlanView { record, commands })
}

/// Approves draft plan `id` as `req` says, by `actor`: its commands, with
/// only the `request_human` checks the caregiver chose, are queued for the
/// robot, which is woken.
pub async fn approve(
    state: &AppState,
    id: &str,
    req: &ApproveRequest,
    actor: &Actor,
) -> Result<PlanRecord, AppError> {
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
    let plan = approve_for(
        &state.store,
        id,
        RobotId(req.robot_id),
        req.comment.as_deref(),
        actor,
        state.settings.max_attempts,
        req.checks.as_deref(),
    )
    .await?;
    state.wakers.wake(req.robot_id);
    state.changes.publish(Change::Plan { id: id.to_owned() });
    Ok(plan)
}

/// Approves draft plan `id` for `robot`: the stored plan and the scene it
/// was made on become the robot's commands (`checks` names the
/// `request_human` checks to send, `None` all of them; the others stay
/// questions on the page), which one storage transaction records and
/// queues with `max_attempts` deliveries each.
pub async fn approve_for(
    store: &Store,
    id: &str,
    robot: RobotId,
    comment: Option<&str>,
    actor: &Actor,
    max_attempts: u32,
    checks: Option<&[String]>,
) -> Result<PlanRecord, PlanError> {
    let basis = store.plans().approval_basis(id).await?;
    let approval =
        mars_core::command::approval(&basis.plan, &basis.scene, checks, basis.assessed_ms)
            .map_err(|e| PlanError::Invalid(e.to_string()))?;
    store
        .plans()
        .queue_approved(&basis.approved(id, robot, &approval, comment, actor, max_attempts))
        .await
}

/// Rejects draft plan `id` with `comment`, by `actor`: nothing reaches a robot.
pub async fn reject(
    state: &AppState,
    id: &str,
    comment: &str,
    actor: &Actor,
) -> Result<PlanRecord, AppError> {
    bounded("comment", comment, MAX_COMMENT_CHARS)?;
    let plan = state.store.plans().reject(id, comment, actor).await?;
    state.changes.publish(Change::Plan { id: id.to_owned() });
    Ok(plan)
}

/// Cancels a queued or running plan, or the rest of one whose command
/// failed, by `actor`; its robot is woken to hear of it.
pub async fn cancel(state: &AppState, id: &str, actor: &Actor) -> Result<PlanRecord, AppError> {
    let plan = state.store.plans().cancel_plan(id, actor).await?;
    settled(state, &plan);
    Ok(plan)
}

/// Retries (`retry`) or skips the failed command plan `id` waits on, by
/// `actor`; its robot is woken.
pub async fn resolve(
    state: &AppState,
    id: &str,
    retry: bool,
    actor: &Actor,
) -> Result<PlanRecord, AppError> {
    let plan = state.store.plans().resolve_failed(id, retry, actor).await?;
    settled(state, &plan);
    Ok(plan)
}

/// Wakes the plan's robot and announces the plan's change.
fn settled(state: &AppState, plan: &PlanRecord) {
    if let Some(robot) = plan.robot_id {
        state.wakers.wake(robot);
    }
    state.changes.publish(Change::Plan {
        id: plan.id.clone(),
    });
}
