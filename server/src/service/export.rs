//! A home's data for the person it belongs to, in one archive: `home.json`
//! (rooms with their facts, profiles with every version, analyses with
//! their scenes, risks and plans, alerts with their timelines, robots
//! without their tokens, accounts without their passwords, the audit log)
//! and every photo still kept, as `photos/<sha256>.<jpg|png|webp>`. A plain
//! tar (photos are compressed already), written to a new file readable by
//! its owner only and streamed from there, so a home of many photos never
//! sits in memory at once.

use mars_storage::{Actor, Store, Subject};
use serde_json::json;
use std::path::{Path, PathBuf};

/// Folder every entry of the archive sits in.
pub const ROOT: &str = "mars-export";

/// What an export wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Exported {
    /// The archive.
    pub path: PathBuf,
    /// Its size, bytes.
    pub bytes: u64,
    /// Analyses in it.
    pub analyses: usize,
    /// Alerts in it.
    pub alerts: usize,
    /// Photos in it (those removed before are listed in `home.json` only).
    pub photos: usize,
}

/// Why an export failed.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// The file is there already: an export never writes over one.
    #[error("{0} exists already: choose a new file")]
    Exists(PathBuf),
    /// Writing the archive failed.
    #[error("writing {path}: {source}")]
    Io {
        /// The archive.
        path: PathBuf,
        /// What the system said.
        source: std::io::Error,
    },
    /// Reading the store failed.
    #[error("reading the data: {0}")]
    Read(String),
}

fn read<E: std::fmt::Display>(e: E) -> ExportError {
    ExportError::Read(e.to_string())
}

/// A photo's file name in the archive.
fn photo_name(hash: &str, content_type: &str) -> String {
    let ext = match content_type {
        "image/png" => "png",
        "image/webp" => "webp",
        _ => "jpg",
    };
    format!("{ROOT}/photos/{hash}.{ext}")
}

/// Writes the archive of everything in `store` to `to` (a new file),
/// audited as `export` by `actor` with what it holds (never the content).
#[tracing::instrument(name = "service.export", level = "debug", skip_all)]
pub async fn export(
    store: &Store,
    to: &Path,
    heartbeat_limit_ms: i64,
    actor: &Actor,
) -> Result<Exported, ExportError> {
    let file = open_new(to)?;
    let (tx, mut rx) = tokio::sync::mpsc::channel::<(String, Vec<u8>)>(2);
    let path = to.to_owned();
    // The archive is written on a thread of its own, an entry at a time.
    let writer = tokio::task::spawn_blocking(move || -> Result<u64, ExportError> {
        let io = |source| ExportError::Io {
            path: path.clone(),
            source,
        };
        let mut tar = tar::Builder::new(std::io::BufWriter::new(file));
        let now_s = mars_storage::now_ms().max(0) as u64 / 1000;
        while let Some((name, bytes)) = rx.blocking_recv() {
            let mut header = tar::Header::new_gnu();
            header.set_size(bytes.len() as u64);
            header.set_mode(0o600);
            header.set_mtime(now_s);
            tar.append_data(&mut header, &name, bytes.as_slice())
                .map_err(io)?;
        }
        let mut out = tar.into_inner().map_err(io)?;
        std::io::Write::flush(&mut out).map_err(io)?;
        let file = out.into_inner().map_err(|e| io(e.into_error()))?;
        file.sync_all().map_err(io)?;
        Ok(file.metadata().map_err(io)?.len())
    });
    let sent = send_entries(store, &tx, heartbeat_limit_ms).await;
    drop(tx);
    let written = writer.await.map_err(read)?;
    let (analyses, alerts, photos) = match (sent, written) {
        (Ok(counts), Ok(_)) => counts,
        (Err(e), _) | (_, Err(e)) => {
            let _ = std::fs::remove_file(to);
            return Err(e);
        }
    };
    let bytes = std::fs::metadata(to).map(|m| m.len()).unwrap_or(0);
    store
        .audit(
            actor,
            "export",
            &Subject::Other("home".into()),
            &format!("{analyses} analyses, {alerts} alerts, {photos} photos, {bytes} bytes"),
        )
        .await
        .map_err(read)?;
    Ok(Exported {
        path: to.to_owned(),
        bytes,
        analyses,
        alerts,
        photos,
    })
}

