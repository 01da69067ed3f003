//! Robot capability profiles: what a robot can lift, push, reach and how
//! fast it moves, used to decide whether an action is feasible.

use crate::units::{Kilograms, Metres, MetresPerSecond};
use serde::{Deserialize, Serialize};

/// What a robot can do.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotProfile {
    /// Display name.
    pub name: String,
    /// Radius of the robot's base, metres.
    pub radius_m: Metres,
    /// Heaviest object it can lift and carry, kilograms.
    pub payload_kg: Kilograms,
    /// Heaviest object it can push along the floor, kilograms.
    pub push_max_kg: Kilograms,
    /// Highest point its gripper reaches above the floor, metres.
    pub reach_height_m: Metres,
    /// How far its gripper reaches from the base edge, metres.
    pub arm_reach_m: Metres,
    /// It can push objects.
    pub can_push: bool,
    /// It can grasp and lift objects.
    pub can_grasp: bool,
    /// It can guide a person (a handle or a lead light).
    pub can_guide: bool,
    /// Cruise speed, metres per second.
    pub speed_mps: MetresPerSecond,
    /// Speed near people, metres per second.
    pub slow_speed_mps: MetresPerSecond,
    /// Highest contact force it applies, newtons.
    pub force_limit_n: f64,
}

/// No preset has this name.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("unknown robot {0:?}; presets are {presets}", presets = ROBOT_PRESETS.join(", "))]
pub struct UnknownRobot(pub String);

/// Names of the built-in robot presets.
pub const ROBOT_PRESETS: &[&str] = &["assistant", "base"];

impl Default for RobotProfile {
    fn default() -> Self {
        RobotProfile {
            name: "assistant".into(),
            radius_m: Metres::of(0.25),
            payload_kg: Kilograms::of(2.0),
            push_max_kg: Kilograms::of(15.0),
            reach_height_m: Metres::of(1.3),
            arm_reach_m: Metres::of(0.5),
            can_push: true,
            can_grasp: true,
            can_guide: true,
            speed_mps: MetresPerSecond::of(0.5),
            slow_speed_mps: MetresPerSecond::of(0.25),
            force_limit_n: 40.0,
        }
    }
}

impl RobotProfile {
    /// A preset: `assistant` is a mobile manipulator; `base` a mobile base with a bumper and no arm.
    pub fn preset(name: &str) -> Result<Self, UnknownRobot> {
        match name {
            "assistant" => Ok(RobotProfile::default()),
            "base" => Ok(RobotProfile {
                name: "base".into(),
                payload_kg: Kilograms::of(0.0),
                push_max_kg: Kilograms::of(10.0),
                reach_height_m: Metres::of(0.0),
                arm_reach_m: Metres::of(0.1),
                can_grasp: false,
                ..RobotProfile::default()
            }),
            other => Err(UnknownRobot(other.into())),
        }
    }
}
