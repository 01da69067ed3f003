//! The durable command queue. An approved plan's commands are queued for
//! one robot; the robot leases them one at a time in plan order, extends the
//! lease with heartbeats and acks each with success or failure. An expired
//! lease is redelivered with its attempt count; after the last attempt the
//! command fails, the rest of its plan is cancelled and the caregiver gets an
//! alert. Acks are idempotent; a robot never sees another robot's commands.

use super::robots::{Presented, RobotId};
use super::statement::{Statement, bind_all, binds};
use super::{Backend, StoreError, alerts, audit, now_ms, sql};
use mars_core::command::Command;
use mars_wire::PlanStatus;
use mars_wire::{Actor, Subject};
use rand::RngCore;
use sqlx::{FromRow, Row};
use std::sync::LazyLock;

pub use mars_wire::{CommandState, CommandStatus, Feedback};

aggregate! {
    /// The store's robot command queue: leases, heartbeats and acks.
    Queue, queue
}

/// A command handed to a robot.
#[derive(Debug, Clone, PartialEq)]
pub struct Leased {
    /// Queue id.
    pub id: i64,
    /// The plan it belongs to.
    pub plan_id: String,
    /// Position in the plan.
    pub seq: u32,
    /// What to do.
    pub command: Command,
    /// Which delivery this is, from 1.
    pub attempt: u32,
    /// Proof of this lease, required for heartbeats and acks.
    pub lease_token: String,
    /// When the lease ends, ms since the epoch.
    pub lease_until_ms: i64,
}

/// How a robot reports a command.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// Done.
    Succeeded,
    /// Could not be done, and why (the robot aborted it).
    Failed(String),
    /// Stopped because its plan was cancelled: the robot confirms the cancel.
    Canceled,
}

/// What an ack did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Acked {
    /// Recorded now.
    Recorded,
    /// The same ack was recorded before; nothing changed.
    AlreadyRecorded,
}

/// Fails the robot's commands whose lease expired on the last attempt,
/// with the rest of their plans, an alert and an audit line each; how many.
async fn dead_letter(
    tx: &mut sqlx::Transaction<'_, sqlx::Any>,
    robot: RobotId,
    now: i64,
) -> Result<usize, QueueError> {
    let dead: Vec<DeadLettered> = sqlx::query_as(
        "UPDATE commands SET status = $3, result = 'lease expired on the last attempt', updated_ms = $2
         WHERE robot_id = $1 AND status = $4 AND lease_until_ms < $2 AND attempts >= max_attempts
         RETURNING id, plan_id, attempts",
    )
    .bind(robot.0)
    .bind(now)
    .bind(CommandStatus::Failed.as_str())
    .bind(CommandStatus::Leased.as_str())
    .fetch_all(&mut **tx)
    .await?;
    dead_lettered(tx, robot, now, &dead).await?;
    Ok(dead.len())
}

/// What follows commands failing on their last lease: their plans fail, and
/// each gets an alert and an audit line.
async fn dead_lettered(
    tx: &mut sqlx::Transaction<'_, sqlx::Any>,
    robot: RobotId,
    now: i64,
    dead: &[DeadLettered],
) -> Result<(), QueueError> {
    for DeadLettered {
        id,
        plan_id: plan,
        attempts,
    } in dead
    {
        set_plan(tx, plan, PlanStatus::Failed, now).await?;
        alerts::raise(
            tx,
            &alerts::Raise::event(
                alerts::AlertLevel::Warning,
                format!("command:{id}"),
                "failed",
                format!(
                    "command {id} of plan {plan} failed: robot {} did not finish it in {attempts} attempts; {WAITS}",
                    robot.0
                ),
            ),
        )
        .await?;
        audit(
            &mut **tx,
            &Actor::Robot(robot.0),
            "dead_letter",
            &Subject::Command(*id),
            &format!("{attempts} attempts"),
        )
        .await?;
    }
    Ok(())
}

/// A queue request that cannot be honoured.
#[derive(Debug, thiserror::Error)]
pub enum QueueError {
    /// No such command for this robot (another robot's commands are not found either).
    #[error("command {0} not found")]
    NotFound(i64),
    /// The lease token is not the command's current lease (expired and redelivered, or never held).
    #[error("command {0} is not leased to this caller (stale or unknown lease)")]
    StaleLease(i64),
    /// An ack that contradicts the one already recorded.
    #[error("command {id} was already acked as {recorded}")]
    Conflict {
        /// The command.
        id: i64,
        /// What was recorded.
        recorded: String,
    },
    /// The command was cancelled (by a caregiver or an emergency stop): stop doing it.
    #[error("command {id} was cancelled: {reason}")]
    Cancelled {
        /// The command.
        id: i64,
        /// Who cancelled it and why.
        reason: String,
    },
    /// The robot is under an emergency stop: it gets no commands until resumed.
    #[error(
        "robot {robot} is under an emergency stop since {at_ms} ms: hold still until a caregiver resumes it"
    )]
    Stopped {
        /// The robot.
        robot: i64,
        /// When it was stopped, ms since the epoch.
        at_ms: i64,
    },
    /// The plan is queued already.
    #[error("plan {0} is already queued")]
    AlreadyQueued(String),
    /// The presented token is not the robot's (any more): revoked, rotated,
    /// or its robot removed. Nothing was changed.
    #[error("the robot token is not valid (revoked or rotated)")]
    Unauthorized,
    /// Storage failed.
    #[error(transparent)]
    Store(#[from] StoreError),
}

impl From<sqlx::Error> for QueueError {
    fn from(e: sqlx::Error) -> Self {
        QueueError::Store(StoreError::Db(e))
    }
}

/// Who asks the queue: a robot, by the token it presented (checked again by
/// the statement that does the work), or a caller inside the process
/// (tools, tests), whom the store trusts.
#[derive(Debug, Clone, Copy)]
struct Caller<'a> {
    robot: RobotId,
    /// The presented token's hash; none for a caller inside the process.
    hash: Option<&'a str>,
}

impl<'a> Caller<'a> {
    fn trusted(robot: RobotId) -> Self {
        Caller { robot, hash: None }
    }
    fn of(who: &'a Presented) -> Self {
        Caller {
            robot: who.robot,
            hash: Some(who.hash.as_str()),
        }
    }
    fn hash(&self) -> Option<String> {
        self.hash.map(str::to_owned)
    }
}

/// What the fast lease (SQLite) found.
enum Fast {
    /// Done: a command leased, or nothing to lease.
    Done(Claim),
    /// A stale plan waits to be held, or expired leases to be failed with
    /// their plans: the full transaction does it.
    Fallback,
}

/// A command a lease claimed.
#[derive(FromRow)]
struct Claimed {
    id: i64,
    plan_id: String,
    seq: i64,
    payload: String,
    attempts: i64,
}

impl Claimed {
    /// The command as its robot gets it, under `lease_token` until
    /// `until_ms`; a payload that is no command is corrupt storage.
    fn leased(self, lease_token: String, until_ms: i64) -> Result<Leased, StoreError> {
        let command: Command =
            serde_json::from_str(&self.payload).map_err(|e| StoreError::Corrupt {
                what: "command",
                reason: e.to_string(),
            })?;
        Ok(Leased {
            id: self.id,
            plan_id: self.plan_id,
            seq: self.seq as u32,
            command,
            attempt: self.attempts as u32,
            lease_token,
            lease_until_ms: until_ms,
        })
    }
}

