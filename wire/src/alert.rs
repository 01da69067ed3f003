//! Alerts as they cross the wire: an alert with its life (raised,
//! acknowledged, resolved), its timeline, its notifications and what
//! each one sent where, and the requests that move it along.

use crate::{AlertEventKind, AlertLevel, AlertState, ChannelKind, DeliveryStatus};
use serde::{Deserialize, Serialize};

/// `GET /alerts`: one alert. One alert is open at a time per dedupe key
/// (place, hazard family, person): analyses that see the same hazard again
/// update it (times seen, last seen, highest level) instead of adding copies.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct AlertRecord {
    /// Id.
    pub id: i64,
    /// When it was raised, milliseconds since the epoch.
    pub at_ms: i64,
    /// How urgent: the highest level it was seen at while open.
    pub level: AlertLevel,
    /// Where it is in its life.
    pub state: AlertState,
    /// The place, hazard and person it is about:
    /// `room:3/people`, `analysis:12/fire`, `robot:2/connection`.
    pub key: String,
    /// What it concerns: `analysis:3`, `command:7`, `robot:2`, `plan:plan-4`.
    #[cfg_attr(feature = "openapi", schema(value_type = String))]
    pub subject: crate::Subject,
    /// What happened, in words, with the rule and numbers behind it.
    pub message: String,
    /// The room, when it is about one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub room_id: Option<i64>,
    /// The hazard family (`people`, `fire`, ...), when it is about one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub family: Option<String>,
    /// How many times it was seen (analyses or events) while open.
    pub times_seen: i64,
    /// When it was last seen, milliseconds since the epoch.
    pub last_seen_ms: i64,
    /// The analysis that raised it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub first_analysis_id: Option<i64>,
    /// The latest analysis that saw it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub last_analysis_id: Option<i64>,
    /// Who took it on, when, and what they said.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub acknowledged: Option<Acknowledged>,
    /// Who or what ended it, when and why.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub resolved: Option<Resolution>,
    /// A person a watch follows: how long they have been on the floor or
    /// still, in words (`on the floor for 4 min 05 s (6 frames)`), as of
    /// the latest frame.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub watched: Option<String>,
    /// Rungs of the ladder climbed early: contacts told before their time
    /// because the person did not answer a robot's question.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub climbed: u32,
}

fn is_zero(n: &u32) -> bool {
    *n == 0
}

/// Who took an alert on.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct Acknowledged {
    /// Who: `user:anna`, or `link:anna` for a notification's link.
    pub by: String,
    /// When, milliseconds since the epoch.
    pub at_ms: i64,
    /// What they said.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub note: String,
}

/// How an alert ended.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct Resolution {
    /// Who or what: `user:anna`, `mars` for evidence.
    pub by: String,
    /// When, milliseconds since the epoch.
    pub at_ms: i64,
    /// Why, with the evidence: "fire checked and not seen in analysis 14".
    pub reason: String,
    /// The analysis that showed the hazard gone, when one did.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub analysis_id: Option<i64>,
}

/// One line of an alert's timeline.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct AlertEvent {
    /// When, milliseconds since the epoch.
    pub at_ms: i64,
    /// What happened.
    pub kind: AlertEventKind,
    /// Who or what did it.
    pub actor: String,
    /// The details, in words.
    pub detail: String,
}

/// One notification of an alert: to whom, through what, and what became of it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct Delivery {
    /// Id.
    pub id: i64,
    /// The channel's name in the configuration.
    pub channel: String,
    /// How it travels.
    pub kind: ChannelKind,
    /// The contact it is for, empty for a channel that gets every alert.
    pub contact: String,
    /// The same for every try of this notification: receivers drop repeats by it.
    pub idempotency_key: String,
    /// Where it is.
    pub status: DeliveryStatus,
    /// Tries so far.
    pub attempts: i64,
    /// The host it goes to (the only place it leaves this machine for).
    pub host: String,
    /// Bytes sent on the last try.
    pub bytes: i64,
    /// The last try's result, in words.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub last_result: String,
    /// When it was delivered, milliseconds since the epoch.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub delivered_ms: Option<i64>,
}

/// `GET /alerts/{id}`: an alert, its timeline and its notifications.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct AlertDetail {
    /// The alert.
    pub alert: AlertRecord,
    /// Its timeline, oldest first.
    pub events: Vec<AlertEvent>,
    /// Its notifications, oldest first.
    pub deliveries: Vec<Delivery>,
}

