//! The caregiver API's bodies: what `/api/v1` answers and what it takes.
//! Times are ms since the epoch; ids are the database's.

use crate::{AgentBackends, Named};
use crate::{CommandStatus, DepthEncoding, PlanStatus, ProfileKind, Role};
use mars_core::planning::action::Plan;
use mars_core::{Report, RobotProfile, UserProfile};
use serde::{Deserialize, Serialize};

/// Every error answer: `{"error": "..."}`, in words a caregiver can act on.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct ErrorBody {
    /// What went wrong and what to do.
    pub error: String,
}

/// `POST /auth/login`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(deny_unknown_fields)]
pub struct LoginRequest {
    /// User name.
    pub username: String,
    /// Password.
    pub password: String,
}

/// Who is signed in, and the token to echo on changes (`/auth/login`, `/auth/me`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct SessionInfo {
    /// The user.
    pub username: String,
    /// Their roles.
    pub roles: Vec<Role>,
    /// Send in `X-CSRF-Token` on every POST, PUT and DELETE.
    pub csrf_token: String,
    /// Whether they may acknowledge alerts: caregivers and administrators
    /// always, viewers where the administrator allows it.
    #[serde(default)]
    pub may_acknowledge: bool,
    /// Whether they may answer an analysis's coverage questions: caregivers
    /// always, viewers where the administrator allows it.
    #[serde(default)]
    pub may_answer: bool,
}

impl SessionInfo {
    /// Whether the user holds `role`.
    pub fn has(&self, role: Role) -> bool {
        self.roles.contains(&role)
    }
}

/// `POST /auth/logout`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct SignedOut {
    /// Always true.
    pub signed_out: bool,
}

/// `POST /auth/password`: a new password, with the current one.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(deny_unknown_fields)]
pub struct PasswordChange {
    /// The password now.
    pub current_password: String,
    /// The new one: at least 10 characters.
    pub new_password: String,
}

/// How many other sessions a password change or "sign out everywhere" ended.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct SessionsEnded {
    /// Sessions ended.
    pub ended: u64,
}

/// `POST /users/{id}/disable` and `/enable` (admin).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct AccountState {
    /// The account.
    pub id: i64,
    /// Whether it is disabled now.
    pub disabled: bool,
}

/// `POST /robots/{id}/revoke` (admin).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct Revoked {
    /// The robot whose token no longer works.
    pub revoked: i64,
}

/// An account.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct User {
    /// Account id.
    pub id: i64,
    /// Login name.
    pub username: String,
    /// Roles held.
    pub roles: Vec<Role>,
}

impl User {
    /// Whether the user holds `role`.
    pub fn has(&self, role: Role) -> bool {
        self.roles.contains(&role)
    }
    /// Who the audit log says acted.
    pub fn actor(&self) -> crate::Actor {
        crate::Actor::user(&self.username)
    }
}

/// `POST /users` (admin).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(deny_unknown_fields)]
pub struct NewUser {
    /// 1-64 letters, digits or . _ - @.
    pub username: String,
    /// At least 10 characters; stored as an argon2id hash.
    pub password: String,
    /// caregiver and/or admin, or viewer alone.
    pub roles: Vec<Role>,
}

/// `POST /users/{id}/roles` (admin): the roles an account holds from its
/// next request on.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(deny_unknown_fields)]
pub struct NewRoles {
    /// caregiver and/or admin, or viewer alone.
    pub roles: Vec<Role>,
}

/// One of your sessions (`GET /auth/sessions`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct SessionEntry {
    /// Names the session to end it (not its secret).
    pub id: String,
    /// The browser or program it was opened from, as it named itself.
    pub device: String,
    /// When it was opened, ms since the epoch (0 when not recorded).
    pub created_ms: i64,
    /// When it was last used, ms since the epoch (to the minute).
    pub seen_ms: i64,
    /// Whether it is the session asking.
    pub current: bool,
}

