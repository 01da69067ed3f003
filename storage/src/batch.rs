//! PostgreSQL's batcher of the robot queue's hot requests (a lease, a
//! successful ack). Each request is one call of a function (`mars_lease_v7`,
//! `mars_ack_v9`); the requests of one kind that wait while the batcher's
//! drivers are busy are sent as one statement, their calls joined by
//! `UNION ALL`, each call's rows tagged with its place (column
//! `mars_batch`, last). The functions are volatile, so each of their
//! statements sees what the calls before it wrote, as if each request had
//! run alone; the statement is one transaction and one commit (a log
//! flush) instead of one per request. The calls run in robot-id order, so
//! two batches (of two instances, or two drivers) take robots' row locks
//! in the same order. When a batch fails, its requests run again one by
//! one, each a statement of its own, so one bad request fails alone.
//!
//! At most [`DRIVERS`] batches are in flight at once: one request alone
//! goes at once, and the requests that arrive while the drivers are busy
//! wait for the next batch (so batches grow with the load, not with a timer).

use crate::statement::{Statement, bind_all};
use crate::writer::{Job, Lists, Request, Tally, chunk, locked};
use sqlx::Row;
use sqlx::any::AnyRow;
use std::sync::{Arc, Mutex};

/// Batches in flight at once (each on a connection of the pool).
pub(crate) const DRIVERS: usize = 4;
/// The most requests one driver takes at a time.
const BATCH: usize = 128;
/// The column that tags each row with its request's place in a statement.
const PLACE: &str = "mars_batch";

#[derive(Default)]
struct Pending {
    jobs: Vec<Job>,
    drivers: usize,
}

/// The batcher: the requests waiting, the statements built so far, and
/// counts of what it ran.
pub(crate) struct Batcher {
    pending: Mutex<Pending>,
    /// The statements built so far.
    lists: Lists,
    /// Statements run, and the requests taken by a driver.
    tally: Tally,
}

impl std::fmt::Debug for Batcher {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Batcher")
            .field("counts", &self.counts())
            .finish_non_exhaustive()
    }
}

impl Batcher {
    pub(crate) fn new() -> Self {
        Batcher {
            pending: Mutex::new(Pending::default()),
            lists: Lists::default(),
            tally: Tally::default(),
        }
    }

    /// The statements run so far and the requests they held.
    pub(crate) fn counts(&self) -> (u64, u64) {
        self.tally.counts()
    }

    fn pending(&self) -> std::sync::MutexGuard<'_, Pending> {
        locked(&self.pending)
    }

    /// Adds a request to those waiting, and starts a driver unless
    /// [`DRIVERS`] run. The caller only waits for its reply, so a caller
    /// that goes away stops nothing; a request whose caller went away
    /// before its batch began is not run.
    pub(crate) fn submit(self: &Arc<Self>, job: Job, pool: &sqlx::AnyPool) {
        let mut p = self.pending();
        p.jobs.push(job);
        if p.drivers < DRIVERS {
            p.drivers += 1;
            let (b, pool) = (self.clone(), pool.clone());
            tokio::spawn(async move { b.drive(pool).await });
        }
    }

    async fn drive(self: Arc<Self>, pool: sqlx::AnyPool) {
        /// Counts this driver out however its task ends.
        struct Driving<'a>(&'a Batcher);
        impl Drop for Driving<'_> {
            fn drop(&mut self) {
                self.0.pending().drivers -= 1;
            }
        }
        let _driving = Driving(&self);
        loop {
            let jobs = {
                let mut p = self.pending();
                p.jobs.retain(|j| !j.reply.is_closed());
                if p.jobs.is_empty() {
                    return;
                }
                let n = p.jobs.len().min(BATCH);
                self.tally.requests(n);
                p.jobs.drain(..n).collect::<Vec<_>>()
            };
            self.run(jobs, &pool).await;
        }
    }

    /// Runs `jobs`: each kind's requests in robot-id order, in statements
    /// of up to 32 requests.
    async fn run(&self, mut jobs: Vec<Job>, pool: &sqlx::AnyPool) {
        jobs.sort_by_key(|j| (j.request.statement.key(), j.request.order));
        let mut rest = jobs;
        while !rest.is_empty() {
            let statement = rest[0].request.statement;
            let same = rest
                .iter()
                .take_while(|j| std::ptr::eq(j.request.statement, statement))
                .count();
            let tail = rest.split_off(chunk(same));
            let group = std::mem::replace(&mut rest, tail);
            self.tally.batch();
            if group.len() == 1 {
                let out = alone(&group[0].request, pool).await;
                reply(group, vec![out]);
                continue;
            }
            match self.together(&group, pool).await {
                Ok(rows) => reply(group, rows.into_iter().map(Ok).collect()),
                Err(e) => {
                    tracing::debug!(error = %e, requests = group.len(), "a queue batch failed: its requests run one by one");
                    let mut out = Vec::with_capacity(group.len());
                    for j in &group {
                        out.push(alone(&j.request, pool).await);
                    }
                    reply(group, out);
                }
            }
        }
    }

    /// The requests of one kind as one statement: each request's rows.
    async fn together(
        &self,
        group: &[Job],
        pool: &sqlx::AnyPool,
    ) -> Result<Vec<Vec<AnyRow>>, sqlx::Error> {
        let k = group.len();
        let list = self.list(group[0].request.statement, k);
        let mut query = sqlx::query(&list);
        for j in group {
            query = bind_all(query, &j.request.args);
        }
        let rows = match query.fetch_all(pool).await {
            Err(e) if ended_before_running(&e) => {
                once_more_if_ended(|| {
                    let mut again = sqlx::query(&list);
                    for j in group {
                        again = bind_all(again, &j.request.args);
                    }
                    again.fetch_all(pool)
                })
                .await?
            }
            other => other?,
        };
        let mut out: Vec<Vec<AnyRow>> = (0..k).map(|_| Vec::new()).collect();
        for row in rows {
            let place: i64 = row.try_get(row.len() - 1)?;
            match usize::try_from(place).ok().and_then(|i| out.get_mut(i)) {
                Some(rows) => rows.push(row),
                None => {
                    return Err(sqlx::Error::Protocol(format!(
                        "a queue batch of {k} answered a row for request {place}"
                    )));
                }
            }
        }
        Ok(out)
    }

    /// The statement of `k` requests of `statement`, each tagged with its place.
    fn list(&self, statement: &'static Statement, k: usize) -> Arc<str> {
        self.lists.get(statement, k, false, || joined(statement, k))
    }
}

