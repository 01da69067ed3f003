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
