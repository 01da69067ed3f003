//! The agents of one analysis: which of the built-in and the language-model
//! agents (`mars-llm`) run each stage of the loop, as the settings choose.

use mars_llm::Backend;
use mars_llm::agents::{ModelEvaluator, ModelPlanner, ModelRisk};
use mars_llm::client::{ImagePart, ModelClient};
use mars_wire::AgentBackends;

/// Runs the four-agent loop with each agent on its backend (`backends`;
/// `ablation` leaves stages out, perception among them); the model's requests are kept in the
/// report. Without a client every agent is built in. The risk agent sees
/// `image` when it runs on the model.
pub fn run(
    scene: &mars_core::SceneDescription,
    profile: &mars_core::UserProfile,
    robot: &mars_core::RobotProfile,
    ablation: mars_core::Ablation,
    backends: AgentBackends,
    client: Option<&ModelClient>,
    image: Option<ImagePart>,
) -> mars_core::Report {
    use mars_core::pipeline::{
        Agents, BuiltinEvaluator, BuiltinPlanner, BuiltinRisk, EvaluationAgent, PlanningAgent,
        RiskAgent, run_ablated,
    };
    use mars_core::semantic::RiskMode;
    let (builtin_risk, builtin_planner, builtin_eval) =
        (BuiltinRisk, BuiltinPlanner, BuiltinEvaluator);
    let model_risk = client
        .filter(|_| backends.risk != Backend::Builtin)
        .map(|c| ModelRisk {
            client: c.clone(),
            mode: if backends.risk == Backend::Hybrid {
                RiskMode::Hybrid
            } else {
                RiskMode::Model
            },
            image,
        });
    let model_planner = client
        .filter(|_| backends.planning != Backend::Builtin)
        .map(|c| ModelPlanner::new(c.clone()));
    let model_eval = client
        .filter(|_| backends.evaluation != Backend::Builtin)
        .map(|c| ModelEvaluator {
            client: c.clone(),
            hybrid: backends.evaluation == Backend::Hybrid,
        });
    let agents = Agents {
        risk: ablation.risk.then(|| {
            model_risk
                .as_ref()
                .map_or(&builtin_risk as &dyn RiskAgent, |m| m as &dyn RiskAgent)
        }),
        planning: ablation.planning.then(|| {
            model_planner
                .as_ref()
                .map_or(&builtin_planner as &dyn PlanningAgent, |m| {
                    m as &dyn PlanningAgent
                })
        }),
        evaluation: ablation.evaluation.then(|| {
            model_eval
                .as_ref()
                .map_or(&builtin_eval as &dyn EvaluationAgent, |m| {
                    m as &dyn EvaluationAgent
                })
        }),
    };
    let mut report = run_ablated(scene, profile, robot, &agents, ablation);
    if let Some(c) = client {
        report.model_calls = c.calls();
    }
    report
}
