//! SQLite's writer of the robot queue's hot requests (a lease, a
//! successful ack). A request is a list of statements that needs no
//! rollback of its own; the requests waiting when the write turn comes
//! round run together, in one transaction (`BEGIN IMMEDIATE` .. `COMMIT`),
//! one after another in the order of their kinds, so each sees what the
//! ones before it wrote, as if each had run alone. Requests of one kind
//! go to the connection's thread in chunks of 1, 2, 4, .. 32 (one
//! statement list each, cached), so a batch of n costs a few round trips
//! and one commit rather than n of each. When any statement of a batch
//! fails, the batch is rolled back and its requests run again one by one,
//! so one bad request fails alone.
//!
//! The connection (a file's) is held by whoever holds the write turn and
//! never handed back to a pool between two batches: a pool's hand-over
//! (its release runs in a task of its own) cost about as much as a
//! transaction.

use sqlx::any::AnyRow;
use sqlx::{AnyConnection, Connection, Executor, Row};
use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use crate::statement::{Arg, Statement, bind_all};

/// A request: its statement, and the values it binds.
#[derive(Debug)]
pub(crate) struct Request {
    /// SQLite: statements separated by `;`, with no transaction of their
    /// own; PostgreSQL: one `SELECT` (see [`crate::batch`]).
    pub statement: &'static Statement,
    /// Its values, as [`Statement::args`] orders them.
    pub args: Vec<Arg>,
    /// Where it goes among the requests of its kind in a batch (the
    /// robot's id: PostgreSQL takes robots' row locks in this order).
    pub order: i64,
}

/// Batches run (SQLite: transactions; PostgreSQL: statements) and the
/// requests they held.
#[derive(Debug, Default)]
pub(crate) struct Tally {
    batches: AtomicU64,
    requests: AtomicU64,
}

impl Tally {
    pub(crate) fn batch(&self) {
        self.batches.fetch_add(1, Ordering::Relaxed);
    }

    pub(crate) fn requests(&self, n: usize) {
        self.requests.fetch_add(n as u64, Ordering::Relaxed);
    }

    /// (batches, requests) so far.
    pub(crate) fn counts(&self) -> (u64, u64) {
        (
            self.batches.load(Ordering::Relaxed),
            self.requests.load(Ordering::Relaxed),
        )
    }
}

/// Statements built once and kept: by a request's statement, the
/// requests joined, and a variant (SQLite: in a transaction of its own).
#[derive(Debug, Default)]
pub(crate) struct Lists(Mutex<HashMap<(usize, usize, bool), Arc<str>>>);

impl Lists {
    pub(crate) fn get(
        &self,
        statement: &'static Statement,
        k: usize,
        variant: bool,
        build: impl FnOnce() -> String,
    ) -> Arc<str> {
        locked(&self.0)
            .entry((statement.key(), k, variant))
            .or_insert_with(|| Arc::from(build()))
            .clone()
    }
}

/// The guard of `m`, also when a holder panicked (what it guards stays whole).
pub(crate) fn locked<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// A request waiting for its batch, and where its rows go.
pub(crate) struct Job {
    pub request: Request,
    pub reply: tokio::sync::oneshot::Sender<Result<Vec<AnyRow>, sqlx::Error>>,
}

/// The largest chunk of one kind sent as one statement list.
const CHUNK: usize = 32;
/// The most requests one batch (one transaction) takes.
pub(crate) const BATCH: usize = 128;
/// The column name of the row that opens each request's rows in a chunk.
const BOUNDARY: &str = "mars_batch";

/// The writer's connection, and whether a batch was cut off on it (its
/// task dropped, as when a runtime shuts down): then it is not used again.
#[derive(Debug)]
struct Held {
    conn: AnyConnection,
    busy: bool,
}

/// The requests waiting, and whether a task is driving them (waiting for
/// the write turn or running a batch).
#[derive(Default)]
struct Pending {
    jobs: Vec<Job>,
    driving: bool,
}

impl std::fmt::Debug for Pending {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Pending")
            .field("jobs", &self.jobs.len())
            .field("driving", &self.driving)
            .finish()
    }
}

/// The writer: requests waiting for the write turn, the connection (opened
/// at first use and again after a failure left it in doubt) and the
/// statement lists built so far.
#[derive(Debug)]
pub(crate) struct Writer {
    /// The database file's URL; none in memory (then the pool's connection).
    url: Option<String>,
    conn: tokio::sync::Mutex<Option<Held>>,
    pending: Mutex<Pending>,
    /// The statement lists built so far.
    lists: Lists,
    /// Batches run, and the requests they held.
    tally: Tally,
}

