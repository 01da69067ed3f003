//! The caregiver API's answers as the dashboard reads them. Fields the
//! dashboard does not show are ignored, so the API may grow.

use mars_core::pipeline::Report;
use mars_core::planning::action::Plan;
pub use mars_wire::{AlertLevel, CommandStatus, PlanStatus, ProfileKind, Role};
use serde::{Deserialize, Serialize};

/// `GET /api/v1/auth/me`: who is signed in.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Me {
    /// User name.
    pub username: String,
    /// What they may do.
    pub roles: Vec<Role>,
    /// Echoed in `X-CSRF-Token` (and the forms' `csrf` field) on every change.
    pub csrf_token: String,
}

impl Me {
    /// Whether the user holds `role`.
    pub fn has(&self, role: Role) -> bool {
        self.roles.contains(&role)
    }
}

/// `GET /api/v1/status`: what the server can do and where data goes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Status {
    /// Whether perception's models are loaded.
    pub perception: bool,
    /// Where they came from, or why they are missing.
    pub models: String,
    /// "nothing leaves this machine", or where photos are sent.
    pub privacy: String,
}

impl Status {
    /// Whether photos or scene data leave this machine.
    pub fn leaves_machine(&self) -> bool {
        self.privacy != "nothing leaves this machine"
    }
}

/// A line of `GET /api/v1/analyses`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AnalysisSummary {
    /// Id.
    pub id: i64,
    /// When, ms since the epoch.
    pub created_ms: i64,
    /// The photo's hash, when it came from one.
    pub photo_hash: Option<String>,
    /// Its plan's id and status.
    pub plan: Option<(String, PlanStatus)>,
    /// The room type of its scene.
    pub room: String,
}

/// A command of an approved plan, as the queue holds it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CommandState {
    /// Position in the plan, from 0.
    pub seq: u32,
    /// Where it is in the queue.
    pub status: CommandStatus,
    /// Deliveries so far.
    pub attempts: u32,
}

/// A plan and its decision (`GET /api/v1/plans/{id}` adds its commands).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanRecord {
    /// `plan-<analysis id>`.
    pub id: String,
    /// The analysis that proposed it.
    pub analysis_id: i64,
    /// Where it is in its life.
    pub status: PlanStatus,
    /// The robot it was approved for.
    pub robot_id: Option<i64>,
    /// Who decided.
    pub decided_by: Option<String>,
    /// The caregiver's comment.
    pub comment: Option<String>,
    /// The plan itself.
    pub plan: Plan,
    /// The queue's commands, once approved.
    #[serde(default)]
    pub commands: Vec<CommandState>,
}

/// `GET /api/v1/analyses/{id}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Analysis {
    /// Id.
    pub id: i64,
    /// When, ms since the epoch.
    pub created_ms: i64,
    /// Who ran it.
    pub created_by: String,
    /// The photo's hash.
    pub photo_hash: Option<String>,
    /// The depth map's hash.
    pub depth_hash: Option<String>,
    /// Person profile version used.
    pub profile_version_id: i64,
    /// Scene, risks, every iteration.
    pub report: Report,
    /// Its proposed plan.
    pub plan: Option<PlanRecord>,
}

/// `GET /api/v1/robots`: a robot and its queue.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Robot {
    /// Id.
    pub id: i64,
    /// Name.
    pub name: String,
    /// Its robot profile (capabilities).
    pub profile_id: Option<i64>,
    /// When an emergency stop began, ms since the epoch.
    pub stopped_ms: Option<i64>,
    /// Commands waiting.
    pub queued: i64,
    /// Commands leased now.
    pub leased: i64,
    /// Commands done.
    pub done: i64,
    /// Commands failed.
    pub failed: i64,
}

/// `POST /api/v1/robots`: the token, shown this once.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Registered {
    /// Id.
    pub id: i64,
    /// Name.
    pub name: String,
    /// Bearer token for the robot API.
    pub token: String,
}

/// `GET /api/v1/alerts`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AlertRecord {
    /// Id.
    pub id: i64,
    /// When, ms since the epoch.
    pub at_ms: i64,
    /// How urgent.
    pub level: AlertLevel,
    /// `analysis:3`, `command:7`, `robot:2`.
    pub subject: String,
    /// What happened.
    pub message: String,
    /// Marked read.
    pub read: bool,
}

/// `GET /api/v1/audit`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AuditEntry {
    /// Id, increasing.
    pub id: i64,
    /// When, ms since the epoch.
    pub at_ms: i64,
    /// `user:NAME`, `robot:ID`, `system`.
    pub actor: String,
    /// What was done.
    pub action: String,
    /// To what.
    pub subject: String,
    /// Details.
    pub detail: String,
}

/// `GET /api/v1/profiles`: the latest version of each profile.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProfileVersion {
    /// This version's id.
    pub version_id: i64,
    /// The profile.
    pub profile_id: i64,
    /// Its name.
    pub name: String,
    /// Person or robot.
    pub kind: ProfileKind,
    /// 1, 2, ...
    pub version: i64,
    /// The thresholds or capabilities, as JSON.
    pub body: serde_json::Value,
}

/// The person profiles of a list, the preset named `default` first (what
/// an upload uses unless the caregiver picks another).
pub fn person_profiles(list: &[ProfileVersion]) -> Vec<ProfileVersion> {
    let mut persons: Vec<ProfileVersion> = list
        .iter()
        .filter(|p| p.kind == ProfileKind::Person)
        .cloned()
        .collect();
    persons.sort_by_key(|p| p.name != "default");
    persons
}

/// A time in ms since the epoch as `YYYY-MM-DD HH:MM:SS` UTC.
pub fn utc(ms: i64) -> String {
    let s = ms.div_euclid(1000);
    let (days, rem) = (s.div_euclid(86_400), s.rem_euclid(86_400));
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02} {:02}:{:02}:{:02}",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn times_are_utc_dates() {
        assert_eq!(utc(0), "1970-01-01 00:00:00");
        assert_eq!(utc(1_781_000_000_000), "2026-06-09 10:13:20");
        assert_eq!(utc(951_782_400_000), "2000-02-29 00:00:00");
    }
}