/// A command failed on its last lease.
#[derive(FromRow)]
struct DeadLettered {
    id: i64,
    plan_id: String,
    attempts: i64,
}

/// The robot's row as the fast lease read it; each flag 1 or 0.
#[derive(FromRow)]
struct RobotRow {
    /// When it was stopped, if it is, ms since the epoch.
    stopped_ms: Option<i64>,
    /// Whether the presented token is still its own.
    token_ok: i64,
    /// Whether a lease of its expired on the last attempt.
    expired: i64,
    /// Whether a command could be given but was not (a stale plan's first).
    waiting: i64,
}

/// A robot's stop and token, as a lease that claimed nothing reads them.
#[derive(FromRow)]
struct RobotHeld {
    stopped_ms: Option<i64>,
    token_hash: Option<String>,
}

/// A command as an ack that needs a closer look reads it.
#[derive(FromRow)]
struct AckedRow {
    status: String,
    lease_token: Option<String>,
    result: Option<String>,
    plan_id: String,
}

/// A command's place in its plan, its state and the robot's latest feedback.
#[derive(FromRow)]
struct CommandRow {
    seq: i64,
    status: String,
    attempts: i64,
    #[sqlx(default)]
    feedback: Option<String>,
    #[sqlx(default)]
    feedback_ms: Option<i64>,
}

/// What is recorded of a command: its status and why.
#[derive(FromRow)]
struct Recorded {
    status: String,
    result: Option<String>,
}

/// The view of the home a plan was approved on (ms since the epoch), and
/// a newer analysis of another photo of its room, if any.
#[derive(FromRow)]
struct View {
    accepted_ms: i64,
    newer: Option<i64>,
}

/// A row of the fast lease ([`LEASE_FAST_SQLITE`], `mars_lease_v7`): the
/// command claimed (tag `claim`), or the robot's row (tag `robot`).
enum FastRow {
    Claim(Claimed),
    Robot(RobotRow),
}

impl FastRow {
    fn read(row: &sqlx::any::AnyRow) -> Result<Self, sqlx::Error> {
        let tag: String = row.try_get("tag")?;
        Ok(if tag == "claim" {
            FastRow::Claim(Claimed::from_row(row)?)
        } else {
            FastRow::Robot(RobotRow::from_row(row)?)
        })
    }
}

/// A row of the full lease ([`LEASE_SQLITE`], [`LEASE_POSTGRES`]): the
/// command claimed, or one failed on its last lease (no payload).
enum LeaseRow {
    Claimed(Claimed),
    DeadLettered(DeadLettered),
}

impl LeaseRow {
    fn read(row: &sqlx::any::AnyRow) -> Result<Self, sqlx::Error> {
        Ok(match row.try_get::<Option<String>, _>("payload")? {
            Some(_) => LeaseRow::Claimed(Claimed::from_row(row)?),
            None => LeaseRow::DeadLettered(DeadLettered::from_row(row)?),
        })
    }
}

fn token() -> String {
    let mut b = [0u8; 16];
    rand::rng().fill_bytes(&mut b);
    hex::encode(b)
}

/// Inserts a plan's commands, queued, inside the caller's transaction.
pub(crate) async fn enqueue_in(
    tx: &mut sqlx::Transaction<'_, sqlx::Any>,
    plan_id: &str,
    robot: RobotId,
    commands: &[Command],
    max_attempts: u32,
) -> Result<(), QueueError> {
    // Every transaction here writes first, so SQLite takes its write lock
    // (waiting out other writers) before reading: a read-then-write
    // transaction could not upgrade under contention. A plan queued twice
    // hits the unique (plan_id, seq) key.
    let now = now_ms();
    for c in commands {
        let payload = serde_json::to_string(c).map_err(|e| StoreError::Corrupt {
            what: "command",
            reason: e.to_string(),
        })?;
        let inserted = sqlx::query(
            "INSERT INTO commands (plan_id, robot_id, seq, payload, status, attempts, max_attempts, updated_ms)
             VALUES ($1, $2, $3, $4, $7, 0, $5, $6)",
        )
        .bind(plan_id)
        .bind(robot.0)
        .bind(i64::from(c.seq))
        .bind(payload)
        .bind(i64::from(max_attempts.max(1)))
        .bind(now)
        .bind(CommandStatus::Queued.as_str())
        .execute(&mut **tx)
        .await;
        if let Err(sqlx::Error::Database(d)) = &inserted
            && d.is_unique_violation()
        {
            return Err(QueueError::AlreadyQueued(plan_id.into()));
        }
        inserted?;
    }
    tracing::info!(
        plan = plan_id,
        robot = robot.0,
        commands = commands.len(),
        "plan queued"
    );
    Ok(())
}

