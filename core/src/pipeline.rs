//! The closed loop: perception -> risk -> { plan -> evaluate } until the mean
//! score reaches the acceptance threshold or the iteration bound, keeping every
//! iteration. Any agent can be switched off; the report says what was skipped.

use crate::evaluation::{Evaluation, Suggestion, builtin_evaluate};
use crate::fallback::Fallback;
use crate::messages::Stage;
use crate::planning::action::{ActionKind, Audience, Plan};
use crate::planning::planner::{PlanInput, PlanPolicy, builtin_plan};
use crate::profile::UserProfile;
use crate::risk::rules::assess_with;
use crate::risk::{Level, RiskId, RiskReport};
use crate::robot::RobotProfile;
use crate::scene::SceneDescription;
use crate::space::costmap::Costmap;
use serde::{Deserialize, Serialize};
use std::borrow::Cow;

/// Report format version.
pub const REPORT_SCHEMA: &str = "mars.report/1";

/// An agent could not answer; the loop falls back to the built-in agent.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{agent} agent failed: {reason}")]
pub struct AgentError {
    /// Which agent.
    pub agent: Stage,
    /// Why, in words.
    pub reason: String,
}

/// Everything a risk agent reads.
#[derive(Debug, Clone, Copy)]
pub struct RiskInput<'a> {
    /// The scene D.
    pub scene: &'a SceneDescription,
    /// The assisted person's profile.
    pub profile: &'a UserProfile,
    /// The robot's capabilities.
    pub robot: &'a RobotProfile,
    /// Grids and paths of this analysis.
    pub costmap: &'a Costmap<'a>,
}

/// One photo as a perception agent reads it.
#[derive(Debug, Clone, Copy)]
pub struct PerceptionInput<'a> {
    /// RGB pixels, 8 bits a channel, row by row: `width_px * height_px * 3` bytes.
    pub rgb: &'a [u8],
    /// Width, pixels.
    pub width_px: u32,
    /// Height, pixels.
    pub height_px: u32,
    /// The encoded file the pixels came from (for EXIF), when there is one.
    pub encoded: Option<&'a [u8]>,
    /// A depth map of the same view with its camera matrix and the depth
    /// pixels per photo pixel.
    pub depth: Option<(
        &'a crate::perception::depth::DepthMap,
        &'a crate::perception::depth::Intrinsics,
        Option<f64>,
    )>,
}

