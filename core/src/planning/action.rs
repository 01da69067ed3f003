//! The base action library A_base and the plan that orders actions: each
//! action has a type, a target, a goal, constraints, the risks it answers
//! and the reason it exists.

use crate::geometry::{FloorPoint, Polygon};
use crate::risk::{Level, RiskId};
use crate::scene::Id;
use crate::space::path::PathPlan;
use serde::{Deserialize, Serialize};
use std::fmt;

/// The base action library.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActionKind {
    /// Drive to `goal_m`.
    Move,
    /// Pick up `target` and put it down at `goal_m`.
    Lift,
    /// Push `target` along the floor to `goal_m`.
    Push,
    /// Lead the person to `goal_m` along the path.
    Guide,
    /// Tell the user or caregiver `message`.
    Alert,
    /// Bring `target` to the person.
    Fetch,
    /// Wait `wait_s` seconds.
    Wait,
    /// Ask a person to do what the robot should not or cannot.
    RequestHuman,
    /// Ask the caregiver on the dashboard what they can answer from the
    /// photo (an unsure person's posture, a family the photo shows): a
    /// question on the page that never reaches a robot.
    AskCaregiver,
}

impl ActionKind {
    /// Whether the action changes the physical world (moves the robot or an object).
    pub fn is_physical(self) -> bool {
        matches!(
            self,
            ActionKind::Move
                | ActionKind::Lift
                | ActionKind::Push
                | ActionKind::Guide
                | ActionKind::Fetch
        )
    }

    /// Whether the action handles an object.
    pub fn handles_object(self) -> bool {
        matches!(
            self,
            ActionKind::Lift | ActionKind::Push | ActionKind::Fetch
        )
    }

    /// Fixed time the action takes beyond travel, seconds.
    pub fn base_duration_s(self) -> f64 {
        match self {
            ActionKind::Move => 0.0,
            ActionKind::Lift => 20.0,
            ActionKind::Push => 15.0,
            ActionKind::Guide => 10.0,
            ActionKind::Alert => 5.0,
            ActionKind::Fetch => 25.0,
            ActionKind::Wait => 0.0,
            ActionKind::RequestHuman => 5.0,
            ActionKind::AskCaregiver => 0.0,
        }
    }
}

impl fmt::Display for ActionKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            ActionKind::Move => "move",
            ActionKind::Lift => "lift",
            ActionKind::Push => "push",
            ActionKind::Guide => "guide",
            ActionKind::Alert => "alert",
            ActionKind::Fetch => "fetch",
            ActionKind::Wait => "wait",
            ActionKind::RequestHuman => "request_human",
            ActionKind::AskCaregiver => "ask_caregiver",
        })
    }
}

/// Who an alert or request is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Audience {
    /// The assisted person, by voice and screen.
    User,
    /// The caregiver, on the dashboard and phone.
    Caregiver,
    /// Both.
    Both,
}

/// An action's id, stable across plan iterations: `task/step`.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(transparent)]
pub struct ActionId(pub String);

impl fmt::Display for ActionId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

/// Limits an action must keep.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Constraints {
    /// Highest contact force, newtons.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub force_limit_n: Option<f64>,
    /// Highest speed, metres per second.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub speed_mps: Option<f64>,
    /// Zones it must stay out of.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub keep_out: Vec<String>,
    /// Ask the person and wait for a yes before doing it.
    #[serde(default)]
    pub requires_consent: bool,
}

/// One action a_i.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Action {
    /// Stable id.
    pub id: ActionId,
    /// Type t_i.
    pub kind: ActionKind,
    /// Target object obj_i.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub target: Option<Id>,
    /// Goal position pos_i, metres.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub goal_m: Option<FloorPoint>,
    /// What an alert or request says.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub message: Option<String>,
    /// Who an alert or request is for.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub audience: Option<Audience>,
    /// How urgent an alert is.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub urgency: Option<Level>,
    /// How long to wait, seconds.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub wait_s: Option<f64>,
    /// Limits.
    pub constraints: Constraints,
    /// The risks it answers.
    pub answers: Vec<RiskId>,
    /// Why it is in the plan, in plain language.
    pub reason: String,
    /// Movement distance d_i = |pos_i - pos_current|, metres.
    pub distance_m: f64,
    /// Expected duration, seconds.
    pub duration_s: f64,
    /// C_i in (0, 1]: 1 for a free action, falling with time and effort.
    pub cost_score: f64,
    /// Pri(a_i) = w_p P_k / max P + w_c C_i.
    pub priority: f64,
}

impl Action {
    /// A new action with no goal, message or numbers yet.
    pub fn new(id: impl Into<String>, kind: ActionKind, reason: impl Into<String>) -> Self {
        Action {
            id: ActionId(id.into()),
            kind,
            target: None,
            goal_m: None,
            message: None,
            audience: None,
            urgency: None,
            wait_s: None,
            constraints: Constraints::default(),
            answers: Vec::new(),
            reason: reason.into(),
            distance_m: 0.0,
            duration_s: 0.0,
            cost_score: 1.0,
            priority: 0.0,
        }
    }
}

