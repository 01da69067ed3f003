//! One error type for every handler: 4xx say what is wrong in a JSON body
//! `{"error": "..."}`, 5xx say little and the cause is logged.

use axum::Json;
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use mars_storage::StoreError;
use mars_storage::plans::PlanError;
use mars_storage::profiles::ProfileError;
use mars_storage::queue::QueueError;
use mars_storage::users::AccountError;

/// A request that could not be served.
#[derive(Debug, thiserror::Error)]
pub enum AppError {
    /// No or wrong credentials (401).
    #[error("{0}")]
    Unauthorized(String),
    /// Signed in, but not allowed: a missing role or CSRF token (403).
    #[error("{0}")]
    Forbidden(String),
    /// Not there, or not yours (404).
    #[error("{0}")]
    NotFound(String),
    /// Was there and was removed, as retention removes photos (410).
    #[error("{0}")]
    Gone(String),
    /// Conflicts with the current state: a stale lease, a second approval (409).
    #[error("{0}")]
    Conflict(String),
    /// The robot is under an emergency stop (423).
    #[error("{0}")]
    Locked(String),
    /// The request itself is wrong (400).
    #[error("{0}")]
    BadRequest(String),
    /// Well-formed JSON with unacceptable content (422).
    #[error("{0}")]
    Unprocessable(String),
    /// The body is larger than this endpoint accepts (413).
    #[error("{0}")]
    TooLarge(String),
    /// The body's type is not one this endpoint accepts (415).
    #[error("{0}")]
    UnsupportedType(String),
    /// Too many attempts; try again after the given seconds (429).
    #[error("{message}")]
    TooManyRequests {
        /// What to tell the caller.
        message: String,
        /// Seconds until a retry is accepted.
        retry_after_s: i64,
    },
    /// A part this server lacks, such as the perception models (503).
    #[error("{0}")]
    Unavailable(String),
    /// Every place for this work is taken; try again after the given seconds (503).
    #[error("{message}")]
    Busy {
        /// What to tell the caller.
        message: String,
        /// Seconds until a place is likely free.
        retry_after_s: i64,
    },
    /// Something broke on our side (500).
    #[error("internal error")]
    Internal(String),
}

impl From<QueueError> for AppError {
    fn from(e: QueueError) -> Self {
        match e {
            QueueError::NotFound(_) => AppError::NotFound(e.to_string()),
            QueueError::StaleLease(_)
            | QueueError::Conflict { .. }
            | QueueError::Cancelled { .. }
            | QueueError::AlreadyQueued(_) => AppError::Conflict(e.to_string()),
            QueueError::Stopped { .. } => AppError::Locked(e.to_string()),
            QueueError::Unauthorized => {
                AppError::Unauthorized("missing or invalid robot token".into())
            }
            QueueError::Store(s) => s.into(),
        }
    }
}

impl From<crate::admission::Busy> for AppError {
    fn from(e: crate::admission::Busy) -> Self {
        let retry_after_s = i64::try_from(e.retry_after_s()).unwrap_or(i64::MAX);
        match e {
            crate::admission::Busy::Full { .. } => AppError::Busy {
                message: e.to_string(),
                retry_after_s,
            },
            crate::admission::Busy::Share { .. } => AppError::TooManyRequests {
                message: e.to_string(),
                retry_after_s,
            },
        }
    }
}

impl From<StoreError> for AppError {
    fn from(e: StoreError) -> Self {
        AppError::Internal(e.to_string())
    }
}

impl From<AccountError> for AppError {
    fn from(e: AccountError) -> Self {
        match e {
            AccountError::BadCredentials => AppError::Unauthorized(e.to_string()),
            AccountError::Throttled { retry_after_s } => AppError::TooManyRequests {
                message: e.to_string(),
                retry_after_s,
            },
            AccountError::Exists(_) => AppError::Conflict(e.to_string()),
            AccountError::Invalid(_) => AppError::Unprocessable(e.to_string()),
            AccountError::Store(s) => s.into(),
        }
    }
}