/// An account as an administrator sees it (`GET /users`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct Account {
    /// Account id.
    pub id: i64,
    /// Login name.
    pub username: String,
    /// Roles held.
    pub roles: Vec<Role>,
    /// When it was made, ms since the epoch.
    pub created_ms: i64,
    /// Since when it is disabled, ms since the epoch.
    pub disabled_ms: Option<i64>,
    /// Until when its invitation or reset link works, ms since the epoch,
    /// while the account waits for its owner to choose a password.
    pub invited_until_ms: Option<i64>,
    /// When one of its sessions was last used, ms since the epoch.
    pub seen_ms: Option<i64>,
}

/// `POST /invitations` (admin): an account whose owner chooses the password.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(deny_unknown_fields)]
pub struct NewInvitation {
    /// 1-64 letters, digits or . _ - @.
    pub username: String,
    /// caregiver and/or admin, or viewer alone.
    pub roles: Vec<Role>,
}

/// A one-time link for an account's owner to choose a password: an
/// invitation, or a reset of a forgotten one. Shown once; only its hash is
/// stored.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct Invitation {
    /// The account.
    pub user: User,
    /// The path of the link on this site: `/invite/{token}`.
    pub path: String,
    /// Until when it works, ms since the epoch.
    pub expires_ms: i64,
}

/// `POST /invitations/accept`: the link's token and the password chosen.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(deny_unknown_fields)]
pub struct AcceptInvitation {
    /// The token of the link.
    pub token: String,
    /// At least 10 characters; stored as an argon2id hash.
    pub password: String,
}

/// The account whose password was chosen: its owner signs in with it now.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct Accepted {
    /// Login name.
    pub username: String,
}

/// The language model the agents use, when one is configured.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct LlmStatus {
    /// Its base URL.
    pub endpoint: String,
    /// The model's name.
    pub model: String,
    /// Whether the endpoint is on this machine.
    pub local: bool,
    /// Whether people are pixelated before a photo is sent.
    pub people_blurred: bool,
    /// Which agents use it.
    pub agents: AgentBackends,
}

/// `GET /status`: what the server can do and where data goes.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct Status {
    /// Whether perception's models are loaded.
    pub perception: bool,
    /// Where they came from, or why they are missing.
    pub models: String,
    /// The language model, if any.
    #[serde(default)]
    pub llm: Option<LlmStatus>,
    /// [`Status::LOCAL`], or where photos are sent.
    pub privacy: String,
}

impl Status {
    /// The privacy line when nothing leaves the machine.
    pub const LOCAL: &'static str = "nothing leaves this machine";

    /// Whether photos or scene data leave this machine.
    pub fn leaves_machine(&self) -> bool {
        self.privacy != Self::LOCAL
    }
}

/// `POST /photos`: what is known of a stored photo.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct PhotoInfo {
    /// SHA-256 of the bytes, hex.
    pub hash: String,
    /// image/jpeg, image/png or image/webp.
    pub content_type: String,
    /// Width, pixels.
    pub width_px: u32,
    /// Height, pixels.
    pub height_px: u32,
    /// Size, bytes.
    pub size_bytes: u64,
    /// Set when the upload's declared type differed from its content.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
}

/// `POST /photos/{hash}/erase`: what went.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct PhotoErased {
    /// The photo's hash; its bytes are gone.
    pub hash: String,
    /// The analyses that used it: they keep their scene, risks and plan.
    pub analyses: i64,
}

/// `POST /analyses/{id}/erase`: what went with the analysis.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct AnalysisErased {
    /// Every version erased, oldest first.
    pub analyses: Vec<i64>,
    /// Their plans.
    pub plans: u64,
    /// Those plans' commands.
    pub commands: u64,
    /// Photos and depth maps erased with it (those no other analysis used).
    pub photos: u64,
    /// Alert links to it forgotten (the alerts keep their words).
    pub alerts: u64,
}

/// A plan and its decision.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct PlanRecord {
    /// `plan-<analysis id>`.
    pub id: String,
    /// The analysis that proposed it.
    pub analysis_id: i64,
    /// Where it is in its life.
    pub status: PlanStatus,
    /// The robot it was approved for.
    pub robot_id: Option<i64>,
    /// Who approved, rejected or cancelled it.
    pub decided_by: Option<String>,
    /// When.
    pub decided_ms: Option<i64>,
    /// The caregiver's comment.
    pub comment: Option<String>,
    /// The plan that replaced it.
    pub superseded_by: Option<String>,
    /// Plain-language guidance for the assisted person.
    pub guidance: Vec<String>,
    /// The plan itself (actions with the risks they answer, zones, path).
    #[cfg_attr(feature = "openapi", schema(value_type = Object))]
    pub plan: Plan,
}