/// `GET /alerts?state=open&room=3`.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::IntoParams))]
#[cfg_attr(feature = "openapi", into_params(parameter_in = Query))]
pub struct AlertQuery {
    /// Only alerts in this state.
    #[serde(default)]
    pub state: Option<AlertState>,
    /// Only open and acknowledged alerts (not resolved).
    #[serde(default)]
    pub active: bool,
    /// Only alerts of this room.
    #[serde(default)]
    pub room: Option<i64>,
}

/// `POST /alerts/{id}/acknowledge`.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(deny_unknown_fields)]
pub struct AcknowledgeRequest {
    /// What the person taking it on says (at most 500 characters).
    #[serde(default)]
    pub note: String,
}

/// `POST /alerts/{id}/resolve`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(deny_unknown_fields)]
pub struct ResolveRequest {
    /// Why it is over (1 to 500 characters).
    pub reason: String,
}

/// The longest note or reason on an alert, characters.
pub const MAX_ALERT_TEXT_CHARS: usize = 500;

/// What a webhook receives: the alert as it is now, and why it was sent.
/// Signed: `X-Mars-Timestamp` (seconds since the epoch) and
/// `X-Mars-Signature: v1=HEX`, HEX being HMAC-SHA256 under the endpoint's
/// secret of `TIMESTAMP.BODY`; `Idempotency-Key` repeats `idempotency_key`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct AlertNotification {
    /// `mars.alert/1`.
    pub schema: String,
    /// The same for every try of this notification.
    pub idempotency_key: String,
    /// Why it was sent: `raised`, `rose`, `resent`, `escalated`,
    /// `acknowledged`, `resolved`.
    pub reason: String,
    /// The alert.
    pub alert: AlertRecord,
    /// The dashboard page of the alert, when the public address is configured.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub url: Option<String>,
    /// A link that acknowledges it (single use, expiring), for contacts.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub acknowledge_url: Option<String>,
    /// Only for a channel marked for thumbnails: the analysed photo, at
    /// most 320 px a side with every person pixelated, as a base64 JPEG.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub thumbnail_jpeg_base64: Option<String>,
}

/// The schema name of [`AlertNotification`].
pub const ALERT_NOTIFICATION_SCHEMA: &str = "mars.alert/1";

/// `GET /alerts/channels`: one channel and how it is doing.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct ChannelStatus {
    /// Its name in the configuration.
    pub name: String,
    /// How it travels.
    pub kind: ChannelKind,
    /// The host notifications through it go to.
    pub host: String,
    /// The contacts it reaches; empty for a channel that hears of every alert change.
    pub contacts: Vec<String>,
    /// MQTT: whether the broker connection is up.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub connected: Option<bool>,
    /// MQTT: why the connection is down, when it is.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub connection_error: String,
    /// The latest notification's status and result, if any was sent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub last: Option<Delivery>,
    /// Whether its latest finished notification was given up on.
    pub failing: bool,
    /// The latest test sent from the settings page, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub test: Option<ChannelTest>,
    /// Whether notifications through it carry a thumbnail.
    pub thumbnail: bool,
    /// A channel set on the dashboard: its settings without the secret,
    /// to change it; `None` for one of the config file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub page: Option<ChannelSettings>,
    /// Whether it holds a secret.
    pub has_secret: bool,
}

/// Longest message an [`AlertChange`] carries, characters.
pub const ALERT_CHANGE_MESSAGE_CHARS: usize = 200;

/// An alert as the live pages hear of it (`Change::Alert`): enough to
/// notify and count without fetching it.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct AlertChange {
    /// The alert.
    pub id: i64,
    /// Its level now.
    pub level: AlertLevel,
    /// Its state now.
    pub state: AlertState,
    /// Its dedupe key: place and hazard.
    pub key: String,
    /// The hazard family, when an analysis raised it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub family: Option<String>,
    /// Its message, cut to [`ALERT_CHANGE_MESSAGE_CHARS`].
    pub message: String,
}

impl AlertChange {
    /// The change of `a`.
    pub fn of(a: &AlertRecord) -> AlertChange {
        AlertChange {
            id: a.id,
            level: a.level,
            state: a.state,
            key: a.key.clone(),
            family: a.family.clone(),
            message: a.message.chars().take(ALERT_CHANGE_MESSAGE_CHARS).collect(),
        }
    }
}

