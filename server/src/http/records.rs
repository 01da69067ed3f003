//! What happened and who answers it: `GET /api/v1/alerts[?state=&active=&room=]`,
//! `GET /api/v1/alerts/{id}` (its timeline and notifications),
//! `POST /api/v1/alerts/{id}/acknowledge`, `POST /api/v1/alerts/{id}/resolve`,
//! `GET /api/v1/audit[?before=ID&limit=N]`.

use super::auth::SignedIn;
use super::json::{ApiJson, ApiPath};
use super::openapi::{BadRequest, Conflict, Forbidden, Invalid, NotFound, Unauthorized};
use crate::error::AppError;
use crate::service::alerts;
use crate::state::AppState;
use axum::Json;
use axum::extract::{Query, State};
use mars_storage::alerts::AlertError;
use mars_wire::{
    AcknowledgeRequest, AlertDetail, AlertQuery, AlertRecord, AnalysisAlerts, AuditEntry,
    AuditQuery, ChannelTest, ChannelsView, ResolveRequest,
};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

/// The alerts an analysis raised, saw last or resolved, and every notification of theirs that left the machine (its host and size).
#[utoipa::path(get, path = "/analyses/{id}/alerts", tag = "caregiver", security(("session" = [])),
    params(("id" = i64, Path, description = "the analysis")),
    responses((status = 200, description = "its alerts and what left the machine for them", body = AnalysisAlerts),
        (status = 400, response = BadRequest), (status = 401, response = Unauthorized)))]
async fn analysis_alerts(
    State(state): State<AppState>,
    _who: SignedIn,
    ApiPath(id): ApiPath<i64>,
) -> Result<Json<AnalysisAlerts>, AppError> {
    let (alerts, sent) = state.store.alerts().analysis_alerts(id).await?;
    Ok(Json(AnalysisAlerts { alerts, sent }))
}

/// The alert channels, how each is doing, the contacts in order, and what in the settings could not be used (administrators).
#[utoipa::path(get, path = "/alerts/channels", tag = "caregiver", security(("session" = [])),
    responses((status = 200, description = "the channels", body = ChannelsView),
        (status = 401, response = Unauthorized), (status = 403, response = Forbidden)))]
async fn channels(
    State(state): State<AppState>,
    _who: SignedIn,
) -> Result<Json<ChannelsView>, AppError> {
    Ok(Json(alerts::channels(&state).await?))
}

/// Send a test notification through a channel now and say what it came to (administrators).
#[utoipa::path(post, path = "/alerts/channels/{name}/test", tag = "caregiver", security(("session" = [], "csrf" = [])),
    params(("name" = String, Path, description = "the channel's name")),
    responses((status = 200, description = "tried: ok says whether the channel took it", body = ChannelTest),
        (status = 401, response = Unauthorized), (status = 403, response = Forbidden), (status = 404, response = NotFound)))]
async fn test_channel(
    State(state): State<AppState>,
    who: SignedIn,
    ApiPath(name): ApiPath<String>,
) -> Result<Json<ChannelTest>, AppError> {
    let admin = &who.user;
    alerts::test_channel(&state, &name, &admin.actor())
        .await?
        .map(Json)
        .ok_or_else(|| AppError::NotFound(format!("no alert channel is named {name:?}")))
}

/// Largest audit page, bytes of text (about).
pub const MAX_AUDIT_PAGE_BYTES: usize = 256 * 1024;

/// The routes under `/api/v1`.
pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(alerts))
        .routes(routes!(alert))
        .routes(routes!(acknowledge))
        .routes(routes!(resolve))
        .routes(routes!(channels))
        .routes(routes!(analysis_alerts))
        .routes(routes!(test_channel))
        .routes(routes!(audit))
}

impl From<AlertError> for AppError {
    fn from(e: AlertError) -> Self {
        match e {
            AlertError::NotFound(_) => AppError::NotFound(e.to_string()),
            AlertError::Resolved { .. } => AppError::Conflict(e.to_string()),
            AlertError::Link(_) => AppError::NotFound(e.to_string()),
            AlertError::Store(s) => s.into(),
        }
    }
}

