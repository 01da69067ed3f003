//! Watching a room from a request: a new watch checked and stored
//! (`crate::watching::setup`), a look out of schedule, a watch ended, each
//! announced to the room's pages. The looking itself is the watcher's
//! (`crate::watching`).

use crate::error::AppError;
use crate::state::AppState;
use crate::watching::setup;
use mars_wire::{Actor, Change, NewWatch, WatchView};

/// `actor` watches room `room` as `req` asks; due at once.
pub async fn add(
    state: &AppState,
    room: i64,
    req: &NewWatch,
    actor: &Actor,
) -> Result<WatchView, AppError> {
    let w = setup::add(&state.store, state.secrets.as_ref(), room, req, actor).await?;
    state.changes.publish(Change::Watch { room });
    Ok(w)
}

fn not_found(id: i64) -> AppError {
    AppError::NotFound(format!("watch {id} not found"))
}

/// Watch `id` looks now, out of schedule, as `actor` asked.
pub async fn look(state: &AppState, id: i64, actor: &Actor) -> Result<WatchView, AppError> {
    let watches = state.store.watches();
    if !watches.look_now(id, actor, "look now").await? {
        return Err(not_found(id));
    }
    let w = watches.watch(id).await?.ok_or_else(|| not_found(id))?;
    state.changes.publish(Change::Watch { room: w.room_id });
    Ok(w)
}

/// `actor` ends watch `id`.
pub async fn remove(state: &AppState, id: i64, actor: &Actor) -> Result<(), AppError> {
    let watches = state.store.watches();
    let room = watches.watch(id).await?.map(|w| w.room_id);
    if !watches.remove_watch(id, actor).await? {
        return Err(not_found(id));
    }
    if let Some(room) = room {
        state.changes.publish(Change::Watch { room });
    }
    Ok(())
}
