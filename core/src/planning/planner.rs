//! The built-in planning agent: each risk becomes a task of actions from the
//! base library, checked for feasibility against the scene and the robot,
//! ordered by Pri(a_i), sequenced through the state model, with a path.
//!
//! The first draft is the cheapest plan that answers every risk. Evaluation
//! feedback arrives as typed suggestions that change the [`PlanPolicy`]:
//! more alerts, consent before handling belongings, announcing intent,
//! slowing near people, escalating to a person.

use crate::geometry::{FloorPoint, FloorRect, Polygon, Segment};
pub use crate::messages::PlanInput;
use crate::messages::{Suggestion, SuggestionKind};
use crate::planning::action::{
    Action, ActionId, ActionKind, Audience, Plan, RouteSpec, Task, TaskKind, Zone, ZoneKind,
};
use crate::planning::transition::{State, World, step};
use crate::profile::Mobility;
use crate::risk::{Level, Risk, RiskCategory, RiskId, RuleId};
use crate::robot::RobotProfile;
use crate::scene::{Id, SceneDescription, SceneObject};
use crate::space::distance::DistanceField;
use crate::space::scene_grid::GridRequest;
use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;

/// Radius of the keep-out zone around a fire, metres.
pub const FIRE_KEEP_OUT_M: f64 = 1.5;
/// How long to wait for a moving obstacle to pass, seconds.
pub const WAIT_FOR_MOVING_S: f64 = 10.0;
/// Effort added to an action's cost per kilogram-metre moved, seconds.
const EFFORT_S_PER_KG_M: f64 = 2.0;
/// C_i = 1 / (1 + cost / COST_REFERENCE_S).
const COST_REFERENCE_S: f64 = 60.0;

/// What the planner does beyond the cheapest plan; evaluation feedback changes it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanPolicy {
    /// Risks at or above this level get an alert.
    pub alert_min_level: Level,
    /// Further risks that get an alert.
    pub alert_risks: BTreeSet<RiskId>,
    /// Actions that ask for consent first.
    pub consent_actions: BTreeSet<ActionId>,
    /// Tell the user before each physical task.
    pub announce_intent: bool,
    /// Speed limits around people and pets.
    pub slow_near_people: bool,
    /// Actions replaced by a request to a person.
    pub forbid_actions: BTreeSet<ActionId>,
    /// Risks that get a request to a person.
    pub escalate_risks: BTreeSet<RiskId>,
}

impl Default for PlanPolicy {
    fn default() -> Self {
        PlanPolicy {
            alert_min_level: Level::High,
            alert_risks: BTreeSet::new(),
            consent_actions: BTreeSet::new(),
            announce_intent: false,
            slow_near_people: false,
            forbid_actions: BTreeSet::new(),
            escalate_risks: BTreeSet::new(),
        }
    }
}

impl PlanPolicy {
    /// Applies suggestions in order; returns what changed, in words.
    pub fn apply(&mut self, suggestions: &[Suggestion]) -> Vec<String> {
        let mut changes = Vec::new();
        for s in suggestions {
            let changed = match &s.kind {
                SuggestionKind::AddAlert { risk } => self.alert_risks.insert(risk.clone()),
                SuggestionKind::AskConsent { action } => {
                    self.consent_actions.insert(action.clone())
                }
                SuggestionKind::AnnounceIntent => {
                    !std::mem::replace(&mut self.announce_intent, true)
                }
                SuggestionKind::SlowNearPeople => {
                    !std::mem::replace(&mut self.slow_near_people, true)
                }
                SuggestionKind::AvoidContact { action } => {
                    self.forbid_actions.insert(action.clone())
                }
                SuggestionKind::EscalateToHuman { risk } | SuggestionKind::AddressRisk { risk } => {
                    self.escalate_risks.insert(risk.clone())
                }
                // The built-in planner always gives reasons and links, and
                // always asks a person to check what is unresolved; nothing to change.
                SuggestionKind::AddReason { .. }
                | SuggestionKind::LinkRisk { .. }
                | SuggestionKind::CheckUnresolved { .. } => false,
            };
            if changed {
                changes.push(format!("{} (from {} feedback)", s.text, s.dimension));
            }
        }
        changes
    }
}

/// Why an action cannot be done by this robot in this scene.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Infeasible {
    /// The target is not in the scene.
    #[error("{0} is not an object of the scene")]
    UnknownObject(String),
    /// The robot lacks a capability.
    #[error("the robot cannot {0}")]
    Capability(&'static str),
    /// The object is too heavy.
    #[error("{what} weighs {mass_kg:.1} kg{assumed}, more than the robot can {verb} ({limit_kg:.1} kg)", assumed = if *.assumed { " (typical for its class)" } else { "" })]
    TooHeavy {
        /// The object.
        what: String,
        /// Its mass, kilograms.
        mass_kg: f64,
        /// Whether the mass was assumed.
        assumed: bool,
        /// The robot's limit, kilograms.
        limit_kg: f64,
        /// lift or push.
        verb: &'static str,
    },
    /// The object is out of the arm's reach.
    #[error("{what} is at {height_m:.2} m, above the robot's reach of {reach_m:.2} m")]
    TooHigh {
        /// The object.
        what: String,
        /// Its height, metres.
        height_m: f64,
        /// The robot's reach, metres.
        reach_m: f64,
    },
    /// The target is a person or a pet.
    #[error("{0} is a living being; the robot does not handle people or animals")]
    Living(String),
}

/// Feasible(a_i): the target is an object of the scene and the robot is capable.
pub fn feasible(
    scene: &SceneDescription,
    robot: &RobotProfile,
    a: &Action,
) -> Result<(), Infeasible> {
    if !a.kind.handles_object() {
        return match a.kind {
            ActionKind::Guide if !robot.can_guide => Err(Infeasible::Capability("guide a person")),
            _ => Ok(()),
        };
    }
    let id = a
        .target
        .as_ref()
        .ok_or(Infeasible::UnknownObject("(no target)".into()))?;
    let o = scene
        .object(id)
        .ok_or_else(|| Infeasible::UnknownObject(id.to_string()))?;
    if o.category.moves_by_itself() {
        return Err(Infeasible::Living(label(o)));
    }
    let (mass, assumed) = o.mass();
    match a.kind {
        ActionKind::Push => {
            if !robot.can_push {
                return Err(Infeasible::Capability("push"));
            }
            if mass > robot.push_max_kg.get() {
                return Err(Infeasible::TooHeavy {
                    what: label(o),
                    mass_kg: mass,
                    assumed,
                    limit_kg: robot.push_max_kg.get(),
                    verb: "push",
                });
            }
        }
        _ => {
            if !robot.can_grasp {
                return Err(Infeasible::Capability("grasp"));
            }
            if mass > robot.payload_kg.get() {
                return Err(Infeasible::TooHeavy {
                    what: label(o),
                    mass_kg: mass,
                    assumed,
                    limit_kg: robot.payload_kg.get(),
                    verb: "lift",
                });
            }
            let h = o.elevation_m.map_or(0.0, |e| e.get());
            if h > robot.reach_height_m.get() {
                return Err(Infeasible::TooHigh {
                    what: label(o),
                    height_m: h,
                    reach_m: robot.reach_height_m.get(),
                });
            }
        }
    }
    Ok(())
}

