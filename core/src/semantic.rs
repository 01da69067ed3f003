//! What a language-model agent may say, checked against the scene, the plan
//! and the robot before any of it is used, and how it combines with the
//! rules. Everything here is deterministic; the model's words only enter as
//! parsed, checked values. A check returns every problem it found, in words
//! the model can act on when they are sent back for a repair.
//!
//! Safety floor: whatever the model says, a High risk found by the rules is
//! never removed or lowered (in hybrid and in model-only risk assessment).

use crate::evaluation::{
    Deduction, Dimension, Evaluation, Suggestion, SuggestionKind, accepts, summarize,
};
use crate::geometry::PixelBox;
use crate::messages::Stage;
use crate::planning::action::{Action, ActionKind, Audience, Plan};
use crate::planning::planner::feasible;
use crate::profile::UserProfile;
use crate::risk::rules::{JudgedHazard, judged_risks};
use crate::risk::{Level, Risk, RiskCategory, RiskReport, rank};
use crate::robot::RobotProfile;
use crate::scene::{Id, SceneDescription};
use crate::space::costmap::Costmap;
use serde::{Deserialize, Serialize};

/// Categories a model may name, as it spells them.
pub const CATEGORIES: &[&str] = &[
    "obstruction",
    "accessibility",
    "collision",
    "user_safety",
    "navigation_feasibility",
    "others",
];

/// A hazard as a model wrote it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelHazard {
    /// One of [`CATEGORIES`].
    pub category: String,
    /// Ids of the objects or the passage it concerns.
    pub subjects: Vec<String>,
    /// s_sev in [0, 1].
    pub severity: f64,
    /// In plain language.
    pub description: String,
    /// [xmin, ymin, xmax, ymax] in image pixels, optional.
    #[serde(default)]
    pub box_px: Option<[f64; 4]>,
}

/// A model's risk answer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelRiskAnswer {
    /// The hazards it sees.
    pub hazards: Vec<ModelHazard>,
}

fn category(s: &str) -> Option<RiskCategory> {
    Some(match s {
        "obstruction" => RiskCategory::Obstruction,
        "accessibility" => RiskCategory::Accessibility,
        "collision" => RiskCategory::Collision,
        "user_safety" | "safety" => RiskCategory::UserSafety,
        "navigation_feasibility" | "navigation" => RiskCategory::NavigationFeasibility,
        "others" | "other" => RiskCategory::Others,
        _ => return None,
    })
}

/// Checks hazards against the scene: known category, subjects that exist,
/// severity in [0, 1], a description, a box inside the image.
pub fn check_hazards(
    scene: &SceneDescription,
    answer: &ModelRiskAnswer,
) -> Result<Vec<JudgedHazard>, Vec<String>> {
    let mut out = Vec::new();
    let mut problems = Vec::new();
    for (i, h) in answer.hazards.iter().enumerate() {
        let at = format!("hazards[{i}]");
        let Some(cat) = category(&h.category) else {
            problems.push(format!(
                "{at}.category {:?} is not one of {}",
                h.category,
                CATEGORIES.join(", ")
            ));
            continue;
        };
        let mut subjects = Vec::new();
        if h.subjects.is_empty() {
            problems.push(format!(
                "{at}.subjects is empty: name at least one object or passage id"
            ));
        }
        for s in &h.subjects {
            let known = Id::new(s.clone()).ok().filter(|id| {
                scene.object(id).is_some() || scene.passages.iter().any(|p| &p.id == id)
            });
            match known {
                Some(id) => subjects.push(id),
                None => problems.push(format!(
                    "{at}.subjects: {s:?} is not an object or passage of the scene"
                )),
            }
        }
        if !(h.severity.is_finite() && (0.0..=1.0).contains(&h.severity)) {
            problems.push(format!("{at}.severity {} is outside [0, 1]", h.severity));
        }
        if h.description.trim().is_empty() {
            problems.push(format!("{at}.description is empty"));
        }
        let box_px = match (h.box_px, scene.image) {
            (None, _) => None,
            (Some(b), Some(img)) => {
                let inside = b.iter().all(|v| v.is_finite())
                    && b[0] >= 0.0
                    && b[1] >= 0.0
                    && b[0] < b[2]
                    && b[1] < b[3]
                    && b[2] <= f64::from(img.width_px)
                    && b[3] <= f64::from(img.height_px);
                if inside {
                    PixelBox::try_from(b).ok()
                } else {
                    problems.push(format!(
                        "{at}.box_px {b:?} is not a box inside the {}x{} image",
                        img.width_px, img.height_px
                    ));
                    None
                }
            }
            (Some(_), None) => {
                problems.push(format!("{at}.box_px given, but this scene has no image"));
                None
            }
        };
        out.push(JudgedHazard {
            category: cat,
            subjects,
            severity: h.severity.clamp(0.0, 1.0),
            description: h.description.trim().to_owned(),
            box_px,
        });
    }
    if problems.is_empty() {
        Ok(out)
    } else {
        Err(problems)
    }
}

