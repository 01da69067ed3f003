//! Storage through sqlx: SQLite in a local file by default, PostgreSQL when
//! `DATABASE_URL` says so, with the same code. The SQL that differs per
//! backend lives in `sql.rs`; the schema is applied at connect.

/// One aggregate's part of the store, `$name` through `Store::$method`:
/// a copy of a reference to the store (so a call's future owns it), with
/// the store's own methods through `Deref`.
macro_rules! aggregate {
    ($(#[$doc:meta])* $name:ident, $method:ident) => {
        $(#[$doc])*
        #[derive(Debug, Clone, Copy)]
        pub struct $name<'a>(&'a $crate::Store);

        impl std::ops::Deref for $name<'_> {
            type Target = $crate::Store;
            fn deref(&self) -> &$crate::Store {
                self.0
            }
        }

        impl $crate::Store {
            $(#[$doc])*
            pub fn $method(&self) -> $name<'_> {
                $name(self)
            }
        }
    };
}

pub mod alert_settings;
pub mod alerts;
pub mod backup;
mod batch;
pub mod export;
pub mod inspect;
pub mod jobs;
pub mod leadership;
pub mod photos;
pub mod plans;
pub mod profiles;
pub mod queue;
pub mod retention;
pub mod robots;
pub mod rooms;
mod sql;
mod statement;
#[cfg(feature = "testing")]
pub mod testing;
pub mod users;
mod wal;
pub mod watches;
mod writer;

use sqlx::any::{AnyPoolOptions, install_default_drivers};
use sqlx::{AnyPool, Executor};
use std::time::{SystemTime, UNIX_EPOCH};

/// Which database is behind the pool.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Backend {
    /// A SQLite file (single server instance).
    Sqlite,
    /// PostgreSQL (several server instances may share it).
    Postgres,
}

impl Backend {
    /// The backend a database URL names, if it names one.
    pub fn of_url(url: &str) -> Option<Self> {
        if url.starts_with("sqlite:") {
            Some(Backend::Sqlite)
        } else if url.starts_with("postgres:") || url.starts_with("postgresql:") {
            Some(Backend::Postgres)
        } else {
            None
        }
    }
}

/// A storage failure.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// The URL names no supported database.
    #[error("unsupported database URL {0:?}: use sqlite://FILE or postgres://...")]
    Url(String),
    /// The database refused or failed.
    #[error("database: {0}")]
    Db(#[from] sqlx::Error),
    /// The database file or its folder could not be made.
    #[error("database file {0}")]
    Io(String),
    /// A stored value could not be read back.
    #[error("stored {what} is unreadable: {reason}")]
    Corrupt {
        /// What was read.
        what: &'static str,
        /// Why.
        reason: String,
    },
}

/// The value of a stored name of a wire enum; a corrupt-row error naming
/// `what` when the database holds another word.
pub(crate) fn stored<T>(
    what: &'static str,
    name: &str,
    parse: fn(&str) -> Option<T>,
) -> Result<T, StoreError> {
    parse(name).ok_or_else(|| StoreError::Corrupt {
        what,
        reason: name.into(),
    })
}

pub use mars_wire::{Actor, AuditEntry, Subject};

/// An audit row as SQL returns it (the wire type is not sqlx's to derive).
#[derive(sqlx::FromRow)]
struct AuditRow {
    id: i64,
    at_ms: i64,
    actor: String,
    action: String,
    subject: String,
    detail: String,
}

impl From<AuditRow> for AuditEntry {
    fn from(r: AuditRow) -> Self {
        AuditEntry {
            id: r.id,
            at_ms: r.at_ms,
            actor: r.actor.into(),
            action: r.action,
            subject: r.subject.into(),
            detail: r.detail,
        }
    }
}

