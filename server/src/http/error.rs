//! One error type for every handler: 4xx say what is wrong, 5xx say little
//! and the cause is logged.

use crate::storage::StoreError;
use crate::storage::queue::QueueError;
use axum::Json;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};

/// A request that could not be served.
#[derive(Debug, thiserror::Error)]
pub enum AppError {
    /// No or wrong credentials.
    #[error("missing or invalid robot token")]
    Unauthorized,
    /// Not there, or not yours.
    #[error("{0}")]
    NotFound(String),
    /// Conflicts with the current state (a stale lease, a contradicting ack).
    #[error("{0}")]
    Conflict(String),
    /// The request itself is wrong.
    #[error("{0}")]
    BadRequest(String),
    /// Something broke on our side.
    #[error("internal error")]
    Internal(String),
}

impl From<QueueError> for AppError {
    fn from(e: QueueError) -> Self {
        match e {
            QueueError::NotFound(_) => AppError::NotFound(e.to_string()),
            QueueError::StaleLease(_)
            | QueueError::Conflict { .. }
            | QueueError::AlreadyQueued(_) => AppError::Conflict(e.to_string()),
            QueueError::Store(s) => s.into(),
        }
    }
}

impl From<StoreError> for AppError {
    fn from(e: StoreError) -> Self {
        AppError::Internal(e.to_string())
    }
}

impl IntoResponse for AppError {
    fn into_response(self) -> Response {
        let status = match &self {
            AppError::Unauthorized => StatusCode::UNAUTHORIZED,
            AppError::NotFound(_) => StatusCode::NOT_FOUND,
            AppError::Conflict(_) => StatusCode::CONFLICT,
            AppError::BadRequest(_) => StatusCode::BAD_REQUEST,
            AppError::Internal(cause) => {
                tracing::error!(%cause, "internal error");
                StatusCode::INTERNAL_SERVER_ERROR
            }
        };
        (
            status,
            Json(serde_json::json!({ "error": self.to_string() })),
        )
            .into_response()
    }
}
