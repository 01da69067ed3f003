//! The alert settings people change on the dashboard:
//! `POST /api/v1/alerts/channels` and `POST /api/v1/alerts/channels/{name}/remove`
//! (administrators), `GET`/`POST /api/v1/alerts/contacts/me` and
//! `POST /api/v1/alerts/contacts/me/remove` (each caregiver for themself),
//! `POST /api/v1/alerts/contacts/{name}/move` (administrators). The checks
//! and the storing are the alerting service's; every change is audited and
//! heard by the other instances.

use super::auth::SignedIn;
use super::json::{ApiJson, ApiPath};
use super::openapi::{BadRequest, Conflict, Forbidden, Invalid, NotFound, Unauthorized};
use crate::alerting::Dispatcher;
use crate::alerting::settings::SettingsError;
use crate::error::AppError;
use crate::state::AppState;
use axum::Json;
use axum::extract::State;
use mars_wire::{
    ChannelSettings, ChannelsView, ContactMove, ContactSettings, MoveDirection, MyContact,
};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

impl From<SettingsError> for AppError {
    fn from(e: SettingsError) -> Self {
        match e {
            SettingsError::Invalid(_) => AppError::Unprocessable(e.to_string()),
            SettingsError::FileChannel(_) => AppError::Conflict(e.to_string()),
            SettingsError::NotFound(_) => AppError::NotFound(e.to_string()),
            SettingsError::Store(s) => s.into(),
        }
    }
}

fn dispatcher(state: &AppState) -> Result<&Dispatcher, AppError> {
    // A process that sends no alerts has no alert settings to change.
    state.alerting.as_ref().ok_or_else(|| {
        AppError::Conflict("alerts are not sent from this process (no dispatcher runs here)".into())
    })
}

/// Tells this instance's pages and the other instances that the settings changed.
fn changed(state: &AppState) {
    state.changes.publish(mars_wire::Change::AlertSettings);
}

/// Add a channel, or change one set on the dashboard (administrators). Its secret is sealed at rest and never shown again; left out, a change keeps the channel's secret.
#[utoipa::path(post, path = "/alerts/channels", tag = "caregiver", security(("session" = [], "csrf" = [])),
    request_body = ChannelSettings,
    responses((status = 200, description = "saved and in force: every channel now", body = ChannelsView),
        (status = 400, response = BadRequest), (status = 401, response = Unauthorized),
        (status = 403, response = Forbidden), (status = 409, response = Conflict),
        (status = 422, response = Invalid)))]
async fn put_channel(
    State(state): State<AppState>,
    who: SignedIn,
    ApiJson(body): ApiJson<ChannelSettings>,
) -> Result<Json<ChannelsView>, AppError> {
    let admin = &who.user;
    let v = dispatcher(&state)?
        .put_channel(&body, &admin.actor())
        .await?;
    changed(&state);
    Ok(Json(v))
}

/// Remove a channel set on the dashboard (administrators); one of the configuration file stays.
#[utoipa::path(post, path = "/alerts/channels/{name}/remove", tag = "caregiver", security(("session" = [], "csrf" = [])),
    params(("name" = String, Path, description = "the channel's name")),
    responses((status = 204, description = "removed"),
        (status = 401, response = Unauthorized), (status = 403, response = Forbidden),
        (status = 404, response = NotFound), (status = 409, response = Conflict)))]
async fn remove_channel(
    State(state): State<AppState>,
    who: SignedIn,
    ApiPath(name): ApiPath<String>,
) -> Result<axum::http::StatusCode, AppError> {
    let admin = &who.user;
    dispatcher(&state)?
        .remove_channel(&name, &admin.actor())
        .await?;
    changed(&state);
    Ok(axum::http::StatusCode::NO_CONTENT)
}

/// The channels the signed-in person can choose, how they are told now, and their place in the order contacts are asked.
#[utoipa::path(get, path = "/alerts/contacts/me", tag = "caregiver", security(("session" = [])),
    responses((status = 200, description = "their choices", body = MyContact),
        (status = 401, response = Unauthorized)))]
async fn my_contact(
    State(state): State<AppState>,
    who: SignedIn,
) -> Result<Json<MyContact>, AppError> {
    Ok(Json(match &state.alerting {
        Some(d) => d.my_contact(&who.user.username),
        None => MyContact {
            ladder: "alerts are not sent from this process (no dispatcher runs here)".into(),
            ..MyContact::default()
        },
    }))
}

/// Choose how MARS reaches the signed-in person: channels, the lowest level, quiet hours (critical alerts pass them). A new contact is asked after the others.
#[utoipa::path(post, path = "/alerts/contacts/me", tag = "caregiver", security(("session" = [], "csrf" = [])),
    request_body = ContactSettings,
    responses((status = 200, description = "saved and in force", body = MyContact),
        (status = 400, response = BadRequest), (status = 401, response = Unauthorized),
        (status = 409, response = Conflict), (status = 422, response = Invalid)))]
async fn set_contact(
    State(state): State<AppState>,
    who: SignedIn,
    ApiJson(body): ApiJson<ContactSettings>,
) -> Result<Json<MyContact>, AppError> {
    let v = dispatcher(&state)?
        .set_contact(&who.user.username, &body, &who.user.actor())
        .await?;
    changed(&state);
    Ok(Json(v))
}

/// Stop being told outside the dashboard.
#[utoipa::path(post, path = "/alerts/contacts/me/remove", tag = "caregiver", security(("session" = [], "csrf" = [])),
    responses((status = 204, description = "no longer a contact"),
        (status = 401, response = Unauthorized), (status = 404, response = NotFound),
        (status = 409, response = Conflict)))]
async fn remove_contact(
    State(state): State<AppState>,
    who: SignedIn,
) -> Result<axum::http::StatusCode, AppError> {
    dispatcher(&state)?
        .remove_contact(&who.user.username, &who.user.actor())
        .await?;
    changed(&state);
    Ok(axum::http::StatusCode::NO_CONTENT)
}

/// Ask a contact set on the dashboard one place earlier or later (administrators); the configuration file's contacts are asked first.
#[utoipa::path(post, path = "/alerts/contacts/{name}/move", tag = "caregiver", security(("session" = [], "csrf" = [])),
    params(("name" = String, Path, description = "the contact's user name")), request_body = ContactMove,
    responses((status = 200, description = "moved (or already first or last): every channel and contact now", body = ChannelsView),
        (status = 400, response = BadRequest), (status = 401, response = Unauthorized),
        (status = 403, response = Forbidden), (status = 404, response = NotFound),
        (status = 409, response = Conflict)))]
async fn move_contact(
    State(state): State<AppState>,
    who: SignedIn,
    ApiPath(name): ApiPath<String>,
    ApiJson(body): ApiJson<ContactMove>,
) -> Result<Json<ChannelsView>, AppError> {
    let admin = &who.user;
    let v = dispatcher(&state)?
        .move_contact(&name, body.direction == MoveDirection::Up, &admin.actor())
        .await?;
    changed(&state);
    Ok(Json(v))
}

/// The routes under `/api/v1`.
pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(put_channel))
        .routes(routes!(remove_channel))
        .routes(routes!(my_contact, set_contact))
        .routes(routes!(remove_contact))
        .routes(routes!(move_contact))
}