/// How a model's risks and the rules' combine.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RiskMode {
    /// The model's risks, plus every rule-based High risk it missed.
    Model,
    /// The rules' risks, plus what the model adds; the model's findings on a
    /// risk the rules found are added to it as corroboration.
    Hybrid,
}

/// The risk report of a model answer, combined with the rules as `mode` says.
pub fn combine(
    costmap: &Costmap<'_>,
    profile: &UserProfile,
    robot: &RobotProfile,
    rules: RiskReport,
    hazards: &[JudgedHazard],
    source: &str,
    mode: RiskMode,
) -> RiskReport {
    let judged = judged_risks(costmap, profile, robot, hazards, source);
    let mut notes = rules.notes.clone();
    let (mut risks, kept): (Vec<Risk>, &str) = match mode {
        RiskMode::Hybrid => (rules.risks.clone(), "rules"),
        RiskMode::Model => (
            rules
                .risks
                .iter()
                .filter(|r| r.level == Level::High)
                .cloned()
                .collect(),
            "rule-based High risks",
        ),
    };
    let (mut added, mut corroborated) = (0, 0);
    let base = risks.len();
    for j in judged {
        match risks[..base].iter_mut().find(|r| r.id == j.id) {
            Some(r) => {
                r.findings.extend(j.findings);
                corroborated += 1;
            }
            None => {
                added += 1;
                risks.push(j);
            }
        }
    }
    if mode == RiskMode::Model {
        let missed = base - corroborated.min(base);
        if missed > 0 {
            notes.push(format!(
                "{missed} rule-based High risk(s) the model did not report were kept (safety floor)"
            ));
        }
    }
    notes.push(format!(
        "{source}: {added} risk(s) added, {corroborated} corroborating the {kept}"
    ));
    rank(&mut risks);
    RiskReport {
        risks,
        ignored_objects: rules.ignored_objects,
        notes,
        coverage: crate::coverage::Coverage::default(),
    }
}

/// A model's evaluation answer: S1..S4 in [0, 10] and optional revisions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelScores {
    /// S1.
    pub assistance_ux: f64,
    /// S2.
    pub task_efficiency: f64,
    /// S3.
    pub transparency: f64,
    /// S4.
    pub ethics: f64,
    /// Why, in words.
    #[serde(default)]
    pub reasons: Vec<String>,
    /// Revisions it asks of the planner (the typed library).
    #[serde(default)]
    pub suggestions: Vec<ModelRevision>,
}

/// A revision as a model writes it: a kind of the library and the risk or
/// action it names (null when the kind needs none).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelRevision {
    /// One of [`REVISIONS`].
    pub kind: String,
    /// A risk id, for add_alert, escalate_to_human, address_risk.
    #[serde(default)]
    pub risk: Option<String>,
    /// An action id, for ask_consent, avoid_contact, add_reason, link_risk.
    #[serde(default)]
    pub action: Option<String>,
}

/// The revision kinds a model may ask for.
pub const REVISIONS: &[&str] = &[
    "add_alert",
    "escalate_to_human",
    "address_risk",
    "ask_consent",
    "avoid_contact",
    "add_reason",
    "link_risk",
    "announce_intent",
    "slow_near_people",
];

impl ModelRevision {
    /// The typed revision, or what is wrong with it.
    pub fn to_kind(&self) -> Result<SuggestionKind, String> {
        use crate::planning::action::ActionId;
        use crate::risk::RiskId;
        let risk = || {
            self.risk
                .clone()
                .map(RiskId::from_text)
                .ok_or_else(|| format!("{} needs a risk id", self.kind))
        };
        let action = || {
            self.action
                .clone()
                .map(ActionId)
                .ok_or_else(|| format!("{} needs an action id", self.kind))
        };
        Ok(match self.kind.as_str() {
            "add_alert" => SuggestionKind::AddAlert { risk: risk()? },
            "escalate_to_human" => SuggestionKind::EscalateToHuman { risk: risk()? },
            "address_risk" => SuggestionKind::AddressRisk { risk: risk()? },
            "ask_consent" => SuggestionKind::AskConsent { action: action()? },
            "avoid_contact" => SuggestionKind::AvoidContact { action: action()? },
            "add_reason" => SuggestionKind::AddReason { action: action()? },
            "link_risk" => SuggestionKind::LinkRisk { action: action()? },
            "announce_intent" => SuggestionKind::AnnounceIntent,
            "slow_near_people" => SuggestionKind::SlowNearPeople,
            other => {
                return Err(format!(
                    "{other:?} is not a revision of the library ({})",
                    REVISIONS.join(", ")
                ));
            }
        })
    }
}