fn label(o: &SceneObject) -> String {
    if o.label.is_empty() {
        o.id.to_string()
    } else {
        format!("the {} ({})", o.label, o.id)
    }
}

fn at(p: FloorPoint) -> String {
    format!("({:.1}, {:.1}) m", p.x_m, p.y_m)
}

/// A task being drafted.
struct Draft {
    kind: TaskKind,
    risks: Vec<RiskId>,
    actions: Vec<Action>,
    zones: Vec<Zone>,
    priority_risk: f64,
}

struct Planner<'a> {
    input: PlanInput<'a>,
    policy: &'a PlanPolicy,
    field: std::rc::Rc<DistanceField>,
    robot_start: FloorPoint,
    routes: Vec<Segment>,
    /// Passage corridors widened by the safety buffer: nothing is put down there.
    passage_zones: Vec<Polygon>,
}

/// The built-in planner.
pub fn builtin_plan(input: PlanInput<'_>, policy: &PlanPolicy, iteration: u32) -> Plan {
    let scene = input.scene;
    let mut assumptions = Vec::new();
    let robot_start = match scene.robot {
        Some(r) => r.position_m,
        None => {
            assumptions.push("the robot's position is unknown; it is assumed to start below the camera at (0, 0) m".into());
            FloorPoint::new(0.0, 0.0)
        }
    };
    // The same grid the risk agent used: everything but the user and their mobility aid.
    let user_at = scene.user_position();
    let exclude = scene.user_and_aids();
    let cover: Vec<FloorPoint> = [
        Some(robot_start),
        user_at,
        scene.user.as_ref().and_then(|u| u.goal_m),
    ]
    .into_iter()
    .flatten()
    .collect();
    let field = input.costmap.field(&GridRequest {
        exclude: &exclude,
        cover: &cover,
        ..GridRequest::default()
    });
    let mut routes = Vec::new();
    if let Some(u) = scene.user_position() {
        routes.push(Segment {
            from: robot_start,
            to: u,
        });
        if let Some(g) = scene.user.as_ref().and_then(|u| u.goal_m) {
            routes.push(Segment { from: u, to: g });
        }
    }
    let buffer = input.profile.thresholds.safety_buffer_m.get();
    let passage_zones = scene
        .passages
        .iter()
        .map(|ps| {
            ps.centerline
                .corridor(ps.nominal_width_m.get() + 2.0 * buffer)
        })
        .collect();
    let planner = Planner {
        input,
        policy,
        field,
        robot_start,
        routes,
        passage_zones,
    };
    planner.run(iteration, assumptions)
}