/// `k` requests of `statement` (one `SELECT`) as one statement: each
/// request's rows with its place appended, its binds after the previous
/// request's.
fn joined(statement: &Statement, k: usize) -> String {
    let width = statement.width();
    let mut s = String::new();
    for i in 0..k {
        if i > 0 {
            s.push_str("\nUNION ALL ");
        }
        s.push_str(&format!(
            "SELECT q.*, {i}::BIGINT AS {PLACE} FROM ({}) q",
            statement.numbered(i * width)
        ));
    }
    s
}

/// One request, a statement of its own.
async fn alone(r: &Request, pool: &sqlx::AnyPool) -> Result<Vec<AnyRow>, sqlx::Error> {
    once_more_if_ended(|| bind_all(sqlx::query(r.statement.sql()), &r.args).fetch_all(pool)).await
}

/// Whether the server ended the connection before it ran the statement
/// (SQLSTATE class 57P: an administrator's `pg_terminate_backend`, a
/// restart, a server shutting down), so running it again cannot run it twice.
pub(crate) fn ended_before_running(e: &sqlx::Error) -> bool {
    match e {
        sqlx::Error::Database(db) => db.code().is_some_and(|c| c.starts_with("57P")),
        _ => false,
    }
}

/// Connections of a pool an ended one may be followed by: the pool's
/// largest size, and one more.
pub(crate) const ENDED_RETRIES: usize = 17;

/// Runs `statement`, and again (on another connection of the pool) while
/// the server had ended the connection it got, at most [`ENDED_RETRIES`]
/// times: a connection that sat idle for less than the pool's check
/// interval is not pinged, so after a server restart or a proxy's cut the
/// first use of each finds it ended. An ended connection is dropped.
pub(crate) async fn once_more_if_ended<T, F, Fut>(statement: F) -> Result<T, sqlx::Error>
where
    F: Fn() -> Fut,
    Fut: std::future::Future<Output = Result<T, sqlx::Error>>,
{
    let mut tries = 0;
    loop {
        match statement().await {
            Err(e) if ended_before_running(&e) && tries < ENDED_RETRIES => {
                tries += 1;
                tracing::info!(error = %e, tries, "the database had ended a connection: the statement runs again on another");
            }
            other => return other,
        }
    }
}

fn reply(jobs: Vec<Job>, out: Vec<Result<Vec<AnyRow>, sqlx::Error>>) {
    for (j, rows) in jobs.into_iter().zip(out) {
        let _ = j.reply.send(rows);
    }
}

#[cfg(test)]
#[allow(clippy::expect_used)]
mod tests {
    use super::*;
    use crate::Store;
    use crate::queue::{CommandStatus, Leased, Outcome, QueueError};
    use crate::robots::RobotId;
    use crate::statement::binds;

    /// A fresh PostgreSQL store with `n` robots, each with a one-command
    /// plan `p<i>`; none when PostgreSQL is unreachable (said by `stores`).
    async fn fleet(n: usize) -> Option<(Store, Vec<RobotId>)> {
        let (_, s) = crate::testing::stores()
            .await
            .into_iter()
            .find(|(name, _)| name == "postgres")?;
        let robots = crate::testing::fleet_on(&s, n).await;
        Some((s, robots))
    }