/// Typed revisions, or every problem found, checked against the plan and risks.
fn check_revisions(
    plan: &Plan,
    risks: &RiskReport,
    field: &str,
    raw: &[ModelRevision],
    problems: &mut Vec<String>,
) -> Vec<SuggestionKind> {
    let mut out = Vec::new();
    for (i, r) in raw.iter().enumerate() {
        let at = format!("{field}[{i}]");
        match r.to_kind() {
            Ok(k) => {
                let before = problems.len();
                check_revision(plan, risks, &at, &k, problems);
                if problems.len() == before {
                    out.push(k);
                }
            }
            Err(e) => problems.push(format!("{at}: {e}")),
        }
    }
    out
}

fn check_revision(
    plan: &Plan,
    risks: &RiskReport,
    at: &str,
    k: &SuggestionKind,
    problems: &mut Vec<String>,
) {
    let risk_ok = |r: &crate::risk::RiskId| risks.risks.iter().any(|x| &x.id == r);
    let action_ok = |a: &crate::planning::action::ActionId| plan.actions.iter().any(|x| &x.id == a);
    match k {
        SuggestionKind::AddAlert { risk }
        | SuggestionKind::EscalateToHuman { risk }
        | SuggestionKind::AddressRisk { risk } => {
            if !risk_ok(risk) {
                problems.push(format!("{at}: risk {risk} is not in the risk report"));
            }
        }
        SuggestionKind::AskConsent { action }
        | SuggestionKind::AvoidContact { action }
        | SuggestionKind::AddReason { action }
        | SuggestionKind::LinkRisk { action } => {
            if !action_ok(action) {
                problems.push(format!("{at}: action {action} is not in the plan"));
            }
        }
        SuggestionKind::CheckUnresolved { item } => {
            if !risks.coverage.unresolved.iter().any(|u| &u.id == item) {
                problems.push(format!("{at}: {item} is not unresolved in this analysis"));
            }
        }
        SuggestionKind::AnnounceIntent | SuggestionKind::SlowNearPeople => {}
    }
}

/// Checks scores (finite, in [0, 10]) and revisions (ids that exist).
pub fn check_scores(
    plan: &Plan,
    risks: &RiskReport,
    s: &ModelScores,
) -> Result<([f64; 4], Vec<SuggestionKind>), Vec<String>> {
    let scores = [s.assistance_ux, s.task_efficiency, s.transparency, s.ethics];
    let names = ["assistance_ux", "task_efficiency", "transparency", "ethics"];
    let mut problems: Vec<String> = scores
        .iter()
        .zip(names)
        .filter(|(v, _)| !(v.is_finite() && (0.0..=10.0).contains(*v)))
        .map(|(v, n)| format!("{n} {v} is outside [0, 10]"))
        .collect();
    let kinds = check_revisions(plan, risks, "suggestions", &s.suggestions, &mut problems);
    if problems.is_empty() {
        Ok((scores, kinds))
    } else {
        Err(problems)
    }
}

/// The dimension a revision improves.
pub fn dimension_of(k: &SuggestionKind) -> Dimension {
    match k {
        SuggestionKind::AddAlert { .. } | SuggestionKind::AnnounceIntent => Dimension::AssistanceUx,
        SuggestionKind::AddressRisk { .. } => Dimension::TaskEfficiency,
        SuggestionKind::AddReason { .. }
        | SuggestionKind::LinkRisk { .. }
        | SuggestionKind::CheckUnresolved { .. } => Dimension::Transparency,
        SuggestionKind::AskConsent { .. }
        | SuggestionKind::AvoidContact { .. }
        | SuggestionKind::EscalateToHuman { .. }
        | SuggestionKind::SlowNearPeople => Dimension::Ethics,
    }
}

