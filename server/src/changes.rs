//! The change hub: every change a page shows (a plan's queue, feedback, a
//! robot's state, alerts) is published here, to this process's open event
//! streams and, on PostgreSQL, to the other instances': batched into one
//! NOTIFY per [`BATCH_MS`], so a busy queue does not pay a round trip per
//! change.

use mars_storage::Store;
use mars_wire::Change;
use std::collections::BTreeSet;
use std::sync::Arc;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;
use tokio::sync::broadcast;

/// Changes a slow page may fall behind by before it is told to fetch everything again.
const BACKLOG: usize = 256;
/// Changes of one instance wait this long to be sent to the others together, milliseconds.
pub const BATCH_MS: u64 = 50;
/// PostgreSQL's NOTIFY takes at most 8000 bytes: a larger batch is sent
/// as one "fetch everything again", which loses nothing.
const MAX_NOTICE_BYTES: usize = 7900;

/// Event streams open at once in this process, at most.
pub const MAX_STREAMS: usize = 512;
/// Event streams one account has open at once, at most.
pub const MAX_STREAMS_PER_USER: usize = 16;

/// The hub: local subscribers, and the batch bound for other instances.
#[derive(Debug, Clone)]
pub struct Changes(Arc<Inner>);

#[derive(Debug)]
struct Inner {
    local: broadcast::Sender<Change>,
    /// This instance's notices carry this, so it skips its own coming back.
    instance: String,
    outbox: Mutex<BTreeSet<String>>,
    flushing: AtomicBool,
    store: Store,
    /// Open event streams per account.
    streams: Mutex<std::collections::HashMap<i64, usize>>,
    /// Set when the server shuts down: every open stream ends (the pages
    /// reconnect to the next server by themselves).
    closing: tokio::sync::watch::Sender<bool>,
}

/// One open event stream, counted while it lives.
pub struct StreamSlot {
    inner: Arc<Inner>,
    user: i64,
}

impl Drop for StreamSlot {
    fn drop(&mut self) {
        let mut s = self
            .inner
            .streams
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        if let Some(n) = s.get_mut(&self.user) {
            *n = n.saturating_sub(1);
            if *n == 0 {
                s.remove(&self.user);
            }
        }
    }
}

impl Changes {
    /// Whether the server is shutting down, as it changes.
    pub fn closing(&self) -> tokio::sync::watch::Receiver<bool> {
        self.0.closing.subscribe()
    }

    /// A hub over `store` (whose backend says whether other instances exist).
    pub fn new(store: Store) -> Self {
        let (local, _) = broadcast::channel(BACKLOG);
        Changes(Arc::new(Inner {
            local,
            instance: format!("{:016x}", rand_id()),
            outbox: Mutex::new(BTreeSet::new()),
            flushing: AtomicBool::new(false),
            store,
            streams: Mutex::default(),
            closing: tokio::sync::watch::Sender::new(false),
        }))
    }

    /// Ends every open event stream, now and from now on: the server is
    /// shutting down, and a stream never ends by itself.
    pub fn close(&self) {
        self.0.closing.send_replace(true);
    }

    /// A slot for one more event stream of `user`, unless they or this
    /// process have as many open as allowed.
    pub(crate) fn open_stream(&self, user: i64) -> Option<StreamSlot> {
        let mut s = self
            .0
            .streams
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        let total: usize = s.values().sum();
        let mine = s.get(&user).copied().unwrap_or(0);
        if total >= MAX_STREAMS || mine >= MAX_STREAMS_PER_USER {
            return None;
        }
        s.insert(user, mine + 1);
        Some(StreamSlot {
            inner: self.0.clone(),
            user,
        })
    }

    /// The changes from now on.
    pub fn subscribe(&self) -> broadcast::Receiver<Change> {
        self.0.local.subscribe()
    }

    /// Tells this instance's pages at once, and the other instances' within [`BATCH_MS`].
    pub fn publish(&self, change: Change) {
        // No page open is no error.
        let _ = self.0.local.send(change.clone());
        if self.0.store.backend() != mars_storage::Backend::Postgres {
            return;
        }
        let Ok(text) = serde_json::to_string(&change) else {
            return;
        };
        // Gathered here; the first change of a batch starts its one flusher.
        self.0
            .outbox
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .insert(text);
        if self.0.flushing.swap(true, Ordering::SeqCst) {
            return;
        }
        let Ok(rt) = tokio::runtime::Handle::try_current() else {
            self.0.flushing.store(false, Ordering::SeqCst);
            return;
        };
        let inner = self.0.clone();
        rt.spawn(async move {
            tokio::time::sleep(Duration::from_millis(BATCH_MS)).await;
            inner.flushing.store(false, Ordering::SeqCst);
            let batch: Vec<String> = std::mem::take(
                &mut *inner
                    .outbox
                    .lock()
                    .unwrap_or_else(std::sync::PoisonError::into_inner),
            )
            .into_iter()
            .collect();
            if batch.is_empty() {
                return;
            }
            let mut payload = format!(
                "{{\"from\":\"{}\",\"changes\":[{}]}}",
                inner.instance,
                batch.join(",")
            );
            if payload.len() > MAX_NOTICE_BYTES {
                payload = format!(
                    "{{\"from\":\"{}\",\"changes\":[{{\"kind\":\"resync\"}}]}}",
                    inner.instance
                );
            }
            if let Err(e) = inner.store.notify_changes(&payload).await {
                tracing::warn!(error = %e, "change notice not sent to the other instances");
            }
        });
    }

    /// A notice from [`Store::listen_changes`]: another instance's changes
    /// for this instance's pages (this instance's own are skipped).
    pub fn heard(&self, payload: &str) {
        #[derive(serde::Deserialize)]
        struct Notice {
            from: String,
            changes: Vec<Change>,
        }
        match serde_json::from_str::<Notice>(payload) {
            Ok(n) if n.from != self.0.instance => {
                for c in n.changes {
                    let _ = self.0.local.send(c);
                }
            }
            Ok(_) => {}
            Err(e) => tracing::warn!(error = %e, "a change notice that is not one"),
        }
    }
}

fn rand_id() -> u64 {
    use std::hash::{BuildHasher, Hasher};
    let mut h = std::collections::hash_map::RandomState::new().build_hasher();
    h.write_u128(
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos()),
    );
    h.finish()
}
