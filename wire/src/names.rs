//! The fixed names: statuses, levels, roles, kinds, encodings, backends.

/// A value that travels and is stored as one of a fixed set of names
/// (what a command-line choice or a storage column parses).
pub trait Named: Sized + Copy + 'static {
    /// Every value, in declaration order.
    const ALL: &'static [Self];
    /// The wire and storage name.
    fn as_str(self) -> &'static str;
    /// The value of a name; `None` for any other text.
    fn from_name(name: &str) -> Option<Self>;
}

/// An enum whose values travel and are stored as fixed names.
macro_rules! named {
    ($(#[$m:meta])* pub enum $t:ident { $($(#[$vm:meta])* $v:ident => $n:literal,)+ }) => {
        $(#[$m])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, ::serde::Serialize, ::serde::Deserialize)]
        #[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
        #[serde(rename_all = "snake_case")]
        pub enum $t { $($(#[$vm])* $v,)+ }

        impl $t {
            /// Every value, in declaration order.
            pub const ALL: &'static [$t] = &[$($t::$v,)+];

            /// The wire and storage name.
            pub fn as_str(self) -> &'static str {
                match self { $($t::$v => $n,)+ }
            }

            /// The value of a wire or storage name; `None` for any other text.
            pub fn from_name(name: &str) -> Option<Self> {
                match name { $($n => Some($t::$v),)+ _ => None }
            }
        }

        impl $crate::Named for $t {
            const ALL: &'static [Self] = $t::ALL;
            fn as_str(self) -> &'static str {
                $t::as_str(self)
            }
            fn from_name(name: &str) -> Option<Self> {
                $t::from_name(name)
            }
        }

        impl ::std::fmt::Display for $t {
            fn fmt(&self, f: &mut ::std::fmt::Formatter<'_>) -> ::std::fmt::Result {
                f.write_str(self.as_str())
            }
        }
    };
}
pub(crate) use named;

named! {
    /// Where a plan is in its life.
    pub enum PlanStatus {
        /// Waiting for a caregiver.
        Draft => "draft",
        /// A caregiver said no.
        Rejected => "rejected",
        /// A newer plan for the same photo or scene replaced it.
        Superseded => "superseded",
        /// Approved; its commands wait for the robot.
        Queued => "queued",
        /// The robot has leased a command.
        InProgress => "in_progress",
        /// Every command succeeded.
        Done => "done",
        /// A command failed or ran out of attempts; the rest waits for the
        /// caregiver: retry it, skip it, or cancel the rest.
        Failed => "failed",
        /// Cancelled by a caregiver or an emergency stop.
        Cancelled => "cancelled",
        /// Approved, then held before delivery: its room has a newer
        /// analysis, or its view of the room is older than `max_plan_age_s`.
        /// It waits for a new approval (or a rejection).
        Held => "held",
    }
}

impl PlanStatus {
    /// A caregiver can decide on it now: a draft, or a held plan.
    pub fn is_open(self) -> bool {
        matches!(self, PlanStatus::Draft | PlanStatus::Held)
    }

    /// Approved and not finished: its robot is working on it or will.
    pub fn is_running(self) -> bool {
        matches!(self, PlanStatus::Queued | PlanStatus::InProgress)
    }
}

named! {
    /// Where a queued command is.
    pub enum CommandStatus {
        /// Waiting for its robot (and for the commands before it).
        Queued => "queued",
        /// Handed to the robot; its lease runs.
        Leased => "leased",
        /// The robot reported success.
        Done => "done",
        /// The robot gave up on it by itself (ROS 2's ABORTED), or it ran
        /// out of attempts; the rest of its plan waits for the caregiver.
        Failed => "failed",
        /// Cancelled by request: a caregiver cancelled its plan, or an
        /// emergency stop (ROS 2's CANCELED; the robot may confirm it).
        Cancelled => "cancelled",
        /// It failed and the caregiver chose to go on without it.
        Skipped => "skipped",
    }
}

named! {
    /// What a robot says it is doing (as VDA 5050's operating modes and
    /// states have it, in short).
    pub enum RobotMode {
        /// Ready, with nothing to do.
        Idle => "idle",
        /// Running a command.
        Executing => "executing",
        /// On its charger.
        Charging => "charging",
        /// Something is wrong with it; it says what in its logs.
        Error => "error",
        /// Someone drives it by hand: MARS must not dispatch to it.
        Manual => "manual",
        /// Signing off: it is going offline on purpose (not a lost connection).
        Offline => "offline",
    }
}

named! {
    /// Whether a robot is in touch, from its state reports.
    pub enum Connection {
        /// It reported within the heartbeat limit.
        Online => "online",
        /// It never reported, or signed off.
        Offline => "offline",
        /// Its last report is older than the heartbeat limit and it did not sign off.
        ConnectionLost => "connection_lost",
    }
}

impl Connection {
    /// The connection of a robot whose last report was at `seen_ms` in
    /// `mode`, at `now_ms`, with reports due every `limit_ms` (ms).
    pub fn of(seen_ms: Option<i64>, mode: Option<RobotMode>, now_ms: i64, limit_ms: i64) -> Self {
        match (seen_ms, mode) {
            (None, _) | (_, Some(RobotMode::Offline)) => Connection::Offline,
            (Some(t), _) if now_ms - t <= limit_ms => Connection::Online,
            _ => Connection::ConnectionLost,
        }
    }
}

named! {
    /// How urgent an alert is.
    pub enum AlertLevel {
        /// Someone must act now, day or night: a person on the floor, fire or
        /// smoke, an emergency stop, a robot lost while executing a command.
        Critical => "critical",
        /// Someone should look soon: another High risk, a failed command, a
        /// plan held before delivery, a notification channel that keeps failing.
        Warning => "warning",
        /// For the record.
        Info => "info",
    }
}

impl AlertLevel {
    /// 0 for info, 1 for warning, 2 for critical: a higher level outranks a lower one.
    pub fn rank(self) -> u8 {
        match self {
            AlertLevel::Info => 0,
            AlertLevel::Warning => 1,
            AlertLevel::Critical => 2,
        }
    }
}

named! {
    /// Where an alert is in its life: raised, then taken on by someone, then ended.
    pub enum AlertState {
        /// Raised and not yet taken on by anyone.
        Open => "open",
        /// Someone said they are on it (who and when are kept).
        Acknowledged => "acknowledged",
        /// Ended, by a person with a reason or by evidence (a later analysis
        /// without the hazard, the answering plan done, a robot back online).
        Resolved => "resolved",
    }
}

named! {
    /// What happened to an alert: one line of its timeline.
    pub enum AlertEventKind {
        /// First raised.
        Raised => "raised",
        /// Seen again at a higher level (notified again).
        Rose => "rose",
        /// Taken on.
        Acknowledged => "acknowledged",
        /// Ended.
        Resolved => "resolved",
        /// A notification was handed to a channel (its result follows).
        Notified => "notified",
        /// A notification was delivered.
        Delivered => "delivered",
        /// A delivery try failed (it is tried again later).
        DeliveryFailed => "delivery_failed",
        /// A notification was given up on after its last try.
        GaveUp => "gave_up",
        /// Sent on to the next contact: nobody acknowledged in time.
        Escalated => "escalated",
        /// Held back: quiet hours or the cooldown of its hazard and place.
        Held => "held",
        /// Looked at again: a frame after its plan was done, or a robot's
        /// question to the person; with what was seen or heard.
        Checked => "checked",
    }
}

named! {
    /// Where a notification is.
    pub enum DeliveryStatus {
        /// Waiting for its next try.
        Pending => "pending",
        /// Delivered (the channel answered success).
        Delivered => "delivered",
        /// Given up after the last try.
        Failed => "failed",
        /// Not sent: no longer needed (the alert ended while it was held back).
        Dropped => "dropped",
    }
}

named! {
    /// How a notification travels.
    pub enum ChannelKind {
        /// An HTTP POST of signed JSON to a URL the administrator gives.
        Webhook => "webhook",
        /// A push through an ntfy server (the ntfy phone app).
        Ntfy => "ntfy",
        /// Retained state on an MQTT broker, with Home Assistant discovery.
        Mqtt => "mqtt",
        /// An e-mail over SMTP.
        Email => "email",
    }
}

named! {
    /// What a user may do.
    pub enum Role {
        /// Runs analyses, approves or rejects plans, tunes profiles, stops robots.
        Caregiver => "caregiver",
        /// Manages accounts and robots.
        Admin => "admin",
        /// Family, or the person themselves: sees rooms, analyses, alerts and
        /// robots and may press the emergency stop; acknowledges alerts and
        /// answers coverage questions only where the administrator allows it.
        Viewer => "viewer",
    }
}

named! {
    /// Which kind of profile.
    pub enum ProfileKind {
        /// The assisted person's thresholds and weights.
        Person => "person",
        /// A robot's capabilities.
        Robot => "robot",
    }
}

named! {
    /// How a depth file stores its values.
    #[derive(Default)]
    pub enum DepthEncoding {
        /// 16-bit PNG, millimetres, 0 unknown.
        #[default]
        Mm => "mm",
        /// 16-bit PNG as SUN RGB-D stores it: millimetres rotated right by 3 bits.
        Sunrgbd => "sunrgbd",
        /// Raw little-endian float32 metres, row by row, at the image's size.
        F32 => "f32",
    }
}

named! {
    /// How one agent runs.
    #[derive(Default)]
    pub enum Backend {
        /// The deterministic built-in agent (the default).
        #[default]
        Builtin => "builtin",
        /// The language model (with the safety floor: rule-based High risks stay).
        Mllm => "mllm",
        /// Rules plus the model's semantic reasoning, merged.
        Hybrid => "hybrid",
    }
}

named! {
    /// How a robot reports a command.
    pub enum AckOutcome {
        /// Done.
        Succeeded => "succeeded",
        /// Not done: the robot gave up by itself (aborted); the ack says
        /// why in `reason`.
        Failed => "failed",
        /// Stopped because MARS asked (its plan was cancelled): the robot
        /// confirms the cancel.
        Canceled => "canceled",
    }
}

named! {
    /// What a dashboard form did, carried back as a code in `?notice=` (a
    /// fixed set, so no one can put words of their own in the banner).
    pub enum Notice {
        /// Signed in.
        SignedIn => "signed_in",
        /// Signed out.
        SignedOut => "signed_out",
        /// A plan was approved.
        Approved => "approved",
        /// A plan was rejected.
        Rejected => "rejected",
        /// A plan was cancelled.
        Cancelled => "cancelled",
        /// A robot was emergency-stopped.
        Stopped => "stopped",
        /// A robot was resumed.
        Resumed => "resumed",
        /// An alert was taken on.
        AlertAcknowledged => "alert_acknowledged",
        /// An alert was resolved by hand.
        AlertResolved => "alert_resolved",
        /// One analysis is ready.
        AnalysisReady => "analysis_ready",
        /// Several analyses are ready.
        AnalysesReady => "analyses_ready",
        /// An analysis is ready, and a file's name or type was not what its bytes are.
        ReadByContent => "read_by_content",
        /// A correction made a new version of an analysis.
        Corrected => "corrected",
        /// A room was made.
        RoomMade => "room_made",
        /// A room's fact was removed.
        FactRemoved => "fact_removed",
        /// A channel was saved.
        ChannelSaved => "channel_saved",
        /// A channel was removed.
        ChannelRemoved => "channel_removed",
        /// The caregiver's own notification choices were saved.
        ContactSaved => "contact_saved",
        /// A watch was made.
        WatchSaved => "watch_saved",
        /// A watch was asked to look now.
        Looking => "looking",
        /// A watch was ended.
        WatchEnded => "watch_ended",
        /// A robot's rooms were saved.
        RobotRoomsSaved => "robot_rooms_saved",
        /// A photo was erased.
        PhotoErased => "photo_erased",
        /// An analysis was erased.
        AnalysisErased => "analysis_erased",
        /// The password was changed.
        PasswordChanged => "password_changed",
        /// One session was signed out.
        SessionEnded => "session_ended",
        /// An invitation or reset link chose a password.
        PasswordChosen => "password_chosen",
        /// An account was disabled.
        AccountDisabled => "account_disabled",
        /// An account was enabled again.
        AccountEnabled => "account_enabled",
        /// A robot's token was revoked.
        TokenRevoked => "token_revoked",
        /// A room was erased with what MARS kept of it.
        RoomErased => "room_erased",
        /// An account's roles were set.
        RolesSet => "roles_set",
        /// Anything else that succeeded.
        Done => "done",
    }
}

impl Notice {
    /// The banner's words.
    pub fn text(self) -> &'static str {
        match self {
            Notice::SignedIn => "Signed in.",
            Notice::SignedOut => "Signed out.",
            Notice::Approved => "Plan approved: its commands are queued for the robot.",
            Notice::Rejected => "Plan rejected: nothing was sent to a robot.",
            Notice::Cancelled => "Plan cancelled.",
            Notice::Stopped => {
                "Emergency stop: the robot's commands are cancelled until it is resumed."
            }
            Notice::Resumed => "Robot resumed.",
            Notice::AlertAcknowledged => {
                "Alert acknowledged: everyone sees you took it on, and reminders stop."
            }
            Notice::AlertResolved => "Alert resolved.",
            Notice::AnalysisReady => "Analysis ready.",
            Notice::AnalysesReady => "Analyses ready.",
            Notice::ReadByContent => {
                "Analysis ready. A file's name or type did not match its content: MARS read it as the image it is."
            }
            Notice::Corrected => {
                "Correction applied: this is the new version of the analysis, and what changed is listed below."
            }
            Notice::RoomMade => "Room made.",
            Notice::FactRemoved => {
                "The room's fact was removed: it no longer applies to new photos."
            }
            Notice::ChannelSaved => "Channel saved: send a test to see it work.",
            Notice::ChannelRemoved => "Channel removed: nothing more is sent through it.",
            Notice::ContactSaved => "Saved: this is how MARS reaches you from now on.",
            Notice::WatchSaved => {
                "Watch made: it looks now, then on its schedule. Its looks show on the room's card."
            }
            Notice::Looking => "Looking now: the room's card shows what it saw in a moment.",
            Notice::WatchEnded => "Watch ended: the room is no longer looked at.",
            Notice::RobotRoomsSaved => {
                "Rooms saved: the robot files observations into these rooms only."
            }
            Notice::PhotoErased => {
                "Photo erased: the analyses that used it keep what MARS saw, the risks and the plan."
            }
            Notice::AnalysisErased => {
                "Analysis erased with every version, its plans and its photo; the audit log says what went."
            }
            Notice::PasswordChanged => {
                "Password changed: every other session of yours was signed out."
            }
            Notice::SessionEnded => "That session was signed out.",
            Notice::PasswordChosen => "Password chosen: sign in with it now.",
            Notice::AccountDisabled => {
                "Account disabled: it cannot sign in, and its sessions were signed out."
            }
            Notice::AccountEnabled => "Account enabled: it can sign in again.",
            Notice::TokenRevoked => {
                "Token revoked: the robot is refused until it is given a new one."
            }
            Notice::RoomErased => {
                "Room erased with its analyses, alerts, watches, facts and photos; the audit log says what went."
            }
            Notice::RolesSet => "Roles set: they hold from the account's next step.",
            Notice::Done => "Done.",
        }
    }
}

named! {
    /// Why a dashboard form was refused, carried back as a code in `?error=`
    /// (the API's own words stay in the API's answer and the server's log).
    pub enum Refusal {
        /// Wrong user name or password.
        WrongPassword => "wrong_password",
        /// The session has ended.
        SignInFirst => "sign_in_first",
        /// The account lacks the role.
        NotAllowed => "not_allowed",
        /// The form's CSRF token is not the session's (an old page, or a forgery).
        StalePage => "stale_page",
        /// It is not there (any more).
        NotFound => "not_found",
        /// The plan was decided or changed already.
        AlreadyDecided => "already_decided",
        /// The name is taken.
        NameTaken => "name_taken",
        /// A field is missing or invalid.
        Invalid => "invalid",
        /// A rejection needs a reason.
        ReasonNeeded => "reason_needed",
        /// The robot is under an emergency stop.
        RobotStopped => "robot_stopped",
        /// Too many failed sign-ins.
        TooManyTries => "too_many_tries",
        /// The upload is too large.
        TooLarge => "too_large",
        /// A file is not a JPEG, PNG or WebP photo.
        NotAPhoto => "not_a_photo",
        /// No photo was chosen.
        NoPhoto => "no_photo",
        /// The perception models are not installed.
        NoModels => "no_models",
        /// No such form.
        NoSuchForm => "no_such_form",
        /// The request came from another site.
        CrossSite => "cross_site",
        /// A drawn box or clicked point lies outside the photo.
        OutsidePhoto => "outside_photo",
        /// A label outside the vocabulary.
        UnknownLabel => "unknown_label",
        /// A clicked point is not on the floor.
        OffTheFloor => "off_the_floor",
        /// A correction of an analysis that has a newer version.
        NewerVersion => "newer_version",
        /// A correction that cannot be applied.
        BadCorrection => "bad_correction",
        /// A channel whose settings cannot work.
        BadChannel => "bad_channel",
        /// A contact choice naming no usable channel or unreadable quiet hours.
        BadContact => "bad_contact",
        /// A channel of the config file, which the dashboard cannot change.
        FileChannel => "file_channel",
        /// A watch that cannot run.
        BadWatch => "bad_watch",
        /// The current password given to change it is wrong.
        WrongCurrentPassword => "wrong_current_password",
        /// A new password too short or too long.
        BadPassword => "bad_password",
        /// An invitation or reset link used already, run out or withdrawn.
        DeadLink => "dead_link",
        /// Roles an account cannot hold (none, or a viewer with another),
        /// or an administrator's own.
        BadRoles => "bad_roles",
        /// The last enabled administrator keeps the role and stays enabled.
        LastAdmin => "last_admin",
        /// Not erased yet: a robot works on a plan of it, or an alert about
        /// the room is not resolved.
        StillInUse => "still_in_use",
        /// Anything else.
        Failed => "failed",
    }
}

impl Refusal {
    /// The refusal of an API answer with `status` (an HTTP status code) to
    /// the form at `path` (under `/api/v1/`); `error` is the API's words.
    pub fn of(path: &str, status: u16, error: &str) -> Self {
        let last = path.rsplit('/').next().unwrap_or("");
        if last == "corrections" {
            match status {
                409 => return Refusal::NewerVersion,
                422 if error.contains("outside the") => return Refusal::OutsidePhoto,
                422 if error.contains("not a known label") => return Refusal::UnknownLabel,
                422 if error.contains("not on the floor") => return Refusal::OffTheFloor,
                400 | 422 => return Refusal::BadCorrection,
                _ => {}
            }
        }
        match status {
            401 if path == "auth/login" => Refusal::WrongPassword,
            401 if error.contains("current password") => Refusal::WrongCurrentPassword,
            404 if path == "invitations/accept" => Refusal::DeadLink,
            422 if path == "auth/password" || path == "invitations/accept" => Refusal::BadPassword,
            401 => Refusal::SignInFirst,
            403 if error.contains("CSRF") => Refusal::StalePage,
            403 => Refusal::NotAllowed,
            404 => Refusal::NotFound,
            409 if path.starts_with("alerts/channels/") => Refusal::FileChannel,
            409 if path.starts_with("users/") => Refusal::LastAdmin,
            409 if last == "erase" => Refusal::StillInUse,
            409 if matches!(
                path,
                "robots" | "users" | "invitations" | "profiles" | "rooms"
            ) =>
            {
                Refusal::NameTaken
            }
            409 => Refusal::AlreadyDecided,
            413 => Refusal::TooLarge,
            415 => Refusal::NotAPhoto,
            422 if last == "reject" || last == "resolve" => Refusal::ReasonNeeded,
            422 if path == "alerts/channels" => Refusal::BadChannel,
            422 if path == "alerts/contacts/me" => Refusal::BadContact,
            422 if last == "watches" => Refusal::BadWatch,
            422 if last == "roles" && path.starts_with("users/") => Refusal::BadRoles,
            400 | 422 => Refusal::Invalid,
            423 => Refusal::RobotStopped,
            429 => Refusal::TooManyTries,
            503 => Refusal::NoModels,
            _ => Refusal::Failed,
        }
    }

    /// The banner's words.
    pub fn text(self) -> &'static str {
        match self {
            Refusal::WrongPassword => "Wrong user name or password.",
            Refusal::SignInFirst => "Your session has ended: sign in again.",
            Refusal::NotAllowed => "Your account may not do this: ask an administrator.",
            Refusal::StalePage => "This page was out of date, so nothing was done: try again.",
            Refusal::NotFound => "It is not there any more: reload the page.",
            Refusal::AlreadyDecided => {
                "This plan was decided or changed already: the page shows its state now."
            }
            Refusal::NameTaken => "That name is taken: choose another.",
            Refusal::Invalid => "Something in the form is missing or not valid: check the fields.",
            Refusal::ReasonNeeded => "Rejecting a plan needs a reason.",
            Refusal::RobotStopped => "The robot is under an emergency stop: resume it first.",
            Refusal::TooManyTries => "Too many failed sign-ins: wait a few minutes and try again.",
            Refusal::TooLarge => {
                "The upload is too large (at most 32 MiB and 8192 pixels a side a photo)."
            }
            Refusal::NotAPhoto => {
                "Photos must be JPEG, PNG or WebP files, and depth maps 16-bit PNG."
            }
            Refusal::NoPhoto => "Choose at least one photo.",
            Refusal::NoModels => {
                "Perception is not installed on this server: run ./scripts/setup-models.sh."
            }
            Refusal::NoSuchForm => "There is no such form.",
            Refusal::CrossSite => "The form came from another site, so nothing was done.",
            Refusal::OutsidePhoto => {
                "The box or point lies outside the photo: draw or click inside it."
            }
            Refusal::UnknownLabel => "Pick a label from the list.",
            Refusal::OffTheFloor => {
                "That point is not on the floor as the camera sees it: click lower, where the floor is."
            }
            Refusal::NewerVersion => {
                "This is not the newest version of the analysis: open the newest one and correct that."
            }
            Refusal::BadCorrection => {
                "The correction could not be applied: check its fields (a dismissal needs a reason, a posture must be standing, sitting, resting, upright, lying or on_floor)."
            }
            Refusal::BadChannel => {
                "The channel was not saved: its settings cannot work. A webhook or ntfy topic needs an http(s) address (a webhook also its secret), a broker an mqtt:// address, e-mail an smtp://, smtps:// or smtp+starttls:// address with a sender and a recipient."
            }
            Refusal::BadContact => {
                "Not saved: choose at least one channel from the list, and write quiet hours as HH:MM-HH:MM (for example 22:00-07:00)."
            }
            Refusal::FileChannel => {
                "That channel is set in the configuration file: change it there."
            }
            Refusal::BadWatch => {
                "The watch was not made: a camera needs an http(s) snapshot address (its user name and password in their own fields), a robot a viewpoint; it looks every 10 s to a day, and night hours are HH:MM-HH:MM."
            }
            Refusal::WrongCurrentPassword => {
                "Your current password is not that: nothing was changed."
            }
            Refusal::BadPassword => {
                "A password needs at least 10 characters (a few words are easy to remember)."
            }
            Refusal::BadRoles => {
                "An account holds at least one role, and a viewer no other; your own roles another administrator changes."
            }
            Refusal::LastAdmin => "This is the last enabled administrator: make another one first.",
            Refusal::StillInUse => {
                "Not erased: a robot is working on a plan of it, or an alert about the room is not resolved. Cancel the plan or resolve the alert first."
            }
            Refusal::DeadLink => {
                "This link was used already or has run out: ask an administrator for a new one."
            }
            Refusal::Failed => "The server could not do this: see its log.",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_robot_is_online_within_the_limit_lost_after_it_and_offline_when_it_signed_off() {
        let limit = 30_000;
        assert_eq!(
            Connection::of(None, None, 100_000, limit),
            Connection::Offline
        );
        let idle = Some(RobotMode::Idle);
        assert_eq!(
            Connection::of(Some(70_000), idle, 100_000, limit),
            Connection::Online
        );
        assert_eq!(
            Connection::of(Some(69_999), idle, 100_000, limit),
            Connection::ConnectionLost
        );
        assert_eq!(
            Connection::of(Some(10_000), Some(RobotMode::Offline), 100_000, limit),
            Connection::Offline
        );
    }
    use serde::{Deserialize, Serialize};
    use std::fmt;

    #[test]
    fn wire_names_are_the_serde_names_and_parse_back() {
        fn check<T: Serialize + for<'de> Deserialize<'de> + PartialEq + fmt::Debug + Copy>(
            all: &[T],
            name: fn(T) -> &'static str,
            parse: fn(&str) -> Option<T>,
        ) {
            for v in all {
                let json = serde_json::to_string(v).expect("json");
                assert_eq!(json, format!("\"{}\"", name(*v)));
                assert_eq!(parse(name(*v)), Some(*v));
                let back: T = serde_json::from_str(&json).expect("back");
                assert_eq!(back, *v);
            }
            assert_eq!(parse("nonsense"), None);
        }
        check(PlanStatus::ALL, PlanStatus::as_str, PlanStatus::from_name);
        check(
            CommandStatus::ALL,
            CommandStatus::as_str,
            CommandStatus::from_name,
        );
        check(AlertLevel::ALL, AlertLevel::as_str, AlertLevel::from_name);
        check(AlertState::ALL, AlertState::as_str, AlertState::from_name);
        check(
            AlertEventKind::ALL,
            AlertEventKind::as_str,
            AlertEventKind::from_name,
        );
        check(
            DeliveryStatus::ALL,
            DeliveryStatus::as_str,
            DeliveryStatus::from_name,
        );
        check(
            ChannelKind::ALL,
            ChannelKind::as_str,
            ChannelKind::from_name,
        );
        check(Role::ALL, Role::as_str, Role::from_name);
        check(
            ProfileKind::ALL,
            ProfileKind::as_str,
            ProfileKind::from_name,
        );
        check(
            DepthEncoding::ALL,
            DepthEncoding::as_str,
            DepthEncoding::from_name,
        );
        check(Backend::ALL, Backend::as_str, Backend::from_name);
        check(AckOutcome::ALL, AckOutcome::as_str, AckOutcome::from_name);
        check(Notice::ALL, Notice::as_str, Notice::from_name);
        check(Refusal::ALL, Refusal::as_str, Refusal::from_name);
        assert_eq!(Refusal::of("auth/login", 401, ""), Refusal::WrongPassword);
        assert_eq!(
            Refusal::of("plans/plan-3/approve", 409, "plan-3 is queued"),
            Refusal::AlreadyDecided
        );
        assert_eq!(
            Refusal::of("plans/plan-3/approve", 403, "missing or wrong CSRF token"),
            Refusal::StalePage
        );
        for (path, status, refusal) in [
            ("rooms/4/erase", 409, Refusal::StillInUse),
            ("analyses/9/erase", 409, Refusal::StillInUse),
            ("users/2/roles", 409, Refusal::LastAdmin),
            ("users/2/disable", 409, Refusal::LastAdmin),
            ("users/2/roles", 422, Refusal::BadRoles),
            ("rooms/4/watches", 422, Refusal::BadWatch),
        ] {
            assert_eq!(Refusal::of(path, status, ""), refusal, "{path} {status}");
        }
        assert_eq!(PlanStatus::InProgress.to_string(), "in_progress");
        assert!(PlanStatus::InProgress.is_running() && !PlanStatus::Draft.is_running());
    }
}
