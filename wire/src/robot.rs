//! The robot API's bodies (`/api/v1/robot`): a leased command, heartbeats
//! and acks. A robot of an older build reads a command of a kind it does
//! not know as `CommandKind::Unknown` and skips it.

use crate::AckOutcome;
use mars_core::command::Command;
use serde::{Deserialize, Serialize};

/// `POST /robot/lease?wait_s=N`: how long to wait for a command.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::IntoParams))]
#[cfg_attr(feature = "openapi", into_params(parameter_in = Query))]
pub struct LeaseQuery {
    /// Seconds, at most 30; 0 answers at once.
    #[serde(default)]
    pub wait_s: u64,
}

/// A leased command as the robot receives it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct Lease {
    /// Queue id, for heartbeat and ack.
    pub id: i64,
    /// The plan it belongs to.
    pub plan_id: String,
    /// Which delivery this is, from 1.
    pub attempt: u32,
    /// Proof of the lease.
    pub lease_token: String,
    /// When the lease ends unless extended, ms since the epoch.
    pub lease_until_ms: i64,
    /// What to do (see the `Command` examples).
    #[cfg_attr(feature = "openapi", schema(value_type = Object))]
    pub command: Command,
}

/// `POST /robot/commands/{id}/heartbeat`: the lease it extends, and how
/// the command is going.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[cfg_attr(feature = "openapi", schema(example = json!({"lease_token": "c0ffee", "feedback": {
    "current_pose": {"x_m": 1.2, "y_m": 0.4, "yaw_rad": 1.57},
    "distance_remaining_m": 2.3, "estimated_time_remaining_s": 6.5, "number_of_recoveries": 0}})))]
#[serde(deny_unknown_fields)]
pub struct HeartbeatRequest {
    /// From the lease.
    pub lease_token: String,
    /// How the command is going, shaped like Nav2's NavigateToPose feedback.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub feedback: Option<Feedback>,
}

/// A pose on the floor: metres in the frame of the command's path
/// (`mars_floor`, or the map a robot's observation named), heading in
/// radians anticlockwise from its x axis.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(deny_unknown_fields)]
pub struct Pose2 {
    /// Metres.
    pub x_m: f64,
    /// Metres.
    pub y_m: f64,
    /// Radians.
    pub yaw_rad: f64,
}

/// How a running command is going (as Nav2's NavigateToPose feedback:
/// current pose, distance and time remaining, recoveries so far).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(deny_unknown_fields)]
pub struct Feedback {
    /// Where the robot is now.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub current_pose: Option<Pose2>,
    /// Path length left, metres.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub distance_remaining_m: Option<f64>,
    /// Time left, seconds.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub estimated_time_remaining_s: Option<f64>,
    /// Recovery behaviours run so far (backing up, spinning, clearing costmaps).
    #[serde(default)]
    pub number_of_recoveries: u32,
}

/// Most recoveries a feedback may report.
pub const MAX_RECOVERIES: u32 = 10_000;

impl Feedback {
    /// Why the feedback cannot be right, if it cannot: non-finite numbers,
    /// negative distance or time, a pose past 1 km, too many recoveries.
    pub fn invalid(&self) -> Option<String> {
        let finite = |v: f64, what: &str, min: f64| {
            (!(v.is_finite() && v >= min && v.abs() <= 1.0e3 * 3600.0))
                .then(|| format!("{what} must be a finite number of at least {min}"))
        };
        if let Some(p) = self.current_pose {
            for (v, what) in [(p.x_m, "current_pose.x_m"), (p.y_m, "current_pose.y_m")] {
                if !(v.is_finite() && v.abs() <= 1000.0) {
                    return Some(format!("{what} must be a finite number within 1000 m"));
                }
            }
            if !p.yaw_rad.is_finite() {
                return Some("current_pose.yaw_rad must be finite".into());
            }
        }
        if let Some(e) = self
            .distance_remaining_m
            .and_then(|d| finite(d, "distance_remaining_m", 0.0))
        {
            return Some(e);
        }
        if let Some(e) = self
            .estimated_time_remaining_s
            .and_then(|t| finite(t, "estimated_time_remaining_s", 0.0))
        {
            return Some(e);
        }
        (self.number_of_recoveries > MAX_RECOVERIES)
            .then(|| format!("number_of_recoveries is at most {MAX_RECOVERIES}"))
    }

    /// In words: "2.30 m to go, about 7 s, 1 recovery, at (1.20, 0.40) m".
    pub fn words(&self) -> String {
        let mut parts = Vec::new();
        if let Some(d) = self.distance_remaining_m {
            parts.push(format!("{d:.2} m to go"));
        }
        if let Some(t) = self.estimated_time_remaining_s {
            parts.push(format!("about {t:.0} s"));
        }
        parts.push(match self.number_of_recoveries {
            1 => "1 recovery".to_owned(),
            n => format!("{n} recoveries"),
        });
        if let Some(p) = self.current_pose {
            parts.push(format!("at ({:.2}, {:.2}) m", p.x_m, p.y_m));
        }
        parts.join(", ")
    }
}

/// A heartbeat's answer.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct LeaseExtended {
    /// When the lease now ends, ms since the epoch.
    pub lease_until_ms: i64,
}

