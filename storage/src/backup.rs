//! Copies of a SQLite database made while MARS runs, and putting one back.
//! A backup is `VACUUM INTO` a new file: one read transaction, so leases,
//! acks and approvals go on meanwhile and the copy holds each of them
//! whole or not at all. A restore checks the copy (SQLite's integrity
//! check, a MARS schema no newer than this build) before it replaces
//! anything, and replaces the database file in one rename. PostgreSQL has
//! its own tools (`pg_dump`, point-in-time recovery); both refuse it.

use crate::{Backend, Store, StoreError, audit, sql, sqlite_path};
use mars_wire::{Actor, Subject};
use sqlx::{AnyConnection, Connection};
use std::path::{Path, PathBuf};

/// Why a backup or restore did not happen.
#[derive(Debug, thiserror::Error)]
pub enum BackupError {
    /// The database is not a SQLite file.
    #[error(
        "backup and restore copy SQLite files; for PostgreSQL use pg_dump and pg_restore, or point-in-time recovery"
    )]
    NotSqlite,
    /// The file to write is there already.
    #[error(
        "{0} exists already: nothing was changed (restore: --replace puts the backup in its place)"
    )]
    Exists(PathBuf),
    /// The file is not a whole SQLite database.
    #[error("{path} is not a whole SQLite database: {why}")]
    Damaged {
        /// The file.
        path: PathBuf,
        /// What SQLite said.
        why: String,
    },
    /// A SQLite database, but not one MARS made.
    #[error("{0} is not a MARS database (it has no migrations table)")]
    NotMars(PathBuf),
    /// Made by a newer MARS than this one.
    #[error(
        "{path} has {applied} migrations and this MARS knows {known}: restore it with a newer MARS"
    )]
    Newer {
        /// The file.
        path: PathBuf,
        /// Migrations it has.
        applied: usize,
        /// Migrations this build knows.
        known: usize,
    },
    /// Reading or writing a file failed.
    #[error("{path}: {why}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What failed.
        why: String,
    },
    /// The database failed.
    #[error(transparent)]
    Store(#[from] StoreError),
}

/// A backup written, or a restore done.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Copied {
    /// The file written.
    pub path: PathBuf,
    /// Its size, bytes.
    pub bytes: u64,
    /// The migrations its schema has.
    pub migrations: usize,
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> BackupError + '_ {
    move |e| BackupError::Io {
        path: path.to_owned(),
        why: e.to_string(),
    }
}

/// Makes `path` empty, readable by its owner only (and its folder, when
/// it is not there, its owner's only); refused when it exists.
fn new_private_file(path: &Path) -> Result<(), BackupError> {
    if let Some(dir) = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty() && !d.exists())
    {
        let mut make = std::fs::DirBuilder::new();
        make.recursive(true);
        #[cfg(unix)]
        {
            use std::os::unix::fs::DirBuilderExt;
            make.mode(0o700);
        }
        make.create(dir).map_err(io(dir))?;
    }
    let mut open = std::fs::OpenOptions::new();
    open.write(true).create_new(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        open.mode(0o600);
    }
    match open.open(path) {
        Ok(_) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
            Err(BackupError::Exists(path.to_owned()))
        }
        Err(e) => Err(io(path)(e)),
    }
}

impl Store {
    /// Writes a consistent copy of this SQLite database to the new file
    /// `to` (readable by its owner only), while the store goes on serving;
    /// audited as `actor`.
    #[tracing::instrument(name = "storage.backup", level = "debug", skip_all)]
    pub async fn backup_to(&self, to: &Path, actor: &Actor) -> Result<Copied, BackupError> {
        if self.backend() != Backend::Sqlite {
            return Err(BackupError::NotSqlite);
        }
        new_private_file(to)?;
        let path = to.to_string_lossy().into_owned();
        if let Err(e) = sqlx::query("VACUUM INTO $1")
            .bind(&path)
            .execute(self.pool())
            .await
        {
            let _ = std::fs::remove_file(to);
            return Err(StoreError::Db(e).into());
        }
        let copied = check(to).await?;
        audit(
            self.pool(),
            actor,
            "backup",
            &Subject::Other(format!("file:{path}")),
            &format!("{} bytes", copied.bytes),
        )
        .await?;
        tracing::info!(path, bytes = copied.bytes, "backup written");
        Ok(copied)
    }
}

