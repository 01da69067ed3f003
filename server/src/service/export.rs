//! A home's data for the person it belongs to, in one archive: `home.json`
//! (rooms with their facts, profiles with every version, analyses with
//! their scenes, risks and plans, alerts with their timelines, robots
//! without their tokens, accounts without their passwords, the audit log)
//! and every photo still kept, as `photos/<sha256>.<jpg|png|webp>`. A plain
//! tar (photos are compressed already), written an entry at a time on a
//! thread of its own: into a new file readable by its owner only
//! ([`export`]), or straight into a download ([`stream`]), so a home of
//! many photos never sits in memory at once, and a download starts at once
//! however long the archive takes.

use mars_storage::{Actor, Store, Subject};
use serde_json::json;
use std::io::Write;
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

/// What an archive holds: analyses, alerts and photos (those removed
/// before are listed in `home.json` only), and its size in bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Held {
    analyses: usize,
    alerts: usize,
    photos: usize,
    bytes: u64,
}

impl Held {
    fn words(&self) -> String {
        format!(
            "{} analyses, {} alerts, {} photos, {} bytes",
            self.analyses, self.alerts, self.photos, self.bytes
        )
    }
}

/// A writer that counts the bytes through it.
struct Counted<W> {
    inner: W,
    bytes: u64,
}

impl<W: Write> Write for Counted<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.bytes += n as u64;
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

/// Writes the archive of everything in `store` into `out` (`what` names it
/// in errors); `out` back, flushed, with what it holds.
async fn write_archive<W: Write + Send + 'static>(
    store: &Store,
    out: W,
    what: &Path,
    heartbeat_limit_ms: i64,
) -> Result<(W, Held), ExportError> {
    let (tx, mut rx) = tokio::sync::mpsc::channel::<(String, Vec<u8>)>(2);
    let path = what.to_owned();
    let writer = tokio::task::spawn_blocking(move || -> Result<(W, u64), ExportError> {
        let io = |source| ExportError::Io {
            path: path.clone(),
            source,
        };
        let counted = Counted {
            inner: std::io::BufWriter::with_capacity(PIECE_BYTES, out),
            bytes: 0,
        };
        let mut tar = tar::Builder::new(counted);
        let now_s = mars_storage::now_ms().max(0) as u64 / 1000;
        while let Some((name, bytes)) = rx.blocking_recv() {
            let mut header = tar::Header::new_gnu();
            header.set_size(bytes.len() as u64);
            header.set_mode(0o600);
            header.set_mtime(now_s);
            tar.append_data(&mut header, &name, bytes.as_slice())
                .map_err(io)?;
        }
        let mut counted = tar.into_inner().map_err(io)?;
        counted.flush().map_err(io)?;
        let out = counted.inner.into_inner().map_err(|e| io(e.into_error()))?;
        Ok((out, counted.bytes))
    });
    let sent = send_entries(store, &tx, heartbeat_limit_ms).await;
    drop(tx);
    let written = writer.await.map_err(read)?;
    match (sent, written) {
        (Ok((analyses, alerts, photos)), Ok((out, bytes))) => Ok((
            out,
            Held {
                analyses,
                alerts,
                photos,
                bytes,
            },
        )),
        // The writer's error says why the entries could not be handed on.
        (_, Err(e)) | (Err(e), _) => Err(e),
    }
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
    let written = match write_archive(store, file, to, heartbeat_limit_ms).await {
        Ok((file, held)) => file
            .sync_all()
            .map(|()| held)
            .map_err(|source| ExportError::Io {
                path: to.to_owned(),
                source,
            }),
        Err(e) => Err(e),
    };
    let held = match written {
        Ok(held) => held,
        Err(e) => {
            let _ = std::fs::remove_file(to);
            return Err(e);
        }
    };
    store
        .audit(
            actor,
            "export",
            &Subject::Other("home".into()),
            &held.words(),
        )
        .await
        .map_err(read)?;
    Ok(Exported {
        path: to.to_owned(),
        bytes: held.bytes,
        analyses: held.analyses,
        alerts: held.alerts,
        photos: held.photos,
    })
}

/// Pieces of a download waiting for the client, at most.
const PIECES_WAITING: usize = 4;
/// A download's piece, bytes.
const PIECE_BYTES: usize = 256 * 1024;

/// A download's pieces as the archive is written: each write hands one on,
/// waiting while the client is slow; a client gone is a broken pipe.
struct Pieces(tokio::sync::mpsc::Sender<Piece>);

/// A piece of a download, or why it stopped.
type Piece = Result<Vec<u8>, std::io::Error>;

impl Write for Pieces {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0
            .blocking_send(Ok(buf.to_vec()))
            .map_err(|_| std::io::Error::from(std::io::ErrorKind::BrokenPipe))?;
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

/// The archive of everything in `store` as a download, written while it is
/// read; audited as `export` by `actor` after the last byte is handed on
/// and before the download ends, or as `export_stopped` with why when it stopped part-way (the client
/// went, or reading failed: the download then ends in an error, so no
/// client takes a cut archive for a whole one).
pub fn stream(
    store: Store,
    heartbeat_limit_ms: i64,
    actor: Actor,
) -> impl futures_util::Stream<Item = Piece> + Send + 'static {
    let (tx, rx) = tokio::sync::mpsc::channel::<Piece>(PIECES_WAITING);
    let fail = tx.clone();
    tokio::spawn(async move {
        let what = Path::new("the download");
        let (action, detail) =
            match write_archive(&store, Pieces(tx), what, heartbeat_limit_ms).await {
                Ok((_, held)) => ("export", held.words()),
                Err(e) => {
                    tracing::warn!(error = %e, "export download stopped part-way");
                    let _ = fail.send(Err(std::io::Error::other(e.to_string()))).await;
                    ("export_stopped", e.to_string())
                }
            };
        let subject = Subject::Other("home".into());
        if let Err(e) = store.audit(&actor, action, &subject, &detail).await {
            tracing::error!(error = %e, action, "auditing an export");
            let _ = fail
                .send(Err(std::io::Error::other("auditing the export failed")))
                .await;
        }
        // The download ends here: once it has, the audit log says so.
        drop(fail);
    });
    futures_util::stream::unfold(rx, |mut rx| async move {
        rx.recv().await.map(|piece| (piece, rx))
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