/// A command of an approved plan, as the queue holds it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct CommandState {
    /// Position in the plan, from 0.
    pub seq: u32,
    /// Where it is in the queue.
    pub status: CommandStatus,
    /// Deliveries so far.
    pub attempts: u32,
    /// The robot's latest feedback on it, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub feedback: Option<crate::Feedback>,
    /// When that feedback came, ms since the epoch.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub feedback_ms: Option<i64>,
}

/// `GET /plans/{id}` and the decisions' answers: a plan with its queue.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct PlanView {
    /// The plan and its decision.
    #[serde(flatten)]
    pub record: PlanRecord,
    /// Its commands, once approved.
    #[serde(default)]
    pub commands: Vec<CommandState>,
}

impl From<PlanRecord> for PlanView {
    /// A plan whose commands are not known (or not queued).
    fn from(record: PlanRecord) -> Self {
        PlanView {
            record,
            commands: Vec::new(),
        }
    }
}

/// `GET /analyses/{id}`: a stored analysis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct AnalysisRecord {
    /// Id.
    pub id: i64,
    /// When.
    pub created_ms: i64,
    /// Who ran it.
    pub created_by: String,
    /// The analysis this re-runs.
    pub parent_id: Option<i64>,
    /// The first analysis of this photo or scene.
    pub root_id: i64,
    /// The photo, when it came from one.
    pub photo_hash: Option<String>,
    /// When retention removed the photo's bytes, ms since the epoch: the
    /// scene and risks stay, the photo is gone.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub photo_removed_ms: Option<i64>,
    /// The depth map that came with the photo.
    pub depth_hash: Option<String>,
    /// The person profile version used.
    pub profile_version_id: i64,
    /// The robot profile version used.
    pub robot_version_id: i64,
    /// The room it belongs to.
    #[serde(default)]
    pub room_id: Option<i64>,
    /// Scene, ranked risks with the rule and numbers that fired, every iteration, outcome.
    #[cfg_attr(feature = "openapi", schema(value_type = Object))]
    pub report: Report,
    /// Its proposed plan, if the loop made one.
    pub plan: Option<PlanRecord>,
}

/// A line of `GET /analyses`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct AnalysisSummary {
    /// Id.
    pub id: i64,
    /// When.
    pub created_ms: i64,
    /// The photo, when it came from one.
    pub photo_hash: Option<String>,
    /// Its plan's id and status.
    #[cfg_attr(feature = "openapi", schema(value_type = Option<Vec<String>>))]
    pub plan: Option<(String, PlanStatus)>,
    /// The room type of its scene (given, or inferred from the objects).
    pub room: String,
    /// The named room it belongs to.
    #[serde(default)]
    pub room_id: Option<i64>,
}

/// `POST /analyses`: a stored photo or a scene description, and the profiles.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(deny_unknown_fields)]
pub struct NewAnalysisRequest {
    /// The hash of a photo uploaded to `/api/v1/photos`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub photo: Option<String>,
    /// A scene description instead of a photo (see tests/fixtures); parsed
    /// by the server so the error names the field.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[cfg_attr(feature = "openapi", schema(value_type = Option<Object>))]
    pub scene: Option<serde_json::Value>,
    /// A depth map for the photo, uploaded to `/api/v1/photos` as a 16-bit PNG.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub depth: Option<DepthRequest>,
    /// The person profile (latest version); default: the `default` preset.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub profile_id: Option<i64>,
    /// The robot profile (latest version); default: the `assistant` preset.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub robot_profile_id: Option<i64>,
    /// The room the photo belongs to: its standing facts are applied.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub room_id: Option<i64>,
}

/// `POST /analyses/trial`: an analysis with agents switched off, to see
/// what each adds. Its report is answered and kept nowhere.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(deny_unknown_fields)]
pub struct TrialRequest {
    /// What is analysed, as for `POST /analyses`.
    pub analysis: NewAnalysisRequest,
    /// The agents that run: `{"perception", "risk", "planning",
    /// "evaluation"}`, each `true` unless switched off.
    #[cfg_attr(feature = "openapi", schema(value_type = Object))]
    pub agents: mars_core::Ablation,
}