impl Writer {
    /// The writer of the SQLite database at `url` (not opened yet), or of
    /// the pool's in-memory database.
    pub(crate) fn new(url: Option<&str>) -> Self {
        Writer {
            url: url.map(str::to_owned),
            conn: tokio::sync::Mutex::new(None),
            pending: Mutex::new(Pending::default()),
            lists: Lists::default(),
            tally: Tally::default(),
        }
    }

    /// The batches run so far and the requests they held.
    pub(crate) fn counts(&self) -> (u64, u64) {
        self.tally.counts()
    }

    fn pending(&self) -> std::sync::MutexGuard<'_, Pending> {
        locked(&self.pending)
    }

    /// Adds a request to those waiting for the next batch, and starts a
    /// task to drive them unless one runs: it waits for the write turn
    /// (`turns`), runs what waits then, lets the turn go (other writers
    /// may take it) and goes on while requests wait. The caller only waits
    /// for its reply, so a caller that goes away stops nothing; a request
    /// whose caller went away before its batch began is not run.
    pub(crate) fn submit(
        self: &Arc<Self>,
        job: Job,
        turns: &Arc<tokio::sync::Mutex<()>>,
        pool: &sqlx::AnyPool,
    ) {
        let mut p = self.pending();
        p.jobs.push(job);
        if !p.driving {
            p.driving = true;
            let (w, turns, pool) = (self.clone(), turns.clone(), pool.clone());
            tokio::spawn(async move { w.drive(turns, pool).await });
        }
    }

    async fn drive(self: Arc<Self>, turns: Arc<tokio::sync::Mutex<()>>, pool: sqlx::AnyPool) {
        /// Lets the next request start a driver should this one be dropped.
        struct Driving<'a>(&'a Writer, bool);
        impl Drop for Driving<'_> {
            fn drop(&mut self) {
                if self.1 {
                    self.0.pending().driving = false;
                }
            }
        }
        let mut driving = Driving(&self, true);
        loop {
            let turn = turns.clone().lock_owned().await;
            let jobs = {
                let mut p = self.pending();
                p.jobs.retain(|j| !j.reply.is_closed());
                if p.jobs.is_empty() {
                    p.driving = false;
                    driving.1 = false;
                    return;
                }
                let n = p.jobs.len().min(BATCH);
                p.jobs.drain(..n).collect::<Vec<_>>()
            };
            self.run(jobs, &pool).await;
            drop(turn);
        }
    }

    /// Runs `jobs` as one batch; the caller holds the write turn. `pool`
    /// serves an in-memory database.
    async fn run(&self, jobs: Vec<Job>, pool: &sqlx::AnyPool) {
        let mut slot = self.conn.lock().await;
        if slot.as_ref().is_some_and(|h| h.busy) {
            tracing::warn!("a queue batch was cut off: its connection is reopened");
            *slot = None;
        }
        let mut pooled: Option<sqlx::pool::PoolConnection<sqlx::Any>> = None;
        let conn: &mut AnyConnection = match &self.url {
            None => match pool.acquire().await {
                Ok(c) => pooled.insert(c),
                Err(e) => return fail_all(jobs, &e),
            },
            Some(url) => match &mut *slot {
                Some(h) => {
                    h.busy = true;
                    &mut h.conn
                }
                None => match open(url).await {
                    Ok(conn) => &mut slot.insert(Held { conn, busy: true }).conn,
                    Err(e) => return fail_all(jobs, &e),
                },
            },
        };
        self.tally.batch();
        self.tally.requests(jobs.len());
        let mut jobs = jobs;
        // Grouped by kind; the sort is stable, so each kind's oldest first.
        jobs.sort_by_key(|j| j.request.statement.key());
        let (out, in_doubt) = if jobs.len() == 1 {
            let one = self.alone(conn, &jobs[0].request).await;
            let in_doubt = one.is_err() && !rolled_back(conn).await;
            (vec![one], in_doubt)
        } else {
            match self.together(conn, &jobs).await {
                Ok(rows) => (rows.into_iter().map(Ok).collect(), false),
                Err(e) => {
                    tracing::debug!(error = %e, requests = jobs.len(), "a queue batch failed: its requests run one by one");
                    let mut in_doubt = !rolled_back(conn).await;
                    let mut out = Vec::with_capacity(jobs.len());
                    for j in &jobs {
                        if in_doubt {
                            out.push(Err(sqlx::Error::Protocol(
                                "the queue's connection could not roll back".into(),
                            )));
                            continue;
                        }
                        let one = self.alone(conn, &j.request).await;
                        if one.is_err() {
                            in_doubt = !rolled_back(conn).await;
                        }
                        out.push(one);
                    }
                    (out, in_doubt)
                }
            }
        };
        if in_doubt {
            tracing::warn!("the queue's connection could not roll back: reopened at next use");
            *slot = None;
        } else if let Some(h) = &mut *slot {
            h.busy = false;
        }
        for (j, rows) in jobs.into_iter().zip(out) {
            let _ = j.reply.send(rows);
        }
    }

    /// One request in a transaction of its own, in one round trip.
    async fn alone(
        &self,
        conn: &mut AnyConnection,
        r: &Request,
    ) -> Result<Vec<AnyRow>, sqlx::Error> {
        let list = self.list(r.statement, 1, true);
        let rows = bind_all(sqlx::query(&list), &r.args)
            .fetch_all(&mut *conn)
            .await?;
        Ok(split(rows, 1).pop().unwrap_or_default())
    }

    /// The requests in one transaction: each request's rows.
    async fn together(
        &self,
        conn: &mut AnyConnection,
        jobs: &[Job],
    ) -> Result<Vec<Vec<AnyRow>>, sqlx::Error> {
        conn.execute("BEGIN IMMEDIATE").await?;
        let mut out = Vec::with_capacity(jobs.len());
        let mut rest = jobs;
        while let Some(first) = rest.first() {
            let statement = first.request.statement;
            let same = rest
                .iter()
                .take_while(|j| std::ptr::eq(j.request.statement, statement))
                .count();
            let k = chunk(same);
            let list = self.list(statement, k, false);
            let mut query = sqlx::query(&list);
            for j in &rest[..k] {
                query = bind_all(query, &j.request.args);
            }
            out.extend(split(query.fetch_all(&mut *conn).await?, k));
            rest = &rest[k..];
        }
        conn.execute("COMMIT").await?;
        Ok(out)
    }

    /// The statement list of `k` requests of `statement`: each opens with
    /// a boundary row, and its binds follow the previous request's.
    fn list(&self, statement: &'static Statement, k: usize, own_transaction: bool) -> Arc<str> {
        self.lists.get(statement, k, own_transaction, || {
            let width = statement.width();
            let mut s = String::new();
            if own_transaction {
                s.push_str("BEGIN IMMEDIATE;\n");
            }
            for i in 0..k {
                s.push_str("SELECT NULL AS ");
                s.push_str(BOUNDARY);
                s.push_str(";\n");
                s.push_str(&statement.numbered(i * width));
                s.push_str(";\n");
            }
            if own_transaction {
                s.push_str("COMMIT");
            }
            s
        })
    }
}

