//! Analyses and the lifecycle of their plans.
//!
//! An analysis stores the scene, the exact profile versions and the whole
//! report (every loop iteration). Its proposed plan starts as a draft:
//!
//! ```text
//! draft -> approved -> queued -> in_progress -> done | failed
//!       -> rejected            \-> cancelled (cancel, emergency stop)
//!       -> superseded (a re-run of the same photo or scene made a newer plan)
//! ```
//!
//! Approval and queueing are one transaction whose first statement moves the
//! plan out of `draft`, so a second approval, an approval of a superseded or
//! rejected plan, or two caregivers approving at once find nothing to move
//! and are refused with the plan's actual state.

use super::queue::{QueueError, enqueue_in};
use super::robots::RobotId;
use super::{StoreError, alerts, audit, now_ms};
use mars_core::Report;
use mars_wire::AlertLevel;
use mars_wire::CommandStatus;
use mars_wire::{Actor, Subject};

pub use mars_wire::{AnalysisRecord, AnalysisSummary, PlanRecord, PlanStatus};

aggregate! {
    /// The store's analyses, their plans and approvals.
    Plans, plans
}

/// A stored plan status; plans approved before `queued` existed say `approved`.
fn parse_status(s: &str) -> Result<PlanStatus, StoreError> {
    match s {
        "approved" => Ok(PlanStatus::Queued),
        other => super::stored("plan status", other, PlanStatus::from_name),
    }
}

/// What to store for a new analysis.
#[derive(Debug)]
pub struct NewAnalysis<'a> {
    /// Who ran it (audit actor).
    pub created_by: &'a str,
    /// The analysis it re-runs.
    pub parent_id: Option<i64>,
    /// The photo.
    pub photo_hash: Option<&'a str>,
    /// Its depth map.
    pub depth_hash: Option<&'a str>,
    /// Person profile version.
    pub profile_version_id: i64,
    /// Robot profile version.
    pub robot_version_id: i64,
    /// The loop's report.
    pub report: &'a Report,
    /// The room the photo belongs to.
    pub room_id: Option<i64>,
}

/// A hazard an analysis saw that alerts someone.
#[derive(Debug, Clone, PartialEq)]
pub struct Sighting {
    /// What it is about at its place: a hazard family's name, or a
    /// family and a person (`people`, `fire`, `sharp`).
    pub concern: String,
    /// How urgent.
    pub level: AlertLevel,
    /// What was seen, with the rules and numbers.
    pub message: String,
    /// The hazard family.
    pub family: Option<String>,
}

/// An analysis's alerts: raised or seen again, and resolved by evidence.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct AnalysisAlerts {
    /// Hazards seen that alert someone.
    pub seen: Vec<Sighting>,
    /// Concerns the analysis showed gone, each with the evidence in words
    /// ("fire checked and nothing found"): their open alerts at the same
    /// place are resolved, linked to this analysis.
    pub cleared: Vec<(String, String)>,
}

