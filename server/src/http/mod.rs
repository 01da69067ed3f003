//! The HTTP side: one router over shared state, so tests drive it without a
//! socket. Today it serves the robot API; the dashboard's routes come next.

pub mod error;
pub mod robot_api;

use crate::storage::Store;
use axum::Router;
use std::time::Duration;

/// Largest request body, bytes.
pub const MAX_BODY_BYTES: usize = 16 * 1024;
/// Longest request, long polls included.
pub const REQUEST_TIMEOUT: Duration = Duration::from_secs(40);

/// What every handler shares.
#[derive(Debug, Clone)]
pub struct AppState {
    /// Storage and the queue.
    pub store: Store,
    /// How long a lease lasts before the command is redelivered, milliseconds.
    pub lease_ms: i64,
}

/// The application's router.
pub fn router(state: AppState) -> Router {
    Router::new()
        .nest("/api/v1/robot", robot_api::routes())
        .layer(tower_http::limit::RequestBodyLimitLayer::new(
            MAX_BODY_BYTES,
        ))
        .layer(tower_http::timeout::TimeoutLayer::with_status_code(
            axum::http::StatusCode::REQUEST_TIMEOUT,
            REQUEST_TIMEOUT,
        ))
        .layer(tower_http::trace::TraceLayer::new_for_http())
        .with_state(state)
}