impl Queue<'_> {
    /// Queues a plan's commands for a robot, in order. A plan is queued once.
    /// (Approved plans are queued by [`Plans::queue_approved`]; this is for tools and tests.)
    #[tracing::instrument(name = "storage.enqueue", level = "debug", skip_all, fields(plan = plan_id, robot = robot.0, actor))]
    pub async fn enqueue(
        self,
        plan_id: &str,
        robot: RobotId,
        commands: &[Command],
        max_attempts: u32,
        actor: &Actor,
    ) -> Result<(), QueueError> {
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        enqueue_in(&mut tx, plan_id, robot, commands, max_attempts).await?;
        audit(
            &mut *tx,
            actor,
            "enqueue",
            &Subject::Plan(plan_id.to_string()),
            &format!("{} commands for robot:{}", commands.len(), robot.0),
        )
        .await?;
        tx.commit().await?;
        Ok(())
    }

    /// Fails every command whose lease expired on its last attempt, on any
    /// robot: the rest of its plan is cancelled, the plan fails and the
    /// caregiver gets an alert, whether or not the robot ever polls again.
    /// Safe to run on several instances at once (each command is failed
    /// once, under its robot's lock, as a lease would). How many it failed.
    #[tracing::instrument(name = "storage.sweep_expired", level = "debug", skip_all)]
    pub async fn sweep_expired(self) -> Result<usize, QueueError> {
        let now = now_ms();
        let robots: Vec<(i64,)> = sqlx::query_as(
            "SELECT DISTINCT robot_id FROM commands
             WHERE status = $1 AND lease_until_ms < $2 AND attempts >= max_attempts",
        )
        .bind(CommandStatus::Leased.as_str())
        .bind(now)
        .fetch_all(self.pool())
        .await?;
        let mut failed = 0;
        for (robot,) in robots {
            let _turn = self.write_turn().await;
            let mut tx = self.begin().await?;
            if let Some(lock) = sql::lock_robot(self.backend()) {
                sqlx::query(lock).bind(robot).execute(&mut *tx).await?;
            }
            failed += dead_letter(&mut tx, RobotId(robot), now).await?;
            tx.commit().await?;
        }
        if failed > 0 {
            tracing::warn!(failed, "commands failed after their last lease expired");
        }
        Ok(failed)
    }

    /// Leases the robot's next command for `lease_ms`, if one is deliverable
    /// (a plan is held when its room has a newer analysis; see [`Queue::lease_with`]).
    pub async fn lease(self, robot: RobotId, lease_ms: i64) -> Result<Option<Leased>, QueueError> {
        self.lease_with(robot, lease_ms, i64::MAX).await
    }

    /// Leases the robot's next command for `lease_ms`. Before a plan's first
    /// delivery it is checked: when its room has an analysis newer than the
    /// view it was approved on, or that view is older than `max_plan_age_ms`,
    /// the plan is held for a new approval (its commands leave the queue,
    /// the caregiver is alerted) and the robot's next plan is tried.
    pub async fn lease_with(
        self,
        robot: RobotId,
        lease_ms: i64,
        max_plan_age_ms: i64,
    ) -> Result<Option<Leased>, QueueError> {
        self.lease_for(Caller::trusted(robot), lease_ms, max_plan_age_ms)
            .await
    }

    /// [`Queue::lease_with`] for a robot by its presented token, which the
    /// lease checks again as it claims: [`QueueError::Unauthorized`] when it
    /// is no longer the robot's.
    pub async fn lease_as(
        self,
        who: &Presented,
        lease_ms: i64,
        max_plan_age_ms: i64,
    ) -> Result<Option<Leased>, QueueError> {
        self.lease_for(Caller::of(who), lease_ms, max_plan_age_ms)
            .await
    }

    async fn lease_for(
        self,
        caller: Caller<'_>,
        lease_ms: i64,
        max_plan_age_ms: i64,
    ) -> Result<Option<Leased>, QueueError> {
        match self.lease_fast(caller, lease_ms, max_plan_age_ms).await? {
            Fast::Done(Claim::Leased(l)) => return Ok(Some(*l)),
            Fast::Done(_) => return Ok(None),
            Fast::Fallback => {}
        }
        // A robot holds at most a few stale plans; each round holds one.
        for _ in 0..16 {
            match self.lease_once(caller, lease_ms, max_plan_age_ms).await? {
                Claim::Held => continue,
                Claim::Leased(l) => return Ok(Some(*l)),
                Claim::Nothing => return Ok(None),
            }
        }
        Ok(None)
    }

    /// The common lease in one round trip ([`lease_fast`]).
    #[tracing::instrument(name = "storage.lease_fast", level = "debug", skip_all, fields(robot = caller.robot.0))]
    async fn lease_fast(
        self,
        caller: Caller<'_>,
        lease_ms: i64,
        max_plan_age_ms: i64,
    ) -> Result<Fast, QueueError> {
        let robot = caller.robot;
        let now = now_ms();
        let lease_token = token();
        let until = now + lease_ms;
        let statement = lease_fast(self.backend());
        let fresh_since = now.saturating_sub(max_plan_age_ms);
        let args = statement.args(LeaseBinds::new(
            caller,
            now,
            &lease_token,
            until,
            fresh_since,
        ));
        let rows = self.hot(statement, robot, args).await?;
        let mut claimed = None;
        let mut state = None;
        for row in &rows {
            match FastRow::read(row)? {
                FastRow::Claim(c) => claimed = Some(c),
                FastRow::Robot(r) => state = Some(r),
            }
        }
        let Some(RobotRow {
            stopped_ms: stopped,
            token_ok,
            expired,
            waiting,
        }) = state
        else {
            // The robot is gone.
            return match caller.hash {
                Some(h) => {
                    self.tokens.forget(h);
                    Err(QueueError::Unauthorized)
                }
                None => Ok(Fast::Done(Claim::Nothing)),
            };
        };
        let (expired, waiting) = (expired != 0, waiting != 0);
        if token_ok == 0 {
            if let Some(h) = caller.hash {
                self.tokens.forget(h);
            }
            return Err(QueueError::Unauthorized);
        }
        let Some(claimed) = claimed else {
            if expired || waiting {
                return Ok(Fast::Fallback);
            }
            return match stopped {
                Some(at) => Err(QueueError::Stopped {
                    robot: robot.0,
                    at_ms: at,
                }),
                None => Ok(Fast::Done(Claim::Nothing)),
            };
        };
        self.durable().await?;
        if expired {
            // Other commands of this robot's ran out of attempts: fail them
            // (and their plans) now, as a sweep would.
            self.fail_expired(robot, now).await?;
        }
        let leased = claimed.leased(lease_token, until)?;
        tracing::info!(
            robot = robot.0,
            command = leased.id,
            attempt = leased.attempt,
            "leased"
        );
        Ok(Fast::Done(Claim::Leased(Box::new(leased))))
    }

    /// Fails the robot's commands whose lease expired on the last attempt,
    /// with their plans (its own transaction, as [`Queue::sweep_expired`]).
    async fn fail_expired(self, robot: RobotId, now: i64) -> Result<usize, QueueError> {
        let failed = {
            let _turn = self.write_turn().await;
            let mut tx = self.begin().await?;
            if let Some(lock) = sql::lock_robot(self.backend()) {
                sqlx::query(lock).bind(robot.0).execute(&mut *tx).await?;
            }
            let failed = dead_letter(&mut tx, robot, now).await?;
            tx.commit().await?;
            failed
        };
        if failed > 0 {
            tracing::warn!(
                robot = robot.0,
                failed,
                "commands failed after their last lease expired"
            );
        }
        Ok(failed)
    }

    #[tracing::instrument(name = "storage.lease", level = "debug", skip_all, fields(robot = caller.robot.0))]
    async fn lease_once(
        self,
        caller: Caller<'_>,
        lease_ms: i64,
        max_plan_age_ms: i64,
    ) -> Result<Claim, QueueError> {
        let robot = caller.robot;
        let now = now_ms();
        let turn = self.write_turn().await;
        let mut tx = crate::begin_on(self.queue_pool()).await?;
        // PostgreSQL: serialise this robot's leases across instances. SQLite:
        // the dead-letter update that opens the lease statement is a write.
        if let Some(lock) = sql::lock_robot(self.backend()) {
            sqlx::query(lock).bind(robot.0).execute(&mut *tx).await?;
        }
        let lease_token = token();
        let until = now + lease_ms;
        // All statements' rows are read (a multi-statement SQLite query stops
        // where its reader stops).
        let statement = lease(self.backend());
        let args = statement.args(LeaseBinds::new(caller, now, &lease_token, until, 0));
        let rows = bind_all(sqlx::query(statement.sql()), &args)
            .fetch_all(&mut *tx)
            .await?;
        let mut claimed = None;
        let mut dead = Vec::new();
        for row in &rows {
            match LeaseRow::read(row)? {
                LeaseRow::Claimed(c) => claimed = Some(c),
                LeaseRow::DeadLettered(d) => dead.push(d),
            }
        }
        dead_lettered(&mut tx, robot, now, &dead).await?;
        let Some(claimed) = claimed else {
            // Nothing claimed: say why when the robot is stopped, or its
            // token no longer works.
            let state: Option<RobotHeld> =
                sqlx::query_as("SELECT stopped_ms, token_hash FROM robots WHERE id = $1")
                    .bind(robot.0)
                    .fetch_optional(&mut *tx)
                    .await?;
            if let Some(h) = caller.hash
                && state
                    .as_ref()
                    .is_none_or(|r| r.token_hash.as_deref() != Some(h))
            {
                self.tokens.forget(h);
                return Err(QueueError::Unauthorized);
            }
            tx.commit().await?;
            if !dead.is_empty() {
                drop(turn);
                self.durable().await?;
            }
            return match state {
                Some(RobotHeld {
                    stopped_ms: Some(at),
                    ..
                }) => Err(QueueError::Stopped {
                    robot: robot.0,
                    at_ms: at,
                }),
                // Out of service (its queue waits), or nothing to deliver.
                _ => Ok(Claim::Nothing),
            };
        };
        if claimed.seq == 0
            && claimed.attempts == 1
            && let Some(why) = stale(&mut tx, &claimed.plan_id, now, max_plan_age_ms).await?
        {
            // Undo the claim (it never reached the robot), then hold the plan.
            tx.rollback().await?;
            let mut tx = crate::begin_on(self.queue_pool()).await?;
            if let Some(lock) = sql::lock_robot(self.backend()) {
                sqlx::query(lock).bind(robot.0).execute(&mut *tx).await?;
            }
            if hold(&mut tx, &claimed.plan_id, &why, now).await? {
                tracing::warn!(plan = claimed.plan_id, why, "plan held before delivery");
            }
            tx.commit().await?;
            drop(turn);
            self.durable().await?;
            return Ok(Claim::Held);
        }
        tx.commit().await?;
        drop(turn);
        self.durable().await?;
        let leased = claimed.leased(lease_token, until)?;
        tracing::info!(
            robot = robot.0,
            command = leased.id,
            attempt = leased.attempt,
            "leased"
        );
        Ok(Claim::Leased(Box::new(leased)))
    }

    /// When the robot's next command becomes deliverable by itself, ms since
    /// the epoch: the earliest end of a lease of its with attempts left
    /// (everything else that makes a command deliverable wakes its poll).
    /// `None` when nothing will.
    #[tracing::instrument(name = "storage.next_redelivery", level = "debug", skip_all, fields(robot = robot.0))]
    pub async fn next_redelivery_ms(self, robot: RobotId) -> Result<Option<i64>, QueueError> {
        let (at,): (Option<i64>,) = sqlx::query_as(
            "SELECT MIN(lease_until_ms) FROM commands WHERE robot_id = $1 AND status = $2 AND attempts < max_attempts",
        )
        .bind(robot.0)
        .bind(CommandStatus::Leased.as_str())
        .fetch_one(self.pool())
        .await?;
        Ok(at.map(|t| t + 1))
    }

    /// Extends a live lease by `lease_ms` from now.
    pub async fn heartbeat(
        self,
        robot: RobotId,
        id: i64,
        lease_token: &str,
        lease_ms: i64,
    ) -> Result<i64, QueueError> {
        self.heartbeat_with(robot, id, lease_token, lease_ms, None)
            .await
    }

    /// Extends a live lease by `lease_ms` from now and keeps the robot's
    /// feedback on the command (the latest replaces the one before; none
    /// keeps it).
    pub async fn heartbeat_with(
        self,
        robot: RobotId,
        id: i64,
        lease_token: &str,
        lease_ms: i64,
        feedback: Option<&Feedback>,
    ) -> Result<i64, QueueError> {
        self.heartbeat_for(Caller::trusted(robot), id, lease_token, lease_ms, feedback)
            .await
    }

    /// [`Queue::heartbeat_with`] for a robot by its presented token, which
    /// the update checks again: [`QueueError::Unauthorized`] when it is no
    /// longer the robot's.
    pub async fn heartbeat_as(
        self,
        who: &Presented,
        id: i64,
        lease_token: &str,
        lease_ms: i64,
        feedback: Option<&Feedback>,
    ) -> Result<i64, QueueError> {
        self.heartbeat_for(Caller::of(who), id, lease_token, lease_ms, feedback)
            .await
    }

    #[tracing::instrument(name = "storage.heartbeat", level = "debug", skip_all, fields(robot = caller.robot.0, id = %id))]
    async fn heartbeat_for(
        self,
        caller: Caller<'_>,
        id: i64,
        lease_token: &str,
        lease_ms: i64,
        feedback: Option<&Feedback>,
    ) -> Result<i64, QueueError> {
        let robot = caller.robot;
        let now = now_ms();
        let until = now + lease_ms;
        let feedback = feedback
            .map(serde_json::to_string)
            .transpose()
            .map_err(|e| {
                QueueError::Store(StoreError::Corrupt {
                    what: "feedback",
                    reason: e.to_string(),
                })
            })?;
        let turn = self.write_turn().await;
        let done = sqlx::query(
            "UPDATE commands SET lease_until_ms = $1, updated_ms = $2,
                feedback = COALESCE($7, feedback),
                feedback_ms = CASE WHEN $7 IS NULL THEN feedback_ms ELSE $2 END
             WHERE id = $3 AND robot_id = $4 AND lease_token = $5 AND status = $6 AND lease_until_ms >= $2
               AND EXISTS (SELECT 1 FROM robots r WHERE r.id = $4 AND ($8 IS NULL OR r.token_hash = $8))",
        )
        .bind(until)
        .bind(now)
        .bind(id)
        .bind(robot.0)
        .bind(lease_token)
        .bind(CommandStatus::Leased.as_str())
        .bind(feedback)
        .bind(caller.hash())
        .execute(self.queue_pool())
        .await?;
        drop(turn);
        if done.rows_affected() == 1 {
            self.durable().await?;
            return Ok(until);
        }
        self.check(caller).await?;
        self.explain(robot, id).await?;
        Err(QueueError::StaleLease(id))
    }

    /// Records the outcome of a leased command. Repeating the same ack changes nothing.
    pub async fn ack(
        self,
        robot: RobotId,
        id: i64,
        lease_token: &str,
        outcome: &Outcome,
    ) -> Result<Acked, QueueError> {
        self.ack_for(Caller::trusted(robot), id, lease_token, outcome)
            .await
    }

    /// [`Queue::ack`] for a robot by its presented token, which the ack
    /// checks again: [`QueueError::Unauthorized`] when it is no longer the
    /// robot's.
    pub async fn ack_as(
        self,
        who: &Presented,
        id: i64,
        lease_token: &str,
        outcome: &Outcome,
    ) -> Result<Acked, QueueError> {
        self.ack_for(Caller::of(who), id, lease_token, outcome)
            .await
    }

    /// An error when the caller's presented token is no longer its robot's.
    async fn check(self, caller: Caller<'_>) -> Result<(), QueueError> {
        let Some(hash) = caller.hash else {
            return Ok(());
        };
        let who = Presented {
            robot: caller.robot,
            hash: hash.to_owned(),
        };
        if self.robots().still_valid(&who).await? {
            Ok(())
        } else {
            Err(QueueError::Unauthorized)
        }
    }

    #[tracing::instrument(name = "storage.ack", level = "debug", skip_all, fields(robot = caller.robot.0, id = %id))]
    async fn ack_for(
        self,
        caller: Caller<'_>,
        id: i64,
        lease_token: &str,
        outcome: &Outcome,
    ) -> Result<Acked, QueueError> {
        let robot = caller.robot;
        let now = now_ms();
        let (status, result) = match outcome {
            Outcome::Succeeded => (CommandStatus::Done, String::new()),
            Outcome::Failed(why) => (CommandStatus::Failed, why.clone()),
            Outcome::Canceled => (CommandStatus::Cancelled, String::new()),
        };
        if *outcome == Outcome::Succeeded {
            // The common case in one round trip: done under the live lease.
            let statement = ack_succeeded(self.backend());
            let args = statement.args(AckBinds::new(caller, now, id, lease_token));
            let acked = self.hot(statement, robot, args).await?;
            if !acked.is_empty() {
                self.durable().await?;
                tracing::info!(robot = robot.0, command = id, status = %CommandStatus::Done, "acked");
                return Ok(Acked::Recorded);
            }
            // Nothing changed: look closer below.
        }
        self.check(caller).await?;
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        // Write first: takes SQLite's write lock, and PostgreSQL's row lock.
        sqlx::query("UPDATE commands SET updated_ms = updated_ms WHERE id = $1 AND robot_id = $2")
            .bind(id)
            .bind(robot.0)
            .execute(&mut *tx)
            .await?;
        let row: Option<AckedRow> = sqlx::query_as(
            "SELECT status, lease_token, result, plan_id FROM commands WHERE id = $1 AND robot_id = $2",
        )
        .bind(id)
        .bind(robot.0)
        .fetch_optional(&mut *tx)
        .await?;
        let Some(AckedRow {
            status: current,
            lease_token: held,
            result: recorded,
            plan_id: plan,
        }) = row
        else {
            return Err(QueueError::NotFound(id));
        };
        let current = super::stored("command status", &current, CommandStatus::from_name)?;
        if held.as_deref() != Some(lease_token) {
            return Err(QueueError::StaleLease(id));
        }
        if current == CommandStatus::Cancelled {
            if *outcome == Outcome::Canceled {
                // The robot confirms it stopped: recorded, nothing else changes.
                audit(
                    &mut *tx,
                    &Actor::Robot(robot.0),
                    "cancel_confirmed",
                    &Subject::Command(id),
                    recorded.as_deref().unwrap_or(""),
                )
                .await?;
                tx.commit().await?;
                return Ok(Acked::Recorded);
            }
            return Err(QueueError::Cancelled {
                id,
                reason: recorded.unwrap_or_default(),
            });
        }
        if *outcome == Outcome::Canceled {
            // Nobody asked: a robot that stops by itself reports a failure.
            return Err(QueueError::Conflict {
                id,
                recorded: format!("{current} (no cancel was asked; ack `failed` with a reason)"),
            });
        }
        if matches!(current, CommandStatus::Done | CommandStatus::Failed) {
            return if current == status && recorded.unwrap_or_default() == result {
                Ok(Acked::AlreadyRecorded)
            } else {
                Err(QueueError::Conflict {
                    id,
                    recorded: current.as_str().to_owned(),
                })
            };
        }
        sqlx::query("UPDATE commands SET status = $1, result = $2, updated_ms = $3 WHERE id = $4 AND lease_token = $5")
            .bind(status.as_str())
            .bind(&result)
            .bind(now)
            .bind(id)
            .bind(lease_token)
            .execute(&mut *tx)
            .await?;
        if status == CommandStatus::Failed {
            set_plan(&mut tx, &plan, PlanStatus::Failed, now).await?;
            alerts::raise(
                &mut tx,
                &alerts::Raise::event(
                    alerts::AlertLevel::Warning,
                    format!("command:{id}"),
                    "failed",
                    format!("command {id} of plan {plan} failed: {result}; {WAITS}"),
                ),
            )
            .await?;
        } else {
            finish_if_done(&mut tx, &plan, now).await?;
        }
        audit(
            &mut *tx,
            &Actor::Robot(robot.0),
            "ack",
            &Subject::Command(id),
            status.as_str(),
        )
        .await?;
        tx.commit().await?;
        tracing::info!(robot = robot.0, command = id, %status, "acked");
        Ok(Acked::Recorded)
    }

    /// Per-status counts of a plan's commands.
    #[tracing::instrument(name = "storage.plan_status", level = "debug", skip_all, fields(plan = plan_id))]
    pub async fn plan_status(
        self,
        plan_id: &str,
    ) -> Result<Vec<(u32, CommandStatus, u32)>, QueueError> {
        let rows: Vec<CommandRow> = sqlx::query_as(
            "SELECT seq, status, attempts FROM commands WHERE plan_id = $1 ORDER BY seq",
        )
        .bind(plan_id)
        .fetch_all(self.pool())
        .await?;
        rows.into_iter()
            .map(|r| {
                let st = super::stored("command status", &r.status, CommandStatus::from_name)?;
                Ok((r.seq as u32, st, r.attempts as u32))
            })
            .collect()
    }

    /// A plan's commands in order, with the robot's latest feedback on each.
    #[tracing::instrument(name = "storage.plan_commands", level = "debug", skip_all)]
    pub async fn plan_commands(self, plan_id: &str) -> Result<Vec<CommandState>, QueueError> {
        let rows: Vec<CommandRow> = sqlx::query_as(
            "SELECT seq, status, attempts, feedback, feedback_ms FROM commands WHERE plan_id = $1 ORDER BY seq",
        )
        .bind(plan_id)
        .fetch_all(self.pool())
        .await?;
        rows.into_iter()
            .map(|r| {
                Ok(CommandState {
                    seq: r.seq as u32,
                    status: super::stored("command status", &r.status, CommandStatus::from_name)?,
                    attempts: r.attempts as u32,
                    feedback: crate::stored_json("command feedback", r.feedback)?,
                    feedback_ms: r.feedback_ms,
                })
            })
            .collect()
    }

    async fn explain(self, robot: RobotId, id: i64) -> Result<(), QueueError> {
        let row: Option<Recorded> =
            sqlx::query_as("SELECT status, result FROM commands WHERE id = $1 AND robot_id = $2")
                .bind(id)
                .bind(robot.0)
                .fetch_optional(self.pool())
                .await?;
        match row {
            None => Err(QueueError::NotFound(id)),
            Some(r) if r.status == CommandStatus::Cancelled.as_str() => {
                Err(QueueError::Cancelled {
                    id,
                    reason: r.result.unwrap_or_default(),
                })
            }
            Some(_) => Ok(()),
        }
    }
}