/// The perception agent: a photo becomes the scene D. The loop itself
/// starts from a scene (perception runs before it, in the server), but the
/// agent is swappable like the other three; `&mut self` because models
/// keep run-time buffers between photos.
pub trait PerceptionAgent {
    /// A short name for reports, e.g. `yolov3-tiny`.
    fn name(&self) -> &str;
    /// Perceives one photo. The scene records the camera it was measured
    /// with in `scene.camera`.
    fn perceive(&mut self, input: PerceptionInput<'_>) -> Result<SceneDescription, AgentError>;
}

/// The risk assessment agent.
pub trait RiskAgent {
    /// A short name for reports, e.g. `builtin`.
    fn name(&self) -> &str;
    /// Assesses the scene for this person and robot.
    fn assess(&self, input: RiskInput<'_>) -> Result<RiskReport, AgentError>;
}

/// The planning agent. It holds no state between iterations: the loop owns
/// the [`PlanPolicy`] that evaluation feedback builds up, so a fallback to
/// the built-in planner keeps what earlier iterations learned.
pub trait PlanningAgent {
    /// A short name for reports.
    fn name(&self) -> &str;
    /// Makes plan number `iteration` under `policy` (evaluation feedback is
    /// already applied to it); `previous` is the last plan, if any. An agent
    /// may tighten the policy further (a model's revisions); the loop keeps
    /// that for the next iteration.
    fn plan(
        &self,
        input: PlanInput<'_>,
        iteration: u32,
        policy: &mut PlanPolicy,
        previous: Option<&Plan>,
    ) -> Result<Plan, AgentError>;
}

/// The evaluation agent.
pub trait EvaluationAgent {
    /// A short name for reports.
    fn name(&self) -> &str;
    /// Scores a plan.
    fn evaluate(&self, input: PlanInput<'_>, plan: &Plan) -> Result<Evaluation, AgentError>;
}

/// The built-in rule-based risk agent.
#[derive(Debug, Clone, Copy, Default)]
pub struct BuiltinRisk;

impl RiskAgent for BuiltinRisk {
    fn name(&self) -> &str {
        "builtin"
    }
    fn assess(&self, input: RiskInput<'_>) -> Result<RiskReport, AgentError> {
        Ok(assess_with(input.costmap, input.profile, input.robot))
    }
}

/// The built-in planner: the plan the policy asks for.
#[derive(Debug, Clone, Copy, Default)]
pub struct BuiltinPlanner;

impl PlanningAgent for BuiltinPlanner {
    fn name(&self) -> &str {
        "builtin"
    }
    fn plan(
        &self,
        input: PlanInput<'_>,
        iteration: u32,
        policy: &mut PlanPolicy,
        _previous: Option<&Plan>,
    ) -> Result<Plan, AgentError> {
        Ok(builtin_plan(input, policy, iteration))
    }
}

/// The built-in evaluator.
#[derive(Debug, Clone, Copy, Default)]
pub struct BuiltinEvaluator;

impl EvaluationAgent for BuiltinEvaluator {
    fn name(&self) -> &str {
        "builtin"
    }
    fn evaluate(&self, input: PlanInput<'_>, plan: &Plan) -> Result<Evaluation, AgentError> {
        Ok(builtin_evaluate(&input, plan))
    }
}

/// Which agents run. Perception is never run by the core itself: a scene
/// file stands in for it, and the server runs it on photos. With
/// `perception` off the other agents are handed a scene of the same photo
/// in which nothing was seen ([`Ablation::scene_seen`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Ablation {
    /// Hand the agents what perception saw.
    pub perception: bool,
    /// Run the risk agent.
    pub risk: bool,
    /// Run the planner.
    pub planning: bool,
    /// Run the evaluator.
    pub evaluation: bool,
}

impl Default for Ablation {
    fn default() -> Self {
        Ablation {
            perception: true,
            risk: true,
            planning: true,
            evaluation: true,
        }
    }
}

impl Ablation {
    /// Whether every agent runs.
    pub fn is_whole(&self) -> bool {
        *self == Ablation::default()
    }

    /// The agents switched off, by name, in the loop's order.
    pub fn off(&self) -> Vec<Stage> {
        [
            (self.perception, Stage::Perception),
            (self.risk, Stage::Risk),
            (self.planning, Stage::Planning),
            (self.evaluation, Stage::Evaluation),
        ]
        .into_iter()
        .filter(|(on, _)| !on)
        .map(|(_, stage)| stage)
        .collect()
    }

    /// The scene the agents are given: `scene` itself, or with perception
    /// off the same photo with nothing seen in it. No signal ran on that
    /// scene, so coverage calls every hazard family unchecked (never clear),
    /// and a model risk agent has only the photo to go on.
    pub fn scene_seen<'a>(&self, scene: &'a SceneDescription) -> Cow<'a, SceneDescription> {
        if self.perception {
            return Cow::Borrowed(scene);
        }
        Cow::Owned(SceneDescription {
            image: scene.image,
            camera: scene.camera,
            sensing: Some(crate::sensing::Sensing::default()),
            notes: vec!["perception is switched off: nothing in the photo was looked at".into()],
            room: None,
            floor: crate::scene::FloorPlan::default(),
            objects: Vec::new(),
            passages: Vec::new(),
            user: None,
            robot: None,
            global_embedding: None,
            answers: Vec::new(),
            dismissed: Vec::new(),
            viewpoint: None,
        })
    }
}

/// Runs the loop on what `ablation` lets the agents see: the scene, or with
/// perception off a scene in which nothing was seen, and then the report
/// names perception among the agents that did not run.
pub fn run_ablated(
    scene: &SceneDescription,
    profile: &UserProfile,
    robot: &RobotProfile,
    agents: &Agents<'_>,
    ablation: Ablation,
) -> Report {
    let seen = ablation.scene_seen(scene);
    let mut report = run_loop(&seen, profile, robot, agents);
    if !ablation.perception {
        report.skipped.insert(
            0,
            Skipped {
                agent: Stage::Perception,
                reason: "perception is switched off: the agents were given the photo with nothing seen in it, so no hazard family could be checked".into(),
            },
        );
    }
    report
}