/// A plan decision that cannot be made.
#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    /// No such plan or analysis.
    #[error("{0} not found")]
    NotFound(String),
    /// The plan is not a draft any more.
    #[error("plan {id} is {status}{}, so it cannot be {verb}", by.as_ref().map(|b| format!(" (by {b})")).unwrap_or_default())]
    NotDraft {
        /// The plan.
        id: String,
        /// Its state.
        status: &'static str,
        /// Who decided, or which plan superseded it.
        by: Option<String>,
        /// approved or rejected.
        verb: &'static str,
    },
    /// Not queued or running, so nothing to cancel.
    #[error("plan {id} is {status}: only a queued or running plan can be cancelled")]
    NotRunning {
        /// The plan.
        id: String,
        /// Its state.
        status: &'static str,
    },
    /// Not waiting on a failed command, so nothing to retry or skip.
    #[error("plan {id} is {status}: only a plan whose command failed can be retried or skipped")]
    NotFailed {
        /// The plan.
        id: String,
        /// Its state.
        status: &'static str,
    },
    /// The robot cannot take it.
    #[error("{0}")]
    Robot(String),
    /// The request is incomplete.
    #[error("{0}")]
    Invalid(String),
    /// An analysis job's lease ran out before its analysis was stored.
    #[error("analysis job {0} is no longer this worker's: its lease ran out")]
    LeaseLost(i64),
    /// The queue refused.
    #[error(transparent)]
    Queue(#[from] QueueError),
    /// Storage failed.
    #[error(transparent)]
    Store(#[from] StoreError),
}

impl From<sqlx::Error> for PlanError {
    fn from(e: sqlx::Error) -> Self {
        PlanError::Store(StoreError::Db(e))
    }
}

fn corrupt(what: &'static str) -> impl Fn(serde_json::Error) -> StoreError {
    move |e| StoreError::Corrupt {
        what,
        reason: e.to_string(),
    }
}

type PlanRow = (
    String,
    i64,
    String,
    String,
    String,
    Option<i64>,
    Option<String>,
    Option<i64>,
    Option<String>,
    Option<String>,
);

const PLAN_SELECT: &str = "SELECT id, analysis_id, status, body, guidance, robot_id, decided_by, decided_ms, comment, superseded_by FROM plans";

fn plan_from_row(r: PlanRow) -> Result<PlanRecord, StoreError> {
    Ok(PlanRecord {
        id: r.0,
        analysis_id: r.1,
        status: parse_status(&r.2)?,
        plan: serde_json::from_str(&r.3).map_err(corrupt("plan"))?,
        guidance: serde_json::from_str(&r.4).map_err(corrupt("guidance"))?,
        robot_id: r.5,
        decided_by: r.6,
        decided_ms: r.7,
        comment: r.8,
        superseded_by: r.9,
    })
}

/// Why a plan could not leave `draft`, read inside the deciding transaction.
async fn not_draft(
    tx: &mut sqlx::Transaction<'_, sqlx::Any>,
    id: &str,
    verb: &'static str,
) -> PlanError {
    type Row = (String, Option<String>, Option<String>);
    let row: Result<Option<Row>, _> =
        sqlx::query_as("SELECT status, decided_by, superseded_by FROM plans WHERE id = $1")
            .bind(id)
            .fetch_optional(&mut **tx)
            .await;
    match row {
        Err(e) => e.into(),
        Ok(None) => PlanError::NotFound(format!("plan {id}")),
        Ok(Some((status, decided_by, superseded_by))) => match parse_status(&status) {
            Err(e) => e.into(),
            Ok(s) => PlanError::NotDraft {
                id: id.into(),
                status: match s {
                    PlanStatus::Queued | PlanStatus::InProgress | PlanStatus::Done => {
                        "already approved"
                    }
                    other => other.as_str(),
                },
                by: superseded_by.or(decided_by),
                verb,
            },
        },
    }
}

/// Moves a draft (or held) plan to `to` as the first write of the deciding
/// transaction; a plan that is no longer open is refused with its state.
/// The view of the home an approval rests on (`accepted_ms`) is the
/// photo's time `assessed_ms`, or now for a held plan approved again (the
/// caregiver says it still fits).
async fn decide(
    tx: &mut sqlx::Transaction<'_, sqlx::Any>,
    id: &str,
    to: PlanStatus,
    actor: &Actor,
    comment: Option<&str>,
    assessed_ms: Option<i64>,
) -> Result<(), PlanError> {
    let now = now_ms();
    let moved = sqlx::query(
        "UPDATE plans SET status = $1, decided_by = $2, decided_ms = $3, comment = $4, updated_ms = $3,
             accepted_ms = CASE WHEN status = $7 THEN $3 ELSE $8 END
         WHERE id = $5 AND status IN ($6, $7)",
    )
    .bind(to.as_str())
    .bind(actor.to_string())
    .bind(now)
    .bind(comment)
    .bind(id)
    .bind(PlanStatus::Draft.as_str())
    .bind(PlanStatus::Held.as_str())
    .bind(assessed_ms)
    .execute(&mut **tx)
    .await?;
    if moved.rows_affected() == 0 {
        let verb = if to == PlanStatus::Rejected {
            "rejected"
        } else {
            "approved"
        };
        return Err(not_draft(tx, id, verb).await);
    }
    Ok(())
}

/// Why a plan could not be moved: not found, or not in a state that allows it.
async fn not_running(tx: &mut sqlx::Transaction<'_, sqlx::Any>, id: &str) -> PlanError {
    refused(tx, id, |id, status| PlanError::NotRunning { id, status }).await
}

/// Why a plan could not be retried or skipped.
async fn not_failed(tx: &mut sqlx::Transaction<'_, sqlx::Any>, id: &str) -> PlanError {
    refused(tx, id, |id, status| PlanError::NotFailed { id, status }).await
}

/// The error `make` gives for the plan's state, or why that state is unknown.
async fn refused(
    tx: &mut sqlx::Transaction<'_, sqlx::Any>,
    id: &str,
    make: impl FnOnce(String, &'static str) -> PlanError,
) -> PlanError {
    let row: Result<Option<(String,)>, _> =
        sqlx::query_as("SELECT status FROM plans WHERE id = $1")
            .bind(id)
            .fetch_optional(&mut **tx)
            .await;
    match row {
        Err(e) => e.into(),
        Ok(None) => PlanError::NotFound(format!("plan {id}")),
        Ok(Some((s,))) => match parse_status(&s) {
            Err(e) => e.into(),
            Ok(status) => make(id.into(), status.as_str()),
        },
    }
}

/// The audit row of a correction keeps at most this many characters of its changes.
pub const MAX_CHANGES_CHARS: usize = 4000;

/// What approving a stored plan starts from ([`Plans::approval_basis`]).
#[derive(Debug, Clone)]
pub struct ApprovalBasis {
    /// The plan as the agents made it, every check in it.
    pub plan: mars_core::planning::action::Plan,
    /// The scene it was made on.
    pub scene: mars_core::SceneDescription,
    /// The robot profile it was made for.
    pub robot_profile: i64,
    /// When the assessment was made, ms since the epoch.
    pub assessed_ms: i64,
}

impl ApprovalBasis {
    /// The approval of this plan (`id`) for `robot`, sending `approval`.
    pub fn approved<'a>(
        &self,
        id: &'a str,
        robot: RobotId,
        approval: &'a mars_core::command::Approval,
        comment: Option<&'a str>,
        actor: &'a Actor,
        max_attempts: u32,
    ) -> Approved<'a> {
        Approved {
            id,
            robot,
            robot_profile: self.robot_profile,
            assessed_ms: self.assessed_ms,
            approval,
            comment,
            actor,
            max_attempts,
        }
    }
}