/// What an alert of a failed command says of the rest of its plan.
const WAITS: &str = "the rest of the plan waits: retry the command, skip it, or cancel the rest";

/// Marks the plan done when none of its commands is left to run.
pub(crate) async fn finish_if_done(
    tx: &mut sqlx::Transaction<'_, sqlx::Any>,
    plan: &str,
    now: i64,
) -> Result<(), QueueError> {
    let (left,): (i64,) = sqlx::query_as(
        "SELECT COUNT(*) FROM commands WHERE plan_id = $1 AND status NOT IN ($2, $3)",
    )
    .bind(plan)
    .bind(CommandStatus::Done.as_str())
    .bind(CommandStatus::Skipped.as_str())
    .fetch_one(&mut **tx)
    .await?;
    if left == 0 {
        set_plan(tx, plan, PlanStatus::Done, now).await?;
    }
    Ok(())
}

/// Moves the plan row (when there is one: tools may queue bare commands)
/// along its lifecycle; a finished or cancelled plan stays as it is.
pub(crate) async fn set_plan(
    tx: &mut sqlx::Transaction<'_, sqlx::Any>,
    plan: &str,
    status: PlanStatus,
    now: i64,
) -> Result<(), QueueError> {
    sqlx::query(
        "UPDATE plans SET status = $1, updated_ms = $2 WHERE id = $3 AND status IN ($4, $5, $6)",
    )
    .bind(status.as_str())
    .bind(now)
    .bind(plan)
    .bind(PlanStatus::Queued.as_str())
    .bind(PlanStatus::InProgress.as_str())
    .bind(PlanStatus::Failed.as_str())
    .execute(&mut **tx)
    .await?;
    Ok(())
}

