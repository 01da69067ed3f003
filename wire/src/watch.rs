//! Watches: a room looked at on a schedule by a fixed camera's snapshot
//! URL or by a robot sent to a viewpoint, each frame compared with the
//! last analysed one and the person followed across frames.

use crate::CameraPose;
use serde::{Deserialize, Serialize};

crate::names::named! {
    /// What looks at the room.
    pub enum WatchKind {
        /// A fixed camera's snapshot URL (an HTTP(S) JPEG).
        Camera => "camera",
        /// A robot sent to a stored viewpoint with an `observe` command.
        Robot => "robot",
    }
}

/// `POST /rooms/{id}/watches`: a camera's snapshot URL, or a robot and the
/// viewpoint it goes to. Creating a robot watch approves its route once:
/// its `observe` commands are queued without another approval.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[cfg_attr(feature = "openapi", schema(example = json!({
    "kind": "camera", "url": "http://homeassistant.local:8123/api/camera_proxy/camera.hall",
    "secret": "a long-lived access token", "every_s": 300, "night_every_s": 900, "night_hours": "22:00-07:00"})))]
#[serde(deny_unknown_fields)]
pub struct NewWatch {
    /// Camera or robot.
    pub kind: WatchKind,
    /// A camera's snapshot URL (http or https).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub url: Option<String>,
    /// The camera's user name: with it `secret` is a password (HTTP basic
    /// authentication), without it a bearer token.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub username: Option<String>,
    /// The camera's password or token: sealed at rest, never shown again.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub secret: Option<String>,
    /// The robot that looks.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub robot_id: Option<i64>,
    /// Where the robot's camera stands to look, in its map.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub viewpoint: Option<CameraPose>,
    /// Between looks, seconds (10 to 86,400).
    pub every_s: u32,
    /// Between looks during `night_hours`, seconds.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub night_every_s: Option<u32>,
    /// The night, local time: `22:00-07:00`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub night_hours: Option<String>,
}

/// A watch as the page shows it: never its secret.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct WatchView {
    /// Id.
    pub id: i64,
    /// The room it watches.
    pub room_id: i64,
    /// Camera or robot.
    pub kind: WatchKind,
    /// The camera's snapshot URL.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub url: Option<String>,
    /// The camera's user name.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub username: Option<String>,
    /// Whether a password or token is kept for it.
    pub has_secret: bool,
    /// The robot that looks.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub robot_id: Option<i64>,
    /// The robot's viewpoint.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub viewpoint: Option<CameraPose>,
    /// Between looks, seconds.
    pub every_s: u32,
    /// Between looks at night, seconds.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub night_every_s: Option<u32>,
    /// The night, local time.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub night_hours: Option<String>,
    /// Who made it (and, for a robot watch, approved its route), and when.
    pub created_by: String,
    /// Ms since the epoch.
    pub created_ms: i64,
    /// Its last look, ms since the epoch.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub last_run_ms: Option<i64>,
    /// Its next look, ms since the epoch.
    pub next_run_ms: i64,
    /// What the last look saw, or why it failed, in words.
    pub last_result: String,
    /// Looks that failed in a row.
    pub failures: u32,
    /// Frames looked at.
    pub frames: u64,
    /// Of them, unchanged since the last analysed one (no model ran).
    pub unchanged: u64,
    /// Of them, analysed.
    pub analysed: u64,
    /// Frames replaced by a newer one of the same viewpoint before they
    /// were analysed.
    pub superseded: u64,
    /// The last analysis of its frames.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub last_analysis_id: Option<i64>,
    /// The person followed across its frames, in words: `on the floor for
    /// 4 min 05 s (6 frames)`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub person: Option<String>,
}