/// What a failed request or batch answers each of its callers.
fn fail_all(jobs: Vec<Job>, e: &sqlx::Error) {
    for j in jobs {
        let _ = j.reply.send(Err(sqlx::Error::Protocol(format!(
            "the queue's connection: {e}"
        ))));
    }
}

async fn open(url: &str) -> Result<AnyConnection, sqlx::Error> {
    let mut c = AnyConnection::connect(url).await?;
    // As the queue's pool: commits wait for the log's sync in the group
    // commit, and checkpoints come every 10,000 pages.
    c.execute("PRAGMA busy_timeout = 10000; PRAGMA foreign_keys = ON; PRAGMA synchronous = NORMAL; PRAGMA wal_autocheckpoint = 10000;")
        .await?;
    Ok(c)
}

/// Rolls back what a failed statement left open: false when the
/// connection is in doubt. Some failures end the transaction by
/// themselves (SQLite rolls back on a full disk or an I/O error), and then `ROLLBACK` fails too; whether the connection
/// is clean is then asked of the connection, not read from the error's
/// text: a transaction begins and rolls back only where none is open.
async fn rolled_back(conn: &mut AnyConnection) -> bool {
    if conn.execute("ROLLBACK").await.is_ok() {
        return true;
    }
    conn.execute("BEGIN").await.is_ok() && conn.execute("ROLLBACK").await.is_ok()
}

/// The largest chunk size (a power of two, at most [`CHUNK`]) not above `n`.
pub(crate) fn chunk(n: usize) -> usize {
    let n = n.clamp(1, CHUNK);
    1 << (usize::BITS - 1 - n.leading_zeros())
}

/// The rows of a chunk of `k` requests, split at their boundary rows.
fn split(rows: Vec<AnyRow>, k: usize) -> Vec<Vec<AnyRow>> {
    let mut out: Vec<Vec<AnyRow>> = Vec::with_capacity(k);
    for row in rows {
        let boundary =
            row.columns().len() == 1 && sqlx::Column::name(&row.columns()[0]) == BOUNDARY;
        if boundary {
            out.push(Vec::new());
        } else if let Some(last) = out.last_mut() {
            last.push(row);
        }
    }
    out.resize_with(k, Vec::new);
    out
}