/// Typed revisions as suggestions with the P_imp of their dimension.
pub fn as_suggestions(kinds: &[SuggestionKind], p_imp: [f64; 4], source: &str) -> Vec<Suggestion> {
    kinds
        .iter()
        .map(|k| {
            let d = dimension_of(k);
            Suggestion {
                dimension: d,
                kind: k.clone(),
                text: format!(
                    "{source} asks: {}",
                    serde_json::to_string(k).unwrap_or_default()
                ),
                priority: p_imp[d.number() - 1],
            }
        })
        .collect()
}

/// An evaluation from checked model scores.
pub fn model_evaluation(
    source: &str,
    (scores, kinds): ([f64; 4], Vec<SuggestionKind>),
    reasons: &[String],
    threshold: f64,
) -> Evaluation {
    let (mean, weakest, p_imp) = summarize(scores);
    let mut suggestions = as_suggestions(&kinds, p_imp, source);
    suggestions.sort_by(|a, b| b.priority.total_cmp(&a.priority));
    Evaluation {
        evaluator: source.to_owned(),
        scores,
        mean,
        weakest,
        improvement_priority: p_imp,
        deductions: reasons
            .iter()
            .map(|r| Deduction {
                dimension: Dimension::ALL[weakest - 1],
                points: 0.0,
                reason: format!("{source}: {r}"),
            })
            .collect(),
        suggestions,
        threshold,
        accepted: accepts(mean, threshold),
        unresolved: Vec::new(),
    }
}

/// Hybrid evaluation: per dimension the lower of the rules' and the model's
/// score (a plan passes only when both would pass it), the rules'
/// deductions and suggestions first, then the model's.
pub fn hybrid_evaluation(builtin: Evaluation, model: Evaluation) -> Evaluation {
    let scores: [f64; 4] = std::array::from_fn(|i| builtin.scores[i].min(model.scores[i]));
    let (mean, weakest, p_imp) = summarize(scores);
    let mut deductions = builtin.deductions;
    deductions.extend(model.deductions);
    let mut suggestions = builtin.suggestions;
    for s in model.suggestions {
        if !suggestions.iter().any(|x| x.kind == s.kind) {
            suggestions.push(s);
        }
    }
    for s in &mut suggestions {
        s.priority = p_imp[s.dimension.number() - 1];
    }
    suggestions.sort_by(|a, b| b.priority.total_cmp(&a.priority));
    Evaluation {
        evaluator: format!("hybrid({}, {})", builtin.evaluator, model.evaluator),
        scores,
        mean,
        weakest,
        improvement_priority: p_imp,
        deductions,
        suggestions,
        threshold: builtin.threshold,
        accepted: accepts(mean, builtin.threshold),
        unresolved: Vec::new(),
    }
}

/// An action a model proposes to add to a plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelAction {
    /// An action of the library (move, lift, push, guide, alert, fetch, wait, request_human).
    pub kind: String,
    /// The object it handles, if any.
    #[serde(default)]
    pub target: Option<String>,
    /// The risk ids it answers.
    #[serde(default)]
    pub answers: Vec<String>,
    /// What an alert or request says.
    #[serde(default)]
    pub message: Option<String>,
}

/// A model's review of a plan: revisions from the typed library, and
/// actions to add.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelPlanReview {
    /// Revisions for the planner.
    #[serde(default)]
    pub revisions: Vec<ModelRevision>,
    /// Actions to add.
    #[serde(default)]
    pub add_actions: Vec<ModelAction>,
}

fn action_kind(s: &str) -> Option<ActionKind> {
    serde_json::from_value(serde_json::Value::String(s.to_owned())).ok()
}

/// Kinds a model may add directly; motion is planned by the built-in planner
/// (paths, keep-out zones, transitions), which a model proposal cannot bypass.
pub const ADDABLE: &[ActionKind] = &[
    ActionKind::Alert,
    ActionKind::RequestHuman,
    ActionKind::AskCaregiver,
    ActionKind::Wait,
];

/// A checked plan review.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckedReview {
    /// Revisions for the planner.
    pub revisions: Vec<SuggestionKind>,
    /// Actions to append.
    pub actions: Vec<Action>,
}