impl Planner<'_> {
    fn run(&self, iteration: u32, assumptions: Vec<String>) -> Plan {
        let risks = &self.input.risks.risks;
        let p_max = self.input.risks.max_priority().max(f64::EPSILON);
        let mut drafts: Vec<Draft> = Vec::new();
        // Objects already handled, with the action that handles them.
        for r in risks {
            let mut d = self.task_for(r, &drafts);
            match d.as_mut() {
                Some(d) => {
                    d.priority_risk = r.priority / p_max;
                }
                None => continue,
            }
            drafts.extend(d);
        }
        if let Some(g) = self.guide_task(risks, p_max) {
            drafts.push(g);
        }
        drafts.extend(self.check_tasks());
        merge_duplicates(&mut drafts);
        let mut alerted = BTreeSet::new();
        for d in &mut drafts {
            self.apply_policy(d, &mut alerted);
        }
        if self.policy.slow_near_people {
            drafts.push(self.slow_zones());
        }
        // Pri per task: w_p P_k / max P + w_c C_task; the guide task goes last
        // because it needs the passages cleared (state transitions).
        let w = self.input.profile.action_weights;
        let mut tasks: Vec<(f64, usize, Draft)> = drafts
            .into_iter()
            .enumerate()
            .map(|(i, d)| {
                let secs: f64 = d.actions.iter().map(|a| self.estimate_s(a)).sum();
                let c = 1.0 / (1.0 + secs / COST_REFERENCE_S);
                (w.priority() * d.priority_risk + w.cost() * c, i, d)
            })
            .collect();
        tasks.sort_by(|a, b| {
            let guide = |d: &Draft| d.kind == TaskKind::GuideUser;
            guide(&a.2)
                .cmp(&guide(&b.2))
                .then(b.0.total_cmp(&a.0))
                .then(a.1.cmp(&b.1))
        });
        self.finish(iteration, tasks, assumptions)
    }

    /// A check for each unchecked family that can be High (behaviour.md §5): the
    /// plan says what MARS could not check. What only someone in the room
    /// can check is a `request_human`; the rest is a question on the page.
    /// Unsure people are risks of their own and get their question from
    /// the escalation task.
    fn check_tasks(&self) -> Vec<Draft> {
        self.input
            .risks
            .coverage
            .unresolved
            .iter()
            .filter(|u| self.input.risks.get(&u.id).is_none())
            .map(|u| {
                let ids = std::slice::from_ref(&u.id);
                let action = if u.in_room {
                    self.request(
                        format!("{}/check", u.id),
                        u.text.clone(),
                        ids,
                        "MARS could not check this from the photo, and only someone in the room can",
                    )
                } else {
                    self.ask(
                        format!("{}/ask", u.id),
                        u.text.clone(),
                        ids,
                        "MARS could not check this from the photo; the caregiver can, on the page",
                    )
                };
                Draft {
                    kind: TaskKind::Escalate,
                    risks: vec![u.id.clone()],
                    actions: vec![action],
                    zones: Vec::new(),
                    priority_risk: 0.5,
                }
            })
            .collect()
    }

    fn risk_level(&self, id: &RiskId) -> Option<&Risk> {
        self.input.risks.get(id)
    }

    /// Rough duration before sequencing, for ordering, seconds.
    fn estimate_s(&self, a: &Action) -> f64 {
        a.kind.base_duration_s() + a.wait_s.unwrap_or(0.0)
    }

    fn alert(
        &self,
        id: String,
        audience: Audience,
        urgency: Level,
        message: String,
        answers: &[RiskId],
        reason: &str,
    ) -> Action {
        let mut a = Action::new(id, ActionKind::Alert, reason);
        a.audience = Some(audience);
        a.urgency = Some(urgency);
        a.message = Some(message);
        a.answers = answers.to_vec();
        a
    }

    /// A question on the page for the caregiver.
    fn ask(&self, id: String, message: String, answers: &[RiskId], reason: &str) -> Action {
        let mut a = Action::new(id, ActionKind::AskCaregiver, reason);
        a.audience = Some(Audience::Caregiver);
        a.message = Some(message);
        a.answers = answers.to_vec();
        a
    }

    fn request(&self, id: String, message: String, answers: &[RiskId], reason: &str) -> Action {
        let mut a = Action::new(id, ActionKind::RequestHuman, reason);
        a.audience = Some(Audience::Caregiver);
        a.message = Some(message);
        a.answers = answers.to_vec();
        a
    }

    /// A free spot next to `o` for the robot to stand, nearest to `from`.
    fn approach(&self, o: &SceneObject, from: FloorPoint) -> FloorPoint {
        let Some(f) = o.footprint else { return from };
        let c = f.centre_m;
        let half = f.width_m.get().max(f.depth_m.get()) / 2.0;
        let r = self.input.robot.radius_m.get();
        let dist = half + r + 0.05;
        let mut best: Option<(f64, FloorPoint)> = None;
        for k in 0..16 {
            let t = f64::from(k) * std::f64::consts::PI / 8.0;
            let p = FloorPoint::new(c.x_m + dist * t.cos(), c.y_m + dist * t.sin());
            let ok = self
                .field
                .spec()
                .cell_of(p)
                .is_some_and(|cell| self.field.fits(cell, r));
            if ok && best.is_none_or(|(d, _)| p.distance(from) < d) {
                best = Some((p.distance(from), p));
            }
        }
        // When nothing around is free, approach along the line from `from`.
        best.map_or_else(
            || {
                let d = c.distance(from).max(f64::EPSILON);
                c.lerp(from, (dist / d).min(1.0))
            },
            |(_, p)| p,
        )
    }

    /// A free spot to put `o` down: off every passage and route, nearest first.
    fn aside(&self, o: &SceneObject) -> Option<FloorPoint> {
        let f = o.footprint?;
        let c = f.centre_m;
        let half_diag = f.width_m.get().hypot(f.depth_m.get()) / 2.0;
        let buffer = self.input.profile.thresholds.safety_buffer_m.get();
        let body = self
            .input
            .profile
            .footprint
            .radius_m()
            .max(self.input.robot.radius_m.get());
        for ring in 1..=10 {
            let dist = 0.3 * f64::from(ring) + half_diag;
            let mut best: Option<(f64, FloorPoint)> = None;
            for k in 0..16 {
                let t = f64::from(k) * std::f64::consts::PI / 8.0;
                let p = FloorPoint::new(c.x_m + dist * t.cos(), c.y_m + dist * t.sin());
                let Some(cell) = self.field.spec().cell_of(p) else {
                    continue;
                };
                if self.field.clearance_m(cell) < half_diag + 0.05 {
                    continue;
                }
                let rect = FloorRect::centred(p, f.width_m.get(), f.depth_m.get());
                let on_route = self
                    .routes
                    .iter()
                    .any(|s| rect.distance_to_segment(s) < body + buffer);
                if on_route {
                    continue;
                }
                let poly = rect.polygon();
                let in_passage = self.passage_zones.iter().any(|z| {
                    let b = z.bounds();
                    // Cheap bounds test before the polygon clip.
                    rect.max_x > b.min_x
                        && rect.min_x < b.max_x
                        && rect.max_y > b.min_y
                        && rect.min_y < b.max_y
                        && poly.convex_intersection_area(z) > 0.0
                });
                if in_passage {
                    continue;
                }
                let d = p.distance(self.robot_start);
                if best.is_none_or(|(bd, _)| d < bd) {
                    best = Some((d, p));
                }
            }
            if let Some((_, p)) = best {
                return Some(p);
            }
        }
        None
    }

    /// Move next to an object, then push or lift it aside; a request to a person when infeasible.
    fn clear_object(
        &self,
        prefix: &str,
        o: &SceneObject,
        answers: &[RiskId],
        purpose: &str,
    ) -> Vec<Action> {
        if o.category.moves_by_itself() {
            return vec![self.alert(
                format!("{prefix}/ask-{}", o.id),
                Audience::Both,
                Level::Medium,
                format!("Please ask {} to make way {purpose}.", label(o)),
                answers,
                "people and animals are asked, never moved",
            )];
        }
        let Some(goal) = self.aside(o) else {
            let mut r = self.request(
                format!("{prefix}/human-{}", o.id),
                format!(
                    "Please move {} {purpose}: there is no free spot the robot can put it.",
                    label(o)
                ),
                answers,
                "no free floor space off the passages was found",
            );
            r.target = Some(o.id.clone());
            return vec![r];
        };
        let mut handle = Action::new(format!("{prefix}/lift-{}", o.id), ActionKind::Lift, "");
        handle.target = Some(o.id.clone());
        handle.goal_m = Some(goal);
        handle.answers = answers.to_vec();
        let lift = feasible(self.input.scene, self.input.robot, &handle);
        if lift.is_err() {
            handle.kind = ActionKind::Push;
            handle.id = ActionId(format!("{prefix}/push-{}", o.id));
        }
        match feasible(self.input.scene, self.input.robot, &handle) {
            Ok(()) => {
                handle.reason = format!(
                    "{} {} to {} {purpose}{}",
                    if handle.kind == ActionKind::Lift {
                        "lift"
                    } else {
                        "push"
                    },
                    label(o),
                    at(goal),
                    lift.err()
                        .map(|e| format!(" (pushed because {e})"))
                        .unwrap_or_default()
                );
                handle.constraints.force_limit_n = Some(self.input.robot.force_limit_n);
                let from = if handle.kind == ActionKind::Push {
                    // Stand on the far side from the goal to push towards it.
                    let c = o.position().unwrap_or(goal);
                    c.lerp(goal, -1.0)
                } else {
                    self.robot_start
                };
                let mut mv = Action::new(
                    format!("{prefix}/move-{}", o.id),
                    ActionKind::Move,
                    format!(
                        "go to {} to {} it",
                        label(o),
                        if handle.kind == ActionKind::Lift {
                            "lift"
                        } else {
                            "push"
                        }
                    ),
                );
                mv.goal_m = Some(self.approach(o, from));
                mv.target = Some(o.id.clone());
                mv.answers = answers.to_vec();
                vec![mv, handle]
            }
            Err(e) => {
                let mut r = self.request(
                    format!("{prefix}/human-{}", o.id),
                    format!("Please move {} {purpose}.", label(o)),
                    answers,
                    &format!("the robot cannot move it: {e}"),
                );
                r.target = Some(o.id.clone());
                vec![r]
            }
        }
    }

    fn zone(
        &self,
        id: String,
        kind: ZoneKind,
        polygon: Polygon,
        answers: &[RiskId],
        reason: String,
    ) -> Zone {
        Zone {
            id,
            kind,
            polygon,
            answers: answers.to_vec(),
            reason,
        }
    }

    fn task_for(&self, r: &Risk, drafts: &[Draft]) -> Option<Draft> {
        let scene = self.input.scene;
        let object = r.location.objects.first().and_then(|id| scene.object(id));
        let mut d = Draft {
            kind: TaskKind::Escalate,
            risks: vec![r.id.clone()],
            actions: Vec::new(),
            zones: Vec::new(),
            priority_risk: 0.0,
        };
        match r.category {
            RiskCategory::Obstruction => self.obstruction_task(r, &mut d),
            RiskCategory::Accessibility => self.accessibility_task(r, object?, &mut d),
            RiskCategory::Collision => self.collision_task(r, object?, drafts, &mut d)?,
            RiskCategory::UserSafety => self.safety_task(r, object, &mut d),
            RiskCategory::NavigationFeasibility => self.navigation_task(r, drafts, &mut d),
            RiskCategory::Others => self.escalation_task(r, &mut d),
        }
        Some(d)
    }

    /// Clear the passage: move what blocks it, or tell the person when it is
    /// narrow by construction.
    fn obstruction_task(&self, r: &Risk, d: &mut Draft) {
        let scene = self.input.scene;
        let ids = std::slice::from_ref(&r.id);
        let prefix = r.id.as_str();
        d.kind = TaskKind::ClearPassage;
        let passage = r
            .location
            .passage
            .as_ref()
            .map(|p| p.to_string())
            .unwrap_or_default();
        for id in &r.location.objects {
            if let Some(o) = scene.object(id) {
                let purpose = format!("out of {passage}");
                d.actions
                    .extend(self.clear_object(prefix, o, ids, &purpose));
            }
        }
        if d.actions.is_empty() {
            // A passage narrow by construction: nothing to move.
            d.kind = TaskKind::SecureRoute;
            d.actions.push(self.alert(
                format!("{prefix}/inform"),
                Audience::Both,
                r.level,
                r.description.clone(),
                ids,
                "the passage is narrow by construction; the person should know",
            ));
        }
    }

    /// Bring the object within reach: offer help for a stretch, fetch it when
    /// the robot can, else ask a person.
    fn accessibility_task(&self, r: &Risk, o: &SceneObject, d: &mut Draft) {
        let scene = self.input.scene;
        let robot = self.input.robot;
        let first_rule = r.findings.first().map(|f| f.rule);
        let ids = std::slice::from_ref(&r.id);
        let prefix = r.id.as_str();
        d.kind = TaskKind::BringWithinReach;
        if first_rule == Some(RuleId::Stretch) {
            d.actions.push(self.alert(
                format!("{prefix}/offer"),
                Audience::User,
                Level::Low,
                format!(
                    "{} is a stretch away; I can bring it if you ask.",
                    capital(&label(o))
                ),
                ids,
                "reachable with stretching: offer help rather than act",
            ));
        } else {
            let mut fetch = Action::new(
                format!("{prefix}/fetch-{}", o.id),
                ActionKind::Fetch,
                format!("bring {} within the user's reach", label(o)),
            );
            fetch.target = Some(o.id.clone());
            fetch.answers = ids.to_vec();
            if let Some(u) = scene.user_position() {
                // Hand over in front of the person, not on top of them.
                let gap = self.input.profile.footprint.radius_m() + robot.radius_m.get();
                let from = o.position().unwrap_or(self.robot_start);
                let dd = u.distance(from).max(f64::EPSILON);
                fetch.goal_m = Some(u.lerp(from, (gap / dd).min(1.0)));
            }
            match feasible(scene, robot, &fetch) {
                Ok(()) => {
                    let mut mv = Action::new(
                        format!("{prefix}/move-{}", o.id),
                        ActionKind::Move,
                        format!("go to {} to pick it up", label(o)),
                    );
                    mv.goal_m = Some(self.approach(o, self.robot_start));
                    mv.target = Some(o.id.clone());
                    mv.answers = ids.to_vec();
                    fetch.constraints.force_limit_n = Some(robot.force_limit_n);
                    d.actions.extend([mv, fetch]);
                }
                Err(e) => d.actions.push(self.request(
                    format!("{prefix}/human-{}", o.id),
                    format!("Please bring {} within the user's reach.", label(o)),
                    ids,
                    &format!("the robot cannot fetch it: {e}"),
                )),
            }
        }
    }

    /// Avoid the collision: wait and slow down for what moves, keep out of
    /// what stands; nothing when an earlier task moves the object anyway.
    /// `None` when the object has no footprint (no task).
    fn collision_task(
        &self,
        r: &Risk,
        o: &SceneObject,
        drafts: &[Draft],
        d: &mut Draft,
    ) -> Option<()> {
        let robot = self.input.robot;
        let ids = std::slice::from_ref(&r.id);
        let prefix = r.id.as_str();
        d.kind = TaskKind::AvoidCollision;
        // Already moved by an earlier task? Then that move answers this risk too.
        if drafts.iter().any(|t| {
            t.actions
                .iter()
                .any(|a| a.kind.handles_object() && a.target.as_ref() == Some(&o.id))
        }) {
            return Some(());
        }
        let f = o.footprint?;
        let buffer = self.input.profile.thresholds.safety_buffer_m.get();
        if o.attributes.moving || o.category.moves_by_itself() {
            let mut w = Action::new(
                format!("{prefix}/wait"),
                ActionKind::Wait,
                format!("wait for {} to leave the path", label(o)),
            );
            w.wait_s = Some(WAIT_FOR_MOVING_S);
            w.answers = ids.to_vec();
            d.actions.push(w);
            d.zones.push(
                self.zone(
                    format!("{prefix}/slow"),
                    ZoneKind::SpeedLimit {
                        max_mps: robot.slow_speed_mps.get(),
                    },
                    f.rect()
                        .inflate(self.input.profile.thresholds.near_m.get())
                        .polygon(),
                    ids,
                    format!("slow down around {}, which moves", label(o)),
                ),
            );
        } else {
            d.zones.push(self.zone(
                format!("{prefix}/keep-out"),
                ZoneKind::KeepOut,
                f.rect().inflate(buffer).polygon(),
                ids,
                format!("keep {buffer:.2} m from {}", label(o)),
            ));
        }
        Some(())
    }

    /// Secure the route: slow down where it is tight, rely on a clearing
    /// task that moves things, else ask a person to clear a way.
    fn navigation_task(&self, r: &Risk, drafts: &[Draft], d: &mut Draft) {
        let robot = self.input.robot;
        let first_rule = r.findings.first().map(|f| f.rule);
        let ids = std::slice::from_ref(&r.id);
        let prefix = r.id.as_str();
        d.kind = TaskKind::SecureRoute;
        match first_rule {
            Some(RuleId::ComplexRoute) => {
                let c = r.location.floor_m.unwrap_or(self.robot_start);
                d.zones.push(self.zone(
                    format!("{prefix}/slow"),
                    ZoneKind::SpeedLimit {
                        max_mps: robot.slow_speed_mps.get(),
                    },
                    FloorRect::centred(c, 1.2, 1.2).polygon(),
                    ids,
                    "slow down where the route is tight".into(),
                ));
            }
            Some(RuleId::RouteNeedsClearing)
                if drafts.iter().any(|t| {
                    t.kind == TaskKind::ClearPassage
                        && t.actions.iter().any(|a| a.kind.handles_object())
                }) =>
            {
                // The clearing task's moves answer this risk too.
            }
            _ => d.actions.push(self.request(
                format!("{prefix}/human"),
                format!("{}. Please clear a way.", r.description),
                ids,
                "no route the robot can make by itself",
            )),
        }
    }

    /// Outside what MARS knows how to judge: a person takes a look.
    fn escalation_task(&self, r: &Risk, d: &mut Draft) {
        let ids = std::slice::from_ref(&r.id);
        let prefix = r.id.as_str();
        d.kind = TaskKind::Escalate;
        if r.findings.iter().all(|f| f.rule.is_question()) {
            // The caregiver sees the photo: what a person there is doing is
            // answered on the page (the posture correction), not in the room.
            d.actions.push(self.ask(
                format!("{prefix}/ask"),
                format!("{}. Please look at the photo and say.", r.description),
                ids,
                "MARS could not judge the person; the caregiver can, from the photo",
            ));
        } else {
            d.actions.push(self.request(
                format!("{prefix}/human"),
                format!("{}. Please take a look.", r.description),
                ids,
                "outside what MARS knows how to judge",
            ));
        }
    }

    /// The task for a user-safety risk, by the rule that found it.
    fn safety_task(&self, r: &Risk, object: Option<&SceneObject>, d: &mut Draft) {
        d.kind = TaskKind::MitigateHazard;
        match r.findings.first().map(|f| f.rule) {
            Some(RuleId::PersonLying | RuleId::PersonOnFloor) => self.assist_person_task(r, d),
            Some(RuleId::Fire) => self.fire_task(r, object, d),
            Some(rule @ (RuleId::WetFloorOnRoute | RuleId::WetFloor)) => {
                self.wet_floor_task(r, rule, object, d)
            }
            Some(RuleId::Unstable) => self.unstable_task(r, object, d),
            Some(RuleId::OpenAtKneeLevel) => self.close_task(r, object, d),
            Some(RuleId::Clutter) => {
                if let Some(o) = object {
                    let ids = std::slice::from_ref(&r.id);
                    d.actions
                        .extend(self.clear_object(r.id.as_str(), o, ids, "off the floor"));
                }
            }
            Some(
                rule @ (RuleId::Stairs
                | RuleId::TripHazard
                | RuleId::Chemical
                | RuleId::HotSurface
                | RuleId::Electrical),
            ) => self.household_task(r, rule, d),
            _ => self.sharp_task(r, d),
        }
    }

    /// A household hazard the robot cannot make safe itself: tell the person,
    /// and ask the caregiver to deal with it in words that fit the hazard.
    fn household_task(&self, r: &Risk, rule: RuleId, d: &mut Draft) {
        let ids = std::slice::from_ref(&r.id);
        let prefix = r.id.as_str();
        let n = r.location.objects.len();
        let ask = match rule {
            RuleId::Stairs => {
                "Please make sure a stair gate is closed or stay with the person near the stairs."
            }
            RuleId::TripHazard if n > 1 => "Please tape down or put away these trip hazards.",
            RuleId::TripHazard => "Please tape it down or put it away.",
            RuleId::Chemical if n > 1 => "Please put them away out of reach.",
            RuleId::Chemical => "Please put it away out of reach.",
            RuleId::HotSurface => "Please check that it is switched off or guarded.",
            _ => "Please check that it is covered or switched off.",
        };
        d.actions.push(self.alert(
            format!("{prefix}/warn"),
            Audience::User,
            r.level,
            format!("{}.", r.description),
            ids,
            "the person should know of the hazard",
        ));
        d.actions.push(self.request(
            format!("{prefix}/human"),
            format!("{}. {ask}", r.description),
            ids,
            "the robot cannot make this hazard safe by itself",
        ));
    }

    /// A person on the floor: alert the caregiver, stay near, reassure, call a person.
    fn assist_person_task(&self, r: &Risk, d: &mut Draft) {
        let ids = std::slice::from_ref(&r.id);
        let prefix = r.id.as_str();
        let robot = self.input.robot;
        let where_ = r
            .location
            .floor_m
            .map(at)
            .unwrap_or_else(|| "in the room".into());
        d.kind = TaskKind::AssistPerson;
        d.actions.push(self.alert(
            format!("{prefix}/alert-caregiver"),
            Audience::Caregiver,
            Level::High,
            format!("{} at {where_}.", r.description),
            ids,
            "a person on the floor needs a person quickly",
        ));
        if let Some(p) = r.location.floor_m {
            let mut mv = Action::new(
                format!("{prefix}/approach"),
                ActionKind::Move,
                "stay near the person so the caregiver can see and talk to them",
            );
            let from = self.robot_start;
            let dd = p.distance(from).max(f64::EPSILON);
            mv.goal_m = Some(p.lerp(from, (0.8 / dd).min(1.0)));
            mv.constraints.speed_mps = Some(robot.slow_speed_mps.get());
            mv.answers = ids.to_vec();
            d.actions.push(mv);
        }
        d.actions.push(self.alert(
            format!("{prefix}/reassure"),
            Audience::User,
            Level::High,
            "Help is on the way: I have told your caregiver. Try to stay still.".into(),
            ids,
            "tell the person what happens next",
        ));
        d.actions.push(self.request(
            format!("{prefix}/human"),
            "Check on the person now; call emergency services if they do not answer.".into(),
            ids,
            "the robot never lifts a person",
        ));
    }

    /// Fire: everyone told, a person called, a keep-out zone around it.
    fn fire_task(&self, r: &Risk, object: Option<&SceneObject>, d: &mut Draft) {
        let ids = std::slice::from_ref(&r.id);
        let prefix = r.id.as_str();
        let where_ = r
            .location
            .floor_m
            .map(at)
            .unwrap_or_else(|| "in the room".into());
        d.actions.push(self.alert(
            format!("{prefix}/alert"),
            Audience::Both,
            Level::High,
            format!("Fire or smoke at {where_}. Leave the room now."),
            ids,
            "fire: everyone must know at once",
        ));
        d.actions.push(self.request(
            format!("{prefix}/human"),
            "Fire reported: call emergency services and check the home.".into(),
            ids,
            "the robot does not fight fires",
        ));
        if let Some(f) = object.and_then(|o| o.footprint) {
            d.zones.push(self.zone(
                format!("{prefix}/keep-out"),
                ZoneKind::KeepOut,
                f.rect().inflate(FIRE_KEEP_OUT_M).polygon(),
                ids,
                format!("stay {FIRE_KEEP_OUT_M} m from the fire"),
            ));
        }
    }

    /// A wet floor: keep out of the liquid, warn the person, and ask for it
    /// to be dried when it is on the route.
    fn wet_floor_task(&self, r: &Risk, rule: RuleId, object: Option<&SceneObject>, d: &mut Draft) {
        let ids = std::slice::from_ref(&r.id);
        let prefix = r.id.as_str();
        let where_ = r
            .location
            .floor_m
            .map(at)
            .unwrap_or_else(|| "in the room".into());
        if let Some(f) = object.and_then(|o| o.footprint) {
            d.zones.push(self.zone(
                format!("{prefix}/keep-out"),
                ZoneKind::KeepOut,
                f.rect().inflate(0.3).polygon(),
                ids,
                "do not drive through liquid".into(),
            ));
        }
        d.actions.push(self.alert(
            format!("{prefix}/warn"),
            Audience::User,
            r.level,
            format!("Careful: the floor is wet at {where_}."),
            ids,
            "the person may slip",
        ));
        if rule == RuleId::WetFloorOnRoute {
            d.actions.push(self.request(
                format!("{prefix}/human"),
                format!("Please dry the floor at {where_}; it is on the route."),
                ids,
                "the robot cannot dry the floor",
            ));
        }
    }

    /// Something that may tip: keep away, ask a person to secure it.
    fn unstable_task(&self, r: &Risk, object: Option<&SceneObject>, d: &mut Draft) {
        let ids = std::slice::from_ref(&r.id);
        let prefix = r.id.as_str();
        if let Some(f) = object.and_then(|o| o.footprint) {
            d.zones.push(self.zone(
                format!("{prefix}/keep-out"),
                ZoneKind::KeepOut,
                f.rect().inflate(0.5).polygon(),
                ids,
                "keep away from what may tip".into(),
            ));
        }
        d.actions.push(self.request(
            format!("{prefix}/human"),
            format!("{}. Please secure it.", r.description),
            ids,
            "an unstable object needs hands, not a robot",
        ));
    }

    /// Something open at knee level: close it gently when the robot can
    /// push, ask a person when it cannot, warn when its place is unknown.
    fn close_task(&self, r: &Risk, object: Option<&SceneObject>, d: &mut Draft) {
        let ids = std::slice::from_ref(&r.id);
        let prefix = r.id.as_str();
        let robot = self.input.robot;
        match object {
            Some(o) if robot.can_push && o.position().is_some() => {
                let p = o.position().unwrap_or(self.robot_start);
                let mut mv = Action::new(
                    format!("{prefix}/move-{}", o.id),
                    ActionKind::Move,
                    format!("go to {} to close it", label(o)),
                );
                mv.goal_m = Some(self.approach(o, self.robot_start));
                mv.target = Some(o.id.clone());
                mv.answers = ids.to_vec();
                let mut push = Action::new(
                    format!("{prefix}/push-{}", o.id),
                    ActionKind::Push,
                    format!("close {} gently", label(o)),
                );
                push.target = Some(o.id.clone());
                push.goal_m = Some(p);
                push.constraints.force_limit_n = Some(robot.force_limit_n.min(20.0));
                push.answers = ids.to_vec();
                if feasible(self.input.scene, robot, &push).is_ok() {
                    d.actions.extend([mv, push]);
                } else {
                    d.actions.push(self.request(
                        format!("{prefix}/human"),
                        format!("Please close {}.", label(o)),
                        ids,
                        "the robot cannot close it",
                    ));
                }
            }
            _ => d.actions.push(self.alert(
                format!("{prefix}/warn"),
                Audience::User,
                r.level,
                format!("{}.", r.description),
                ids,
                "the person may knock into it",
            )),
        }
    }

    /// Sharp objects and anything else: warn and ask a person; the robot
    /// does not handle blades.
    fn sharp_task(&self, r: &Risk, d: &mut Draft) {
        let ids = std::slice::from_ref(&r.id);
        let prefix = r.id.as_str();
        d.actions.push(self.alert(
            format!("{prefix}/warn"),
            Audience::User,
            r.level,
            format!("{}.", r.description),
            ids,
            "the person should know of the hazard",
        ));
        let it = if r.location.objects.len() > 1 {
            "them"
        } else {
            "it"
        };
        d.actions.push(self.request(
            format!("{prefix}/human"),
            format!("{}. Please put {it} away safely.", r.description),
            ids,
            "the robot does not handle sharp objects near people",
        ));
    }

    /// Leads a wheelchair or walker user to their goal once passages are clear.
    fn guide_task(&self, risks: &[Risk], p_max: f64) -> Option<Draft> {
        let scene = self.input.scene;
        let goal = scene.user.as_ref()?.goal_m?;
        if !self.input.robot.can_guide
            || !matches!(
                self.input.profile.mobility,
                Mobility::Wheelchair | Mobility::Walker
            )
        {
            return None;
        }
        let on_route: Vec<&Risk> = risks
            .iter()
            .filter(|r| r.category == RiskCategory::Obstruction)
            .collect();
        if on_route.is_empty() {
            return None;
        }
        let ids: Vec<RiskId> = on_route.iter().map(|r| r.id.clone()).collect();
        let mut g = Action::new(
            "guide/user",
            ActionKind::Guide,
            format!("lead the user to {} through the cleared passage", at(goal)),
        );
        g.goal_m = Some(goal);
        g.constraints.speed_mps = Some(self.input.robot.slow_speed_mps.get());
        g.answers = ids.clone();
        let top = on_route.iter().map(|r| r.priority).fold(0.0, f64::max);
        Some(Draft {
            kind: TaskKind::GuideUser,
            risks: ids,
            actions: vec![g],
            zones: Vec::new(),
            priority_risk: top / p_max,
        })
    }

    fn apply_policy(&self, d: &mut Draft, alerted: &mut BTreeSet<RiskId>) {
        let p = self.policy;
        let scene = self.input.scene;
        // Forbidden actions become requests to a person.
        for a in &mut d.actions {
            if p.forbid_actions.contains(&a.id) {
                let what = a
                    .target
                    .as_ref()
                    .and_then(|t| scene.object(t))
                    .map(label)
                    .unwrap_or_else(|| "it".into());
                let answers = a.answers.clone();
                *a = self.request(
                    format!("{}/human", a.id),
                    format!("Please {} {what} instead of the robot.", a.kind),
                    &answers,
                    "evaluation asked the robot not to touch a person",
                );
            }
        }
        // Consent before handling belongings.
        for a in &mut d.actions {
            if p.consent_actions.contains(&a.id) && !a.constraints.requires_consent {
                a.constraints.requires_consent = true;
                a.reason.push_str("; asks the user first");
            }
        }
        // Announce intent before the first physical action.
        if p.announce_intent
            && let Some(i) = d
                .actions
                .iter()
                .position(|a| a.kind.handles_object() || a.kind == ActionKind::Guide)
        {
            let what = d.actions[i].reason.clone();
            let id = format!("{}/announce", d.actions[i].id);
            let answers = d.actions[i].answers.clone();
            d.actions.insert(
                i.saturating_sub(usize::from(
                    i > 0 && d.actions[i - 1].kind == ActionKind::Move,
                )),
                self.alert(
                    id,
                    Audience::User,
                    Level::Low,
                    format!("I am going to {what}."),
                    &answers,
                    "say what the robot will do before it does it",
                ),
            );
        }
        // Alerts for risks at or above the policy level, or asked for.
        for rid in d.risks.clone() {
            let Some(r) = self.risk_level(&rid) else {
                continue;
            };
            let wanted = r.level >= p.alert_min_level || p.alert_risks.contains(&rid);
            // A question on the page is the caregiver's notice; nobody in
            // the room is told of what is only a question.
            let asked = r.findings.iter().all(|f| f.rule.is_question())
                && d.actions
                    .iter()
                    .any(|a| a.kind == ActionKind::AskCaregiver && a.answers.contains(&rid));
            let has = alerted.contains(&rid)
                || asked
                || d.actions.iter().any(|a| {
                    a.kind == ActionKind::Alert
                        && a.answers.contains(&rid)
                        && !a.id.0.ends_with("/announce")
                });
            if wanted && !has {
                let audience = if r.level == Level::High {
                    Audience::Both
                } else {
                    Audience::User
                };
                let msg = match r.location.floor_m {
                    Some(p) => format!("{} (at {}).", r.description, at(p)),
                    None => format!("{}.", r.description),
                };
                d.actions.insert(
                    0,
                    self.alert(
                        format!("{rid}/alert"),
                        audience,
                        r.level,
                        msg,
                        std::slice::from_ref(&rid),
                        "the person should know of this risk",
                    ),
                );
            }
            if wanted {
                alerted.insert(rid.clone());
            }
            if p.escalate_risks.contains(&rid)
                && !d
                    .actions
                    .iter()
                    .any(|a| matches!(a.kind, ActionKind::RequestHuman | ActionKind::AskCaregiver))
            {
                d.actions.push(self.request(
                    format!("{rid}/escalate"),
                    format!("{}. Please check this.", r.description),
                    std::slice::from_ref(&rid),
                    "evaluation asked for a person to check this",
                ));
            }
        }
    }

    fn slow_zones(&self) -> Draft {
        let scene = self.input.scene;
        let near = self.input.profile.thresholds.near_m.get();
        let slow = self.input.robot.slow_speed_mps.get();
        let mut zones = Vec::new();
        let mut answers = Vec::new();
        for r in &self.input.risks.risks {
            if matches!(
                r.category,
                RiskCategory::Collision | RiskCategory::UserSafety
            ) {
                answers.push(r.id.clone());
            }
        }
        if let Some(u) = scene.user_position() {
            zones.push(self.zone(
                "people/user".into(),
                ZoneKind::SpeedLimit { max_mps: slow },
                FloorRect::centred(u, 2.0 * near, 2.0 * near).polygon(),
                &answers,
                format!("move at {slow:.2} m/s within {near:.1} m of the user"),
            ));
        }
        for o in scene
            .objects
            .iter()
            .filter(|o| o.category.moves_by_itself())
        {
            if let Some(f) = o.footprint {
                zones.push(self.zone(
                    format!("people/{}", o.id),
                    ZoneKind::SpeedLimit { max_mps: slow },
                    f.rect().inflate(near).polygon(),
                    &answers,
                    format!("move at {slow:.2} m/s near {}", label(o)),
                ));
            }
        }
        Draft {
            kind: TaskKind::SecureRoute,
            risks: Vec::new(),
            actions: Vec::new(),
            zones,
            priority_risk: 0.0,
        }
    }

    fn finish(
        &self,
        iteration: u32,
        tasks: Vec<(f64, usize, Draft)>,
        assumptions: Vec<String>,
    ) -> Plan {
        let scene = self.input.scene;
        let robot = self.input.robot;
        let w = self.input.profile.action_weights;
        let mut state = State::initial(scene, self.robot_start);
        let zones: Vec<Zone> = tasks
            .iter()
            .flat_map(|t| t.2.zones.iter().cloned())
            .collect();
        let keep_out: Vec<Polygon> = zones
            .iter()
            .filter(|z| z.kind == ZoneKind::KeepOut)
            .map(|z| z.polygon.clone())
            .collect();
        let world = World {
            scene,
            robot,
            user_radius_m: self.input.profile.footprint.radius_m(),
            keep_out: &keep_out,
            costmap: self.input.costmap,
        };
        let mut plan_tasks = Vec::new();
        let mut actions: Vec<Action> = Vec::new();
        let mut changes = Vec::new();
        for (pri, i, d) in tasks {
            let mut ids = Vec::new();
            let rp = d.priority_risk;
            for mut a in d.actions {
                // Sequence through the state model. A guide that has no route
                // is dropped; any other action that cannot follow its
                // predecessor becomes a request to a person.
                let (next, dist) = match step(&world, &state, &a) {
                    Ok(x) => x,
                    Err(e) if a.kind == ActionKind::Guide => {
                        changes.push(format!("{} left out: {e}", a.id));
                        // Its announcement goes with it.
                        let announce = ActionId(format!("{}/announce", a.id));
                        actions.retain(|x| x.id != announce);
                        ids.retain(|x| *x != announce);
                        continue;
                    }
                    Err(e) => {
                        changes.push(format!("{} replaced by a request to a person: {e}", a.id));
                        let answers = a.answers.clone();
                        a = self.request(
                            format!("{}/human", a.id),
                            format!("Please {} instead of the robot.", a.reason),
                            &answers,
                            "it could not be sequenced",
                        );
                        (state.clone(), 0.0)
                    }
                };
                let speed = a
                    .constraints
                    .speed_mps
                    .unwrap_or(robot.speed_mps.get())
                    .max(0.05);
                let (mass, _) = a
                    .target
                    .as_ref()
                    .and_then(|t| scene.object(t))
                    .filter(|_| a.kind.handles_object())
                    .map_or((0.0, false), SceneObject::mass);
                a.distance_m = dist;
                a.duration_s = a.kind.base_duration_s() + a.wait_s.unwrap_or(0.0) + dist / speed;
                let cost = a.duration_s + EFFORT_S_PER_KG_M * mass * dist;
                a.cost_score = 1.0 / (1.0 + cost / COST_REFERENCE_S);
                a.priority = w.priority() * rp + w.cost() * a.cost_score;
                state = next;
                ids.push(a.id.clone());
                actions.push(a);
            }
            if !ids.is_empty() {
                plan_tasks.push(Task {
                    id: format!("task-{}", i + 1),
                    kind: d.kind,
                    risks: d.risks,
                    actions: ids,
                    priority: pri,
                });
            }
        }
        let (route, path, path_problem) = self.route(&state, &zones);
        let guidance = actions
            .iter()
            .filter(|a| {
                a.kind == ActionKind::Alert
                    && matches!(a.audience, Some(Audience::User | Audience::Both))
            })
            .filter_map(|a| a.message.clone())
            .collect();
        let mut plan = Plan {
            iteration,
            planner: "builtin".into(),
            tasks: plan_tasks,
            total_distance_m: actions.iter().map(|a| a.distance_m).sum(),
            total_duration_s: actions.iter().map(|a| a.duration_s).sum(),
            actions,
            zones,
            route,
            path,
            path_problem,
            guidance,
            assumptions,
            unaddressed: Vec::new(),
            changes,
        };
        plan.unaddressed = self
            .input
            .risks
            .risks
            .iter()
            .filter(|r| !plan.answers(&r.id))
            .map(|r| r.id.clone())
            .collect();
        plan
    }

    /// The path the plan serves: the user's route to their goal, else the robot's to the user.
    fn route(
        &self,
        end: &State,
        zones: &[Zone],
    ) -> (
        Option<RouteSpec>,
        Option<crate::space::path::PathPlan>,
        Option<String>,
    ) {
        let scene = self.input.scene;
        let user = scene.user_position();
        let goal = scene.user.as_ref().and_then(|u| u.goal_m);
        let (who, from, to, radius) = match (user, goal) {
            (Some(u), Some(g)) => ("user", u, g, self.input.profile.footprint.radius_m()),
            (Some(u), None) => (
                "robot",
                self.robot_start,
                u,
                self.input.robot.radius_m.get(),
            ),
            _ => {
                return (
                    None,
                    None,
                    Some("no route: the user's position is unknown".into()),
                );
            }
        };
        let exclude = scene.user_and_aids();
        let moved: Vec<(Id, FloorPoint)> = end.moved.iter().map(|(k, v)| (k.clone(), *v)).collect();
        let keep_out: Vec<Polygon> = zones
            .iter()
            .filter(|z| z.kind == ZoneKind::KeepOut)
            .map(|z| z.polygon.clone())
            .collect();
        let cover = [from, to];
        let req = GridRequest {
            exclude: &exclude,
            moved: &moved,
            keep_out: &keep_out,
            cover: &cover,
        };
        let spec = RouteSpec {
            who: who.into(),
            from,
            to,
        };
        match self.input.costmap.path(&req, from, to, radius) {
            Ok(p) => (Some(spec), Some(p), None),
            Err(e) => {
                let zones: Vec<&str> = zones
                    .iter()
                    .filter(|z| z.kind == ZoneKind::KeepOut)
                    .map(|z| z.id.as_str())
                    .collect();
                let why = if zones.is_empty() {
                    e.to_string()
                } else {
                    format!("{e} while keeping out of {}", zones.join(", "))
                };
                (Some(spec), None, Some(why))
            }
        }
    }
}