/// `POST /rooms`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(deny_unknown_fields)]
pub struct NewRoomRequest {
    /// 1 to 100 characters, unique: "kitchen", "Mum's bedroom".
    pub name: String,
}

/// A named room of the home.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct RoomInfo {
    /// Id.
    pub id: i64,
    /// Name.
    pub name: String,
    /// When it was made.
    pub created_ms: i64,
    /// Who made it.
    pub created_by: String,
}

/// A line of `GET /rooms`: the room, its latest analysis and what is still unchecked there.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct RoomSummary {
    /// The room.
    #[serde(flatten)]
    pub room: RoomInfo,
    /// Its standing facts in force.
    pub facts: usize,
    /// Its newest analysis.
    pub latest_analysis: Option<i64>,
    /// When that was made.
    pub latest_ms: Option<i64>,
    /// Families that analysis could not check (wire names, e.g. `stairs`).
    pub unchecked: Vec<String>,
    /// Items that keep its plan from being accepted.
    pub unresolved: usize,
    /// What MARS keeps of it, all of which erasing it takes along.
    pub holds: RoomHolds,
}

/// What MARS keeps of a room: what erasing it would take along.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct RoomHolds {
    /// Analyses of it (a chain of versions counts once).
    pub analyses: u64,
    /// Photos and depth maps of those analyses still kept.
    pub photos: u64,
    /// Watches on it in force.
    pub watches: u64,
    /// Robots that may file observations into it.
    pub robots: u64,
    /// Alerts about it, resolved or not.
    pub alerts: u64,
    /// Of those, the ones not yet resolved (erasing waits for them).
    pub open_alerts: u64,
}

/// `POST /rooms/{id}/erase` (caregiver): what went with the room.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct RoomErased {
    /// The room.
    pub room: i64,
    /// Every analysis version erased, oldest first.
    pub analyses: Vec<i64>,
    /// Their plans.
    pub plans: u64,
    /// Those plans' commands.
    pub commands: u64,
    /// Photos and depth maps erased (those nothing kept uses).
    pub photos: u64,
    /// Its standing facts, in force or removed.
    pub facts: u64,
    /// Its watches, in force or ended, with the frames they waited on.
    pub watches: u64,
    /// Robots that no longer file observations into it.
    pub robots: u64,
    /// Its alerts, with their timelines and notifications.
    pub alerts: u64,
    /// Links from other rooms' alerts to its analyses, forgotten.
    pub alert_links: u64,
}

/// One standing fact with who made it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct RoomFactRecord {
    /// Id.
    pub id: i64,
    /// The fact, tagged by `kind`: `hazard` {label, box_px}, `doorway`
    /// {box_px, width_m}, `dismissed_region` {label, box_px, reason},
    /// `person_place` {at_px}, `answer` {family, present}.
    #[cfg_attr(feature = "openapi", schema(value_type = Object))]
    pub fact: mars_core::room::Fact,
    /// Who made it.
    pub created_by: String,
    /// When.
    pub created_ms: i64,
}

/// `GET /rooms/{id}`: the room and its facts in force.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct RoomDetail {
    /// The room.
    #[serde(flatten)]
    pub room: RoomInfo,
    /// Facts in force, oldest first.
    pub facts: Vec<RoomFactRecord>,
}

/// `POST /rooms/{id}/facts`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(deny_unknown_fields)]
#[cfg_attr(feature = "openapi", schema(example = json!({"facts": [
    {"kind": "hazard", "label": "stairs", "box_px": [90, 40, 220, 300]},
    {"kind": "dismissed_region", "label": "knife", "box_px": [100, 50, 200, 200], "reason": "stair rails"},
    {"kind": "doorway", "box_px": [300, 60, 420, 400], "width_m": 0.74},
    {"kind": "answer", "family": "wet_floor", "present": false}
]})))]
pub struct NewFactsRequest {
    /// One to 100 facts.
    #[cfg_attr(feature = "openapi", schema(value_type = Vec<Object>))]
    pub facts: Vec<mars_core::room::Fact>,
}