/// Checks a plan review: revisions name what exists; each added action is of
/// the library, its target exists, it is feasible for this robot, it answers
/// known risks, and it is a kind a model may add.
pub fn check_review(
    scene: &SceneDescription,
    robot: &RobotProfile,
    risks: &RiskReport,
    plan: &Plan,
    review: &ModelPlanReview,
) -> Result<CheckedReview, Vec<String>> {
    let mut problems = Vec::new();
    let revisions = check_revisions(plan, risks, "revisions", &review.revisions, &mut problems);
    let mut out = Vec::new();
    for (i, a) in review.add_actions.iter().enumerate() {
        let at = format!("add_actions[{i}]");
        let Some(kind) = action_kind(&a.kind) else {
            problems.push(format!(
                "{at}.kind {:?} is not an action of the library (move, lift, push, guide, alert, fetch, wait, request_human)",
                a.kind
            ));
            continue;
        };
        let mut action = Action::new(
            format!("model/{i}"),
            kind,
            a.message
                .clone()
                .unwrap_or_else(|| "proposed by the model".into()),
        );
        if let Some(t) = &a.target {
            match Id::new(t.clone())
                .ok()
                .filter(|id| scene.object(id).is_some())
            {
                Some(id) => action.target = Some(id),
                None => {
                    problems.push(format!("{at}.target {t:?} is not an object of the scene"));
                    continue;
                }
            }
        }
        if let Err(e) = feasible(scene, robot, &action) {
            problems.push(format!("{at}: infeasible: {e}"));
            continue;
        }
        if !ADDABLE.contains(&kind) {
            problems.push(format!(
                "{at}: a {} cannot be added by the model; motion is planned by the built-in planner (ask for it with a revision such as address_risk)",
                a.kind
            ));
            continue;
        }
        for r in &a.answers {
            match risks.risks.iter().find(|x| x.id.to_string() == *r) {
                Some(x) => action.answers.push(x.id.clone()),
                None => problems.push(format!("{at}.answers: {r:?} is not a risk of the report")),
            }
        }
        if kind != ActionKind::Wait {
            let Some(m) = a.message.as_ref().filter(|m| !m.trim().is_empty()) else {
                problems.push(format!("{at}: an {} needs a message", a.kind));
                continue;
            };
            action.message = Some(m.trim().to_owned());
            action.audience = Some(Audience::Caregiver);
            action.urgency = Some(Level::Medium);
        } else {
            action.wait_s = Some(10.0);
        }
        action.duration_s = kind.base_duration_s();
        action.cost_score = 1.0 / (1.0 + action.duration_s / 60.0);
        out.push(action);
    }
    if problems.is_empty() {
        Ok(CheckedReview {
            revisions,
            actions: out,
        })
    } else {
        Err(problems)
    }
}

/// Appends checked model actions to a plan, with new ids, after its last action.
pub fn append_actions(plan: &mut Plan, actions: Vec<Action>, source: &str) {
    for (n, mut a) in actions.into_iter().enumerate() {
        a.id = crate::planning::action::ActionId(format!("model/{}-{n}", plan.iteration));
        plan.total_duration_s += a.duration_s;
        plan.changes.push(format!(
            "{source} added {} {}",
            serde_json::to_string(&a.kind).unwrap_or_default(),
            a.id
        ));
        plan.actions.push(a);
    }
}

/// One request to a language model and what came back, kept with the analysis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelCall {
    /// Which agent asked.
    pub agent: Stage,
    /// The endpoint's base URL (never the key).
    pub endpoint: String,
    /// The model name.
    pub model: String,
    /// 1 for the first try, 2.. for repairs and retries.
    pub attempt: u32,
    /// The messages sent; image data is replaced by a note with its hash.
    pub request: serde_json::Value,
    /// The answer's text, or empty.
    pub response: String,
    /// Tokens in, when the server counted them.
    pub prompt_tokens: Option<u64>,
    /// Tokens out, when the server counted them.
    pub completion_tokens: Option<u64>,
    /// Wall time of the request, milliseconds.
    pub latency_ms: f64,
    /// What became of it: accepted, sent back for repair, or failed.
    pub outcome: CallOutcome,
    /// The photo this endpoint saw: its content hash and whether people were blurred.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub photo: Option<PhotoSent>,
}

/// What became of one model request. Stored and served as one line of
/// text (`accepted`, `repair: PROBLEMS`, `error: WHY[; NEXT]`), the form
/// older reports have too.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CallOutcome {
    /// The answer was parsed, checked against the scene and used.
    Accepted,
    /// The answer was sent back with these problems (`; ` between them).
    Repair(String),
    /// The request failed, and why; `next` is what was asked next, if anything.
    Failed {
        /// Why, as the client saw it.
        why: String,
        /// What was asked next; `None` when the step fell back.
        next: Option<Retry>,
    },
}

