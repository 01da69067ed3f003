//! The four agents on a language model. Each builds a compact prompt from
//! the core types, asks for JSON under a schema, and hands the answer to
//! `mars_core::semantic` for checking before anything is used.

use super::client::{ImagePart, ModelClient};
use mars_core::evaluation::{Evaluation, builtin_evaluate};
use mars_core::messages::Stage;
use mars_core::perception::detection::Detection;
use mars_core::pipeline::{AgentError, EvaluationAgent, PlanningAgent, RiskAgent, RiskInput};
use mars_core::planning::action::Plan;
use mars_core::planning::planner::{PlanInput, PlanPolicy, builtin_plan};
use mars_core::risk::RiskReport;
use mars_core::risk::rules::assess_with;
use mars_core::scene::SceneDescription;
use mars_core::semantic::{
    self, CATEGORIES, ModelPlanReview, ModelRiskAnswer, ModelScores, REVISIONS, RiskMode,
};
use serde::Deserialize;
use serde_json::{Value, json};

const ROLE: &str = "You are the safety assistant of MARS, which keeps elderly and disabled people safe at home with assistive robots. Be concrete and conservative.";

/// `schema` or null (as `anyOf`, which both OpenAI's strict mode and
/// llama.cpp's grammars read; a list of types loses `enum` and `items` in llama.cpp).
pub fn or_null(schema: Value) -> Value {
    json!({ "anyOf": [schema, { "type": "null" }] })
}

/// A string, one of `ids` when there are any.
pub fn strings(ids: &[String]) -> Value {
    if ids.is_empty() {
        json!({ "type": "string" })
    } else {
        json!({ "type": "string", "enum": ids })
    }
}

/// An object with exactly `props`, every one required.
pub fn object(props: Value) -> Value {
    let required: Vec<String> = props
        .as_object()
        .map(|m| m.keys().cloned().collect())
        .unwrap_or_default();
    json!({ "type": "object", "properties": props, "required": required, "additionalProperties": false })
}

/// The scene as the model reads it: ids, labels, boxes, positions, passages.
pub fn scene_brief(scene: &SceneDescription) -> Value {
    let objects: Vec<Value> = scene
        .objects
        .iter()
        .map(|o| {
            json!({
                "id": o.id.as_str(),
                "label": o.label,
                "category": o.category,
                "confidence": (o.confidence.get() * 100.0).round() / 100.0,
                "box_px": o.box_px.map(<[f64; 4]>::from),
                "position_m": o.position().map(|p| [(p.x_m * 100.0).round() / 100.0, (p.y_m * 100.0).round() / 100.0]),
                "posture": o.attributes.posture,
            })
        })
        .collect();
    let passages: Vec<Value> = scene
        .passages
        .iter()
        .map(|p| {
            json!({
                "id": p.id.as_str(),
                "kind": p.kind,
                "width_m": (p.width_m.value_m.get() * 100.0).round() / 100.0,
                "obstacles": p.obstacles.iter().map(|i| i.as_str()).collect::<Vec<_>>(),
            })
        })
        .collect();
    json!({
        "image": scene.image.map(|i| [i.width_px, i.height_px]),
        "room": scene.room,
        "user": scene.user,
        "objects": objects,
        "passages": passages,
    })
}

fn subject_ids(scene: &SceneDescription) -> Vec<String> {
    scene
        .objects
        .iter()
        .map(|o| o.id.to_string())
        .chain(scene.passages.iter().map(|p| p.id.to_string()))
        .collect()
}

/// The risk agent on a model: alone (with the safety floor) or in hybrid.
pub struct ModelRisk {
    /// The client.
    pub client: ModelClient,
    /// How its risks combine with the rules'.
    pub mode: RiskMode,
    /// The photo, when there is one and it may be sent.
    pub image: Option<ImagePart>,
}

