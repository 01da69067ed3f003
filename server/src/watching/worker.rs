//! Analysis workers: each takes the oldest waiting frame of the job table
//! ([`mars_storage::jobs`]), analyses it with its lease extended while the
//! models run, stores the analysis in the transaction that marks the job
//! done, then follows the person and records the look. `mars serve` runs
//! [`WORKERS`] of them by default; `mars worker` runs them on other
//! machines against the same PostgreSQL database (each job is claimed by
//! one worker: `FOR UPDATE SKIP LOCKED`). A worker that dies leaves its job
//! leased; when the lease runs out another takes it, so none is lost and
//! none is stored twice.

use super::{Following, Frame, JobFrame, Saw, Timing, after, analyse_frame};
use crate::analyzer::DepthSource;
use crate::error::AppError;
use crate::service::analysis::profile_of;
use crate::state::AppState;
use mars_core::watch::Sight;
use mars_storage::jobs::LeasedJob;
use mars_storage::watches::Seen;
use mars_wire::ProfileKind;
use std::time::Duration;

/// Tries of a job before it fails.
pub const JOB_ATTEMPTS: u32 = 3;
/// How long a job is leased, milliseconds; extended every third of it.
pub const JOB_LEASE_MS: i64 = 30_000;
/// Workers `mars serve` runs in its own process by default.
pub const WORKERS: usize = 1;
/// How long an idle worker waits before it looks again.
const IDLE: Duration = Duration::from_millis(250);

/// One worker.
#[derive(Clone)]
pub struct Worker {
    state: AppState,
    name: String,
    lease_ms: i64,
}

impl Worker {
    /// A worker named `name` (in the job table: which worker took a job).
    pub fn new(state: AppState, name: impl Into<String>) -> Worker {
        Worker {
            state,
            name: name.into(),
            lease_ms: JOB_LEASE_MS,
        }
    }

    /// The same worker with leases of `ms` milliseconds.
    pub fn with_lease_ms(mut self, ms: i64) -> Worker {
        self.lease_ms = ms.max(1_000);
        self
    }

    /// Takes one job and works it; whether there was one.
    pub async fn once(&self) -> Result<bool, AppError> {
        let Some(job) = self
            .state
            .store
            .jobs()
            .claim_job(&self.name, self.lease_ms)
            .await?
        else {
            return Ok(false);
        };
        if let Err(e) = self.work(&job).await {
            let why = match &e {
                AppError::Internal(m) => m.clone(),
                e => e.to_string(),
            };
            let failed = self
                .state
                .store
                .jobs()
                .job_failed(job.id, &job.lease_token, &why)
                .await?;
            tracing::warn!(job = job.id, failed, "an analysis job failed: {why}");
        }
        Ok(true)
    }

    /// Works jobs until none is waiting; how many it took.
    pub async fn drain(&self) -> Result<usize, AppError> {
        let mut n = 0;
        while self.once().await? {
            n += 1;
        }
        Ok(n)
    }

    async fn work(&self, job: &LeasedJob) -> Result<(), AppError> {
        let store = &self.state.store;
        let w = store
            .watches()
            .watch(job.watch_id)
            .await?
            .ok_or_else(|| AppError::NotFound(format!("watch {} was ended", job.watch_id)))?;
        let stored = |hash: String| async move {
            store
                .photos()
                .photo_bytes(&hash)
                .await?
                .map(|(_, b)| b)
                .ok_or_else(|| AppError::Internal(format!("photo {hash} is not stored")))
        };
        let bytes = stored(job.photo_hash.clone()).await?;
        let jf: JobFrame = serde_json::from_str(&job.frame)
            .map_err(|e| AppError::Internal(format!("job {}: {e}", job.id)))?;
        let depth = match jf.depth {
            Some(d) => Some((
                d.hash.clone(),
                DepthSource {
                    bytes: stored(d.hash).await?,
                    name: d.name,
                    encoding: d.encoding,
                    intrinsics: d.intrinsics,
                    scale: d.scale,
                },
            )),
            None => None,
        };
        let f = Frame {
            bytes,
            depth,
            depth_file: None,
            view: jf.view.map(Box::new),
            robot_profile: jf.robot_profile,
        };
        let person = profile_of(&self.state, None, ProfileKind::Person, "default").await?;
        let analysis = analyse_frame(
            &self.state,
            &w,
            &f,
            &job.photo_hash,
            &person,
            (job.id, &job.lease_token),
        );
        // The lease is extended beside the analysis, never instead of it:
        // the analysis's own transaction marks the job done and so locks
        // its row, and an extension waiting for that lock while the
        // analysis waited for the extension would wait for ever.
        let heartbeat = async {
            let mut beat = tokio::time::interval(Duration::from_millis((self.lease_ms / 3) as u64));
            beat.tick().await;
            loop {
                beat.tick().await;
                match store
                    .jobs()
                    .extend_job(job.id, &job.lease_token, self.lease_ms)
                    .await
                {
                    Ok(true) => {}
                    Ok(false) => tracing::warn!(
                        job = job.id,
                        "the job's lease ran out while it was analysed"
                    ),
                    Err(e) => tracing::warn!(job = job.id, "extending the job's lease failed: {e}"),
                }
            }
        };
        let (record, report) = tokio::select! {
            r = analysis => r?,
            never = heartbeat => match never {},
        };
        let high = report.risks.as_ref().map_or(0, |r| {
            r.risks
                .iter()
                .filter(|r| r.level == mars_core::risk::Level::High)
                .count()
        });
        let waited_s = (mars_storage::now_ms() - job.created_ms) as f64 / 1000.0;
        after(
            &self.state,
            &w,
            Saw {
                seen: Seen::Analysed {
                    analysis_id: record.id,
                },
                sight: Sight::of(&report.scene),
                report: Some(&report),
            },
            Following::of(&store.watches().watch_memory(w.id).await?, &person),
            Timing {
                at_ms: job.created_ms,
                next_run_ms: None,
            },
            format!(
                "analysed in analysis {} ({high} High risks), {waited_s:.1} s after the frame came",
                record.id
            ),
        )
        .await?;
        Ok(())
    }
}

/// Works jobs for as long as the process runs.
pub async fn run(w: Worker) {
    loop {
        match w.once().await {
            Ok(true) => {}
            Ok(false) => tokio::time::sleep(IDLE).await,
            Err(e) => {
                tracing::warn!(worker = w.name, "the job table could not be read: {e}");
                tokio::time::sleep(Duration::from_secs(1)).await;
            }
        }
    }
}