/// What one round of leasing did.
enum Claim {
    /// A command, leased.
    Leased(Box<Leased>),
    /// A stale plan was held; try again.
    Held,
    /// Nothing to deliver.
    Nothing,
}

/// Why a plan must not be delivered now, if it must not: its room has an
/// analysis (of another photo) newer than the view of the home it was
/// approved on, or that view is older than `max_plan_age_ms`. A queue
/// entry with no plan record (commands queued directly) is never stale.
async fn stale(
    tx: &mut sqlx::Transaction<'_, sqlx::Any>,
    plan_id: &str,
    now: i64,
    max_plan_age_ms: i64,
) -> Result<Option<String>, QueueError> {
    // One statement: the view it was approved on, and the newest analysis
    // of another photo of its room after that view.
    let row: Option<View> = sqlx::query_as(
        "SELECT COALESCE(p.accepted_ms, a.created_ms) AS accepted_ms,
            (SELECT b.id FROM analyses b
             WHERE a.room_id IS NOT NULL AND b.room_id = a.room_id
               AND b.created_ms > COALESCE(p.accepted_ms, a.created_ms)
               AND COALESCE(b.root_id, b.id) <> COALESCE(a.root_id, a.id)
             ORDER BY b.created_ms DESC LIMIT 1) AS newer
         FROM plans p JOIN analyses a ON a.id = p.analysis_id WHERE p.id = $1",
    )
    .bind(plan_id)
    .fetch_optional(&mut **tx)
    .await?;
    let Some(View {
        accepted_ms: accepted,
        newer,
    }) = row
    else {
        return Ok(None);
    };
    if let Some(b) = newer {
        return Ok(Some(format!(
            "its room has a newer analysis ({b}) than the one it was approved on: the home may have changed"
        )));
    }
    let age = now.saturating_sub(accepted);
    if age > max_plan_age_ms {
        return Ok(Some(format!(
            "its view of the home is {:.0} min old (max_plan_age {:.0} min): the home may have changed",
            age as f64 / 60_000.0,
            max_plan_age_ms as f64 / 60_000.0
        )));
    }
    Ok(None)
}

