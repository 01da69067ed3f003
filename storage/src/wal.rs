//! Group commit for the robot queue on SQLite. The queue's connection
//! commits without waiting for the disk (`synchronous = NORMAL`: a commit
//! survives the process crashing, not yet the machine losing power); before
//! its answer goes out, each commit waits here until the write-ahead log is
//! on disk. One `fdatasync` covers every commit made before it started, so
//! while one sync runs the next transactions already go ahead, and under
//! load many commits share a sync instead of paying one each (SQLite's
//! `synchronous = FULL` syncs inside the commit, with the write lock held).

use super::StoreError;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// The durability barrier of one SQLite database file.
#[derive(Debug)]
pub(crate) struct WalSync {
    /// The database's write-ahead log, `<file>-wal`.
    wal: PathBuf,
    /// Commits that asked to be made durable, counted from 1.
    committed: AtomicU64,
    /// The count of commits on disk; held while a sync runs.
    synced: tokio::sync::Mutex<u64>,
    /// Syncs run so far.
    syncs: AtomicU64,
}

impl WalSync {
    /// The barrier of the database at `db`.
    pub(crate) fn new(db: &Path) -> Self {
        let mut wal = db.as_os_str().to_owned();
        wal.push("-wal");
        WalSync {
            wal: PathBuf::from(wal),
            committed: AtomicU64::new(0),
            synced: tokio::sync::Mutex::new(0),
            syncs: AtomicU64::new(0),
        }
    }

    /// Returns once the transaction the caller has just committed is on
    /// disk: at once when a sync that started after the commit has ended,
    /// else after one more sync (which covers the commits of others too).
    pub(crate) async fn wait(&self) -> Result<(), StoreError> {
        let mine = self.committed.fetch_add(1, Ordering::SeqCst) + 1;
        let mut synced = self.synced.lock().await;
        if *synced >= mine {
            return Ok(());
        }
        // Every commit counted so far had ended before it was counted.
        let upto = self.committed.load(Ordering::SeqCst);
        let wal = self.wal.clone();
        let io = |e: std::io::Error| StoreError::Io(format!("syncing {}: {e}", self.wal.display()));
        tokio::task::spawn_blocking(move || match std::fs::File::open(&wal) {
            Ok(f) => f.sync_data(),
            // Checkpointed into the database file and removed: SQLite
            // synced the database file before it did.
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
            Err(e) => Err(e),
        })
        .await
        .map_err(|e| StoreError::Io(format!("syncing {}: {e}", self.wal.display())))?
        .map_err(io)?;
        self.syncs.fetch_add(1, Ordering::Relaxed);
        *synced = upto;
        Ok(())
    }

    /// Syncs run so far.
    #[cfg(test)]
    fn syncs(&self) -> u64 {
        self.syncs.load(Ordering::Relaxed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn commits_waiting_together_share_syncs_and_each_waits_for_one_after_it() {
        let dir = std::env::temp_dir().join(format!("mars-wal-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let db = dir.join("q.db");
        std::fs::write(dir.join("q.db-wal"), b"frames").expect("wal");
        let w = Arc::new(WalSync::new(&db));
        // One commit alone: one sync of its own.
        w.wait().await.expect("sync");
        assert_eq!(w.syncs(), 1);
        // A second commit after that sync ended is not covered by it.
        w.wait().await.expect("sync");
        assert_eq!(w.syncs(), 2);
        // 200 commits while a sync runs (the test holds its place): each
        // returns after a sync that began after it, and they share one.
        let running = w.synced.lock().await;
        let all: Vec<_> = (0..200)
            .map(|_| {
                let w = w.clone();
                tokio::spawn(async move { w.wait().await })
            })
            .collect();
        while w.committed.load(Ordering::SeqCst) < 202 {
            tokio::task::yield_now().await;
        }
        drop(running);
        for t in all {
            t.await.expect("task").expect("sync");
        }
        assert_eq!(w.syncs(), 3, "one sync for the 200");
        // No log (checkpointed and removed): nothing to sync, no error.
        std::fs::remove_file(dir.join("q.db-wal")).expect("rm");
        w.wait().await.expect("no log");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
