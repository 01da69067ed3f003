//! Live pages: every change a page shows (a plan's queue, feedback, a
//! robot's state, alerts) is pushed to the open dashboards as server-sent
//! events (`GET /api/v1/events`) from the change hub ([`crate::changes`]),
//! which replaces polling.

use super::auth::SignedIn;
use super::openapi::Unauthorized;
use crate::changes::{MAX_STREAMS_PER_USER, StreamSlot};
use crate::error::AppError;
use crate::state::AppState;
use axum::extract::State;
use axum::response::sse::{Event, KeepAlive, Sse};
use mars_storage::Store;
use mars_wire::Change;
use std::convert::Infallible;
use std::time::Duration;
use tokio::sync::broadcast;

/// A comment line keeps idle connections (and proxies) open, seconds.
const KEEP_ALIVE_S: u64 = 15;
/// An open stream checks its session this often, seconds (and at once when
/// its account's sessions end).
const SESSION_CHECK_S: u64 = 30;

/// Changes as they happen, as server-sent events named `change` whose data
/// is a `Change`; a reader that falls behind gets `{"kind": "resync"}`. At
/// most 16 open at once per account (512 in all); a stream ends when its
/// session does (sign-out, a password change, the account disabled, expiry).
#[utoipa::path(get, path = "/events", tag = "caregiver", security(("session" = [])),
    responses((status = 200, description = "a stream of change events", body = Change,
            content_type = "text/event-stream"),
        (status = 401, response = Unauthorized),
        (status = 429, response = super::openapi::TooManyOpen)))]
pub(super) async fn events(
    State(state): State<AppState>,
    who: SignedIn,
) -> Result<Sse<impl futures_util::Stream<Item = Result<Event, Infallible>>>, AppError> {
    let slot = state.changes.open_stream(who.user.id).ok_or_else(|| {
        AppError::TooManyRequests {
            message: format!(
                "at most {MAX_STREAMS_PER_USER} event streams per account are open at once: close a page"
            ),
            retry_after_s: 5,
        }
    })?;
    let rx = state.changes.subscribe();
    let watch = Watch {
        rx,
        closing: state.changes.closing(),
        _slot: slot,
        store: state.store.clone(),
        token: who.token().to_owned(),
        user: who.user.id,
    };
    let stream = futures_util::stream::unfold(watch, |mut w| async move {
        let change = loop {
            if *w.closing.borrow_and_update() {
                return None;
            }
            let heard = tokio::select! {
                c = w.rx.recv() => c,
                _ = w.closing.changed() => return None,
                _ = tokio::time::sleep(Duration::from_secs(SESSION_CHECK_S)) => {
                    if !w.in_force().await {
                        return None;
                    }
                    continue;
                }
            };
            match heard {
                Ok(Change::SessionsEnded { user }) if user == w.user => {
                    if !w.in_force().await {
                        return None;
                    }
                }
                Ok(c) => break c,
                Err(broadcast::error::RecvError::Lagged(_)) => break Change::Resync,
                Err(broadcast::error::RecvError::Closed) => return None,
            }
        };
        let event = Event::default()
            .event("change")
            .json_data(&change)
            .unwrap_or_else(|_| {
                Event::default()
                    .event("change")
                    .data("{\"kind\":\"resync\"}")
            });
        Some((Ok(event), w))
    });
    Ok(Sse::new(stream).keep_alive(KeepAlive::new().interval(Duration::from_secs(KEEP_ALIVE_S))))
}

/// What an open stream holds: its changes, its slot, and its session.
struct Watch {
    rx: broadcast::Receiver<Change>,
    /// Whether the server is shutting down.
    closing: tokio::sync::watch::Receiver<bool>,
    /// Counted while the stream lives, freed when it is dropped.
    _slot: StreamSlot,
    store: Store,
    token: String,
    user: i64,
}

impl Watch {
    /// Whether the stream's session still stands (a database error keeps it open).
    async fn in_force(&self) -> bool {
        self.store
            .users()
            .session_in_force(&self.token)
            .await
            .unwrap_or(true)
    }
}