/// The store: a connection pool and its backend.
#[derive(Debug, Clone)]
pub struct Store {
    pool: AnyPool,
    /// One connection kept for emergency stops.
    urgent: AnyPool,
    backend: Backend,
    /// SQLite takes one writer at a time: its writers take turns here,
    /// first come first served, instead of in SQLite's busy handler, whose
    /// backoff sleeps (up to 100 ms a try) made the slowest leases slow.
    writer: Option<std::sync::Arc<tokio::sync::Mutex<()>>>,
    /// The robot queue's leases, successful acks and heartbeats. SQLite:
    /// one connection of its own that commits without syncing, each commit
    /// then waiting at `wal` (group commit); PostgreSQL: the pool.
    queue: AnyPool,
    /// SQLite's durability barrier for `queue` (none in memory, none on PostgreSQL).
    wal: Option<std::sync::Arc<wal::WalSync>>,
    /// SQLite: the writer of the queue's hot requests, which batches
    /// those that wait together (on PostgreSQL: none).
    fused: Option<std::sync::Arc<writer::Writer>>,
    /// PostgreSQL: the batcher of the queue's hot requests, which joins
    /// those that wait together in one statement (on SQLite: none).
    batched: Option<std::sync::Arc<batch::Batcher>>,
    /// The robot each token hash named when this process last looked it
    /// up; the queue's statements check the hash again as they run.
    tokens: robots::TokenCache,
}

/// Milliseconds since the Unix epoch.
pub fn now_ms() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as i64)
}

/// The file of a `sqlite://` URL, if it names one (not `:memory:`).
fn sqlite_path(url: &str) -> Option<&std::path::Path> {
    let rest = url
        .strip_prefix("sqlite://")
        .or_else(|| url.strip_prefix("sqlite:"))?;
    let path = rest.split('?').next().unwrap_or(rest);
    (!path.is_empty() && !path.contains(":memory:")).then(|| std::path::Path::new(path))
}

/// Makes the database file readable by its owner only (0600), and the
/// folder it creates for it 0700: it holds photos of homes, password
/// hashes and session secrets. A folder that exists is left as it is.
fn private_file(url: &str) -> Result<(), StoreError> {
    let Some(path) = sqlite_path(url) else {
        return Ok(());
    };
    let io = |e: std::io::Error| StoreError::Io(format!("{}: {e}", path.display()));
    #[cfg(unix)]
    {
        use std::os::unix::fs::{DirBuilderExt, OpenOptionsExt, PermissionsExt};
        if let Some(dir) = path
            .parent()
            .filter(|d| !d.as_os_str().is_empty() && !d.exists())
        {
            std::fs::DirBuilder::new()
                .recursive(true)
                .mode(0o700)
                .create(dir)
                .map_err(io)?;
        }
        std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .mode(0o600)
            .open(path)
            .map_err(io)?;
        std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o600)).map_err(io)?;
    }
    #[cfg(not(unix))]
    {
        let _ = io;
    }
    Ok(())
}

/// A pooled connection idle for longer than this is checked (a round trip)
/// before it is used again (seconds).
const CHECK_AFTER_IDLE_S: u64 = 1;

/// Whether a pooled connection is fit for use: a PostgreSQL connection
/// that sat idle is pinged first (the server may have restarted or a
/// proxy dropped it), one in steady use is not, as a round trip per query
/// cost the queue about as much as the query. A SQLite connection is a
/// file in this process: there is nothing to check.
async fn checked(
    backend: Backend,
    conn: &mut sqlx::AnyConnection,
    meta: sqlx::pool::PoolConnectionMetadata,
) -> Result<bool, sqlx::Error> {
    if backend == Backend::Postgres
        && meta.idle_for >= std::time::Duration::from_secs(CHECK_AFTER_IDLE_S)
    {
        sqlx::Connection::ping(conn).await?;
    }
    Ok(true)
}

