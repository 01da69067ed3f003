//! Acknowledge from anywhere: `GET /ack/{token}` shows the alert a
//! notification's link is for and a button; `POST /ack/{token}` (that
//! button, or ntfy's Acknowledge action) acknowledges it in the contact's
//! name. The token is single use and expires; only its SHA-256 is kept.
//! Both are in the audit log. No session is needed: the token is the proof.

use crate::error::AppError;
use crate::state::AppState;
use axum::Router;
use axum::extract::{Path, State};
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use mars_storage::alerts::AlertError;

/// The routes.
pub fn routes() -> Router<AppState> {
    Router::new().route("/ack/{token}", get(confirm).post(acknowledge))
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
        .replace('\'', "&#39;")
}

fn page(status: StatusCode, title: &str, body: &str) -> Response {
    let html = format!(
        "<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\"><meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\
         <title>{t} - MARS</title><link rel=\"stylesheet\" href=\"/pkg/mars.css\"></head>\
         <body><main><h1>{t}</h1>{body}</main></body></html>",
        t = escape(title)
    );
    (
        status,
        [(header::CONTENT_TYPE, "text/html; charset=utf-8")],
        html,
    )
        .into_response()
}

fn well_formed(token: &str) -> bool {
    token.len() == 64 && token.bytes().all(|b| b.is_ascii_hexdigit())
}

fn refused(e: AlertError) -> Response {
    match e {
        AlertError::Link(why) => page(
            StatusCode::NOT_FOUND,
            "Link not valid",
            &format!(
                "<p>This link is {}. Open the dashboard to see the alert.</p>",
                escape(why)
            ),
        ),
        AlertError::Resolved { id, by, reason } => page(
            StatusCode::CONFLICT,
            "Alert already resolved",
            &format!(
                "<p>Alert {id} was resolved by {}: {}</p>",
                escape(&by),
                escape(&reason)
            ),
        ),
        other => AppError::from(other).into_response(),
    }
}

async fn confirm(State(state): State<AppState>, Path(token): Path<String>) -> Response {
    if !well_formed(&token) {
        return refused(AlertError::Link("unknown"));
    }
    let hash = crate::alerting::token_hash(&token);
    match state
        .store
        .alerts()
        .ack_link(&hash, mars_storage::now_ms())
        .await
    {
        Ok((alert, contact)) => {
            if let Err(e) = state
                .store
                .audit(
                    &mars_wire::Actor::from(format!("link:{contact}")),
                    "ack_link_opened",
                    &mars_wire::Subject::Alert(alert.id),
                    "",
                )
                .await
            {
                return AppError::from(e).into_response();
            }
            page(
                StatusCode::OK,
                "Acknowledge this alert?",
                &format!(
                    "<p><strong>{}</strong>: {}</p><p>Acknowledging tells everyone that {} is taking care of it, and stops the reminders.</p>\
                     <form method=\"post\" action=\"/ack/{token}\"><button type=\"submit\">Acknowledge as {}</button></form>",
                    escape(alert.level.as_str()),
                    escape(&alert.message),
                    escape(&contact),
                    escape(&contact),
                ),
            )
        }
        Err(e) => refused(e),
    }
}

async fn acknowledge(State(state): State<AppState>, Path(token): Path<String>) -> Response {
    if !well_formed(&token) {
        return refused(AlertError::Link("unknown"));
    }
    let hash = crate::alerting::token_hash(&token);
    match state
        .store
        .alerts()
        .ack_by_link(&hash, mars_storage::now_ms())
        .await
    {
        Ok(alert) => {
            state.changes.publish(mars_wire::Change::Alert {
                alert: Some(mars_wire::AlertChange::of(&alert)),
            });
            let by = alert
                .acknowledged
                .as_ref()
                .map(|a| a.by.clone())
                .unwrap_or_default();
            page(
                StatusCode::OK,
                "Alert acknowledged",
                &format!(
                    "<p>Alert {} is taken on by {}. Reminders stop.</p>",
                    alert.id,
                    escape(&by)
                ),
            )
        }
        Err(e) => refused(e),
    }
}
