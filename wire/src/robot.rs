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

/// `POST /robot/commands/{id}/heartbeat`: the lease it extends.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(deny_unknown_fields)]
pub struct HeartbeatRequest {
    /// From the lease.
    pub lease_token: String,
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