/// One action per object: a later task that would move (or ask a person to
/// move) an object an earlier task already handles adds its risks to that
/// earlier action instead.
fn merge_duplicates(drafts: &mut [Draft]) {
    let handles = |a: &Action| {
        a.kind.handles_object() || (a.kind == ActionKind::RequestHuman && a.target.is_some())
    };
    for i in 1..drafts.len() {
        let (before, rest) = drafts.split_at_mut(i);
        let d = &mut rest[0];
        let mut keep = Vec::with_capacity(d.actions.len());
        for a in d.actions.drain(..) {
            let earlier = before
                .iter_mut()
                .flat_map(|t| t.actions.iter_mut())
                .find(|b| handles(b) && handles(&a) && b.target.is_some() && b.target == a.target);
            match earlier {
                Some(b) => {
                    for r in &a.answers {
                        if !b.answers.contains(r) {
                            b.answers.push(r.clone());
                        }
                    }
                    // The approach move of an earlier handling also serves.
                }
                None => keep.push(a),
            }
        }
        // A move whose handling action was merged away has nothing left to do.
        let targets: Vec<Option<Id>> = keep
            .iter()
            .filter(|a| handles(a))
            .map(|a| a.target.clone())
            .collect();
        keep.retain(|a| {
            a.kind != ActionKind::Move || a.target.is_none() || targets.contains(&a.target)
        });
        d.actions = keep;
        for r in d.risks.clone() {
            let answered = before
                .iter()
                .any(|t| t.actions.iter().any(|a| a.answers.contains(&r)));
            if answered && d.actions.is_empty() && d.zones.is_empty() {
                d.risks.clear();
            }
        }
    }
}

fn capital(s: &str) -> String {
    let mut c = s.chars();
    c.next()
        .map(|f| f.to_uppercase().collect::<String>() + c.as_str())
        .unwrap_or_default()
}