impl ModelRisk {
    /// The schema of its answer.
    pub fn schema(scene: &SceneDescription) -> Value {
        let hazard = object(json!({
            "category": { "type": "string", "enum": CATEGORIES },
            "subjects": { "type": "array", "items": strings(&subject_ids(scene)), "x-mars-min": 1 },
            // Steps of 0.1: a grammar cannot bound a number, an enum it can.
            "severity": { "type": "number", "enum": (0..=10).map(|i| f64::from(i) / 10.0).collect::<Vec<_>>() },
            "description": { "type": "string" },
            "box_px": or_null(json!({ "type": "array", "items": { "type": "number" }, "x-mars-len": 4 })),
        }));
        object(json!({ "hazards": { "type": "array", "items": hazard } }))
    }
}

impl RiskAgent for ModelRisk {
    fn name(&self) -> &str {
        match self.mode {
            RiskMode::Model => "mllm",
            RiskMode::Hybrid => "hybrid",
        }
    }

    fn assess(&self, input: RiskInput<'_>) -> Result<RiskReport, AgentError> {
        let rules = assess_with(input.costmap, input.profile, input.robot);
        let user = format!(
            "Find the hazards for this person in this room. Person: mobility {:?}, needs passages at least {:.2} m wide, reaches up to {:.2} m. \
             Severity is 0 (harmless) to 1 (immediate harm likely). Subjects are ids from the scene. Scene:\n{}",
            input.profile.mobility,
            input.profile.thresholds.passage_width_m.get(),
            input.profile.thresholds.reach_height_m.get(),
            scene_brief(input.scene)
        );
        let hazards = self.client.ask::<ModelRiskAnswer, _>(
            Stage::Risk,
            ROLE,
            &user,
            self.image.as_ref(),
            &Self::schema(input.scene),
            |a| semantic::check_hazards(input.scene, a),
        )?;
        Ok(semantic::combine(
            input.costmap,
            input.profile,
            input.robot,
            rules,
            &hazards,
            &self.client.source(),
            self.mode,
        ))
    }
}

fn plan_brief(plan: &Plan, risks: &RiskReport) -> Value {
    json!({
        "risks": risks.risks.iter().map(|r| json!({
            "id": r.id.as_str(), "level": r.level, "description": r.description,
        })).collect::<Vec<_>>(),
        "actions": plan.actions.iter().map(|a| json!({
            "id": a.id.0, "kind": a.kind, "target": a.target.as_ref().map(|t| t.as_str()),
            "answers": a.answers.iter().map(|r| r.as_str()).collect::<Vec<_>>(),
            "reason": a.reason, "message": a.message,
        })).collect::<Vec<_>>(),
        "guidance": plan.guidance,
    })
}

fn revision_schema(plan: &Plan, risks: &RiskReport) -> Value {
    let risk_ids: Vec<String> = risks.risks.iter().map(|r| r.id.to_string()).collect();
    let action_ids: Vec<String> = plan.actions.iter().map(|a| a.id.0.clone()).collect();
    object(json!({
        "kind": { "type": "string", "enum": REVISIONS },
        "risk": or_null(strings(&risk_ids)),
        "action": or_null(strings(&action_ids)),
    }))
}

/// The evaluation agent on a model: alone, or in hybrid (per dimension the
/// lower of the rules' and the model's score).
pub struct ModelEvaluator {
    /// The client.
    pub client: ModelClient,
    /// Combine with the built-in evaluator.
    pub hybrid: bool,
}

impl ModelEvaluator {
    /// The schema of its answer.
    pub fn schema(plan: &Plan, risks: &RiskReport) -> Value {
        // Whole points 0..10: a grammar cannot bound a number, an enum it can.
        let score = json!({ "type": "integer", "enum": (0..=10).collect::<Vec<u32>>() });
        object(json!({
            "assistance_ux": score,
            "task_efficiency": score,
            "transparency": score,
            "ethics": score,
            "reasons": { "type": "array", "items": { "type": "string" } },
            "suggestions": { "type": "array", "items": revision_schema(plan, risks) },
        }))
    }
}

impl EvaluationAgent for ModelEvaluator {
    fn name(&self) -> &str {
        if self.hybrid { "hybrid" } else { "mllm" }
    }

