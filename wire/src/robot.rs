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

/// A pose on the floor: metres in the plan's floor frame (`mars_floor`),
/// heading in radians anticlockwise from its x axis.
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