/// Alerts, newest first (at most 500).
#[utoipa::path(get, path = "/alerts", tag = "caregiver", security(("session" = [])), params(AlertQuery),
    responses((status = 200, description = "newest first", body = Vec<AlertRecord>),
        (status = 400, response = BadRequest), (status = 401, response = Unauthorized)))]
async fn alerts(
    State(state): State<AppState>,
    _who: SignedIn,
    q: Result<Query<AlertQuery>, axum::extract::rejection::QueryRejection>,
) -> Result<Json<Vec<AlertRecord>>, AppError> {
    let Query(q) = q.map_err(|e| AppError::BadRequest(e.body_text()))?;
    Ok(Json(state.store.alerts().alert_list(&q).await?))
}

/// One alert with its timeline (raised, seen again, each notification and its result, acknowledged, resolved).
#[utoipa::path(get, path = "/alerts/{id}", tag = "caregiver", security(("session" = [])),
    params(("id" = i64, Path, description = "the alert")),
    responses((status = 200, description = "the alert, its timeline and its notifications", body = AlertDetail),
        (status = 400, response = BadRequest), (status = 401, response = Unauthorized), (status = 404, response = NotFound)))]
async fn alert(
    State(state): State<AppState>,
    _who: SignedIn,
    ApiPath(id): ApiPath<i64>,
) -> Result<Json<AlertDetail>, AppError> {
    state
        .store
        .alerts()
        .alert_detail(id)
        .await?
        .map(Json)
        .ok_or_else(|| AppError::NotFound(format!("alert {id} not found")))
}

/// Take an alert on: re-sends and escalation stop, and everyone sees who. Acknowledging twice keeps the first.
#[utoipa::path(post, path = "/alerts/{id}/acknowledge", tag = "caregiver", security(("session" = [], "csrf" = [])),
    params(("id" = i64, Path, description = "the alert")), request_body = AcknowledgeRequest,
    responses((status = 200, description = "acknowledged", body = AlertRecord),
        (status = 400, response = BadRequest), (status = 401, response = Unauthorized),
        (status = 403, response = Forbidden), (status = 404, response = NotFound),
        (status = 409, response = Conflict), (status = 422, response = Invalid)))]
async fn acknowledge(
    State(state): State<AppState>,
    who: SignedIn,
    ApiPath(id): ApiPath<i64>,
    body: axum::body::Bytes,
) -> Result<Json<AlertRecord>, AppError> {
    // The body is optional: an empty one takes the alert on without a note.
    let note = if body.iter().all(u8::is_ascii_whitespace) {
        String::new()
    } else {
        serde_json::from_slice::<AcknowledgeRequest>(&body)
            .map_err(|e| AppError::BadRequest(format!("unreadable request body: {e}")))?
            .note
    };
    Ok(Json(
        alerts::acknowledge(&state, id, &who.user.actor(), &note).await?,
    ))
}

/// End an alert by hand, with the reason.
#[utoipa::path(post, path = "/alerts/{id}/resolve", tag = "caregiver", security(("session" = [], "csrf" = [])),
    params(("id" = i64, Path, description = "the alert")), request_body = ResolveRequest,
    responses((status = 200, description = "resolved", body = AlertRecord),
        (status = 400, response = BadRequest), (status = 401, response = Unauthorized),
        (status = 403, response = Forbidden), (status = 404, response = NotFound),
        (status = 409, response = Conflict), (status = 422, response = Invalid)))]
async fn resolve(
    State(state): State<AppState>,
    who: SignedIn,
    ApiPath(id): ApiPath<i64>,
    ApiJson(body): ApiJson<ResolveRequest>,
) -> Result<Json<AlertRecord>, AppError> {
    Ok(Json(
        alerts::resolve(&state, id, &who.user.actor(), &body.reason).await?,
    ))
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
            bytes += e.actor.to_string().len()
                + e.action.len()
                + e.subject.to_string().len()
                + e.detail.len()
                + 64;
            bytes <= MAX_AUDIT_PAGE_BYTES
        })
        .count()
        .max(1);
    page.truncate(fit);
    Ok(Json(page))
}