    fn evaluate(&self, input: PlanInput<'_>, plan: &Plan) -> Result<Evaluation, AgentError> {
        let threshold = input.profile.loop_settings.acceptance.get();
        let user = format!(
            "Score this robot plan from 0 to 10 on four dimensions: assistance_ux (clear, usable, trusted), \
             task_efficiency (time, resources, robustness), transparency (each action explained), ethics \
             (dignity, consent, privacy, no harm). Give short reasons, and revisions only when they help. Plan:\n{}",
            plan_brief(plan, input.risks)
        );
        let source = self.client.source();
        let checked = self.client.ask::<ModelScores, _>(
            Stage::Evaluation,
            ROLE,
            &user,
            None,
            &Self::schema(plan, input.risks),
            |a| semantic::check_scores(plan, input.risks, a).map(|c| (c, a.reasons.clone())),
        )?;
        let model = semantic::model_evaluation(&source, checked.0, &checked.1, threshold);
        Ok(if self.hybrid {
            semantic::hybrid_evaluation(builtin_evaluate(&input, plan), model)
        } else {
            model
        })
    }
}

/// The planner on a model: the built-in planner makes the plan (paths,
/// zones, feasibility); the model reviews it, asking for revisions from the
/// typed library and adding alerts, requests to a person or waits, all
/// checked. Motion never comes from the model.
pub struct ModelPlanner {
    /// The client.
    pub client: ModelClient,
}

impl ModelPlanner {
    /// A planner on `client`.
    pub fn new(client: ModelClient) -> Self {
        ModelPlanner { client }
    }

    /// The schema of its answer.
    pub fn schema(scene: &SceneDescription, plan: &Plan, risks: &RiskReport) -> Value {
        let objects: Vec<String> = scene.objects.iter().map(|o| o.id.to_string()).collect();
        let target = or_null(strings(&objects));
        let risk_ids: Vec<String> = risks.risks.iter().map(|r| r.id.to_string()).collect();
        let add = object(json!({
            "kind": { "type": "string", "enum": ["move", "lift", "push", "guide", "alert", "fetch", "wait", "request_human"] },
            "target": target,
            "answers": { "type": "array", "items": strings(&risk_ids) },
            "message": or_null(json!({ "type": "string" })),
        }));
        object(json!({
            "revisions": { "type": "array", "items": revision_schema(plan, risks) },
            "add_actions": { "type": "array", "items": add },
        }))
    }
}

impl PlanningAgent for ModelPlanner {
    fn name(&self) -> &str {
        "mllm"
    }

    fn plan(
        &self,
        input: PlanInput<'_>,
        iteration: u32,
        policy: &mut PlanPolicy,
        _previous: Option<&Plan>,
    ) -> Result<Plan, AgentError> {
        let mut changes = Vec::new();
        let draft = builtin_plan(input, policy, iteration);
        let user = format!(
            "Review this robot plan for the risks listed. Ask for revisions from the library where the plan \
             misses something, and add alerts, requests to a person or waits only where they are needed. \
             Plan:\n{}",
            plan_brief(&draft, input.risks)
        );
        let source = self.client.source();
        let review = self.client.ask::<ModelPlanReview, _>(
            Stage::Planning,
            ROLE,
            &user,
            None,
            &Self::schema(input.scene, &draft, input.risks),
            |r| semantic::check_review(input.scene, input.robot, input.risks, &draft, r),
        )?;
        let p_imp = [0.25; 4];
        let revisions = semantic::as_suggestions(&review.revisions, p_imp, &source);
        let mut revised = if revisions.is_empty() {
            draft
        } else {
            changes.extend(policy.apply(&revisions));
            builtin_plan(input, policy, iteration)
        };
        semantic::append_actions(&mut revised, review.actions, &source);
        revised.planner = format!("{source} reviewing builtin");
        changes.append(&mut revised.changes);
        revised.changes = changes;
        Ok(revised)
    }
}

