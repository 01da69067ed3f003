//! Analysis jobs: watched frames waiting for the models, leased by workers
//! (in `mars serve`, or `mars worker` processes on other machines sharing
//! one PostgreSQL database) like robot commands: a lease with a time
//! limit, extended while the work goes on, claimed again by another worker
//! when it runs out, a job's analysis stored once (in the same transaction
//! that marks it done, [`Plans::create_analysis_for_job`]).
//!
//! A viewpoint keeps at most one job waiting: a newer frame supersedes the
//! one not yet started (counted on its watch), so a burst of frames costs
//! one analysis and the table stays as small as the watches.

use super::{StoreError, now_ms, sql};

aggregate! {
    /// The store's queue of watch frames waiting for analysis.
    Jobs, jobs
}

/// A frame to queue.
#[derive(Debug, Clone, PartialEq)]
pub struct NewJob<'a> {
    /// The watch it is a frame of.
    pub watch_id: i64,
    /// The stored photo.
    pub photo_hash: &'a str,
    /// What else the worker needs (the watching service's JSON: depth,
    /// the robot's view).
    pub frame: &'a str,
    /// Tries before it fails.
    pub max_attempts: u32,
    /// The frame's signature, the last one of its watch from now on.
    pub signature: &'a [u8],
    /// Its content hash.
    pub frame_hash: &'a str,
}

/// A claimed job.
#[derive(Debug, Clone, PartialEq, Eq, sqlx::FromRow)]
pub struct LeasedJob {
    /// Id.
    pub id: i64,
    /// Its watch.
    pub watch_id: i64,
    /// The stored photo.
    pub photo_hash: String,
    /// The watching service's JSON.
    pub frame: String,
    /// When the frame came, ms since the epoch.
    pub created_ms: i64,
    /// This try, from 1.
    pub attempts: i64,
    /// The lease this worker holds.
    #[sqlx(skip)]
    pub lease_token: String,
}

/// How many jobs are in each state.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct JobCounts {
    /// Waiting for a worker.
    pub queued: i64,
    /// Being analysed.
    pub leased: i64,
    /// Analysed.
    pub done: i64,
    /// Replaced by a newer frame of their viewpoint before they started.
    pub superseded: i64,
    /// Out of tries.
    pub failed: i64,
}

fn token() -> String {
    use rand::RngCore;
    let mut b = [0u8; 16];
    rand::rng().fill_bytes(&mut b);
    hex::encode(b)
}