/// A new file readable by its owner only; refused when one is there.
fn open_new(to: &Path) -> Result<std::fs::File, ExportError> {
    let mut options = std::fs::OpenOptions::new();
    options.write(true).create_new(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        options.mode(0o600);
    }
    options.open(to).map_err(|source| match source.kind() {
        std::io::ErrorKind::AlreadyExists => ExportError::Exists(to.to_owned()),
        _ => ExportError::Io {
            path: to.to_owned(),
            source,
        },
    })
}

/// Reads the store and hands each entry to the writer: `home.json` first,
/// then the photos. How many analyses, alerts and photos.
async fn send_entries(
    store: &Store,
    tx: &tokio::sync::mpsc::Sender<(String, Vec<u8>)>,
    heartbeat_limit_ms: i64,
) -> Result<(usize, usize, usize), ExportError> {
    let gone = || ExportError::Read("the archive's writer stopped".into());
    let mut rooms = Vec::new();
    for r in store.rooms().list().await.map_err(read)? {
        rooms.push(store.rooms().room(r.room.id).await.map_err(read)?);
    }
    let mut profiles = Vec::new();
    for p in store.profiles().list().await.map_err(read)? {
        profiles.push(
            store
                .profiles()
                .profile_history(p.profile_id)
                .await
                .map_err(read)?,
        );
    }
    let mut analyses = Vec::new();
    for id in store.analysis_ids().await.map_err(read)? {
        analyses.push(store.plans().analysis(id).await.map_err(read)?);
    }
    let mut alerts = Vec::new();
    for id in store.alert_ids().await.map_err(read)? {
        if let Some(a) = store.alerts().alert_detail(id).await.map_err(read)? {
            alerts.push(a);
        }
    }
    let mut audit = Vec::new();
    let mut before = None;
    loop {
        let page = store.audit_page(before, 1000).await.map_err(read)?;
        let Some(last) = page.last() else { break };
        before = Some(last.id);
        audit.extend(page);
    }
    audit.reverse();
    let photos = store.photo_entries().await.map_err(read)?;
    let home = json!({
        "format": "mars-export 1",
        "exported_ms": mars_storage::now_ms(),
        "rooms": rooms,
        "profiles": profiles,
        "analyses": analyses,
        "alerts": alerts,
        "robots": store.robots().list(heartbeat_limit_ms).await.map_err(read)?,
        "accounts": store.users().accounts().await.map_err(read)?,
        "photos": photos.iter().map(|p| json!({
            "hash": p.hash,
            "content_type": p.content_type,
            "bytes": p.bytes,
            "removed_ms": p.removed_ms,
            "file": p.removed_ms.is_none().then(|| photo_name(&p.hash, &p.content_type)),
        })).collect::<Vec<_>>(),
        "audit": audit,
    });
    let body = serde_json::to_vec_pretty(&home).map_err(read)?;
    tx.send((format!("{ROOT}/home.json"), body))
        .await
        .map_err(|_| gone())?;
    let mut kept = 0;
    for p in photos.iter().filter(|p| p.removed_ms.is_none()) {
        // Erased since it was listed: listed as it was, not in the archive.
        let Some((content_type, bytes)) =
            store.photos().photo_bytes(&p.hash).await.map_err(read)?
        else {
            continue;
        };
        tx.send((photo_name(&p.hash, &content_type), bytes))
            .await
            .map_err(|_| gone())?;
        kept += 1;
    }
    Ok((analyses.len(), alerts.len(), kept))
}
