//! Live pages: every change a page shows (a plan's queue, feedback, a
//! robot's state, alerts) is published here and pushed to the open
//! dashboards as server-sent events (`GET /api/v1/events`), which replaces
//! polling. On PostgreSQL the changes of one instance reach the pages
//! served by the others: batched into one NOTIFY per
//! [`BATCH_MS`], so a busy queue does not pay a round trip per change.

use super::AppState;
use super::auth::SignedIn;
use super::openapi::Unauthorized;
use axum::extract::State;
use axum::response::sse::{Event, KeepAlive, Sse};
use mars_storage::Store;
use mars_wire::Change;
use std::collections::BTreeSet;
use std::convert::Infallible;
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
/// A comment line keeps idle connections (and proxies) open, seconds.
const KEEP_ALIVE_S: u64 = 15;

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
}

impl Changes {
    /// A hub over `store` (whose backend says whether other instances exist).
    pub fn new(store: Store) -> Self {
        let (local, _) = broadcast::channel(BACKLOG);
        Changes(Arc::new(Inner {
            local,
            instance: format!("{:016x}", rand_id()),
            outbox: Mutex::new(BTreeSet::new()),
            flushing: AtomicBool::new(false),
            store,
        }))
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

/// Changes as they happen, as server-sent events named `change` whose data
/// is a `Change`; a reader that falls behind gets `{"kind": "resync"}`.
#[utoipa::path(get, path = "/events", tag = "caregiver", security(("session" = [])),
    responses((status = 200, description = "a stream of change events", body = Change,
            content_type = "text/event-stream"),
        (status = 401, response = Unauthorized)))]
pub(super) async fn events(
    State(state): State<AppState>,
    _who: SignedIn,
) -> Sse<impl futures_util::Stream<Item = Result<Event, Infallible>>> {
    let rx = state.changes.subscribe();
    let stream = futures_util::stream::unfold(rx, |mut rx| async move {
        let change = match rx.recv().await {
            Ok(c) => c,
            Err(broadcast::error::RecvError::Lagged(_)) => Change::Resync,
            Err(broadcast::error::RecvError::Closed) => return None,
        };
        let event = Event::default()
            .event("change")
            .json_data(&change)
            .unwrap_or_else(|_| {
                Event::default()
                    .event("change")
                    .data("{\"kind\":\"resync\"}")
            });
        Some((Ok(event), rx))
    });
    Sse::new(stream).keep_alive(KeepAlive::new().interval(Duration::from_secs(KEEP_ALIVE_S)))
}