/// A transaction on `pool`, its `BEGIN` sent again on another connection
/// while the server had ended the one it got (nothing ran on it yet).
pub(crate) async fn begin_on(
    pool: &AnyPool,
) -> Result<sqlx::Transaction<'static, sqlx::Any>, sqlx::Error> {
    batch::once_more_if_ended(|| pool.begin()).await
}

impl Store {
    /// Connects and applies the schema. `sqlite://path` creates the file.
    #[tracing::instrument(name = "storage.connect", level = "debug", skip_all)]
    pub async fn connect(url: &str) -> Result<Self, StoreError> {
        install_default_drivers();
        let backend = Backend::of_url(url).ok_or_else(|| StoreError::Url(url.into()))?;
        if backend == Backend::Sqlite {
            private_file(url)?;
        }
        let url = match backend {
            Backend::Sqlite if !url.contains("mode=") && !url.contains(":memory:") => {
                format!("{url}{}mode=rwc", if url.contains('?') { "&" } else { "?" })
            }
            _ => url.to_string(),
        };
        let pool = AnyPoolOptions::new()
            .max_connections(if backend == Backend::Sqlite { 4 } else { 16 })
            .test_before_acquire(false)
            .before_acquire(move |conn, meta| Box::pin(checked(backend, conn, meta)))
            .after_connect(move |conn, _| {
                Box::pin(async move {
                    if backend == Backend::Sqlite {
                        conn.execute("PRAGMA journal_mode = WAL; PRAGMA busy_timeout = 10000; PRAGMA foreign_keys = ON;")
                            .await?;
                    }
                    Ok(())
                })
            })
            .connect(&url)
            .await?;
        // (An in-memory database exists once, in its own pool.)
        let urgent = if url.contains(":memory:") {
            pool.clone()
        } else {
            AnyPoolOptions::new()
                .max_connections(1)
                .test_before_acquire(false)
                .before_acquire(move |conn, meta| Box::pin(checked(backend, conn, meta)))
                .after_connect(move |conn, _| {
                    Box::pin(async move {
                        if backend == Backend::Sqlite {
                            conn.execute("PRAGMA busy_timeout = 10000; PRAGMA foreign_keys = ON;")
                                .await?;
                        }
                        Ok(())
                    })
                })
                .connect_lazy(&url)?
        };
        let file = sqlite_path(&url).map(std::path::Path::to_path_buf);
        // The queue's commits rewrite the same few pages (its commands, their
        // plans, the audit log's tail), and a checkpoint copies a page once
        // however often the log holds it: this connection checkpoints when
        // the log passes 10,000 pages (about 40 MB) rather than SQLite's
        // 1,000, so far fewer pages are copied, inside the write turn.
        let queue = match &file {
            Some(_) if backend == Backend::Sqlite => AnyPoolOptions::new()
                .max_connections(1)
                .test_before_acquire(false)
                .after_connect(|conn, _| {
                    Box::pin(async move {
                        conn.execute("PRAGMA busy_timeout = 10000; PRAGMA foreign_keys = ON; PRAGMA synchronous = NORMAL; PRAGMA wal_autocheckpoint = 10000;")
                            .await?;
                        Ok(())
                    })
                })
                .connect_lazy(&url)?,
            _ => pool.clone(),
        };
        let fused = (backend == Backend::Sqlite)
            .then(|| std::sync::Arc::new(writer::Writer::new(file.as_ref().map(|_| url.as_str()))));
        let wal = file
            .filter(|_| backend == Backend::Sqlite)
            .map(|f| std::sync::Arc::new(wal::WalSync::new(&f)));
        let store = Store {
            pool,
            urgent,
            backend,
            queue,
            wal,
            writer: (backend == Backend::Sqlite)
                .then(|| std::sync::Arc::new(tokio::sync::Mutex::new(()))),
            tokens: robots::TokenCache::default(),
            fused,
            batched: (backend == Backend::Postgres)
                .then(|| std::sync::Arc::new(batch::Batcher::new())),
        };
        store.migrate().await?;
        Ok(store)
    }