/// Holds a queued plan for a new approval: its commands leave the queue
/// (none was delivered), the caregiver is alerted and the audit log says
/// why. False when the plan is no longer queued (another server instance
/// held it first), and nothing changed.
async fn hold(
    tx: &mut sqlx::Transaction<'_, sqlx::Any>,
    plan_id: &str,
    why: &str,
    now: i64,
) -> Result<bool, QueueError> {
    let held = sqlx::query(
        "UPDATE plans SET status = $1, updated_ms = $2, comment = $3 WHERE id = $4 AND status = $5",
    )
    .bind(PlanStatus::Held.as_str())
    .bind(now)
    .bind(format!("held before delivery: {why}"))
    .bind(plan_id)
    .bind(PlanStatus::Queued.as_str())
    .execute(&mut **tx)
    .await?;
    if held.rows_affected() == 0 {
        return Ok(false);
    }
    sqlx::query("DELETE FROM commands WHERE plan_id = $1")
        .bind(plan_id)
        .execute(&mut **tx)
        .await?;
    alerts::raise(
        tx,
        &alerts::Raise::event(
            alerts::AlertLevel::Warning,
            format!("plan:{plan_id}"),
            "held",
            format!("plan {plan_id} held before delivery: {why}; approve it again if it still fits, or reject it"),
        ),
    )
    .await?;
    audit(
        &mut **tx,
        &Actor::Mars,
        "hold",
        &Subject::Plan(plan_id.to_string()),
        why,
    )
    .await?;
    Ok(true)
}

// The lease and the successful ack: the statements of the queue's hot
// path, their binds by name and the values they take. SQLite runs each
// as statements separated by `;` (the writer joins the requests waiting
// for the write turn in one transaction); PostgreSQL runs one statement,
// a call of a function its migrations made (the batcher joins the calls
// waiting together), except the full lease, which runs in its caller's
// transaction.

binds! {
    /// The values of a lease, in the order of `mars_lease_v7`'s parameters.
    struct LeaseBinds {
        robot: i64,
        /// Now, ms since the epoch.
        now: i64,
        /// The new lease's token.
        token: String,
        /// When the new lease ends, ms since the epoch.
        until: i64,
        leased: &'static str,
        queued: &'static str,
        done: &'static str,
        skipped: &'static str,
        plan_running: &'static str,
        plan_queued: &'static str,
        actor: String,
        failed: &'static str,
        /// The presented token's hash; none for a caller inside the process.
        token_hash: Option<String>,
        /// The oldest view of the home a plan's first delivery may have been
        /// approved on, ms since the epoch (the fast lease only).
        fresh_since: i64,
    }
}

impl LeaseBinds {
    fn new(caller: Caller<'_>, now: i64, token: &str, until: i64, fresh_since: i64) -> Self {
        LeaseBinds {
            robot: caller.robot.0,
            now,
            token: token.to_owned(),
            until,
            leased: CommandStatus::Leased.as_str(),
            queued: CommandStatus::Queued.as_str(),
            done: CommandStatus::Done.as_str(),
            skipped: CommandStatus::Skipped.as_str(),
            plan_running: PlanStatus::InProgress.as_str(),
            plan_queued: PlanStatus::Queued.as_str(),
            actor: format!("robot:{}", caller.robot.0),
            failed: CommandStatus::Failed.as_str(),
            token_hash: caller.hash(),
            fresh_since,
        }
    }
}

binds! {
    /// The values of a successful ack, in the order of `mars_ack_v9`'s parameters.
    struct AckBinds {
        done: &'static str,
        /// Now, ms since the epoch.
        now: i64,
        /// The command.
        id: i64,
        robot: i64,
        /// The lease token the robot presents.
        token: String,
        leased: &'static str,
        skipped: &'static str,
        plan_done: &'static str,
        plan_queued: &'static str,
        plan_running: &'static str,
        plan_failed: &'static str,
        actor: String,
        /// The presented token's hash; none for a caller inside the process.
        token_hash: Option<String>,
    }
}

impl AckBinds {
    fn new(caller: Caller<'_>, now: i64, id: i64, token: &str) -> Self {
        AckBinds {
            done: CommandStatus::Done.as_str(),
            now,
            id,
            robot: caller.robot.0,
            token: token.to_owned(),
            leased: CommandStatus::Leased.as_str(),
            skipped: CommandStatus::Skipped.as_str(),
            plan_done: PlanStatus::Done.as_str(),
            plan_queued: PlanStatus::Queued.as_str(),
            plan_running: PlanStatus::InProgress.as_str(),
            plan_failed: PlanStatus::Failed.as_str(),
            actor: format!("robot:{}", caller.robot.0),
            token_hash: caller.hash(),
        }
    }
}

/// The statuses of commands still to run, as the partial index
/// `commands_active` names them: written out, so a planner can tell that
/// a query asking for them may use the index.
macro_rules! active {
    () => {
        "'queued', 'leased'"
    };
}

