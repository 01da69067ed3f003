//! A database seen without changing it: whether it is there, how far its
//! schema is migrated and whether anyone can sign in as an administrator.
//! `mars doctor` reports it; nothing here creates, migrates or writes.

use crate::users::Role;
use crate::{Backend, StoreError, sql, sqlite_path};
use sqlx::AnyConnection;
use sqlx::Connection;
use sqlx::any::install_default_drivers;
use std::time::Duration;

/// How long a database may take to answer before it counts as unreachable.
pub const INSPECT_TIMEOUT: Duration = Duration::from_secs(5);

/// What a database holds.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Inspection {
    /// Which backend the URL names.
    pub backend: Backend,
    /// False for a SQLite file that does not exist yet (`mars serve`
    /// creates it); PostgreSQL databases always exist once reachable.
    pub exists: bool,
    /// Migrations applied: 0 for a database MARS never started on.
    pub applied: usize,
    /// Migrations this build of MARS knows.
    pub known: usize,
    /// Enabled accounts with the administrator role.
    pub admins: usize,
}

/// Looks at the database at `url` read-only. A SQLite file that is not
/// there is reported, not created; a server that does not answer within
/// [`INSPECT_TIMEOUT`] is an error.
pub async fn inspect(url: &str) -> Result<Inspection, StoreError> {
    install_default_drivers();
    let backend = Backend::of_url(url).ok_or_else(|| StoreError::Url(url.into()))?;
    let known = sql::migrations(backend).len();
    let url = match (backend, sqlite_path(url)) {
        (Backend::Sqlite, Some(path)) if !path.is_file() => {
            return Ok(Inspection {
                backend,
                exists: false,
                applied: 0,
                known,
                admins: 0,
            });
        }
        (Backend::Sqlite, Some(_)) => {
            let sep = if url.contains('?') { '&' } else { '?' };
            format!("{url}{sep}mode=ro")
        }
        _ => url.to_string(),
    };
    // One connection, tried once: a pool would retry until its timeout
    // and hide why the server refused.
    let mut conn = tokio::time::timeout(INSPECT_TIMEOUT, AnyConnection::connect(&url))
        .await
        .map_err(|_| {
            StoreError::Io(format!("no answer within {} s", INSPECT_TIMEOUT.as_secs()))
        })??;
    let migrated: Option<(i64,)> = sqlx::query_as("SELECT COUNT(*) FROM mars_migrations")
        .fetch_one(&mut conn)
        .await
        .ok();
    let applied = migrated.map_or(0, |(n,)| usize::try_from(n).unwrap_or(0));
    let admins = if applied == 0 {
        0
    } else {
        let rows: Vec<(String,)> =
            sqlx::query_as("SELECT roles FROM users WHERE disabled_ms IS NULL")
                .fetch_all(&mut conn)
                .await?;
        rows.iter()
            .filter(|(roles,)| crate::users::parse_roles(roles).contains(&Role::Admin))
            .count()
    };
    let _ = conn.close().await;
    Ok(Inspection {
        backend,
        exists: true,
        applied,
        known,
        admins,
    })
}
