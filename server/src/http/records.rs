//! What happened: `GET /api/v1/alerts[?unread=true]`,
//! `POST /api/v1/alerts/{id}/read`, `GET /api/v1/audit[?before=ID&limit=N]`.

use super::AppState;
use super::auth::SignedIn;
use super::error::AppError;
use super::json::ApiPath;
use super::openapi::{BadRequest, Forbidden, NotFound, Unauthorized};
use axum::Json;
use axum::extract::{Query, State};
use mars_wire::{AlertQuery, AlertRecord, AuditEntry, AuditQuery, MarkedRead};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

/// Largest audit page, bytes of text (about).
pub const MAX_AUDIT_PAGE_BYTES: usize = 256 * 1024;

/// The routes under `/api/v1`.
pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(alerts))
        .routes(routes!(read))
        .routes(routes!(audit))
}

/// Alerts, newest first.
#[utoipa::path(get, path = "/alerts", tag = "caregiver", security(("session" = [])), params(AlertQuery),
    responses((status = 200, description = "newest first", body = Vec<AlertRecord>),
        (status = 400, response = BadRequest), (status = 401, response = Unauthorized)))]
async fn alerts(
    State(state): State<AppState>,
    _who: SignedIn,
    q: Result<Query<AlertQuery>, axum::extract::rejection::QueryRejection>,
) -> Result<Json<Vec<AlertRecord>>, AppError> {
    let Query(q) = q.map_err(|e| AppError::BadRequest(e.body_text()))?;
    Ok(Json(state.store.alert_list(q.unread).await?))
}

/// Mark an alert read.
#[utoipa::path(post, path = "/alerts/{id}/read", tag = "caregiver", security(("session" = [], "csrf" = [])),
    params(("id" = i64, Path, description = "the alert")),
    responses((status = 200, description = "marked", body = MarkedRead),
        (status = 400, response = BadRequest), (status = 401, response = Unauthorized),
        (status = 403, response = Forbidden), (status = 404, response = NotFound)))]
async fn read(
    State(state): State<AppState>,
    who: SignedIn,
    ApiPath(id): ApiPath<i64>,
) -> Result<Json<MarkedRead>, AppError> {
    if !state.store.mark_alert_read(id, &who.user.actor()).await? {
        return Err(AppError::NotFound(format!("alert {id} not found")));
    }
    Ok(Json(MarkedRead { read: id }))
}

/// The audit log, newest first (?before=ID&limit=N, at most about 256 KiB a page): logins, approvals, rejections, leases, acks, stops.
#[utoipa::path(get, path = "/audit", tag = "caregiver", security(("session" = [])), params(AuditQuery),
    responses((status = 200, description = "newest first", body = Vec<AuditEntry>),
        (status = 400, response = BadRequest), (status = 401, response = Unauthorized)))]
async fn audit(
    State(state): State<AppState>,
    _who: SignedIn,
    q: Result<Query<AuditQuery>, axum::extract::rejection::QueryRejection>,
) -> Result<Json<Vec<AuditEntry>>, AppError> {
    let Query(q) = q.map_err(|e| AppError::BadRequest(e.body_text()))?;
    let limit = q.limit.unwrap_or(200).clamp(1, 1000);
    let mut page = state.store.audit_page(q.before, limit).await?;
    // Paged by size too: the entries that fit in MAX_AUDIT_PAGE_BYTES (at
    // least one); the next page starts before the last id given.
    let mut bytes = 0;
    let fit = page
        .iter()
        .take_while(|e| {
            bytes += e.actor.len() + e.action.len() + e.subject.len() + e.detail.len() + 64;
            bytes <= MAX_AUDIT_PAGE_BYTES
        })
        .count()
        .max(1);
    page.truncate(fit);
    Ok(Json(page))
}