/// Checks that `path` is a whole MARS database this build can run on:
/// SQLite's integrity check passes and its migrations are known.
pub async fn check(path: &Path) -> Result<Copied, BackupError> {
    sqlx::any::install_default_drivers();
    let bytes = std::fs::metadata(path).map_err(io(path))?.len();
    let damaged = |e: sqlx::Error| BackupError::Damaged {
        path: path.to_owned(),
        why: e.to_string(),
    };
    let url = format!("sqlite://{}?mode=ro", path.display());
    let mut conn = AnyConnection::connect(&url).await.map_err(damaged)?;
    let verdict: Vec<(String,)> = sqlx::query_as("PRAGMA integrity_check")
        .fetch_all(&mut conn)
        .await
        .map_err(damaged)?;
    if verdict.first().map(|(v,)| v.as_str()) != Some("ok") {
        let why = verdict
            .into_iter()
            .map(|(v,)| v)
            .take(3)
            .collect::<Vec<_>>()
            .join("; ");
        return Err(BackupError::Damaged {
            path: path.to_owned(),
            why,
        });
    }
    let applied: (i64,) = sqlx::query_as("SELECT COUNT(*) FROM mars_migrations")
        .fetch_one(&mut conn)
        .await
        .map_err(|_| BackupError::NotMars(path.to_owned()))?;
    let _ = conn.close().await;
    let applied = usize::try_from(applied.0).unwrap_or(0);
    let known = sql::migrations(Backend::Sqlite).len();
    if applied > known {
        return Err(BackupError::Newer {
            path: path.to_owned(),
            applied,
            known,
        });
    }
    Ok(Copied {
        path: path.to_owned(),
        bytes,
        migrations: applied,
    })
}

/// Puts the backup `from` in place of the SQLite database at `to_url`,
/// after checking it ([`check`]); a database already there is replaced
/// only when `replace` (stop `mars serve` on it first). The copy goes to a
/// file beside the database and then over it in one rename, so the
/// database is never half written; the old one's write-ahead log goes
/// with it. Audited, in the restored database, as `actor`.
pub async fn restore(
    from: &Path,
    to_url: &str,
    replace: bool,
    actor: &Actor,
) -> Result<Copied, BackupError> {
    let to = match (Backend::of_url(to_url), sqlite_path(to_url)) {
        (Some(Backend::Sqlite), Some(p)) => p.to_owned(),
        (Some(_), _) => return Err(BackupError::NotSqlite),
        (None, _) => return Err(StoreError::Url(to_url.into()).into()),
    };
    let checked = check(from).await?;
    if to.exists() && !replace {
        return Err(BackupError::Exists(to));
    }
    let name = to
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "mars.db".into());
    let part = to.with_file_name(format!(".{name}.restoring"));
    let _ = std::fs::remove_file(&part);
    new_private_file(&part)?;
    std::fs::copy(from, &part).map_err(io(&part))?;
    std::fs::File::open(&part)
        .and_then(|f| f.sync_all())
        .map_err(io(&part))?;
    for stale in ["-wal", "-shm"] {
        let p = PathBuf::from(format!("{}{stale}", to.display()));
        match std::fs::remove_file(&p) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(io(&p)(e)),
        }
    }
    std::fs::rename(&part, &to).map_err(io(&to))?;
    let store = Store::connect(to_url).await?;
    audit(
        store.pool(),
        actor,
        "restore",
        &Subject::Other(format!("file:{}", from.display())),
        &format!("{} bytes, {} migrations", checked.bytes, checked.migrations),
    )
    .await?;
    store.pool().close().await;
    tracing::info!(from = %from.display(), to = %to.display(), "backup restored");
    Ok(Copied {
        path: to,
        bytes: checked.bytes,
        migrations: checked.migrations,
    })
}