/// An agent that did not run, and why.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Skipped {
    /// Which agent.
    pub agent: Stage,
    /// Why, and what follows from it.
    pub reason: String,
}

/// One turn of the loop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Iteration {
    /// The plan.
    pub plan: Plan,
    /// Its evaluation, unless evaluation was off.
    pub evaluation: Option<Evaluation>,
}

/// How the loop ended.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "status")]
pub enum Outcome {
    /// A plan reached the acceptance threshold.
    Accepted {
        /// Its iteration, from 1.
        iteration: u32,
        /// Its mean score.
        mean: f64,
    },
    /// No plan reached it within the bound; the best one is proposed.
    BestEffort {
        /// Its iteration, from 1.
        iteration: u32,
        /// Its mean score.
        mean: f64,
    },
    /// Evaluation was off: the first plan is proposed unscored.
    Unevaluated {
        /// Always 1.
        iteration: u32,
    },
    /// Planning was off: there is no plan.
    NoPlan,
}

impl Outcome {
    /// The iteration whose plan is proposed.
    pub fn chosen(&self) -> Option<u32> {
        match self {
            Outcome::Accepted { iteration, .. }
            | Outcome::BestEffort { iteration, .. }
            | Outcome::Unevaluated { iteration } => Some(*iteration),
            Outcome::NoPlan => None,
        }
    }
}

/// A message for the user or the caregiver.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Alert {
    /// How urgent.
    pub level: Level,
    /// Who it is for.
    pub audience: Audience,
    /// What it says.
    pub message: String,
    /// The risk behind it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub risk: Option<RiskId>,
}

/// Which agent implementation made each part.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AgentNames {
    /// Risk agent.
    pub risk: Option<String>,
    /// Planner.
    pub planning: Option<String>,
    /// Evaluator.
    pub evaluation: Option<String>,
}

/// The full analysis report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// Format version.
    pub schema: String,
    /// The scene D.
    pub scene: SceneDescription,
    /// The profile used.
    pub profile: UserProfile,
    /// The robot used.
    pub robot: RobotProfile,
    /// Agent implementations.
    pub agents: AgentNames,
    /// The risk report R, unless risk assessment was off.
    pub risks: Option<RiskReport>,
    /// Every plan iteration with its evaluation.
    pub iterations: Vec<Iteration>,
    /// How the loop ended and which plan is proposed.
    pub outcome: Outcome,
    /// Alerts for the user and caregiver.
    pub alerts: Vec<Alert>,
    /// Agents that did not run.
    pub skipped: Vec<Skipped>,
    /// Steps a model could not do, and what was done instead.
    pub fallbacks: Vec<crate::fallback::Fallback>,
    /// Every request to a language model, with its answer, tokens and latency.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub model_calls: Vec<crate::semantic::ModelCall>,
    /// What changed from the version this one corrects: the caregiver's
    /// corrections and facts applied, and the risks that came and went.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub changes: Vec<String>,
}

impl Report {
    /// The differences in risks from an earlier report, in words.
    pub fn risk_changes(&self, before: &Report) -> Vec<String> {
        let ids = |r: &Report| -> Vec<(crate::risk::RiskId, Level, String)> {
            r.risks
                .iter()
                .flat_map(|x| &x.risks)
                .map(|x| (x.id.clone(), x.level, x.description.clone()))
                .collect()
        };
        let (old, new) = (ids(before), ids(self));
        let mut out = Vec::new();
        for (id, level, d) in &new {
            match old.iter().find(|o| &o.0 == id) {
                None => out.push(format!("new {level} risk {id}: {d}")),
                Some((_, was, _)) if was != level => {
                    out.push(format!("{id} is now {level} (was {was})"))
                }
                Some(_) => {}
            }
        }
        for (id, level, d) in &old {
            if !new.iter().any(|n| &n.0 == id) {
                out.push(format!("gone: {level} risk {id}: {d}"));
            }
        }
        let unresolved = |r: &Report| r.risks.as_ref().map_or(0, |x| x.coverage.unresolved.len());
        let (a, b) = (unresolved(before), unresolved(self));
        if a != b {
            out.push(format!("unresolved items: {a} -> {b}"));
        }
        out
    }
}