/// `POST /alerts/channels`: a channel set on the dashboard, added or
/// replaced by name (administrators). The secret is written, never read
/// back: left out, a replaced channel keeps the one it has.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(deny_unknown_fields)]
pub struct ChannelSettings {
    /// Its name (1 to 100 characters), which contacts choose it by.
    pub name: String,
    /// How it travels.
    pub kind: ChannelKind,
    /// Where to: a webhook's or ntfy topic's http(s) URL, `mqtt://HOST:PORT`,
    /// or `smtp://`, `smtps://` or `smtp+starttls://HOST:PORT`.
    pub url: String,
    /// The broker's or mail server's user name.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub username: Option<String>,
    /// The webhook's signing secret, the ntfy token, or the password.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub secret: Option<String>,
    /// MQTT: the prefix of MARS's topics (default `mars`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub topic_prefix: Option<String>,
    /// MQTT: Home Assistant's discovery prefix (default `homeassistant`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub discovery_prefix: Option<String>,
    /// E-mail: the sender's address.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub from: Option<String>,
    /// E-mail: the recipient's address.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub to: Option<String>,
    /// Whether notifications carry a small photo with people pixelated.
    #[serde(default)]
    pub thumbnail: bool,
}

/// A contact: who is told, through which channels, from which level.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct ContactView {
    /// Their name: a caregiver's user name, or a name in the config file.
    pub name: String,
    /// The channels that reach them.
    pub channels: Vec<String>,
    /// The lowest level they are told of.
    pub min_level: AlertLevel,
    /// When warnings and info wait, local time (`22:00-07:00`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub quiet_hours: Option<String>,
    /// Whether a caregiver set it on the dashboard (else the config file).
    pub from_page: bool,
}

/// `POST /alerts/contacts/me`: how the signed-in caregiver is told.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(deny_unknown_fields)]
pub struct ContactSettings {
    /// The channels that reach them, by name (at least one).
    pub channels: Vec<String>,
    /// The lowest level they are told of (critical alerts always pass quiet hours).
    pub min_level: AlertLevel,
    /// When warnings and info wait, local time, `HH:MM-HH:MM`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub quiet_hours: Option<String>,
}

/// `POST /alerts/contacts/{name}/move`: one place earlier or later in the
/// order contacts are asked (administrators).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(deny_unknown_fields)]
pub struct ContactMove {
    /// `up`: asked earlier; `down`: later.
    pub direction: MoveDirection,
}

/// Which way a contact moves in the order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(rename_all = "snake_case")]
pub enum MoveDirection {
    /// Asked earlier.
    Up,
    /// Asked later.
    Down,
}

/// A channel a caregiver can choose.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct ChannelChoice {
    /// Its name.
    pub name: String,
    /// How it travels.
    pub kind: ChannelKind,
}

/// `GET /alerts/contacts/me`: the channels the signed-in caregiver can
/// choose, how they are told now, and their place in the order.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct MyContact {
    /// The usable channels.
    pub channels: Vec<ChannelChoice>,
    /// How they are told now, if they are a contact.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub contact: Option<ContactView>,
    /// Their place in the order contacts are asked, from 1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub position: Option<usize>,
    /// How many contacts there are.
    pub contacts: usize,
    /// The ladder: re-send, escalation and cooldown, in words.
    pub ladder: String,
}

/// `GET /alerts/channels`: every channel, the contacts in order, and what
/// in the configuration could not be used.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct ChannelsView {
    /// The usable channels.
    pub channels: Vec<ChannelStatus>,
    /// The contacts in the order they are asked.
    pub contacts: Vec<ContactView>,
    /// What could not be used, in words.
    pub problems: Vec<String>,
    /// The ladder: re-send, escalation and cooldown, in words.
    pub ladder: String,
}

/// `POST /alerts/channels/{name}/test`: what a test notification came to.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct ChannelTest {
    /// Whether the channel took it.
    pub ok: bool,
    /// The answer, or why there was none, in words.
    pub result: String,
    /// Where it went.
    pub host: String,
    /// Bytes sent.
    pub bytes: i64,
    /// When, milliseconds since the epoch.
    pub at_ms: i64,
    /// Who sent it.
    pub by: String,
}

/// `GET /analyses/{id}/alerts`: the alerts an analysis raised, saw last or
/// resolved, and what left the machine for them.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct AnalysisAlerts {
    /// The alerts.
    pub alerts: Vec<AlertRecord>,
    /// Their notifications that were tried: each one's host and size.
    pub sent: Vec<Delivery>,
}