/// A depth map and the camera matrix of its pixels.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(deny_unknown_fields)]
pub struct DepthRequest {
    /// Hash of the 16-bit greyscale PNG uploaded to `/api/v1/photos`.
    pub photo: String,
    /// The 3x3 camera matrix, row by row: fx 0 cx 0 fy cy 0 0 1 (pixels).
    pub intrinsics: [f64; 9],
    /// mm (default) or sunrgbd (millimetres rotated right by 3 bits).
    #[serde(default)]
    pub encoding: DepthEncoding,
    /// Depth pixels per photo pixel, when the sizes differ.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scale: Option<f64>,
}

/// `POST /analyses/{id}/rerun`: a re-run with other profiles.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(deny_unknown_fields)]
pub struct RerunRequest {
    /// The person profile (latest version); default: the one used before, at its latest version.
    #[serde(default)]
    pub profile_id: Option<i64>,
    /// The robot profile; default: the one used before, at its latest version.
    #[serde(default)]
    pub robot_profile_id: Option<i64>,
}

/// `POST /analyses/{id}/corrections`: the caregiver's corrections of the
/// scene, applied all or none; the analysis is re-run as a new version.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(deny_unknown_fields)]
#[cfg_attr(feature = "openapi", schema(example = json!({"corrections": [
    {"kind": "dismiss", "object": "knife-1", "reason": "stair spindles, not knives"},
    {"kind": "relabel", "object": "knife-2", "label": "stairs"},
    {"kind": "add", "label": "cable", "box_px": [280, 400, 360, 420]},
    {"kind": "assisted", "object": "person-2"},
    {"kind": "child", "object": "person-2", "child": true},
    {"kind": "posture", "posture": "lying"},
    {"kind": "place", "what": "person", "at_px": [320, 360]},
    {"kind": "doorway", "box_px": [100, 80, 220, 400], "width_m": 0.74},
    {"kind": "answer", "family": "stairs", "present": true}
], "remember": true})))]
pub struct CorrectionsRequest {
    /// One to 100 corrections, each tagged by `kind`: `confirm` {object},
    /// `dismiss` {object, reason}, `relabel` {object, label}, `add` {label,
    /// box_px}, `assisted` {object} (which person MARS looks after),
    /// `child` {object, child: true | false}, `posture` {object?, posture:
    /// standing | sitting | resting | upright | lying | on_floor},
    /// `place` {what: person | goal | robot, at_px}, `doorway` {box_px,
    /// width_m}, `answer` {family, present}. Labels come from
    /// `GET /vocabulary`; boxes and points are photo pixels.
    #[cfg_attr(feature = "openapi", schema(value_type = Vec<Object>))]
    pub corrections: Vec<mars_core::correction::Correction>,
    /// Also keep them as standing facts of the analysis's room, applied to
    /// its later photos (dismissals become dismissed regions).
    #[serde(default)]
    pub remember: bool,
}

/// The answer to `POST /analyses/{id}/corrections`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct Corrected {
    /// The new version of the analysis; the old one is kept and its draft plan superseded.
    pub analysis: AnalysisRecord,
    /// What changed, in words: each correction, and the risks that came and went.
    pub changes: Vec<String>,
}

/// One label of the hazard vocabulary (`GET /vocabulary`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct VocabularyTerm {
    /// The label to draw or relabel with.
    pub label: String,
    /// The risk table's category it maps to, e.g. `trip`.
    pub category: String,
    /// Its hazard family, e.g. `cables`.
    pub family: Option<String>,
    /// Whether it lies on the floor (its box's bottom gives its floor position).
    pub on_floor: bool,
}

/// `POST /plans/{id}/approve`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(deny_unknown_fields)]
pub struct ApproveRequest {
    /// The robot that will carry it out.
    pub robot_id: i64,
    /// Optional words for the record.
    #[serde(default)]
    pub comment: Option<String>,
    /// The ids of the plan's `request_human` checks to send to the robot;
    /// absent: all of them. A check left out stays with the caregiver.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub checks: Option<Vec<String>>,
}

