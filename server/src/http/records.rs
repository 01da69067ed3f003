//! What happened: `GET /api/v1/alerts[?unread=true]`,
//! `POST /api/v1/alerts/{id}/read`, `GET /api/v1/audit[?before=ID&limit=N]`.

use super::AppState;
use super::auth::SignedIn;
use super::error::AppError;
use super::json::ApiPath;
use axum::extract::{Query, State};
use axum::routing::{get, post};
use axum::{Json, Router};
use mars_storage::AuditEntry;
use mars_storage::alerts::AlertRecord;
use serde::Deserialize;

/// The routes under `/api/v1`.
pub fn routes() -> Router<AppState> {
    Router::new()
        .route("/alerts", get(alerts))
        .route("/alerts/{id}/read", post(read))
        .route("/audit", get(audit))
}

/// `?unread=true` lists only unread alerts.
#[derive(Debug, Deserialize)]
pub struct AlertQuery {
    /// Only unread ones.
    #[serde(default)]
    pub unread: bool,
}

async fn alerts(
    State(state): State<AppState>,
    _who: SignedIn,
    q: Result<Query<AlertQuery>, axum::extract::rejection::QueryRejection>,
) -> Result<Json<Vec<AlertRecord>>, AppError> {
    let Query(q) = q.map_err(|e| AppError::BadRequest(e.body_text()))?;
    Ok(Json(state.store.alert_list(q.unread).await?))
}

async fn read(
    State(state): State<AppState>,
    who: SignedIn,
    ApiPath(id): ApiPath<i64>,
) -> Result<Json<serde_json::Value>, AppError> {
    if !state.store.mark_alert_read(id, &who.user.actor()).await? {
        return Err(AppError::NotFound(format!("alert {id} not found")));
    }
    Ok(Json(serde_json::json!({ "read": id })))
}

/// A page of the audit log.
#[derive(Debug, Deserialize)]
pub struct AuditQuery {
    /// Entries older than this id.
    #[serde(default)]
    pub before: Option<i64>,
    /// At most this many, up to 1000 (default 200).
    #[serde(default)]
    pub limit: Option<i64>,
}

async fn audit(
    State(state): State<AppState>,
    _who: SignedIn,
    q: Result<Query<AuditQuery>, axum::extract::rejection::QueryRejection>,
) -> Result<Json<Vec<AuditEntry>>, AppError> {
    let Query(q) = q.map_err(|e| AppError::BadRequest(e.body_text()))?;
    let limit = q.limit.unwrap_or(200).clamp(1, 1000);
    Ok(Json(state.store.audit_page(q.before, limit).await?))
}