    /// This process's turn to write, on SQLite (none needed on PostgreSQL):
    /// held for the whole write transaction. Emergency stops do not wait
    /// for it (they have their own connection and SQLite's busy handler).
    pub(crate) async fn write_turn(&self) -> Option<tokio::sync::OwnedMutexGuard<()>> {
        match &self.writer {
            Some(m) => Some(m.clone().lock_owned().await),
            None => None,
        }
    }

    /// The backend.
    pub fn backend(&self) -> Backend {
        self.backend
    }

    /// The pool, for tests and tools.
    pub fn pool(&self) -> &AnyPool {
        &self.pool
    }

    /// The robot queue's hot paths write here; each commit is followed by
    /// [`Store::durable`] before it is answered.
    pub(crate) fn queue_pool(&self) -> &AnyPool {
        &self.queue
    }

    /// Returns once what the caller committed on [`Store::queue_pool`] is
    /// on disk (SQLite's group commit; at once on PostgreSQL, whose commit
    /// already waited for its log, and in memory).
    pub(crate) async fn durable(&self) -> Result<(), StoreError> {
        match &self.wal {
            Some(w) => w.wait().await,
            None => Ok(()),
        }
    }

    /// Runs one request of the robot queue's hot path: statements that need
    /// no rollback of their own, binds `$1` ... On SQLite it runs on the
    /// queue's writer, together with the other requests waiting when this
    /// process's write turn comes round: one transaction, each request's
    /// rows its own ([`writer`]). The batch runs to its end in a task of
    /// its own, so a request that goes away mid-way (a robot hanging up)
    /// cannot leave a transaction open; a request whose caller went away
    /// before its batch began is not run. On PostgreSQL it is a function's
    /// call, joined in one statement with the calls of its kind waiting
    /// then ([`batch`]). `robot` orders the requests of a batch.
    pub(crate) async fn hot(
        &self,
        statement: &'static statement::Statement,
        robot: robots::RobotId,
        args: Vec<statement::Arg>,
    ) -> Result<Vec<sqlx::any::AnyRow>, StoreError> {
        let (reply, rx) = tokio::sync::oneshot::channel();
        let job = writer::Job {
            request: writer::Request {
                statement,
                args,
                order: robot.0,
            },
            reply,
        };
        match (&self.fused, &self.writer, &self.batched) {
            (Some(w), Some(turns), _) => w.submit(job, turns, self.queue_pool()),
            (_, _, Some(b)) => b.submit(job, self.queue_pool()),
            _ => {
                return Ok(
                    statement::bind_all(sqlx::query(statement.sql()), &job.request.args)
                        .fetch_all(self.queue_pool())
                        .await?,
                );
            }
        }
        let out = rx
            .await
            .map_err(|_| StoreError::Io("the queue's writer task failed".into()))?;
        Ok(out?)
    }

    /// How the queue's hot requests were batched so far: (transactions,
    /// requests they held). SQLite: the writer's transactions; PostgreSQL:
    /// the batcher's statements (each its own transaction).
    pub fn queue_batching(&self) -> Option<(u64, u64)> {
        match (&self.fused, &self.batched) {
            (Some(w), _) => Some(w.counts()),
            (_, Some(b)) => Some(b.counts()),
            _ => None,
        }
    }