/// `POST /plans/{id}/reject`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(deny_unknown_fields)]
pub struct RejectRequest {
    /// Why (required).
    pub comment: String,
}

/// `GET /robots`: a robot and the state of its queue.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct RobotInfo {
    /// Id.
    pub id: i64,
    /// Name.
    pub name: String,
    /// Its robot profile (capabilities), if assigned.
    pub profile_id: Option<i64>,
    /// When an emergency stop began; none when running.
    pub stopped_ms: Option<i64>,
    /// Commands waiting.
    pub queued: i64,
    /// Commands leased now.
    pub leased: i64,
    /// Commands done.
    pub done: i64,
    /// Commands failed.
    pub failed: i64,
    /// In touch or not, from its state reports and the heartbeat limit.
    pub connection: crate::Connection,
    /// Its last state report, ms since the epoch; none before the first.
    pub seen_ms: Option<i64>,
    /// What it said it was doing then.
    pub mode: Option<crate::RobotMode>,
    /// Its battery then, percent.
    pub battery_pct: Option<u8>,
    /// Since when it is out of service (no command is dispatched to it);
    /// none when in service.
    pub out_of_service_ms: Option<i64>,
    /// The command it holds a lease on now, with its latest feedback.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub running: Option<RunningCommand>,
    /// The rooms it may file observations into (ids), which an
    /// administrator assigns; it files into no other.
    #[serde(default)]
    pub room_ids: Vec<i64>,
}

/// `POST /robots/{id}/rooms` (admin): the rooms a robot may file
/// observations into, replacing the ones it had.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(deny_unknown_fields)]
pub struct RobotRooms {
    /// The rooms (ids); empty: none.
    pub room_ids: Vec<i64>,
}

/// The command a robot runs now.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct RunningCommand {
    /// Queue id.
    pub id: i64,
    /// Its plan.
    pub plan_id: String,
    /// Position in the plan, from 0.
    pub seq: u32,
    /// The robot's latest feedback on it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub feedback: Option<crate::Feedback>,
    /// When that feedback came, ms since the epoch.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub feedback_ms: Option<i64>,
}

/// `POST /robots` (admin).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(deny_unknown_fields)]
pub struct NewRobot {
    /// Unique name.
    pub name: String,
    /// Its robot profile (capabilities); plans made for another are refused.
    #[serde(default)]
    pub profile_id: Option<i64>,
}

/// A registered robot and its token, shown this once.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct Registered {
    /// Id.
    pub id: i64,
    /// Name.
    pub name: String,
    /// The bearer token for the robot API; only its hash is stored.
    pub token: String,
}

/// `POST /robots/{id}/stop`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct Stopped {
    /// The robot stopped.
    pub stopped: i64,
}

/// `POST /robots/{id}/out-of-service` and `/in-service`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct Service {
    /// The robot.
    pub robot: i64,
    /// Whether commands are dispatched to it now.
    pub in_service: bool,
}

/// `POST /robots/{id}/resume`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct Resumed {
    /// The robot resumed.
    pub resumed: i64,
}

/// `GET /audit`: one line of the audit log.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct AuditEntry {
    /// Id, increasing.
    pub id: i64,
    /// When.
    pub at_ms: i64,
    /// `user:NAME`, `robot:ID`, `mars` or `system`.
    #[cfg_attr(feature = "openapi", schema(value_type = String))]
    pub actor: crate::Actor,
    /// login, login_failed, approve, reject, lease, ack, emergency_stop, ...
    pub action: String,
    /// What it was done to: `plan:plan-3`, `command:7`.
    #[cfg_attr(feature = "openapi", schema(value_type = String))]
    pub subject: crate::Subject,
    /// Details.
    pub detail: String,
}

/// `GET /audit?before=ID&limit=N`: a page of the audit log.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::IntoParams))]
#[cfg_attr(feature = "openapi", into_params(parameter_in = Query))]
pub struct AuditQuery {
    /// Entries older than this id.
    #[serde(default)]
    pub before: Option<i64>,
    /// At most this many, up to 1000 (default 200).
    #[serde(default)]
    pub limit: Option<i64>,
}