/// An approval to record ([`Plans::queue_approved`]): what the plan sends,
/// made from its [`ApprovalBasis`].
#[derive(Debug, Clone, Copy)]
pub struct Approved<'a> {
    /// The plan.
    pub id: &'a str,
    /// The robot it goes to.
    pub robot: RobotId,
    /// The robot profile the plan was made for ([`ApprovalBasis::robot_profile`]).
    pub robot_profile: i64,
    /// When its assessment was made ([`ApprovalBasis::assessed_ms`]).
    pub assessed_ms: i64,
    /// Its commands and the checks left to the caregiver.
    pub approval: &'a mars_core::command::Approval,
    /// The caregiver's comment.
    pub comment: Option<&'a str>,
    /// Who approved, as the audit log names them.
    pub actor: &'a Actor,
    /// Deliveries per command before it fails.
    pub max_attempts: u32,
}

/// The id of an analysis's plan.
pub fn plan_id(analysis_id: i64) -> String {
    format!("plan-{analysis_id}")
}

impl Plans<'_> {
    /// Stores an analysis with its draft plan and its alerts (raised, seen
    /// again or resolved, as the alerting service decided) in one
    /// transaction; drafts of earlier analyses of the same photo or scene
    /// become superseded.
    #[tracing::instrument(name = "storage.create_analysis", level = "debug", skip_all)]
    pub async fn create_analysis(
        self,
        a: &NewAnalysis<'_>,
        alerts: &AnalysisAlerts,
    ) -> Result<AnalysisRecord, PlanError> {
        self.create_analysis_in(a, alerts, None).await
    }

    /// [`Plans::create_analysis`] for an analysis job: stored only while
    /// `lease_token` still holds job `job`, which is marked done with it in
    /// the same transaction, so a job's analysis is stored once however its
    /// workers come and go (a lost lease answers [`PlanError::LeaseLost`]).
    pub async fn create_analysis_for_job(
        self,
        a: &NewAnalysis<'_>,
        alerts: &AnalysisAlerts,
        job: i64,
        lease_token: &str,
    ) -> Result<AnalysisRecord, PlanError> {
        self.create_analysis_in(a, alerts, Some((job, lease_token)))
            .await
    }

    async fn create_analysis_in(
        self,
        a: &NewAnalysis<'_>,
        alerts: &AnalysisAlerts,
        job: Option<(i64, &str)>,
    ) -> Result<AnalysisRecord, PlanError> {
        let now = now_ms();
        let scene = serde_json::to_string(&a.report.scene).map_err(corrupt("scene"))?;
        let report = serde_json::to_string(a.report).map_err(corrupt("report"))?;
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        let (id,): (i64,) = sqlx::query_as(
            "INSERT INTO analyses (created_ms, created_by, parent_id, photo_hash, depth_hash, profile_version_id, robot_version_id, scene, report, room_id)
             VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10) RETURNING id",
        )
        .bind(now)
        .bind(a.created_by)
        .bind(a.parent_id)
        .bind(a.photo_hash)
        .bind(a.depth_hash)
        .bind(a.profile_version_id)
        .bind(a.robot_version_id)
        .bind(scene)
        .bind(report)
        .bind(a.room_id)
        .fetch_one(&mut *tx)
        .await?;
        let root = match a.parent_id {
            Some(p) => {
                let row: Option<(Option<i64>,)> =
                    sqlx::query_as("SELECT root_id FROM analyses WHERE id = $1")
                        .bind(p)
                        .fetch_optional(&mut *tx)
                        .await?;
                row.ok_or_else(|| PlanError::NotFound(format!("analysis {p}")))?
                    .0
                    .unwrap_or(p)
            }
            None => id,
        };
        sqlx::query("UPDATE analyses SET root_id = $1 WHERE id = $2")
            .bind(root)
            .bind(id)
            .execute(&mut *tx)
            .await?;
        if let Some((job, token)) = job {
            let held = sqlx::query(
                "UPDATE analysis_jobs SET status = 'done', analysis_id = $1, done_ms = $2
                 WHERE id = $3 AND lease_token = $4 AND status = 'leased'",
            )
            .bind(id)
            .bind(now)
            .bind(job)
            .bind(token)
            .execute(&mut *tx)
            .await?
            .rows_affected();
            if held == 0 {
                // Dropping the transaction rolls the analysis back.
                return Err(PlanError::LeaseLost(job));
            }
        }
        let pid = plan_id(id);
        if let Some(it) = a.report.proposed() {
            sqlx::query(
                "UPDATE plans SET status = $5, superseded_by = $1, updated_ms = $2
                 WHERE status = $6 AND analysis_id IN (SELECT id FROM analyses WHERE root_id = $3 AND id <> $4)",
            )
            .bind(&pid)
            .bind(now)
            .bind(root)
            .bind(id)
            .bind(PlanStatus::Superseded.as_str())
            .bind(PlanStatus::Draft.as_str())
            .execute(&mut *tx)
            .await?;
            sqlx::query(
                "INSERT INTO plans (id, analysis_id, status, body, guidance, updated_ms) VALUES ($1, $2, $6, $3, $4, $5)",
            )
            .bind(&pid)
            .bind(id)
            .bind(serde_json::to_string(&it.plan).map_err(corrupt("plan"))?)
            .bind(serde_json::to_string(&it.plan.guidance).map_err(corrupt("guidance"))?)
            .bind(now)
            .bind(PlanStatus::Draft.as_str())
            .execute(&mut *tx)
            .await?;
        }
        // The place an alert of this analysis is about: its room, else the
        // photo or scene (the analysis it corrects, if any).
        let place = match a.room_id {
            Some(room) => format!("room:{room}"),
            None => format!("analysis:{root}"),
        };
        for s in &alerts.seen {
            alerts::raise(
                &mut tx,
                &alerts::Raise {
                    key: format!("{place}/{}", s.concern),
                    level: s.level,
                    subject: format!("analysis:{id}"),
                    message: s.message.clone(),
                    room_id: a.room_id,
                    family: s.family.clone(),
                    analysis_id: Some(id),
                },
            )
            .await?;
        }
        for (concern, why) in &alerts.cleared {
            if alerts.seen.iter().any(|s| &s.concern == concern) {
                continue;
            }
            alerts::resolve_key(
                &mut tx,
                &format!("{place}/{concern}"),
                &Actor::Mars,
                &format!("{why} in analysis {id}"),
                Some(id),
            )
            .await?;
        }
        if !a.report.changes.is_empty() {
            // Every correction is the caregiver's measurement: who, when (the row's time), what.
            let mut detail = a.report.changes.join("; ");
            if detail.chars().count() > MAX_CHANGES_CHARS {
                detail = detail.chars().take(MAX_CHANGES_CHARS).collect::<String>() + "…";
            }
            audit(
                &mut *tx,
                &Actor::from(a.created_by),
                "correct",
                &Subject::Analysis(id),
                &format!("corrects analysis {}: {detail}", a.parent_id.unwrap_or(id)),
            )
            .await?;
        }
        audit(
            &mut *tx,
            &Actor::from(a.created_by),
            "analyze",
            &Subject::Analysis(id),
            &format!(
                "profile_version {} robot_version {}",
                a.profile_version_id, a.robot_version_id
            ),
        )
        .await?;
        tx.commit().await?;
        self.analysis(id).await
    }

    /// How many analyses `actor` created after `since_ms` (ms since the
    /// epoch), and when the first of them was: what a robot's observation
    /// rate is counted by, on every instance alike.
    #[tracing::instrument(name = "storage.analyses_since", level = "debug", skip_all)]
    pub async fn analyses_since(
        self,
        actor: &Actor,
        since_ms: i64,
    ) -> Result<(i64, Option<i64>), PlanError> {
        Ok(sqlx::query_as(
            "SELECT COUNT(*), MIN(created_ms) FROM analyses WHERE created_by = $1 AND created_ms > $2",
        )
        .bind(actor.to_string())
        .bind(since_ms)
        .fetch_one(self.pool())
        .await?)
    }

    /// The newest version (highest id) of the analyses sharing `root_id`.
    #[tracing::instrument(name = "storage.newest_version", level = "debug", skip_all)]
    pub async fn newest_version(self, root_id: i64) -> Result<i64, PlanError> {
        let (id,): (Option<i64>,) =
            sqlx::query_as("SELECT MAX(id) FROM analyses WHERE root_id = $1 OR id = $1")
                .bind(root_id)
                .fetch_one(self.pool())
                .await?;
        id.ok_or_else(|| PlanError::NotFound(format!("analysis {root_id}")))
    }

    /// One analysis with its plan.
    #[tracing::instrument(name = "storage.analysis", level = "debug", skip_all, fields(id = %id))]
    pub async fn analysis(self, id: i64) -> Result<AnalysisRecord, PlanError> {
        type Row = (
            i64,
            String,
            Option<i64>,
            Option<i64>,
            Option<String>,
            i64,
            i64,
            String,
            Option<String>,
            Option<i64>,
            Option<i64>,
        );
        let row: Option<Row> = sqlx::query_as(
            "SELECT created_ms, created_by, parent_id, root_id, photo_hash, profile_version_id, robot_version_id, report, depth_hash, room_id,
                (SELECT removed_ms FROM photos WHERE photos.hash = analyses.photo_hash)
             FROM analyses WHERE id = $1",
        )
        .bind(id)
        .fetch_optional(self.pool())
        .await?;
        let r = row.ok_or_else(|| PlanError::NotFound(format!("analysis {id}")))?;
        let report: Report = serde_json::from_str(&r.7).map_err(corrupt("report"))?;
        let plan = self.plan_opt(&plan_id(id)).await?;
        Ok(AnalysisRecord {
            id,
            created_ms: r.0,
            created_by: r.1,
            parent_id: r.2,
            root_id: r.3.unwrap_or(id),
            photo_hash: r.4,
            photo_removed_ms: r.10,
            depth_hash: r.8,
            profile_version_id: r.5,
            robot_version_id: r.6,
            room_id: r.9,
            report,
            plan,
        })
    }

    /// The newest analyses first.
    #[tracing::instrument(name = "storage.analyses", level = "debug", skip_all)]
    pub async fn analyses(self, limit: i64) -> Result<Vec<AnalysisSummary>, PlanError> {
        type Row = (
            i64,
            i64,
            Option<String>,
            Option<String>,
            Option<String>,
            String,
            Option<i64>,
        );
        let rows: Vec<Row> = sqlx::query_as(
            "SELECT a.id, a.created_ms, a.photo_hash, p.id, p.status, a.scene, a.room_id FROM analyses a
             LEFT JOIN plans p ON p.analysis_id = a.id ORDER BY a.id DESC LIMIT $1",
        )
        .bind(limit)
        .fetch_all(self.pool())
        .await?;
        rows.into_iter()
            .map(|(id, created_ms, photo_hash, pid, st, scene, room_id)| {
                let plan = match (pid, st) {
                    (Some(p), Some(s)) => Some((p, parse_status(&s)?)),
                    _ => None,
                };
                let scene: mars_core::scene::SceneDescription =
                    serde_json::from_str(&scene).map_err(corrupt("scene"))?;
                Ok(AnalysisSummary {
                    id,
                    created_ms,
                    photo_hash,
                    plan,
                    room: scene.room().room_type.to_string(),
                    room_id,
                })
            })
            .collect()
    }

    async fn plan_opt(self, id: &str) -> Result<Option<PlanRecord>, PlanError> {
        let row: Option<PlanRow> = sqlx::query_as(&format!("{PLAN_SELECT} WHERE id = $1"))
            .bind(id)
            .fetch_optional(self.pool())
            .await?;
        Ok(row.map(plan_from_row).transpose()?)
    }

    /// One plan.
    #[tracing::instrument(name = "storage.plan", level = "debug", skip_all, fields(id = %id))]
    pub async fn plan(self, id: &str) -> Result<PlanRecord, PlanError> {
        self.plan_opt(id)
            .await?
            .ok_or_else(|| PlanError::NotFound(format!("plan {id}")))
    }

    /// What approving plan `id` starts from: the plan, the scene it was
    /// made on, the robot profile it was made for and when the assessment
    /// was made, in one read.
    #[tracing::instrument(name = "storage.approval_basis", level = "debug", skip_all, fields(id = %id))]
    pub async fn approval_basis(self, id: &str) -> Result<ApprovalBasis, PlanError> {
        let row: Option<(String, String, i64, i64)> = sqlx::query_as(
            "SELECT p.body, a.scene, v.profile_id, a.created_ms FROM plans p
             JOIN analyses a ON a.id = p.analysis_id
             JOIN profile_versions v ON v.id = a.robot_version_id
             WHERE p.id = $1",
        )
        .bind(id)
        .fetch_optional(self.pool())
        .await?;
        let (body, scene, robot_profile, assessed_ms) =
            row.ok_or_else(|| PlanError::NotFound(format!("plan {id}")))?;
        Ok(ApprovalBasis {
            plan: serde_json::from_str(&body).map_err(corrupt("plan"))?,
            scene: serde_json::from_str(&scene).map_err(corrupt("scene"))?,
            robot_profile,
            assessed_ms,
        })
    }

    /// Records an approval and queues its commands for the robot, in one
    /// transaction: refused when the plan is no longer a draft, the robot
    /// is under an emergency stop, or the robot's profile is not the one
    /// the plan was made for. A plan without commands is done at once.
    #[tracing::instrument(name = "storage.queue_approved", level = "debug", skip_all, fields(id = %a.id, robot = a.robot.0, actor = %a.actor))]
    pub async fn queue_approved(self, a: &Approved<'_>) -> Result<PlanRecord, PlanError> {
        let Approved {
            id,
            robot,
            robot_profile: plan_profile,
            assessed_ms,
            approval,
            comment,
            actor,
            max_attempts,
        } = *a;
        let commands = &approval.commands;
        let left = &approval.checks_left;
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        // The robot's row first: an emergency stop holds it while it cancels,
        // so an approval either sees the stop (and is refused) or is done
        // before the stop looks for commands to cancel, never in between.
        if let Some(lock) = super::sql::lock_robot(self.backend()) {
            sqlx::query(lock).bind(robot.0).execute(&mut *tx).await?;
        }
        decide(
            &mut tx,
            id,
            PlanStatus::Queued,
            actor,
            comment,
            Some(assessed_ms),
        )
        .await?;
        let robot_row: Option<(String, Option<i64>, Option<i64>)> =
            sqlx::query_as("SELECT name, profile_id, stopped_ms FROM robots WHERE id = $1")
                .bind(robot.0)
                .fetch_optional(&mut *tx)
                .await?;
        let Some((name, profile, stopped)) = robot_row else {
            return Err(PlanError::NotFound(format!("robot {}", robot.0)));
        };
        if stopped.is_some() {
            return Err(PlanError::Robot(format!(
                "robot {} ({name}) is under an emergency stop: resume it first",
                robot.0
            )));
        }
        if let Some(want) = profile
            && want != plan_profile
        {
            return Err(PlanError::Robot(format!(
                "plan {id} was made for robot profile {plan_profile}, but robot {} ({name}) has profile {want}: re-run the analysis with its profile",
                robot.0
            )));
        }
        sqlx::query("UPDATE plans SET robot_id = $1 WHERE id = $2")
            .bind(robot.0)
            .bind(id)
            .execute(&mut *tx)
            .await?;
        enqueue_in(&mut tx, id, robot, commands, max_attempts).await?;
        self.notify_robot_in(&mut tx, robot.0).await?;
        if commands.is_empty() {
            sqlx::query("UPDATE plans SET status = $2 WHERE id = $1")
                .bind(id)
                .bind(PlanStatus::Done.as_str())
                .execute(&mut *tx)
                .await?;
        }
        audit(
            &mut *tx,
            actor,
            "approve",
            &Subject::Plan(id.to_string()),
            &format!(
                "robot:{}; {} commands; checks left to the caregiver: {}; comment: {}",
                robot.0,
                commands.len(),
                if left.is_empty() {
                    "none".to_owned()
                } else {
                    left.join(", ")
                },
                comment.unwrap_or("")
            ),
        )
        .await?;
        tx.commit().await?;
        tracing::info!(plan = id, robot = robot.0, by = %actor, "plan approved");
        self.plan(id).await
    }

    /// Rejects a draft plan; nothing reaches a robot.
    #[tracing::instrument(name = "storage.reject", level = "debug", skip_all, fields(id = %id, actor))]
    pub async fn reject(
        self,
        id: &str,
        comment: &str,
        actor: &Actor,
    ) -> Result<PlanRecord, PlanError> {
        if comment.trim().is_empty() {
            return Err(PlanError::Invalid(
                "a rejection needs a comment saying why".into(),
            ));
        }
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        decide(
            &mut tx,
            id,
            PlanStatus::Rejected,
            actor,
            Some(comment),
            None,
        )
        .await?;
        audit(
            &mut *tx,
            actor,
            "reject",
            &Subject::Plan(id.to_string()),
            comment,
        )
        .await?;
        tx.commit().await?;
        self.plan(id).await
    }

    /// Cancels a queued or running plan, or the rest of one whose command
    /// failed: its waiting and leased commands are cancelled (the robot's
    /// next heartbeat or ack is refused and says so; it may confirm with an
    /// ack `canceled`).
    #[tracing::instrument(name = "storage.cancel_plan", level = "debug", skip_all, fields(id = %id, actor))]
    pub async fn cancel_plan(self, id: &str, actor: &Actor) -> Result<PlanRecord, PlanError> {
        let now = now_ms();
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        let moved = sqlx::query(
            "UPDATE plans SET status = $3, updated_ms = $1 WHERE id = $2 AND status IN ($4, $5, $6)",
        )
        .bind(now)
        .bind(id)
        .bind(PlanStatus::Cancelled.as_str())
        .bind(PlanStatus::Queued.as_str())
        .bind(PlanStatus::InProgress.as_str())
        .bind(PlanStatus::Failed.as_str())
        .execute(&mut *tx)
        .await?;
        if moved.rows_affected() == 0 {
            return Err(not_running(&mut tx, id).await);
        }
        sqlx::query(
            "UPDATE commands SET status = $4, result = $1, updated_ms = $2 WHERE plan_id = $3 AND status IN ($5, $6)",
        )
        .bind(format!("cancelled by {actor}"))
        .bind(now)
        .bind(id)
        .bind(CommandStatus::Cancelled.as_str())
        .bind(CommandStatus::Queued.as_str())
        .bind(CommandStatus::Leased.as_str())
        .execute(&mut *tx)
        .await?;
        audit(
            &mut *tx,
            actor,
            "cancel",
            &Subject::Plan(id.to_string()),
            "",
        )
        .await?;
        // Its robot may have others waiting behind the cancelled lease.
        let robot: Option<(Option<i64>,)> =
            sqlx::query_as("SELECT robot_id FROM plans WHERE id = $1")
                .bind(id)
                .fetch_optional(&mut *tx)
                .await?;
        if let Some((Some(r),)) = robot {
            self.notify_robot_in(&mut tx, r).await?;
        }
        tx.commit().await?;
        self.plan(id).await
    }

    /// The caregiver's choice for a plan whose command failed: `retry` it
    /// (delivered again with fresh attempts) or `skip` it (the plan goes on
    /// with the next command; done when none is left). The command, or an
    /// error when the plan does not wait on a failed command.
    #[tracing::instrument(name = "storage.resolve_failed", level = "debug", skip_all, fields(id = %id, retry, actor))]
    pub async fn resolve_failed(
        self,
        id: &str,
        retry: bool,
        actor: &Actor,
    ) -> Result<PlanRecord, PlanError> {
        let now = now_ms();
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        // Write first: SQLite's write lock, PostgreSQL's row lock on the plan.
        let moved = sqlx::query(
            "UPDATE plans SET status = $1, updated_ms = $2 WHERE id = $3 AND status = $4",
        )
        .bind(PlanStatus::InProgress.as_str())
        .bind(now)
        .bind(id)
        .bind(PlanStatus::Failed.as_str())
        .execute(&mut *tx)
        .await?;
        if moved.rows_affected() == 0 {
            return Err(not_failed(&mut tx, id).await);
        }
        let failed: Option<(i64, i64, i64)> = sqlx::query_as(
            "SELECT id, seq, robot_id FROM commands WHERE plan_id = $1 AND status = $2 ORDER BY seq LIMIT 1",
        )
        .bind(id)
        .bind(CommandStatus::Failed.as_str())
        .fetch_optional(&mut *tx)
        .await?;
        let Some((command, seq, robot)) = failed else {
            return Err(PlanError::NotFailed {
                id: id.into(),
                status: "failed without a failed command",
            });
        };
        if retry {
            sqlx::query(
                "UPDATE commands SET status = $1, attempts = 0, lease_token = NULL, lease_until_ms = NULL, result = NULL, updated_ms = $2 WHERE id = $3",
            )
            .bind(CommandStatus::Queued.as_str())
            .bind(now)
            .bind(command)
            .execute(&mut *tx)
            .await?;
        } else {
            sqlx::query("UPDATE commands SET status = $1, updated_ms = $2 WHERE id = $3")
                .bind(CommandStatus::Skipped.as_str())
                .bind(now)
                .bind(command)
                .execute(&mut *tx)
                .await?;
            super::queue::finish_if_done(&mut tx, id, now).await?;
        }
        audit(
            &mut *tx,
            actor,
            if retry { "retry" } else { "skip" },
            &Subject::Plan(id.to_string()),
            &format!("command:{command} (seq {seq})"),
        )
        .await?;
        self.notify_robot_in(&mut tx, robot).await?;
        tx.commit().await?;
        self.plan(id).await
    }
}