impl Report {
    /// The proposed plan.
    pub fn proposed(&self) -> Option<&Iteration> {
        let i = self.outcome.chosen()?;
        self.iterations.get(i as usize - 1)
    }
}

/// The agents the loop calls; `None` switches one off.
pub struct Agents<'a> {
    /// Risk agent.
    pub risk: Option<&'a dyn RiskAgent>,
    /// Planner.
    pub planning: Option<&'a dyn PlanningAgent>,
    /// Evaluator.
    pub evaluation: Option<&'a dyn EvaluationAgent>,
}

/// Runs the built-in agents with the given ablation.
pub fn analyze(
    scene: &SceneDescription,
    profile: &UserProfile,
    robot: &RobotProfile,
    ablation: Ablation,
) -> Report {
    let risk = BuiltinRisk;
    let planner = BuiltinPlanner;
    let evaluator = BuiltinEvaluator;
    let agents = Agents {
        risk: ablation.risk.then_some(&risk as &dyn RiskAgent),
        planning: ablation.planning.then_some(&planner as &dyn PlanningAgent),
        evaluation: ablation
            .evaluation
            .then_some(&evaluator as &dyn EvaluationAgent),
    };
    run_ablated(scene, profile, robot, &agents, ablation)
}

/// Runs the loop with any agents. A failing agent is replaced by the built-in one for that step.
pub fn run_loop(
    scene: &SceneDescription,
    profile: &UserProfile,
    robot: &RobotProfile,
    agents: &Agents<'_>,
) -> Report {
    let mut skipped = Vec::new();
    let mut fallbacks = Vec::new();
    let costmap = Costmap::new(scene);
    let risk_input = RiskInput {
        scene,
        profile,
        robot,
        costmap: &costmap,
    };
    let names = AgentNames {
        risk: agents.risk.map(|a| a.name().to_owned()),
        planning: agents.planning.map(|a| a.name().to_owned()),
        evaluation: agents.evaluation.map(|a| a.name().to_owned()),
    };
    let risks = match agents.risk {
        Some(agent) => Some(agent.assess(risk_input).unwrap_or_else(|e| {
            fallbacks.push(Fallback::Risk { why: e.reason });
            assess_with(&costmap, profile, robot)
        })),
        None => {
            skipped.push(Skipped {
                agent: Stage::Risk,
                reason: "risk assessment is switched off: no hazards were assessed, so the planner has nothing to answer".into(),
            });
            None
        }
    };
    // Coverage is the loop's, not the agent's: every risk agent's report says
    // what was checked the same way, and unchecked is never "safe".
    let mut risks = risks;
    let coverage =
        crate::coverage::assess(scene, risks.as_ref().map(|r| r.risks.as_slice()), profile);
    let empty = RiskReport {
        risks: Vec::new(),
        ignored_objects: Vec::new(),
        notes: Vec::new(),
        coverage: coverage.clone(),
    };
    if let Some(r) = risks.as_mut() {
        r.coverage = coverage;
    }
    let report_risks = risks.as_ref().unwrap_or(&empty);
    let input = PlanInput {
        scene,
        risks: report_risks,
        profile,
        robot,
        costmap: &costmap,
    };
    let mut iterations: Vec<Iteration> = Vec::new();
    let outcome = match agents.planning {
        None => {
            skipped.push(Skipped {
                agent: Stage::Planning,
                reason: "planning is switched off: no actions were planned; risks are reported as alerts only".into(),
            });
            skipped.push(Skipped {
                agent: Stage::Evaluation,
                reason: if agents.evaluation.is_some() {
                    "evaluation had no plan to score because planning is off".into()
                } else {
                    "evaluation is switched off, and there was no plan to score: planning is off too".into()
                },
            });
            Outcome::NoPlan
        }
        Some(planner) => {
            let max = profile.loop_settings.max_iterations.get();
            let mut feedback: Vec<Suggestion> = Vec::new();
            let mut policy = PlanPolicy::default();
            let mut outcome = None;
            for n in 1..=max {
                let previous = iterations.last().map(|i| &i.plan);
                // What this iteration changes, in words, ahead of the planner's own notes.
                let mut changes = policy.apply(&feedback);
                let mut tried = policy.clone();
                let mut plan = match planner.plan(input, n, &mut tried, previous) {
                    Ok(plan) => {
                        policy = tried;
                        plan
                    }
                    Err(e) => {
                        // The built-in planner under the same policy: earlier feedback stays.
                        fallbacks.push(Fallback::Planner {
                            plan: n,
                            why: e.reason,
                        });
                        builtin_plan(input, &policy, n)
                    }
                };
                changes.append(&mut plan.changes);
                plan.changes = changes;
                let Some(evaluator) = agents.evaluation else {
                    skipped.push(Skipped {
                        agent: Stage::Evaluation,
                        reason: "evaluation is switched off: the first plan is proposed without scores or revision".into(),
                    });
                    iterations.push(Iteration {
                        plan,
                        evaluation: None,
                    });
                    outcome = Some(Outcome::Unevaluated { iteration: 1 });
                    break;
                };
                let mut eval = evaluator.evaluate(input, &plan).unwrap_or_else(|e| {
                    fallbacks.push(Fallback::Evaluator {
                        plan: n,
                        why: e.reason,
                    });
                    builtin_evaluate(&input, &plan)
                });
                crate::evaluation::hold_unresolved(&mut eval, &input, &plan);
                let accepted = eval.accepted;
                let mean = eval.mean;
                feedback = eval.suggestions.clone();
                let no_more = feedback.is_empty();
                iterations.push(Iteration {
                    plan,
                    evaluation: Some(eval),
                });
                if accepted {
                    outcome = Some(Outcome::Accepted { iteration: n, mean });
                    break;
                }
                if no_more {
                    // Nothing left to suggest: another revision would repeat this plan.
                    break;
                }
            }
            outcome.unwrap_or_else(|| {
                let (i, mean) = iterations
                    .iter()
                    .enumerate()
                    .map(|(i, it)| (i, it.evaluation.as_ref().map_or(0.0, |e| e.mean)))
                    .fold((0, f64::NEG_INFINITY), |best, cur| {
                        if cur.1 > best.1 { cur } else { best }
                    });
                Outcome::BestEffort {
                    iteration: i as u32 + 1,
                    mean,
                }
            })
        }
    };
    let alerts = collect_alerts(
        report_risks,
        outcome
            .chosen()
            .and_then(|i| iterations.get(i as usize - 1)),
    );
    Report {
        schema: REPORT_SCHEMA.into(),
        scene: scene.clone(),
        profile: profile.clone(),
        robot: robot.clone(),
        agents: names,
        risks,
        iterations,
        outcome,
        alerts,
        skipped,
        fallbacks,
        model_calls: Vec::new(),
        changes: Vec::new(),
    }
}

/// Alerts of the proposed plan; without a plan, one per High or Medium risk.
fn collect_alerts(risks: &RiskReport, chosen: Option<&Iteration>) -> Vec<Alert> {
    match chosen {
        Some(it) => it
            .plan
            .actions
            .iter()
            .filter(|a| {
                matches!(
                    a.kind,
                    ActionKind::Alert | ActionKind::RequestHuman | ActionKind::AskCaregiver
                )
            })
            .map(|a| Alert {
                level: a.urgency.unwrap_or(Level::Medium),
                audience: a.audience.unwrap_or(Audience::Caregiver),
                message: a.message.clone().unwrap_or_else(|| a.reason.clone()),
                risk: a.answers.first().cloned(),
            })
            .collect(),
        None => risks
            .risks
            .iter()
            .filter(|r| r.level >= Level::Medium)
            .map(|r| Alert {
                level: r.level,
                audience: Audience::Caregiver,
                message: r.description.clone(),
                risk: Some(r.id.clone()),
            })
            .collect(),
    }
}