/// A profile body, parsed by its kind.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum ProfileBody {
    /// An assisted person's thresholds and weights (behaviour.md §2).
    Person(Box<UserProfile>),
    /// A robot's capabilities.
    Robot(RobotProfile),
}

impl ProfileBody {
    /// Parses `body` as a profile of `kind`; the error names the field.
    pub fn parse(kind: ProfileKind, body: &serde_json::Value) -> Result<Self, String> {
        let text = body.to_string();
        match kind {
            ProfileKind::Person => mars_core::parse_json::<UserProfile>(&text)
                .map(|p| ProfileBody::Person(Box::new(p))),
            ProfileKind::Robot => {
                mars_core::parse_json::<RobotProfile>(&text).map(ProfileBody::Robot)
            }
        }
        .map_err(|e| e.to_string())
    }

    /// Person or robot.
    pub fn kind(&self) -> ProfileKind {
        match self {
            ProfileBody::Person(_) => ProfileKind::Person,
            ProfileBody::Robot(_) => ProfileKind::Robot,
        }
    }

    /// The body as JSON (what the profile editor changes field by field).
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::to_value(self).unwrap_or(serde_json::Value::Null)
    }
}

/// One stored version of a profile.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(try_from = "RawProfileVersion")]
pub struct ProfileVersion {
    /// Id of this version (what an analysis records).
    pub version_id: i64,
    /// The profile it belongs to.
    pub profile_id: i64,
    /// The profile's name.
    pub name: String,
    /// person or robot.
    pub kind: ProfileKind,
    /// 1, 2, ... per profile.
    pub version: i64,
    /// Who made it.
    pub created_by: String,
    /// When.
    pub created_ms: i64,
    /// The thresholds (person) or capabilities (robot).
    #[cfg_attr(feature = "openapi", schema(value_type = Object))]
    pub body: ProfileBody,
}

/// A profile version as it travels, before its body is parsed by its kind
/// (an untagged body would read a robot's capabilities as a person with
/// every threshold defaulted).
#[derive(Deserialize)]
struct RawProfileVersion {
    version_id: i64,
    profile_id: i64,
    name: String,
    kind: ProfileKind,
    version: i64,
    created_by: String,
    created_ms: i64,
    body: serde_json::Value,
}

impl TryFrom<RawProfileVersion> for ProfileVersion {
    type Error = String;
    fn try_from(r: RawProfileVersion) -> Result<Self, String> {
        Ok(ProfileVersion {
            body: ProfileBody::parse(r.kind, &r.body)
                .map_err(|e| format!("profile version {}: {e}", r.version_id))?,
            version_id: r.version_id,
            profile_id: r.profile_id,
            name: r.name,
            kind: r.kind,
            version: r.version,
            created_by: r.created_by,
            created_ms: r.created_ms,
        })
    }
}

/// `POST /profiles`: a new profile (version 1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(deny_unknown_fields)]
pub struct NewProfile {
    /// Unique per kind.
    pub name: String,
    /// person or robot.
    pub kind: ProfileKind,
    /// A person profile (thresholds of behaviour.md §2) or robot capabilities; missing
    /// person fields take the defaults of behaviour.md §2.
    #[cfg_attr(feature = "openapi", schema(value_type = Object))]
    pub body: serde_json::Value,
}

/// `PUT /profiles/{id}`: a new version of a profile.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(deny_unknown_fields)]
pub struct ProfileUpdate {
    /// The whole new body.
    #[cfg_attr(feature = "openapi", schema(value_type = Object))]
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

/// Every name of a [`Named`] type, for a form's choices.
pub fn names<T: Named>() -> impl Iterator<Item = &'static str> {
    T::ALL.iter().map(|v| v.as_str())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn version(kind: ProfileKind, body: serde_json::Value) -> serde_json::Value {
        serde_json::json!({ "version_id": 7, "profile_id": 3, "name": "p", "kind": kind,
            "version": 1, "created_by": "user:ana", "created_ms": 0, "body": body })
    }