impl From<ProfileError> for AppError {
    fn from(e: ProfileError) -> Self {
        match e {
            ProfileError::NotFound(_) => AppError::NotFound(e.to_string()),
            ProfileError::Exists { .. } => AppError::Conflict(e.to_string()),
            ProfileError::Invalid(_) => AppError::Unprocessable(e.to_string()),
            ProfileError::Store(s) => s.into(),
        }
    }
}

impl From<PlanError> for AppError {
    fn from(e: PlanError) -> Self {
        match e {
            PlanError::NotFound(_) => AppError::NotFound(e.to_string()),
            PlanError::NotDraft { .. }
            | PlanError::NotRunning { .. }
            | PlanError::NotFailed { .. }
            | PlanError::Robot(_)
            | PlanError::LeaseLost(_) => AppError::Conflict(e.to_string()),
            PlanError::Invalid(_) => AppError::Unprocessable(e.to_string()),
            PlanError::Queue(q) => q.into(),
            PlanError::Store(s) => s.into(),
        }
    }
}

impl From<mars_storage::rooms::RoomError> for AppError {
    fn from(e: mars_storage::rooms::RoomError) -> Self {
        use mars_storage::rooms::RoomError;
        match e {
            RoomError::NotFound(_) => AppError::NotFound(e.to_string()),
            RoomError::Exists(_) => AppError::Conflict(e.to_string()),
            RoomError::BadName | RoomError::TooManyFacts { .. } => {
                AppError::Unprocessable(e.to_string())
            }
            RoomError::Store(s) => s.into(),
        }
    }
}

impl AppError {
    /// The HTTP status.
    pub fn status(&self) -> StatusCode {
        match self {
            AppError::Unauthorized(_) => StatusCode::UNAUTHORIZED,
            AppError::Forbidden(_) => StatusCode::FORBIDDEN,
            AppError::NotFound(_) => StatusCode::NOT_FOUND,
            AppError::Gone(_) => StatusCode::GONE,
            AppError::Conflict(_) => StatusCode::CONFLICT,
            AppError::Locked(_) => StatusCode::LOCKED,
            AppError::BadRequest(_) => StatusCode::BAD_REQUEST,
            AppError::Unprocessable(_) => StatusCode::UNPROCESSABLE_ENTITY,
            AppError::TooLarge(_) => StatusCode::PAYLOAD_TOO_LARGE,
            AppError::UnsupportedType(_) => StatusCode::UNSUPPORTED_MEDIA_TYPE,
            AppError::TooManyRequests { .. } => StatusCode::TOO_MANY_REQUESTS,
            AppError::Unavailable(_) | AppError::Busy { .. } => StatusCode::SERVICE_UNAVAILABLE,
            AppError::Internal(_) => StatusCode::INTERNAL_SERVER_ERROR,
        }
    }
}

impl IntoResponse for AppError {
    fn into_response(self) -> Response {
        let status = self.status();
        if let AppError::Internal(cause) = &self {
            tracing::error!(%cause, "internal error");
        }
        let mut res = (
            status,
            Json(serde_json::json!({ "error": self.to_string() })),
        )
            .into_response();
        if let AppError::TooManyRequests { retry_after_s, .. }
        | AppError::Busy { retry_after_s, .. } = &self
            && let Ok(v) = HeaderValue::from_str(&retry_after_s.to_string())
        {
            res.headers_mut().insert(header::RETRY_AFTER, v);
        }
        res
    }
}

/// Refuses a text field longer than `max_chars` characters (422, naming
/// the field): every string that is stored is bounded where it comes in.
pub fn bounded(field: &str, text: &str, max_chars: usize) -> Result<(), AppError> {
    if text.chars().count() > max_chars {
        Err(AppError::Unprocessable(format!(
            "{field} has at most {max_chars} characters"
        )))
    } else {
        Ok(())
    }
}

/// Longest comment or reason, characters.
pub const MAX_COMMENT_CHARS: usize = 2000;
/// Longest name of a profile or robot, characters.
pub const MAX_NAME_CHARS: usize = 100;
