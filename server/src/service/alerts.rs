//! Answering alerts: taking one on and ending one by hand, with the limits
//! on what a person writes and the change everyone's page hears of; the
//! alert channels as this process sees them, and a test notification.
//! Raising, escalating and notifying are the dispatcher's
//! (`crate::alerting`).

use crate::error::AppError;
use crate::state::AppState;
use mars_wire::MAX_ALERT_TEXT_CHARS;
use mars_wire::{Actor, AlertChange, AlertRecord, Change, ChannelTest, ChannelsView};

/// Refused unless `s` is at most [`MAX_ALERT_TEXT_CHARS`] characters and,
/// when `required`, not blank.
fn text_ok(what: &str, s: &str, required: bool) -> Result<(), AppError> {
    let n = s.chars().count();
    if n > MAX_ALERT_TEXT_CHARS || (required && s.trim().is_empty()) {
        return Err(AppError::Unprocessable(format!(
            "{what} must be {} to {MAX_ALERT_TEXT_CHARS} characters",
            u8::from(required)
        )));
    }
    Ok(())
}

/// Tells every open page that `a` changed.
fn announce(state: &AppState, a: &AlertRecord) {
    state.changes.publish(Change::Alert {
        alert: Some(AlertChange::of(a)),
    });
}

/// `actor` takes alert `id` on, with an optional note: re-sends and
/// escalation stop. Taking it on twice keeps the first.
pub async fn acknowledge(
    state: &AppState,
    id: i64,
    actor: &Actor,
    note: &str,
) -> Result<AlertRecord, AppError> {
    text_ok("the note", note, false)?;
    let a = state
        .store
        .alerts()
        .acknowledge_alert(id, actor, note.trim())
        .await?;
    announce(state, &a);
    Ok(a)
}

/// `actor` ends alert `id` by hand, for `reason` (required).
pub async fn resolve(
    state: &AppState,
    id: i64,
    actor: &Actor,
    reason: &str,
) -> Result<AlertRecord, AppError> {
    text_ok("the reason", reason, true)?;
    let a = state
        .store
        .alerts()
        .resolve_alert(id, actor, reason.trim())
        .await?;
    announce(state, &a);
    Ok(a)
}

/// The alert channels and contacts and how each is doing; when no
/// dispatcher runs in this process, only that.
pub async fn channels(state: &AppState) -> Result<ChannelsView, AppError> {
    Ok(match &state.alerting {
        Some(d) => d.status().await?,
        None => ChannelsView {
            problems: vec![
                "alerts are not sent from this process (no dispatcher runs here)".into(),
            ],
            ..ChannelsView::default()
        },
    })
}

/// A test notification through channel `name` now, sent by `actor`, and
/// what it came to; none when there is no such channel here.
pub async fn test_channel(
    state: &AppState,
    name: &str,
    actor: &Actor,
) -> Result<Option<ChannelTest>, AppError> {
    match &state.alerting {
        Some(d) => Ok(d.send_test(name, actor).await?),
        None => Ok(None),
    }
}