/// The robot's next deliverable command, if any (in parentheses, without
/// the robot's own conditions): queued, or leased with an expired lease
/// and attempts left; the first of its plan not yet done or skipped; only
/// while the robot holds no live lease. PostgreSQL adds its row lock. It
/// walks the robot's commands still to run in id order
/// (`commands_active`), so its cost does not grow with the robot's history.
macro_rules! candidate {
    ($lock:literal) => {
        concat!(
            "(SELECT c.id FROM commands c
        WHERE c.robot_id = :robot AND c.status IN (",
            active!(),
            ")
          AND (c.status = :queued OR (c.status = :leased AND c.lease_until_ms < :now AND c.attempts < c.max_attempts))
          AND NOT EXISTS (SELECT 1 FROM commands p WHERE p.plan_id = c.plan_id AND p.seq < c.seq AND p.status NOT IN (:done, :skipped))
          AND NOT EXISTS (SELECT 1 FROM commands l WHERE l.robot_id = :robot AND l.status = :leased AND l.lease_until_ms >= :now)
        ORDER BY c.id LIMIT 1",
            $lock,
            ")"
        )
    };
}

/// The robot takes commands: not stopped, in service, and the presented
/// token (when there is one) is still its own.
macro_rules! ready {
    () => {
        "EXISTS (SELECT 1 FROM robots r WHERE r.id = :robot AND r.stopped_ms IS NULL AND r.out_of_service_ms IS NULL
            AND (:token_hash IS NULL OR r.token_hash = :token_hash))"
    };
}

/// Fails the robot's commands whose lease expired on the last attempt.
macro_rules! dead_letter {
    () => {
        "UPDATE commands SET status = :failed, result = 'lease expired on the last attempt', updated_ms = :now
    WHERE robot_id = :robot AND status = :leased AND lease_until_ms < :now AND attempts >= max_attempts"
    };
}

/// The claim's update, up to its RETURNING.
macro_rules! claim {
    ($lock:literal) => {
        concat!(
            "UPDATE commands SET status = :leased, attempts = attempts + 1,
        lease_token = :token, lease_until_ms = :until, updated_ms = :now
    WHERE id = ",
            candidate!($lock),
            " AND ",
            ready!()
        )
    };
}

/// The plan starts on its first command's first delivery, and the audit
/// log gets the lease's line (SQLite: after the claim, which they find by
/// its fresh token).
macro_rules! leased_sqlite {
    () => {
        "UPDATE plans SET status = :plan_running, updated_ms = :now
    WHERE status = :plan_queued AND id = (
        SELECT plan_id FROM commands WHERE robot_id = :robot AND status = :leased AND lease_token = :token AND attempts = 1);
    INSERT INTO audit (at_ms, actor, action, subject, detail)
    SELECT :now, :actor, 'lease', 'command:' || id, 'attempt ' || attempts
    FROM commands WHERE robot_id = :robot AND status = :leased AND lease_token = :token"
    };
}

/// A plan's first delivery is claimed only when the plan is fresh, by the
/// conditions of the staleness check ([`stale`]): its view of the home
/// not older than `fresh_since`, and no newer analysis of another photo of
/// its room.
macro_rules! fresh {
    () => {
        "
      AND (seq > 0 OR attempts > 0 OR NOT EXISTS (
        SELECT 1 FROM plans p JOIN analyses a ON a.id = p.analysis_id
        WHERE p.id = commands.plan_id
          AND (COALESCE(p.accepted_ms, a.created_ms) < :fresh_since OR EXISTS (
            SELECT 1 FROM analyses b
            WHERE a.room_id IS NOT NULL AND b.room_id = a.room_id
              AND b.created_ms > COALESCE(p.accepted_ms, a.created_ms)
              AND COALESCE(b.root_id, b.id) <> COALESCE(a.root_id, a.id)))))"
    };
}

/// The full lease on SQLite, in its caller's transaction: claims the
/// robot's next command ([`candidate`]) when the robot is [`ready`]; in
/// the same round trip the robot's commands whose lease expired on the
/// last attempt fail (their rows come back with no payload, for the caller
/// to fail their plans and alert; they never change what is claimed, as a
/// failed command blocks its plan as its lease did), the plan starts on
/// the command's first delivery and the audit log gets its `lease` line.
/// The first statement is a write, which takes the write lock; the ones
/// after the claim find the claimed row by its fresh token. Rows of
/// [`LeaseRow`].
static LEASE_SQLITE: LazyLock<Statement> = LazyLock::new(|| {
    Statement::of::<LeaseBinds>(concat!(
        dead_letter!(),
        "
    RETURNING id, plan_id, seq, NULL AS payload, attempts;
    ",
        claim!(""),
        "
    RETURNING id, plan_id, seq, payload, attempts;
    ",
        leased_sqlite!()
    ))
});

/// The full lease on PostgreSQL: as [`LEASE_SQLITE`], one statement whose
/// parts read the claim's rows, skipping rows another transaction holds.
static LEASE_POSTGRES: LazyLock<Statement> = LazyLock::new(|| {
    Statement::of::<LeaseBinds>(concat!(
        "WITH dead AS (",
        dead_letter!(),
        "
    RETURNING id, plan_id, seq, attempts),
claim AS (
    ",
        claim!(" FOR UPDATE SKIP LOCKED"),
        "
    RETURNING id, plan_id, seq, payload, attempts),
started AS (
    UPDATE plans SET status = :plan_running, updated_ms = :now
    WHERE status = :plan_queued AND id IN (SELECT plan_id FROM claim WHERE attempts = 1)),
logged AS (
    INSERT INTO audit (at_ms, actor, action, subject, detail)
    SELECT :now, :actor, 'lease', 'command:' || id, 'attempt ' || attempts FROM claim)
SELECT id, plan_id, seq, payload, attempts FROM claim
UNION ALL SELECT id, plan_id, seq, NULL, attempts FROM dead"
    ))
});

/// The full lease of the backend.
fn lease(b: Backend) -> &'static Statement {
    match b {
        Backend::Sqlite => &LEASE_SQLITE,
        Backend::Postgres => &LEASE_POSTGRES,
    }
}

/// The `robot` row of the fast lease on SQLite, after its claim.
macro_rules! robot_row {
    () => {
        concat!(
            "SELECT 'robot' AS tag, NULL AS id, NULL AS plan_id, NULL AS seq, NULL AS payload, NULL AS attempts,
        stopped_ms,
        CASE WHEN :token_hash IS NULL OR token_hash = :token_hash THEN 1 ELSE 0 END AS token_ok,
        CASE WHEN EXISTS (SELECT 1 FROM commands WHERE robot_id = :robot AND status = :leased AND lease_until_ms < :now AND attempts >= max_attempts) THEN 1 ELSE 0 END AS expired,
        CASE WHEN out_of_service_ms IS NULL AND ",
            candidate!(""),
            " IS NOT NULL THEN 1 ELSE 0 END AS waiting
    FROM robots WHERE id = :robot"
        )
    };
}

