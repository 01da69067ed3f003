//! `mars backup FILE` and `mars restore FILE`: a consistent copy of the
//! SQLite database made while MARS runs, and a checked copy put back;
//! `mars export FILE`: the home's data as an archive for its person.

use super::serve::{redact, runtime};
use crate::cli::{BackupArgs, ExportArgs, RestoreArgs};
use anyhow::Context;
use mars_storage::backup::{self, BackupError};
use mars_storage::inspect::inspect;
use mars_storage::{Actor, Backend, Store};
use std::process::ExitCode;

/// Writes the copy; refuses a database that is not there (it is not made).
pub fn backup(a: &BackupArgs) -> anyhow::Result<ExitCode> {
    let url = &a.db.database;
    runtime()?.block_on(async {
        let seen = inspect(url)
            .await
            .with_context(|| format!("opening {}", redact(url)))?;
        if seen.backend != Backend::Sqlite {
            return Err(BackupError::NotSqlite.into());
        }
        if !seen.exists {
            anyhow::bail!(
                "there is no database at {}: nothing to back up",
                redact(url)
            );
        }
        let store = Store::connect(url)
            .await
            .with_context(|| format!("opening {}", redact(url)))?;
        let copied = store
            .backup_to(&a.file, &Actor::from("cli:backup"))
            .await
            .with_context(|| format!("backing up {}", redact(url)))?;
        println!(
            "mars: {} written, {} bytes, {} migrations; `mars restore {}` puts it back",
            copied.path.display(),
            copied.bytes,
            copied.migrations,
            copied.path.display()
        );
        Ok(ExitCode::SUCCESS)
    })
}

/// Checks the backup and puts it in place.
pub fn restore(a: &RestoreArgs) -> anyhow::Result<ExitCode> {
    let url = &a.db.database;
    runtime()?.block_on(async {
        let copied = backup::restore(&a.file, url, a.replace, &Actor::from("cli:restore"))
            .await
            .with_context(|| format!("restoring {} to {}", a.file.display(), redact(url)))?;
        println!(
            "mars: {} restored from {} ({} bytes, {} migrations when backed up)",
            copied.path.display(),
            a.file.display(),
            copied.bytes,
            copied.migrations
        );
        Ok(ExitCode::SUCCESS)
    })
}

/// Writes the export archive of the database (either backend).
pub fn export(a: &ExportArgs) -> anyhow::Result<ExitCode> {
    let url = &a.db.database;
    runtime()?.block_on(async {
        let seen = inspect(url)
            .await
            .with_context(|| format!("opening {}", redact(url)))?;
        if !seen.exists {
            anyhow::bail!("there is no database at {}: nothing to export", redact(url));
        }
        let store = Store::connect(url)
            .await
            .with_context(|| format!("opening {}", redact(url)))?;
        let done = crate::service::export::export(
            &store,
            &a.file,
            crate::state::Settings::default().heartbeat_limit_ms,
            &Actor::from("cli:export"),
        )
        .await?;
        println!(
            "mars: {} written, {} bytes: {} analyses, {} alerts, {} photos (tar; home.json says what is in it)",
            done.path.display(),
            done.bytes,
            done.analyses,
            done.alerts,
            done.photos
        );
        Ok(ExitCode::SUCCESS)
    })
}