    /// A transaction on the main pool: see [`begin_on`].
    pub(crate) async fn begin(&self) -> Result<sqlx::Transaction<'static, sqlx::Any>, sqlx::Error> {
        begin_on(&self.pool).await
    }

    /// The connection kept for emergency stops (opened at the first).
    pub(crate) fn urgent_pool(&self) -> &AnyPool {
        &self.urgent
    }

    /// Applies the migrations not yet applied, in one transaction, so several
    /// instances starting at once apply each exactly once.
    async fn migrate(&self) -> Result<(), StoreError> {
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        if let Some(lock) = sql::migration_lock(self.backend) {
            tx.execute(lock).await?;
        }
        tx.execute("CREATE TABLE IF NOT EXISTS mars_migrations (version INTEGER PRIMARY KEY, applied_ms BIGINT NOT NULL)")
            .await?;
        let done: Vec<(i64,)> = sqlx::query_as("SELECT version FROM mars_migrations")
            .fetch_all(&mut *tx)
            .await?;
        for (i, statements) in sql::migrations(self.backend).iter().enumerate() {
            let version = i as i64 + 1;
            if done.iter().any(|(v,)| *v == version) {
                continue;
            }
            for stmt in statements {
                tx.execute(stmt.as_str()).await?;
            }
            sqlx::query("INSERT INTO mars_migrations (version, applied_ms) VALUES ($1, $2)")
                .bind(version)
                .bind(now_ms())
                .execute(&mut *tx)
                .await?;
            tracing::info!(version, "migration applied");
        }
        profiles::seed(&mut tx).await?;
        tx.commit().await?;
        Ok(())
    }

    /// Appends to the audit log.
    #[tracing::instrument(name = "storage.audit", level = "debug", skip_all, fields(actor))]
    pub async fn audit(
        &self,
        actor: &Actor,
        action: &str,
        subject: &Subject,
        detail: &str,
    ) -> Result<(), StoreError> {
        audit(&self.pool, actor, action, subject, detail).await
    }

    /// The whole audit log, oldest first.
    #[tracing::instrument(name = "storage.audit_log", level = "debug", skip_all)]
    pub async fn audit_log(&self) -> Result<Vec<AuditEntry>, StoreError> {
        let rows: Vec<AuditRow> = sqlx::query_as(
            "SELECT id, at_ms, actor, action, subject, detail FROM audit ORDER BY id",
        )
        .fetch_all(&self.pool)
        .await?;
        Ok(rows.into_iter().map(AuditEntry::from).collect())
    }

    /// A page of the audit log, newest first, entries with id below `before` (all when `None`).
    #[tracing::instrument(name = "storage.audit_page", level = "debug", skip_all)]
    pub async fn audit_page(
        &self,
        before: Option<i64>,
        limit: i64,
    ) -> Result<Vec<AuditEntry>, StoreError> {
        let rows: Vec<AuditRow> = sqlx::query_as(
            "SELECT id, at_ms, actor, action, subject, detail FROM audit WHERE id < $1 ORDER BY id DESC LIMIT $2",
        )
        .bind(before.unwrap_or(i64::MAX))
        .bind(limit)
        .fetch_all(&self.pool)
        .await?;
        Ok(rows.into_iter().map(AuditEntry::from).collect())
    }

    /// Rows per table, to show in tests and tools that a refused request changed nothing.
    #[tracing::instrument(name = "storage.row_counts", level = "debug", skip_all)]
    pub async fn row_counts(&self) -> Result<Vec<(&'static str, i64)>, StoreError> {
        let mut out = Vec::new();
        for t in [
            "users",
            "sessions",
            "login_failures",
            "profiles",
            "profile_versions",
            "photos",
            "analyses",
            "plans",
            "robots",
            "commands",
            "alerts",
            "audit",
            "rooms",
            "room_facts",
        ] {
            let (n,): (i64,) = sqlx::query_as(&format!("SELECT COUNT(*) FROM {t}"))
                .fetch_one(&self.pool)
                .await?;
            out.push((t, n));
        }
        Ok(out)
    }
}

/// Where the robots' wake-ups arrive from other instances.
pub const ROBOT_CHANNEL: &str = "mars_robot";

impl Store {
    /// Asks every instance to wake the robot's long poll, at commit.
    pub(crate) async fn notify_robot_in(
        &self,
        tx: &mut sqlx::Transaction<'_, sqlx::Any>,
        robot: i64,
    ) -> Result<(), StoreError> {
        if let Some(q) = sql::notify_robot(self.backend) {
            sqlx::query(q)
                .bind(robot.to_string())
                .execute(&mut **tx)
                .await?;
        }
        Ok(())
    }