/// `POST /robot/commands/{id}/ack`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(deny_unknown_fields)]
pub struct AckRequest {
    /// From the lease.
    pub lease_token: String,
    /// Succeeded or failed.
    pub outcome: AckOutcome,
    /// Why it failed (required then).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    /// For an `ask` command: what the person answered (`yes`, or their
    /// words); absent when nobody answered in time.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub answer: Option<String>,
}

crate::names::named! {
    /// Whether an ack was recorded now or had been before (acks repeat safely).
    pub enum Recorded {
        /// Recorded now.
        Now => "now",
        /// The same ack was recorded before; nothing changed.
        Before => "before",
    }
}

/// An ack's answer.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct AckAnswer {
    /// Now, or before.
    pub recorded: Recorded,
}

/// `POST /robot/state`: what the robot is doing, at least every
/// `report_within_s` seconds (30 by default, as VDA 5050 asks); a robot
/// that stops reporting shows "connection lost" and the caregiver is told.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[cfg_attr(feature = "openapi", schema(example = json!({"mode": "idle", "battery_pct": 87})))]
#[serde(deny_unknown_fields)]
pub struct StateReport {
    /// What it is doing; `offline` signs off (no "connection lost" follows).
    pub mode: crate::RobotMode,
    /// Battery charge, percent (0-100).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub battery_pct: Option<u8>,
}

/// The answer to a state report.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct StateAnswer {
    /// Report again within this many seconds.
    pub report_within_s: u64,
    /// Out of service: no command will be dispatched to it.
    pub out_of_service: bool,
    /// Under an emergency stop.
    pub stopped: bool,
}

/// Where the camera stood when it took a photo, in the robot's map (REP
/// 103: `x` forward, `y` left, `z` up; the floor at `z` = 0).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(deny_unknown_fields)]
pub struct CameraPose {
    /// Metres.
    pub x_m: f64,
    /// Metres.
    pub y_m: f64,
    /// Height above the floor, metres.
    pub z_m: f64,
    /// Heading, radians anticlockwise from the map's `x`.
    pub yaw_rad: f64,
    /// Tilt, radians; positive looks down (as REP 103's pitch).
    pub pitch_rad: f64,
}

/// The depth part of an observation: how it encodes depth, and its camera.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(deny_unknown_fields)]
pub struct ObservationDepth {
    /// The depth camera's 3x3 matrix, row by row: fx 0 cx 0 fy cy 0 0 1 (depth pixels).
    pub intrinsics: [f64; 9],
    /// mm (default) or sunrgbd (millimetres rotated right by 3 bits), in a 16-bit PNG.
    #[serde(default)]
    pub encoding: crate::DepthEncoding,
    /// Depth pixels per photo pixel, when the sizes differ.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scale: Option<f64>,
}

fn map_frame() -> String {
    "map".into()
}

/// `POST /robot/observations`, the `observation` part of the multipart
/// body: what the `photo` part (and the optional `depth` part) show, and
/// from where. The robot is the token's; a robot files only as itself.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[cfg_attr(feature = "openapi", schema(example = json!({
    "room_id": 1, "captured_ms": 1_765_000_000_000_i64, "frame_id": "map",
    "camera": {"x_m": 2.0, "y_m": 1.0, "z_m": 1.0, "yaw_rad": 0.0, "pitch_rad": 0.44},
    "robot": {"x_m": 1.8, "y_m": 1.0, "yaw_rad": 0.0},
    "depth": {"intrinsics": [300, 0, 160, 0, 300, 120, 0, 0, 1], "encoding": "mm"}})))]
#[serde(deny_unknown_fields)]
pub struct Observation {
    /// The room it shows (an id of `/api/v1/rooms`), when the robot knows it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub room_id: Option<i64>,
    /// The watch whose `observe` command it answers: the frame is compared
    /// with the watch's last analysed one and its person followed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub watch_id: Option<i64>,
    /// When the camera captured it, ms since the epoch: not in the future,
    /// and not older than the server's plan age limit.
    pub captured_ms: i64,
    /// The map frame the poses are in, and the robot's commands will be.
    #[serde(default = "map_frame")]
    pub frame_id: String,
    /// The camera's pose in the map.
    pub camera: CameraPose,
    /// The robot's own pose in the map.
    pub robot: Pose2,
    /// The photo camera's matrix (pixels), for a photo without depth: its
    /// field of view.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub intrinsics: Option<[f64; 9]>,
    /// The `depth` part's encoding and camera; required with a `depth` part.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub depth: Option<ObservationDepth>,
}

/// A watch's frame that changed (202): queued for analysis, its analysis
/// on the room's card and in `GET /analyses` once a worker has made it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct ObservationQueued {
    /// The analysis job.
    pub job_id: i64,
    /// Frames of the viewpoint still waiting that it replaced.
    pub superseded: u64,
}

/// What became of an observation: an analysis like an upload's, its draft
/// plan waiting for a caregiver's approval.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct ObservationAnswer {
    /// The analysis.
    pub analysis_id: i64,
    /// Its draft plan, when the loop proposed one: it waits for approval.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plan_id: Option<String>,
    /// Risks found.
    pub risks: u32,
    /// High risks found (each raised a caregiver alert).
    pub high_risks: u32,
    /// For a watch's frame: it did not change since the last analysed one,
    /// so no model ran and `analysis_id` is that analysis.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub unchanged: bool,
    /// What MARS could not check and the plan rests on (hazard families it
    /// has no eyes for, a person whose state is unknown): none found is
    /// not safe; they wait for the caregiver.
    pub unresolved: u32,
}