/// What a failed model request was followed by.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Retry {
    /// The same request again (a transient failure).
    Again,
    /// The same request without the photo (a text-only model).
    WithoutPhoto,
    /// Structured output was refused: `json_object` with the schema.
    JsonObject,
    /// Structured output was refused again: the schema in the prompt only.
    SchemaInPrompt,
}

impl Retry {
    const ALL: [Retry; 4] = [
        Retry::Again,
        Retry::WithoutPhoto,
        Retry::JsonObject,
        Retry::SchemaInPrompt,
    ];

    /// How the outcome line says it.
    pub fn as_str(self) -> &'static str {
        match self {
            Retry::Again => "retrying",
            Retry::WithoutPhoto => "asking again without the photo",
            Retry::JsonObject => "asking again with json_object and a schema",
            Retry::SchemaInPrompt => "asking again with the schema in the prompt only",
        }
    }
}

impl std::fmt::Display for CallOutcome {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CallOutcome::Accepted => f.write_str("accepted"),
            CallOutcome::Repair(problems) => write!(f, "repair: {problems}"),
            CallOutcome::Failed { why, next: None } => write!(f, "error: {why}"),
            CallOutcome::Failed {
                why,
                next: Some(next),
            } => write!(f, "error: {why}; {}", next.as_str()),
        }
    }
}

impl std::str::FromStr for CallOutcome {
    type Err = String;

    fn from_str(line: &str) -> Result<Self, String> {
        if line == "accepted" {
            return Ok(CallOutcome::Accepted);
        }
        if let Some(problems) = line.strip_prefix("repair: ") {
            return Ok(CallOutcome::Repair(problems.to_owned()));
        }
        let Some(rest) = line.strip_prefix("error: ") else {
            return Err(format!(
                "{line:?} is no model call outcome (accepted, repair: ..., error: ...)"
            ));
        };
        for next in Retry::ALL {
            if let Some(why) = rest.strip_suffix(next.as_str())
                && let Some(why) = why.strip_suffix("; ")
            {
                return Ok(CallOutcome::Failed {
                    why: why.to_owned(),
                    next: Some(next),
                });
            }
        }
        Ok(CallOutcome::Failed {
            why: rest.to_owned(),
            next: None,
        })
    }
}

impl Serialize for CallOutcome {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for CallOutcome {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let line = String::deserialize(d)?;
        line.parse().map_err(serde::de::Error::custom)
    }
}

/// A photo that left the process for a model endpoint.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct PhotoSent {
    /// SHA-256 of the photo as uploaded.
    pub hash: String,
    /// Whether people were pixelated before sending.
    pub people_blurred: bool,
}

#[cfg(test)]
mod outcome_tests {
    use super::{CallOutcome, Retry};

    /// Every outcome reads back from its line, and the lines are the ones
    /// stored reports hold.
    #[test]
    fn a_call_outcome_is_its_line_and_back() {
        let cases = [
            (CallOutcome::Accepted, "accepted"),
            (
                CallOutcome::Repair("not JSON; no hazards".into()),
                "repair: not JSON; no hazards",
            ),
            (
                CallOutcome::Failed {
                    why: "HTTP 500; upstream".into(),
                    next: Some(Retry::Again),
                },
                "error: HTTP 500; upstream; retrying",
            ),
            (
                CallOutcome::Failed {
                    why: "HTTP 400".into(),
                    next: Some(Retry::WithoutPhoto),
                },
                "error: HTTP 400; asking again without the photo",
            ),
            (
                CallOutcome::Failed {
                    why: "structured output refused (400)".into(),
                    next: Some(Retry::SchemaInPrompt),
                },
                "error: structured output refused (400); asking again with the schema in the prompt only",
            ),
            (
                CallOutcome::Failed {
                    why: "timed out".into(),
                    next: None,
                },
                "error: timed out",
            ),
        ];
        for (outcome, line) in cases {
            assert_eq!(outcome.to_string(), line);
            assert_eq!(line.parse::<CallOutcome>(), Ok(outcome.clone()), "{line}");
            let json = serde_json::to_string(&outcome).expect("json");
            assert_eq!(json, format!("{line:?}"));
            assert_eq!(
                serde_json::from_str::<CallOutcome>(&json).expect("back"),
                outcome
            );
        }
        assert!("maybe".parse::<CallOutcome>().is_err());
        assert!(serde_json::from_str::<CallOutcome>("\"\"").is_err());
    }
}