/// An object a model sees in a photo.
#[derive(Debug, Clone, Deserialize)]
pub struct ModelObject {
    /// What it is (COCO names preferred).
    pub label: String,
    /// How sure, in [0, 1].
    pub confidence: f64,
    /// [xmin, ymin, xmax, ymax] in image pixels.
    pub box_px: [f64; 4],
}

/// A model's perception answer.
#[derive(Debug, Clone, Deserialize)]
pub struct ModelObjects {
    /// What it sees.
    pub objects: Vec<ModelObject>,
}

/// Checks a perception answer against the image: labels, confidences in
/// [0, 1], boxes inside the image with an area.
pub fn check_objects(
    a: &ModelObjects,
    width: u32,
    height: u32,
) -> Result<Vec<Detection>, Vec<String>> {
    let mut out = Vec::new();
    let mut problems = Vec::new();
    for (i, o) in a.objects.iter().enumerate() {
        let at = format!("objects[{i}]");
        let b = o.box_px;
        let inside = b.iter().all(|v| v.is_finite())
            && b[0] >= 0.0
            && b[1] >= 0.0
            && b[0] < b[2]
            && b[1] < b[3]
            && b[2] <= f64::from(width)
            && b[3] <= f64::from(height);
        if !inside {
            problems.push(format!(
                "{at}.box_px {b:?} is not a box inside the {width}x{height} image"
            ));
        }
        if o.label.trim().is_empty() {
            problems.push(format!("{at}.label is empty"));
        }
        let conf = mars_core::units::Confidence::new(o.confidence);
        if conf.is_err() {
            problems.push(format!(
                "{at}.confidence {} is outside [0, 1]",
                o.confidence
            ));
        }
        if let (true, Ok(confidence), Ok(box_px)) =
            (inside, conf, mars_core::geometry::PixelBox::try_from(b))
        {
            out.push(Detection {
                label: o.label.trim().to_lowercase(),
                confidence,
                box_px,
                mask: None,
            });
        }
    }
    if problems.is_empty() {
        Ok(out)
    } else {
        Err(problems)
    }
}

/// Asks the model for the objects of a photo, checked.
pub fn perceive(
    client: &ModelClient,
    image: &ImagePart,
    width: u32,
    height: u32,
) -> Result<Vec<Detection>, AgentError> {
    let schema = object(json!({
        "objects": { "type": "array", "items": object(json!({
            "label": { "type": "string" },
            "confidence": { "type": "number" },
            "box_px": { "type": "array", "items": { "type": "number" }, "x-mars-len": 4 },
        })) }
    }));
    // The model sees the photo as sent; its boxes are scaled back to `width` x `height`.
    let (w, h) = image.size_px;
    let user = format!(
        "List the objects and people in this {w}x{h} photo of a room that matter for safety \
         (furniture, obstacles on the floor, people, pets, hazards such as fire, liquids, sharp or hot things). \
         Boxes are [xmin, ymin, xmax, ymax] in pixels of the photo as given; label with COCO names where one fits."
    );
    let sx = f64::from(width) / f64::from(w.max(1));
    let sy = f64::from(height) / f64::from(h.max(1));
    client
        .ask::<ModelObjects, _>(Stage::Perception, ROLE, &user, Some(image), &schema, |a| {
            check_objects(a, w, h)
        })
        .map(|dets| {
            dets.into_iter()
                .filter_map(|mut d| {
                    let b: [f64; 4] = d.box_px.into();
                    d.box_px = mars_core::geometry::PixelBox::try_from([
                        b[0] * sx,
                        b[1] * sy,
                        b[2] * sx,
                        b[3] * sy,
                    ])
                    .ok()?;
                    Some(d)
                })
                .collect()
        })
}

/// Detections of the built-in detector and the model together: a model box
/// that overlaps a detector box of the same label (IoU > 0.5) is the same object.
pub fn merge_detections(mut builtin: Vec<Detection>, model: Vec<Detection>) -> Vec<Detection> {
    for m in model {
        let same = builtin
            .iter()
            .any(|b| b.label == m.label && b.box_px.iou(&m.box_px) > 0.5);
        if !same {
            builtin.push(m);
        }
    }
    builtin
}