#[cfg(test)]
#[allow(clippy::expect_used)]
mod tests {
    use super::*;
    use crate::Store;
    use crate::queue::{Outcome, QueueError};
    use crate::robots::RobotId;

    /// A SQLite file with `n` robots, each with a one-command plan `p<i>`.
    async fn fleet(n: usize) -> (Store, Vec<RobotId>, std::path::PathBuf) {
        static N: AtomicU64 = AtomicU64::new(0);
        let file = std::env::temp_dir().join(format!(
            "mars-writer-{}-{}.db",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        let _ = std::fs::remove_file(&file);
        let s = Store::connect(&format!("sqlite://{}", file.display()))
            .await
            .expect("sqlite");
        let robots = crate::testing::fleet_on(&s, n).await;
        (s, robots, file)
    }

    /// Leases for every robot while the write turn is held elsewhere; once
    /// all wait, the turn is let go. Each robot's lease, in order.
    async fn leases_behind_the_turn(
        s: &Store,
        robots: &[RobotId],
    ) -> Vec<Result<Option<crate::queue::Leased>, QueueError>> {
        let turn = s.write_turn().await;
        let tasks: Vec<_> = robots
            .iter()
            .map(|&r| {
                let s = s.clone();
                tokio::spawn(async move { s.queue().lease(r, 30_000).await })
            })
            .collect();
        let w = s.fused.clone().expect("a writer");
        while w.pending().jobs.len() < robots.len() {
            tokio::time::sleep(std::time::Duration::from_millis(2)).await;
        }
        drop(turn);
        let mut out = Vec::new();
        for t in tasks {
            out.push(t.await.expect("lease task"));
        }
        out
    }

    #[tokio::test]
    async fn requests_that_wait_together_run_as_one_transaction_and_each_gets_its_own_rows() {
        let (s, robots, file) = fleet(37).await;
        let w = s.fused.clone().expect("a writer");
        let before = w.counts();
        let leased = leases_behind_the_turn(&s, &robots).await;
        // 37 leases in one batch: chunks of 32, 4 and 1.
        assert_eq!(w.counts().0 - before.0, 1, "one batch");
        assert_eq!(w.counts().1 - before.1, 37);
        for (i, l) in leased.into_iter().enumerate() {
            let l = l.expect("lease").expect("a command");
            assert_eq!(
                l.plan_id,
                format!("p{i}"),
                "each robot its own plan's command"
            );
            s.queue()
                .ack(robots[i], l.id, &l.lease_token, &Outcome::Succeeded)
                .await
                .expect("ack");
        }
        let leases: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM audit WHERE action = 'lease'")
            .fetch_one(s.pool())
            .await
            .expect("audit");
        assert_eq!(leases, 37, "one audit line per lease");
        let _ = std::fs::remove_file(&file);
    }

    /// Six robots lease in one batch while a trigger refuses the audit
    /// line of robot `refused`'s lease with `raise` (`ABORT` keeps the
    /// transaction open; `ROLLBACK` ends it, as a full disk does): only
    /// that lease fails.
    async fn one_refused_by(raise: &str, refused: usize) {
        let (s, robots, file) = fleet(6).await;
        sqlx::query(&format!(
            "CREATE TRIGGER refuse BEFORE INSERT ON audit WHEN NEW.actor = 'robot:{}'
             BEGIN SELECT RAISE({raise}, 'disk full'); END",
            robots[refused].0
        ))
        .execute(s.pool())
        .await
        .expect("trigger");
        let leased = leases_behind_the_turn(&s, &robots).await;
        crate::testing::one_refused_in_a_batch(&s, &robots, leased, refused, "DROP TRIGGER refuse")
            .await;
        let _ = std::fs::remove_file(&file);
    }

    #[tokio::test]
    async fn a_request_that_fails_in_a_batch_fails_alone() {
        one_refused_by("ABORT", 3).await;
    }

    #[tokio::test]
    async fn a_failure_that_ends_the_transaction_by_itself_fails_only_its_request() {
        // The writer's own ROLLBACK then finds no transaction open, and the
        // connection is still clean for the others.
        one_refused_by("ROLLBACK", 2).await;
    }

    #[test]
    fn chunks_are_the_largest_power_of_two_that_fits() {
        let got: Vec<usize> = [1, 2, 3, 5, 8, 31, 32, 33, 200]
            .into_iter()
            .map(chunk)
            .collect();
        assert_eq!(got, [1, 2, 2, 4, 8, 16, 32, 32, 32]);
    }
}