    /// Leases for every robot while another transaction holds every robot's
    /// row lock: the first [`DRIVERS`] wait on it, the rest wait for a
    /// driver; once all wait, the lock is let go. Each robot's lease, in order.
    async fn leases_behind_a_lock(
        s: &Store,
        robots: &[RobotId],
    ) -> Vec<Result<Option<Leased>, QueueError>> {
        let mut tx = s.pool().begin().await.expect("begin");
        sqlx::query("SELECT id FROM robots FOR UPDATE")
            .execute(&mut *tx)
            .await
            .expect("lock robots");
        let tasks: Vec<_> = robots
            .iter()
            .rev()
            .map(|&r| {
                let s = s.clone();
                tokio::spawn(async move { s.queue().lease(r, 30_000).await })
            })
            .collect();
        let b = s.batched.clone().expect("a batcher");
        let started = b.counts().1;
        // Until every lease is taken by a driver (which waits for the lock)
        // or waits for one.
        while (b.counts().1 - started) as usize + b.pending().jobs.len() < robots.len() {
            tokio::time::sleep(std::time::Duration::from_millis(2)).await;
        }
        tokio::time::sleep(std::time::Duration::from_millis(20)).await;
        tx.commit().await.expect("let go");
        let mut out = Vec::new();
        for t in tasks.into_iter().rev() {
            out.push(t.await.expect("lease task"));
        }
        out
    }

    #[tokio::test]
    async fn leases_that_wait_together_run_as_one_statement_and_each_gets_its_own_command() {
        let Some((s, robots)) = fleet(40).await else {
            return;
        };
        let b = s.batched.clone().expect("a batcher");
        let before = b.counts();
        let leased = leases_behind_a_lock(&s, &robots).await;
        let (statements, requests) = (b.counts().0 - before.0, b.counts().1 - before.1);
        assert_eq!(requests, 40);
        // The drivers' first statements wait for the lock; the leases that
        // came meanwhile go in chunks of 32, 16, .. 1 (40 alone would be 40).
        assert!(statements <= 12, "{statements} statements");
        let mut acks = Vec::new();
        for (i, l) in leased.into_iter().enumerate() {
            let l = l.expect("lease").expect("a command");
            assert_eq!(
                l.plan_id,
                format!("p{i}"),
                "each robot its own plan's command"
            );
            let (s, r) = (s.clone(), robots[i]);
            acks.push(tokio::spawn(async move {
                s.queue()
                    .ack(r, l.id, &l.lease_token, &Outcome::Succeeded)
                    .await
            }));
        }
        for a in acks {
            a.await.expect("ack task").expect("ack");
        }
        let done: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM commands WHERE status = $1")
            .bind(CommandStatus::Done.as_str())
            .fetch_one(s.pool())
            .await
            .expect("commands");
        assert_eq!(done, 40, "every command done");
        let audit: Vec<(String, i64)> = sqlx::query_as(
            "SELECT action, COUNT(*) FROM audit WHERE action IN ('lease', 'ack') GROUP BY action ORDER BY action",
        )
        .fetch_all(s.pool())
        .await
        .expect("audit");
        assert_eq!(audit, [("ack".to_owned(), 40), ("lease".to_owned(), 40)]);
    }

    #[tokio::test]
    async fn a_request_that_fails_in_a_batch_fails_alone() {
        let Some((s, robots)) = fleet(8).await else {
            return;
        };
        let refused = robots[5];
        sqlx::raw_sql(&format!(
            "CREATE FUNCTION no_audit() RETURNS trigger LANGUAGE plpgsql AS $f$
             BEGIN IF NEW.actor = 'robot:{}' THEN RAISE EXCEPTION 'disk full'; END IF; RETURN NEW; END $f$;
             CREATE TRIGGER no_audit BEFORE INSERT ON audit FOR EACH ROW EXECUTE FUNCTION no_audit()",
            refused.0
        ))
        .execute(s.pool())
        .await
        .expect("trigger");
        let leased = leases_behind_a_lock(&s, &robots).await;
        crate::testing::one_refused_in_a_batch(
            &s,
            &robots,
            leased,
            5,
            "DROP TRIGGER no_audit ON audit",
        )
        .await;
    }

    #[test]
    fn each_request_of_a_statement_has_its_own_binds_and_place() {
        binds! {
            struct Two {
                a: i64,
                b: i64,
            }
        }
        let s = Statement::of::<Two>("SELECT * FROM f(:a, :b)");
        assert_eq!(
            joined(&s, 3),
            "SELECT q.*, 0::BIGINT AS mars_batch FROM (SELECT * FROM f($1, $2)) q\n\
             UNION ALL SELECT q.*, 1::BIGINT AS mars_batch FROM (SELECT * FROM f($3, $4)) q\n\
             UNION ALL SELECT q.*, 2::BIGINT AS mars_batch FROM (SELECT * FROM f($5, $6)) q"
        );
    }
}