/// A zone kind, in the shape of Nav2's costmap filters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum ZoneKind {
    /// Never enter.
    KeepOut,
    /// Enter no faster than `max_mps`.
    SpeedLimit {
        /// Metres per second.
        max_mps: f64,
    },
}

/// A keep-out or speed zone on the floor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Zone {
    /// Stable id.
    pub id: String,
    /// Keep-out or speed limit.
    #[serde(flatten)]
    pub kind: ZoneKind,
    /// The zone's outline, metres.
    pub polygon: Polygon,
    /// The risks it answers.
    pub answers: Vec<RiskId>,
    /// Why it exists.
    pub reason: String,
}

/// What a task does for its risk.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TaskKind {
    /// Move obstacles out of a passage.
    ClearPassage,
    /// Bring a needed object within reach.
    BringWithinReach,
    /// Keep the robot clear of an object.
    AvoidCollision,
    /// Make a hazard safe or call for help.
    MitigateHazard,
    /// Help a person who may have fallen.
    AssistPerson,
    /// Make the route passable or go slowly.
    SecureRoute,
    /// Hand over to a person.
    Escalate,
    /// Lead the person to their goal.
    GuideUser,
}

/// A task T_k for one risk.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Task {
    /// Stable id.
    pub id: String,
    /// What it does.
    pub kind: TaskKind,
    /// The risks it answers.
    pub risks: Vec<RiskId>,
    /// Its actions in order.
    pub actions: Vec<ActionId>,
    /// The task's priority: w_p P_k / max P + w_c C_task.
    pub priority: f64,
}

/// The route a plan's path is for.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RouteSpec {
    /// `user` or `robot`.
    pub who: String,
    /// Start, metres.
    pub from: FloorPoint,
    /// Goal, metres.
    pub to: FloorPoint,
}

/// An action sequence A with its path, zones and totals.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    /// Which loop iteration made it, from 1.
    pub iteration: u32,
    /// Which planner made it.
    pub planner: String,
    /// Tasks, in execution order.
    pub tasks: Vec<Task>,
    /// Actions, in execution order (a total order).
    pub actions: Vec<Action>,
    /// Keep-out and speed zones for all motion.
    pub zones: Vec<Zone>,
    /// The route the path serves.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub route: Option<RouteSpec>,
    /// The path, when one was found.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub path: Option<PathPlan>,
    /// Why there is no path, when there is none.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub path_problem: Option<String>,
    /// Plain-language guidance for the assisted person.
    pub guidance: Vec<String>,
    /// What the planner assumed (a default robot position, say).
    pub assumptions: Vec<String>,
    /// Risks that no action or zone answers.
    pub unaddressed: Vec<RiskId>,
    /// What changed since the previous iteration and why.
    pub changes: Vec<String>,
    /// Sum of d_i, metres.
    pub total_distance_m: f64,
    /// Sum of durations, seconds.
    pub total_duration_s: f64,
}

/// A check named at approval that is not one of the plan's `request_human`
/// checks.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0} is not a request_human check of this plan")]
pub struct UnknownCheck(pub String);

impl Plan {
    /// The plan's checks for someone in the room (`request_human`).
    pub fn checks(&self) -> impl Iterator<Item = &Action> {
        self.actions
            .iter()
            .filter(|a| a.kind == ActionKind::RequestHuman)
    }

    /// The plan with only the `request_human` checks named in `keep` (the
    /// ones the caregiver chose to send when approving); every other action
    /// stays. A name that is not one of its checks is refused.
    pub fn keeping_checks(&self, keep: &[String]) -> Result<Plan, UnknownCheck> {
        if let Some(bad) = keep.iter().find(|k| !self.checks().any(|a| a.id.0 == **k)) {
            return Err(UnknownCheck(bad.clone()));
        }
        let mut plan = self.clone();
        plan.actions
            .retain(|a| a.kind != ActionKind::RequestHuman || keep.contains(&a.id.0));
        Ok(plan)
    }

    /// The action with this id.
    pub fn action(&self, id: &ActionId) -> Option<&Action> {
        self.actions.iter().find(|a| &a.id == id)
    }

    /// Whether some action or zone answers the risk.
    pub fn answers(&self, risk: &RiskId) -> bool {
        self.actions.iter().any(|a| a.answers.contains(risk))
            || self.zones.iter().any(|z| z.answers.contains(risk))
    }

    /// Whether a person is asked about `risk`: a `request_human` check,
    /// or a question on the page.
    pub fn asks_about(&self, risk: &RiskId) -> bool {
        self.actions.iter().any(|a| {
            matches!(a.kind, ActionKind::RequestHuman | ActionKind::AskCaregiver)
                && a.answers.contains(risk)
        })
    }

    /// Whether an alert answers the risk.
    pub fn alerts_for(&self, risk: &RiskId) -> bool {
        self.actions
            .iter()
            .any(|a| a.kind == ActionKind::Alert && a.answers.contains(risk))
    }
}
