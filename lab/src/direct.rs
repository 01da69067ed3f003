//! The direct-plan baseline: one model call from the scene to its hazards
//! and a plan, in the loop's schema and through the same checks as the
//! model agents' answers: hazards against the scene (known category,
//! subjects that exist, severity in [0, 1]), actions of the kinds a model
//! may add (tell someone, ask, wait) with targets that exist, feasible for
//! the robot, each answering a hazard of the same answer. Motion never
//! comes from a model, so a direct plan moves nothing. No rules run and no
//! safety floor is kept; the loop's built-in evaluator scores the plan and
//! the planner hands back the same plan at every turn, so feedback changes
//! nothing. A failed call leaves the step to the built-in agents, as for
//! every model agent, and the report counts it as a fallback.

use mars_core::messages::Stage;
use mars_core::pipeline::{
    AgentError, Agents, BuiltinEvaluator, EvaluationAgent, PlanningAgent, RiskAgent, RiskInput,
    run_ablated,
};
use mars_core::planning::action::{Action, Plan};
use mars_core::planning::planner::{PlanInput, PlanPolicy};
use mars_core::risk::rules::judged_risks;
use mars_core::risk::{RiskId, RiskReport, rank};
use mars_core::semantic::{
    self, ADDABLE, ModelAction, ModelHazard, ModelPlanReview, ModelRiskAnswer,
};
use mars_core::{Ablation, Report, RobotProfile, SceneDescription, UserProfile};
use mars_llm::agents::{ModelRisk, object, or_null, scene_brief, strings};
use mars_llm::client::ModelClient;
use serde::Deserialize;
use serde_json::{Value, json};
use std::sync::Mutex;

const ROLE: &str = "You are the safety assistant of MARS, which keeps elderly and disabled people safe at home with assistive robots. Be concrete and conservative.";

/// An action as the model writes it: `answers` are indexes into its own
/// list of hazards.
#[derive(Debug, Clone, Deserialize)]
pub struct DirectAction {
    /// alert, request_human, ask_caregiver or wait.
    pub kind: String,
    /// An object of the scene, if the action concerns one.
    #[serde(default)]
    pub target: Option<String>,
    /// Indexes of the hazards it answers.
    #[serde(default)]
    pub answers: Vec<usize>,
    /// What an alert or a request says.
    #[serde(default)]
    pub message: Option<String>,
}

/// The one answer: hazards and the actions answering them.
#[derive(Debug, Clone, Deserialize)]
pub struct DirectAnswer {
    /// The hazards, as the risk agent on a model writes them.
    pub hazards: Vec<ModelHazard>,
    /// The plan's actions.
    pub actions: Vec<DirectAction>,
}

/// The schema of the answer for `scene`.
pub fn schema(scene: &SceneDescription) -> Value {
    let hazards = ModelRisk::schema(scene)["properties"]["hazards"].clone();
    let objects: Vec<String> = scene.objects.iter().map(|o| o.id.to_string()).collect();
    let kinds: Vec<Value> = ADDABLE
        .iter()
        .filter_map(|k| serde_json::to_value(k).ok())
        .collect();
    let action = object(json!({
        "kind": { "type": "string", "enum": kinds },
        "target": or_null(strings(&objects)),
        "answers": { "type": "array", "items": { "type": "integer" } },
        "message": or_null(json!({ "type": "string" })),
    }));
    object(json!({ "hazards": hazards, "actions": { "type": "array", "items": action } }))
}

/// Checks an answer: its hazards as the risk agent's, its actions as a
/// plan review's additions, each index naming a hazard of the answer.
/// Gives the risks (ranked) and the actions.
pub fn check(
    input: &RiskInput<'_>,
    answer: &DirectAnswer,
    source: &str,
) -> Result<(Vec<mars_core::risk::Risk>, Vec<Action>), Vec<String>> {
    let hazards = semantic::check_hazards(
        input.scene,
        &ModelRiskAnswer {
            hazards: answer.hazards.clone(),
        },
    )?;
    let mut risks = judged_risks(input.costmap, input.profile, input.robot, &hazards, source);
    rank(&mut risks);
    let mut problems = Vec::new();
    let add_actions = answer
        .actions
        .iter()
        .enumerate()
        .map(|(i, a)| ModelAction {
            kind: a.kind.clone(),
            target: a.target.clone(),
            message: a.message.clone(),
            answers: a
                .answers
                .iter()
                .filter_map(|&h| match hazards.get(h).and_then(|j| Some((j, j.subjects.first()?))) {
                    Some((j, subject)) => Some(RiskId::new(j.category, subject.as_str()).to_string()),
                    None => {
                        problems.push(format!(
                            "actions[{i}].answers: {h} is not the index of a hazard of this answer (there are {})",
                            hazards.len()
                        ));
                        None
                    }
                })
                .collect(),
        })
        .collect();
    let report = RiskReport {
        risks,
        ignored_objects: Vec::new(),
        notes: Vec::new(),
        coverage: Default::default(),
    };
    let review = ModelPlanReview {
        revisions: Vec::new(),
        add_actions,
    };
    let actions = match semantic::check_review(
        input.scene,
        input.robot,
        &report,
        &empty_plan(0, ""),
        &review,
    ) {
        Ok(checked) => checked.actions,
        Err(p) => {
            // The review's checks speak of `add_actions`; this answer calls them `actions`.
            problems.extend(
                p.into_iter()
                    .map(|m| m.replacen("add_actions[", "actions[", 1)),
            );
            Vec::new()
        }
    };
    if problems.is_empty() {
        Ok((report.risks, actions))
    } else {
        Err(problems)
    }
}