    #[test]
    fn a_profile_body_is_read_by_its_kind() {
        let robot = RobotProfile::default();
        let v: ProfileVersion = serde_json::from_value(version(
            ProfileKind::Robot,
            serde_json::to_value(&robot).expect("json"),
        ))
        .expect("robot");
        assert_eq!(v.body, ProfileBody::Robot(robot));
        let p: ProfileVersion = serde_json::from_value(version(
            ProfileKind::Person,
            serde_json::json!({ "name": "gran", "thresholds": { "passage_width_m": 0.8 } }),
        ))
        .expect("person");
        let ProfileBody::Person(gran) = &p.body else {
            panic!("{:?}", p.body)
        };
        assert_eq!(gran.name, "gran");
        // Round trip through the wire.
        let back: ProfileVersion =
            serde_json::from_value(serde_json::to_value(&p).expect("json")).expect("back");
        assert_eq!(back, p);
        // A body that is not of its kind is refused, naming the version.
        let e = serde_json::from_value::<ProfileVersion>(version(
            ProfileKind::Person,
            serde_json::json!({ "thresholds": { "passage_width_m": "wide" } }),
        ))
        .expect_err("bad body");
        assert!(e.to_string().contains("profile version 7"), "{e}");
    }

    /// The plan the built-in agents make for the doorway fixture.
    fn doorway_plan() -> Plan {
        let scene: mars_core::SceneDescription = mars_core::parse_json(include_str!(
            "../../tests/fixtures/doorway-blocked-by-chair.json"
        ))
        .expect("fixture");
        let report = mars_core::analyze(
            &scene,
            &UserProfile::default(),
            &RobotProfile::default(),
            mars_core::Ablation::default(),
        );
        report.proposed().expect("a plan").plan.clone()
    }

    #[test]
    fn a_plan_view_is_the_record_with_its_commands_beside() {
        let json = serde_json::json!({ "id": "plan-3", "analysis_id": 3, "status": "queued",
            "robot_id": 1, "decided_by": "user:ana", "decided_ms": 5, "comment": null,
            "superseded_by": null, "guidance": [], "plan": serde_json::to_value(doorway_plan()).expect("plan"),
            "commands": [{ "seq": 0, "status": "leased", "attempts": 1 }] });
        let v: PlanView = serde_json::from_value(json.clone()).expect("view");
        assert_eq!(v.record.status, PlanStatus::Queued);
        assert_eq!(v.commands[0].status, CommandStatus::Leased);
        assert_eq!(serde_json::to_value(&v).expect("json"), json);
        // An analysis's plan has no commands: it reads as a view with none.
        let mut bare = json;
        bare.as_object_mut().expect("object").remove("commands");
        let v: PlanView = serde_json::from_value(bare).expect("bare");
        assert!(v.commands.is_empty());
    }

    #[test]
    fn the_privacy_line_says_whether_photos_leave() {
        let mut s = Status {
            perception: true,
            models: "models/".into(),
            llm: None,
            privacy: Status::LOCAL.into(),
        };
        assert!(!s.leaves_machine());
        s.privacy = "scene data and photos are sent to https://api.example".into();
        assert!(s.leaves_machine());
    }
}

/// What changed, as the live pages hear it (`GET /api/v1/events`, each a
/// server-sent event named `change`): they fetch what they show again
/// when it concerns them.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[cfg_attr(feature = "openapi", schema(example = json!({"kind": "plan", "id": "plan-3"})))]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Change {
    /// A plan's state or its queue moved (a decision, a lease, feedback, an ack).
    Plan {
        /// The plan.
        id: String,
    },
    /// A robot's state, connection or service moved.
    Robot {
        /// The robot.
        id: i64,
    },
    /// A new analysis (an upload, a correction, a robot's observation).
    Analysis {
        /// The analysis.
        id: i64,
    },
    /// An alert was raised, seen again, acknowledged or resolved, or its
    /// notifications moved; with the alert when one alert changed.
    Alert {
        /// The alert, in short.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        alert: Option<crate::AlertChange>,
    },
    /// Alert channels or contacts were changed on the dashboard.
    AlertSettings,
    /// A room's watch looked, failed, or was made or ended.
    Watch {
        /// The room.
        room: i64,
    },
    /// Sessions of this account ended (signed out, a password change, the
    /// account disabled): its open pages and event streams stop.
    SessionsEnded {
        /// The account.
        user: i64,
    },
    /// Changes were missed (a slow reader): fetch everything shown again.
    Resync,
}