impl Jobs<'_> {
    /// Queues a frame of a watch that came at `at_ms`, superseding its
    /// frame still waiting (if any), and makes it the watch's last frame
    /// (its next look at `next_run_ms`); the job's id and how many waiting
    /// frames it replaced.
    #[tracing::instrument(name = "storage.enqueue_job", level = "debug", skip_all)]
    pub async fn enqueue_job(
        self,
        j: &NewJob<'_>,
        at_ms: i64,
        next_run_ms: i64,
        result: &str,
    ) -> Result<(i64, u64), StoreError> {
        let now = at_ms;
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        let replaced = sqlx::query(
            "UPDATE analysis_jobs SET status = 'superseded', done_ms = $1,
                 result = 'replaced by a newer frame before it was analysed'
             WHERE watch_id = $2 AND status = 'queued'",
        )
        .bind(now)
        .bind(j.watch_id)
        .execute(&mut *tx)
        .await?
        .rows_affected();
        let (id,): (i64,) = sqlx::query_as(
            "INSERT INTO analysis_jobs (watch_id, status, photo_hash, frame, created_ms, max_attempts)
             VALUES ($1, 'queued', $2, $3, $4, $5) RETURNING id",
        )
        .bind(j.watch_id)
        .bind(j.photo_hash)
        .bind(j.frame)
        .bind(now)
        .bind(i64::from(j.max_attempts.max(1)))
        .fetch_one(&mut *tx)
        .await?;
        sqlx::query(
            "UPDATE watches SET last_run_ms = $1, last_result = $2, failures = 0, frames = frames + 1,
                 superseded = superseded + $3, signature = $4, frame_hash = $5, command_id = NULL,
                 next_run_ms = $7
             WHERE id = $6",
        )
        .bind(now)
        .bind(format!("{result} (job {id})"))
        .bind(i64::try_from(replaced).unwrap_or(i64::MAX))
        .bind(j.signature)
        .bind(j.frame_hash)
        .bind(j.watch_id)
        .bind(next_run_ms)
        .execute(&mut *tx)
        .await?;
        tx.commit().await?;
        Ok((id, replaced))
    }

    /// Claims the oldest job a worker may take, leased for `lease_ms`.
    #[tracing::instrument(name = "storage.claim_job", level = "debug", skip_all)]
    pub async fn claim_job(
        self,
        worker: &str,
        lease_ms: i64,
    ) -> Result<Option<LeasedJob>, StoreError> {
        let now = now_ms();
        let lease = token();
        let _turn = self.write_turn().await;
        let job: Option<LeasedJob> = sqlx::query_as(sql::claim_job(self.backend()))
            .bind(now)
            .bind(&lease)
            .bind(now + lease_ms)
            .bind(worker)
            .fetch_optional(self.pool())
            .await?;
        Ok(job.map(|j| LeasedJob {
            lease_token: lease,
            ..j
        }))
    }

    /// Extends a lease still held; false when it is not this worker's any more.
    pub async fn extend_job(
        self,
        id: i64,
        lease_token: &str,
        lease_ms: i64,
    ) -> Result<bool, StoreError> {
        let _turn = self.write_turn().await;
        Ok(sqlx::query(
            "UPDATE analysis_jobs SET lease_until_ms = $1 WHERE id = $2 AND lease_token = $3 AND status = 'leased'",
        )
        .bind(now_ms() + lease_ms)
        .bind(id)
        .bind(lease_token)
        .execute(self.pool())
        .await?
        .rows_affected()
            == 1)
    }

    /// Gives a job back after a try that failed: queued again while it has
    /// tries left, else failed with `reason`. Whether it failed for good.
    pub async fn job_failed(
        self,
        id: i64,
        lease_token: &str,
        reason: &str,
    ) -> Result<bool, StoreError> {
        let _turn = self.write_turn().await;
        let row: Option<(String,)> = sqlx::query_as(
            "UPDATE analysis_jobs SET
                 status = CASE WHEN attempts >= max_attempts THEN 'failed' ELSE 'queued' END,
                 result = $1, lease_token = NULL, lease_until_ms = NULL,
                 done_ms = CASE WHEN attempts >= max_attempts THEN $2 ELSE NULL END
             WHERE id = $3 AND lease_token = $4 AND status = 'leased' RETURNING status",
        )
        .bind(reason)
        .bind(now_ms())
        .bind(id)
        .bind(lease_token)
        .fetch_optional(self.pool())
        .await?;
        Ok(row.is_some_and(|(s,)| s == "failed"))
    }

    /// The jobs by state.
    pub async fn job_counts(self) -> Result<JobCounts, StoreError> {
        let rows: Vec<(String, i64)> =
            sqlx::query_as("SELECT status, COUNT(*) FROM analysis_jobs GROUP BY status")
                .fetch_all(self.pool())
                .await?;
        let mut c = JobCounts::default();
        for (status, n) in rows {
            match status.as_str() {
                "queued" => c.queued = n,
                "leased" => c.leased = n,
                "done" => c.done = n,
                "superseded" => c.superseded = n,
                "failed" => c.failed = n,
                _ => {}
            }
        }
        Ok(c)
    }

    /// Each job that was analysed: its id, analysis, worker, and the time
    /// from its frame to its analysis, ms.
    pub async fn done_jobs(self) -> Result<Vec<(i64, i64, String, i64)>, StoreError> {
        Ok(sqlx::query_as(
            "SELECT id, analysis_id, COALESCE(worker, ''), done_ms - created_ms FROM analysis_jobs
             WHERE status = 'done' ORDER BY id",
        )
        .fetch_all(self.pool())
        .await?)
    }
}