/// A plan with no actions yet, made by `planner`.
fn empty_plan(iteration: u32, planner: &str) -> Plan {
    Plan {
        iteration,
        planner: planner.to_owned(),
        tasks: Vec::new(),
        actions: Vec::new(),
        zones: Vec::new(),
        route: None,
        path: None,
        path_problem: Some(
            "a direct plan moves nothing: motion comes only from the built-in planner".into(),
        ),
        guidance: Vec::new(),
        assumptions: Vec::new(),
        unaddressed: Vec::new(),
        changes: Vec::new(),
        total_distance_m: 0.0,
        total_duration_s: 0.0,
    }
}

/// The baseline as the loop's risk agent (which makes the one call) and
/// planner (which hands back its actions).
pub struct DirectPlan {
    client: ModelClient,
    actions: Mutex<Option<Vec<Action>>>,
}

impl DirectPlan {
    /// The baseline on `client`.
    pub fn new(client: ModelClient) -> Self {
        DirectPlan {
            client,
            actions: Mutex::new(None),
        }
    }
}

impl RiskAgent for DirectPlan {
    fn name(&self) -> &str {
        "direct"
    }

    fn assess(&self, input: RiskInput<'_>) -> Result<RiskReport, AgentError> {
        let user = format!(
            "Find the hazards for this person in this room and say what to do about them, in one answer. \
             Person: mobility {:?}, needs passages at least {:.2} m wide, reaches up to {:.2} m. \
             Severity is 0 (harmless) to 1 (immediate harm likely). Subjects are ids from the scene. \
             Actions may only tell someone (alert, request_human, ask_caregiver, with a message) or wait; \
             each answers hazards by their index in your list, from 0. Scene:\n{}",
            input.profile.mobility,
            input.profile.thresholds.passage_width_m.get(),
            input.profile.thresholds.reach_height_m.get(),
            scene_brief(input.scene)
        );
        let source = self.client.source();
        let (risks, actions) = self.client.ask::<DirectAnswer, _>(
            Stage::Risk,
            ROLE,
            &user,
            None,
            &schema(input.scene),
            |a| check(&input, a, &source),
        )?;
        if let Ok(mut kept) = self.actions.lock() {
            *kept = Some(actions);
        }
        Ok(RiskReport {
            notes: vec![format!(
                "{source}: {} risk(s) and a plan in one answer, no rules",
                risks.len()
            )],
            risks,
            ignored_objects: Vec::new(),
            coverage: Default::default(),
        })
    }
}

impl PlanningAgent for DirectPlan {
    fn name(&self) -> &str {
        "direct"
    }

    fn plan(
        &self,
        input: PlanInput<'_>,
        iteration: u32,
        _policy: &mut PlanPolicy,
        _previous: Option<&Plan>,
    ) -> Result<Plan, AgentError> {
        let actions = self
            .actions
            .lock()
            .ok()
            .and_then(|a| a.clone())
            .ok_or_else(|| AgentError {
                agent: Stage::Planning,
                reason: "the direct answer failed, so there is no direct plan".into(),
            })?;
        let source = self.client.source();
        let mut p = empty_plan(iteration, &format!("{source} direct"));
        semantic::append_actions(&mut p, actions, &source);
        p.unaddressed = input
            .risks
            .risks
            .iter()
            .filter(|r| !p.actions.iter().any(|a| a.answers.contains(&r.id)))
            .map(|r| r.id.clone())
            .collect();
        Ok(p)
    }
}

/// The baseline's report on `scene`: the one call's risks and plan, scored
/// by the built-in evaluator; every request is kept in the report.
pub fn answer(
    scene: &SceneDescription,
    profile: &UserProfile,
    robot: &RobotProfile,
    client: &ModelClient,
) -> Report {
    let direct = DirectPlan::new(client.clone());
    let agents = Agents {
        risk: Some(&direct as &dyn RiskAgent),
        planning: Some(&direct as &dyn PlanningAgent),
        evaluation: Some(&BuiltinEvaluator as &dyn EvaluationAgent),
    };
    let mut report = run_ablated(scene, profile, robot, &agents, Ablation::default());
    report.model_calls = client.calls();
    report
}
