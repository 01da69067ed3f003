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
        /// A command failed or ran out of attempts.
        Failed => "failed",
        /// Cancelled by a caregiver or an emergency stop.
        Cancelled => "cancelled",
    }
}

impl PlanStatus {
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
        /// The robot reported failure, or it ran out of attempts.
        Failed => "failed",
        /// Cancelled: an earlier command failed, a caregiver cancelled, or an emergency stop.
        Cancelled => "cancelled",
    }
}

named! {
    /// How urgent an alert is.
    pub enum AlertLevel {
        /// Someone should act now: a High risk, a failed command, an emergency stop.
        High => "high",
        /// For the record.
        Info => "info",
    }
}

named! {
    /// What a user may do.
    pub enum Role {
        /// Runs analyses, approves or rejects plans, tunes profiles, stops robots.
        Caregiver => "caregiver",
        /// Manages accounts and robots.
        Admin => "admin",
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
        /// Not done; the ack says why in `reason`.
        Failed => "failed",
    }
}

#[cfg(test)]
mod tests {
    use super::*;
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
        assert_eq!(PlanStatus::InProgress.to_string(), "in_progress");
        assert!(PlanStatus::InProgress.is_running() && !PlanStatus::Draft.is_running());
    }
}
