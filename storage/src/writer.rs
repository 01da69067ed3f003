//! The SQLite connection the robot queue's one-round-trip transactions run
//! on (a lease, a successful ack: `BEGIN IMMEDIATE` .. `COMMIT` in one
//! statement list). Held by whoever holds the write turn, it is never handed
//! back to a pool between two of them: a pool's hand-over (its release runs
//! in a task of its own) cost about as much as the transaction itself.

use sqlx::any::AnyRow;
use sqlx::{AnyConnection, Connection, Executor};

/// One connection, opened at first use and again after a failure left it
/// in doubt.
#[derive(Debug)]
pub(crate) struct Writer {
    url: String,
    conn: tokio::sync::Mutex<Option<AnyConnection>>,
}

/// A statement list with its arguments, owned (it may outlive its caller).
pub(crate) type Fused = sqlx::query::Query<'static, sqlx::Any, sqlx::any::AnyArguments<'static>>;

impl Writer {
    /// The writer of the SQLite database at `url` (not opened yet).
    pub(crate) fn new(url: &str) -> Self {
        Writer {
            url: url.to_owned(),
            conn: tokio::sync::Mutex::new(None),
        }
    }

    /// Runs a statement list that opens and commits its own transaction;
    /// the caller holds the write turn. On an error the transaction is
    /// rolled back, or the connection dropped when even that fails.
    pub(crate) async fn run(&self, query: Fused) -> Result<Vec<AnyRow>, sqlx::Error> {
        let mut slot = self.conn.lock().await;
        let conn = match &mut *slot {
            Some(c) => c,
            None => {
                let mut c = AnyConnection::connect(&self.url).await?;
                // As the queue's pool: commits wait for the log's sync in
                // the group commit, and checkpoints come every 10,000 pages.
                c.execute("PRAGMA busy_timeout = 10000; PRAGMA foreign_keys = ON; PRAGMA synchronous = NORMAL; PRAGMA wal_autocheckpoint = 10000;")
                    .await?;
                slot.insert(c)
            }
        };
        let out = query.fetch_all(&mut *conn).await;
        if out.is_err()
            && let Err(e) = conn.execute("ROLLBACK").await
            && !e.to_string().contains("no transaction is active")
        {
            tracing::warn!(error = %e, "the queue's connection could not roll back: reopened at next use");
            *slot = None;
        }
        out
    }
}