/// The common lease in one round trip: the claim of the full lease,
/// except that a plan's first delivery is claimed only when the plan is
/// [`fresh`], and dead letters are not failed here. Rows of [`FastRow`]:
/// the claim, when there was one; then the robot's row (none when the
/// robot is gone). When that row asks for more (a lease expired on its
/// last attempt, or a stale plan's first command waits), the caller falls
/// back to the full lease.
static LEASE_FAST_SQLITE: LazyLock<Statement> = LazyLock::new(|| {
    Statement::of::<LeaseBinds>(concat!(
        claim!(""),
        fresh!(),
        "
    RETURNING 'claim' AS tag, id, plan_id, seq, payload, attempts,
        NULL AS stopped_ms, NULL AS token_ok, NULL AS expired, NULL AS waiting;
    ",
        leased_sqlite!(),
        ";
    ",
        robot_row!()
    ))
});

/// The fast lease on PostgreSQL: `mars_lease_v7` (migrations 7 and 8),
/// which takes the robot's row lock and then claims, each statement seeing
/// what committed before it, and answers the rows of [`LEASE_FAST_SQLITE`].
static LEASE_FAST_POSTGRES: LazyLock<Statement> = LazyLock::new(|| {
    Statement::of::<LeaseBinds>(
        "SELECT * FROM mars_lease_v7(:robot, :now, :token, :until, :leased, :queued, :done, :skipped,
            :plan_running, :plan_queued, :actor, :failed, :token_hash, :fresh_since)",
    )
});

/// The fast lease of the backend.
fn lease_fast(b: Backend) -> &'static Statement {
    match b {
        Backend::Sqlite => &LEASE_FAST_SQLITE,
        Backend::Postgres => &LEASE_FAST_POSTGRES,
    }
}

/// The command is live under the lease token, for a robot that still holds
/// the presented token.
macro_rules! acked_live {
    () => {
        "id = :id AND robot_id = :robot AND lease_token = :token AND status = :leased
      AND EXISTS (SELECT 1 FROM robots r WHERE r.id = :robot AND (:token_hash IS NULL OR r.token_hash = :token_hash))"
    };
}

/// A successful ack of a command the robot holds under this lease token,
/// in one round trip: the command is done; its plan is done when none of
/// its other commands is left to run; the audit log gets its `ack` line.
/// Answers the plan's id when the command was leased under the token to a
/// robot still holding the presented token, and no row, having changed
/// nothing, otherwise (then the caller looks closer: a repeated ack, a
/// cancelled command, a stale lease, a revoked token). Every part tests
/// the command's state before the ack, so none needs a rollback of its own.
static ACK_SQLITE: LazyLock<Statement> = LazyLock::new(|| {
    Statement::of::<AckBinds>(concat!(
        "INSERT INTO audit (at_ms, actor, action, subject, detail)
    SELECT :now, :actor, 'ack', 'command:' || :id, :done FROM commands WHERE ",
        acked_live!(),
        ";
    UPDATE plans SET status = :plan_done, updated_ms = :now
    WHERE status IN (:plan_queued, :plan_running, :plan_failed) AND id = (SELECT plan_id FROM commands WHERE ",
        acked_live!(),
        ")
      AND NOT EXISTS (SELECT 1 FROM commands c WHERE c.plan_id = plans.id AND c.id <> :id AND c.status NOT IN (:done, :skipped));
    UPDATE commands SET status = :done, result = '', updated_ms = :now WHERE ",
        acked_live!(),
        "
    RETURNING plan_id"
    ))
});

/// The successful ack on PostgreSQL: `mars_ack_v9` (migration 9), the same
/// in one statement.
static ACK_POSTGRES: LazyLock<Statement> = LazyLock::new(|| {
    Statement::of::<AckBinds>(
        "SELECT * FROM mars_ack_v9(:done, :now, :id, :robot, :token, :leased, :skipped,
            :plan_done, :plan_queued, :plan_running, :plan_failed, :actor, :token_hash)",
    )
});

/// The successful ack of the backend.
fn ack_succeeded(b: Backend) -> &'static Statement {
    match b {
        Backend::Sqlite => &ACK_SQLITE,
        Backend::Postgres => &ACK_POSTGRES,
    }
}

#[cfg(test)]
#[allow(clippy::expect_used)]
mod tests {
    use super::*;
    use crate::statement::Arg;

    #[test]
    fn every_statement_names_only_values_of_its_binds() {
        for (name, s) in [
            ("lease, SQLite", &*LEASE_SQLITE),
            ("lease, PostgreSQL", &*LEASE_POSTGRES),
            ("fast lease, SQLite", &*LEASE_FAST_SQLITE),
            ("fast lease, PostgreSQL", &*LEASE_FAST_POSTGRES),
            ("ack, SQLite", &*ACK_SQLITE),
            ("ack, PostgreSQL", &*ACK_POSTGRES),
        ] {
            assert!(s.unknown().is_empty(), "{name}: {:?}", s.unknown());
        }
        // The functions take every value, in their parameters' order.
        assert_eq!(LEASE_FAST_POSTGRES.width(), 14);
        assert!(
            LEASE_FAST_POSTGRES
                .sql()
                .contains("($1, $2, $3, $4, $5, $6, $7, $8,")
        );
        assert_eq!(ACK_POSTGRES.width(), 13);
    }

    #[test]
    fn the_statuses_written_out_are_the_queues_own() {
        assert_eq!(
            active!(),
            format!(
                "'{}', '{}'",
                CommandStatus::Queued.as_str(),
                CommandStatus::Leased.as_str()
            )
        );
    }

    /// The plan of the lease's search for the robot's next command, as the
    /// database would run it with any values (PostgreSQL: its generic plan).
    async fn candidate_plan(backend: Backend, store: &crate::Store) -> String {
        let search = Statement::of::<LeaseBinds>(concat!("SELECT ", candidate!("")));
        let robot = RobotId(1);
        let args = search.args(LeaseBinds::new(Caller::trusted(robot), 1, "", 1, 0));
        let mut conn = store.pool().acquire().await.expect("connection");
        let rows: Vec<String> = match backend {
            Backend::Sqlite => {
                let rows: Vec<(i64, i64, i64, String)> = bind_all(
                    sqlx::query(&format!("EXPLAIN QUERY PLAN {}", search.sql())),
                    &args,
                )
                .fetch_all(&mut *conn)
                .await
                .expect("explain")
                .iter()
                .map(|r| FromRow::from_row(r).expect("a plan row"))
                .collect();
                rows.into_iter().map(|r| r.3).collect()
            }
            Backend::Postgres => {
                let values: Vec<String> = args
                    .iter()
                    .map(|a| match a {
                        Arg::Int(v) => v.to_string(),
                        Arg::Text(t) => format!("'{t}'"),
                        Arg::Null => "NULL".into(),
                    })
                    .collect();
                sqlx::raw_sql(&format!(
                    "PREPARE cand AS {}; SET plan_cache_mode = force_generic_plan",
                    search.sql()
                ))
                .execute(&mut *conn)
                .await
                .expect("prepare");
                sqlx::query_scalar(&format!("EXPLAIN EXECUTE cand({})", values.join(", ")))
                    .fetch_all(&mut *conn)
                    .await
                    .expect("explain")
            }
        };
        rows.join("\n")
    }

    #[tokio::test]
    async fn a_lease_looks_only_at_the_robots_commands_still_to_run() {
        for (name, store) in crate::testing::stores().await {
            let plan = candidate_plan(store.backend(), &store).await;
            assert!(plan.contains("commands_active"), "{name}: {plan}");
        }
    }
}