    /// On PostgreSQL, calls `wake(robot)` for every robot another instance
    /// (or this one) queued work for, until the process ends; reconnects
    /// after a lost connection. Nothing to do on SQLite.
    #[tracing::instrument(name = "storage.listen_robots", level = "debug", skip_all)]
    pub async fn listen_robots(
        url: &str,
        wake: impl Fn(i64) + Send + 'static,
    ) -> Result<Option<tokio::task::JoinHandle<()>>, StoreError> {
        listen(url, ROBOT_CHANNEL, move |payload| {
            if let Ok(id) = payload.parse::<i64>() {
                wake(id);
            }
        })
        .await
    }
}

/// Where the live pages' change notices travel between instances.
pub const CHANGES_CHANNEL: &str = "mars_changes";

impl Store {
    /// Sends `payload` to every instance listening with
    /// [`Store::listen_changes`] (PostgreSQL's NOTIFY); nothing on SQLite,
    /// which has one instance.
    pub async fn notify_changes(&self, payload: &str) -> Result<(), StoreError> {
        if self.backend == Backend::Postgres {
            sqlx::query("SELECT pg_notify($1, $2)")
                .bind(CHANGES_CHANNEL)
                .bind(payload)
                .execute(&self.pool)
                .await?;
        }
        Ok(())
    }

    /// On PostgreSQL, calls `seen(payload)` for every change notice any
    /// instance sends, until the process ends; reconnects after a lost
    /// connection. Nothing to do on SQLite.
    pub async fn listen_changes(
        url: &str,
        seen: impl Fn(&str) + Send + 'static,
    ) -> Result<Option<tokio::task::JoinHandle<()>>, StoreError> {
        listen(url, CHANGES_CHANNEL, seen).await
    }
}

/// On PostgreSQL, calls `heard(payload)` for every notice on `channel`
/// until the process ends, reconnecting after a lost connection; `None` on
/// SQLite, which has one instance.
async fn listen(
    url: &str,
    channel: &'static str,
    heard: impl Fn(&str) + Send + 'static,
) -> Result<Option<tokio::task::JoinHandle<()>>, StoreError> {
    if Backend::of_url(url) != Some(Backend::Postgres) {
        return Ok(None);
    }
    let mut listener = sqlx::postgres::PgListener::connect(url).await?;
    listener.listen(channel).await?;
    Ok(Some(tokio::spawn(async move {
        loop {
            match listener.recv().await {
                Ok(n) => heard(n.payload()),
                Err(e) => {
                    tracing::warn!(error = %e, channel, "listener: retrying");
                    tokio::time::sleep(std::time::Duration::from_secs(1)).await;
                }
            }
        }
    })))
}

/// A value stored as JSON text (`what`, for the error), read back.
pub(crate) fn stored_json<T: serde::de::DeserializeOwned>(
    what: &'static str,
    json: Option<String>,
) -> Result<Option<T>, StoreError> {
    json.map(|j| {
        serde_json::from_str(&j).map_err(|e| StoreError::Corrupt {
            what,
            reason: e.to_string(),
        })
    })
    .transpose()
}

pub(crate) async fn audit<'e, E: sqlx::Executor<'e, Database = sqlx::Any>>(
    e: E,
    actor: &Actor,
    action: &str,
    subject: &Subject,
    detail: &str,
) -> Result<(), StoreError> {
    sqlx::query(
        "INSERT INTO audit (at_ms, actor, action, subject, detail) VALUES ($1, $2, $3, $4, $5)",
    )
    .bind(now_ms())
    .bind(actor.to_string())
    .bind(action)
    .bind(subject.to_string())
    .bind(detail)
    .execute(e)
    .await?;
    Ok(())
}
