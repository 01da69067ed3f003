//! Stage 4, evaluation. The built-in evaluation agent: four scores in [0, 10] from explicit,
//! readable deductions, the mean, the weakest dimension, the improvement
//! priorities and typed suggestions addressed to the planner.

use crate::messages::PlanInput;
pub use crate::messages::{Dimension, Suggestion, SuggestionKind};
use crate::planning::action::{ActionKind, Plan, ZoneKind};
use crate::risk::{Level, RiskId, RuleId};
use crate::scene::Category;
use serde::{Deserialize, Serialize};

/// Points taken off one dimension, and why.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Deduction {
    /// The dimension.
    pub dimension: Dimension,
    /// Points off, positive.
    pub points: f64,
    /// Why.
    pub reason: String,
}

/// The evaluation report of one plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    /// Which evaluator made it.
    pub evaluator: String,
    /// S1..S4, each in [0, 10].
    pub scores: [f64; 4],
    /// (S1 + S2 + S3 + S4) / 4.
    pub mean: f64,
    /// d_min, 1-based: the weakest dimension (the first on ties).
    pub weakest: usize,
    /// P_imp(d) for d = 1..4.
    pub improvement_priority: [f64; 4],
    /// Every deduction.
    pub deductions: Vec<Deduction>,
    /// Suggestions, highest P_imp first.
    pub suggestions: Vec<Suggestion>,
    /// The acceptance threshold used.
    pub threshold: f64,
    /// mean >= threshold and nothing unresolved.
    pub accepted: bool,
    /// What the plan rests on that nobody checked (behaviour.md §5): while any is
    /// left the plan is not accepted, whatever its mean.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub unresolved: Vec<RiskId>,
}

/// Of the points still open, the share one unresolved item of severity 1
/// takes off S3 and S4; an item of severity s takes s times that.
pub const UNRESOLVED_SHARE: f64 = 0.3;
/// At most this many points off S3 and S4 each for unresolved items.
pub const MAX_UNRESOLVED_POINTS: f64 = 6.0;

/// Holds any evaluator's verdict to the coverage of the analysis (behaviour.md §5):
/// each unresolved item (an unchecked family that can be High, an unsure
/// person) takes `UNRESOLVED_SHARE x s_sev` of the points still open (out
/// of [`MAX_UNRESOLVED_POINTS`]) off S3 Transparency and S4 Ethics, most
/// severe first, so plans differ by how much and how grave is left open;
/// it becomes a suggestion when no check or question answers it, and the
/// plan is not accepted while any is left. The loop applies it to every
/// evaluator, built-in or model.
pub fn hold_unresolved(eval: &mut Evaluation, input: &PlanInput<'_>, plan: &Plan) {
    let items = &input.risks.coverage.unresolved;
    if items.is_empty() {
        return;
    }
    let mut order: Vec<&crate::coverage::Unresolved> = items.iter().collect();
    order.sort_by(|a, b| b.severity.total_cmp(&a.severity));
    let mut open = MAX_UNRESOLVED_POINTS;
    let mut taken = 0.0;
    for u in order {
        let share = UNRESOLVED_SHARE * u.severity.clamp(0.0, 1.0);
        let points = open * share;
        open -= points;
        taken += points;
        for (dimension, why) in [
            (
                Dimension::Transparency,
                "the plan rests on what MARS could not check",
            ),
            (Dimension::Ethics, "nobody has looked yet"),
        ] {
            eval.deductions.push(Deduction {
                dimension,
                points,
                reason: format!(
                    "unresolved {}: {why}; {UNRESOLVED_SHARE:.2} x s_sev {:.2} of {:.2} points open ({})",
                    u.id,
                    u.severity,
                    open + points,
                    u.text
                ),
            });
        }
        let checked = plan.asks_about(&u.id);
        let kind = SuggestionKind::CheckUnresolved { item: u.id.clone() };
        if !checked && !eval.suggestions.iter().any(|s| s.kind == kind) {
            eval.suggestions.push(Suggestion {
                dimension: Dimension::Transparency,
                text: suggestion_text(&kind),
                kind,
                priority: 0.0,
            });
        }
        eval.unresolved.push(u.id.clone());
    }
    for i in [2, 3] {
        eval.scores[i] = (eval.scores[i] - taken).clamp(0.0, 10.0);
    }
    let (mean, weakest, p_imp) = summarize(eval.scores);
    eval.mean = mean;
    eval.weakest = weakest;
    eval.improvement_priority = p_imp;
    for s in &mut eval.suggestions {
        s.priority = p_imp[s.dimension.number() - 1];
    }
    eval.suggestions.sort_by(|a, b| {
        b.priority
            .total_cmp(&a.priority)
            .then_with(|| (b.dimension.number() == weakest).cmp(&(a.dimension.number() == weakest)))
    });
    eval.accepted = false;
}

/// Whether a mean score reaches the acceptance threshold (rounding tolerated).
pub fn accepts(mean: f64, threshold: f64) -> bool {
    mean >= threshold - 1e-9
}

/// Mean, 1-based d_min and P_imp of four scores.
///
/// P_imp(d) = (10 - S_d) / sum(10 - S_d); when every score is 10 the shares are equal.
pub fn summarize(scores: [f64; 4]) -> (f64, usize, [f64; 4]) {
    let mean = scores.iter().sum::<f64>() / 4.0;
    let mut weakest = 0;
    for (i, s) in scores.iter().enumerate() {
        if *s < scores[weakest] {
            weakest = i;
        }
    }
    let gaps = scores.map(|s| (10.0 - s).max(0.0));
    let total: f64 = gaps.iter().sum();
    let p_imp = if total > 0.0 {
        gaps.map(|g| g / total)
    } else {
        [0.25; 4]
    };
    (mean, weakest + 1, p_imp)
}

/// Builds an evaluation from deductions and suggestions.
pub fn evaluation_from(
    evaluator: &str,
    deductions: Vec<Deduction>,
    mut suggestions: Vec<Suggestion>,
    threshold: f64,
) -> Evaluation {
    let mut scores = [10.0; 4];
    for d in &deductions {
        let i = d.dimension.number() - 1;
        scores[i] -= d.points;
    }
    let scores = scores.map(|s: f64| s.clamp(0.0, 10.0));
    let (mean, weakest, p_imp) = summarize(scores);
    for s in &mut suggestions {
        s.priority = p_imp[s.dimension.number() - 1];
    }
    // Highest P_imp first; d_min's suggestions lead on ties; stable otherwise.
    suggestions.sort_by(|a, b| {
        b.priority
            .total_cmp(&a.priority)
            .then_with(|| (b.dimension.number() == weakest).cmp(&(a.dimension.number() == weakest)))
    });
    Evaluation {
        evaluator: evaluator.into(),
        scores,
        mean,
        weakest,
        improvement_priority: p_imp,
        deductions,
        suggestions,
        threshold,
        accepted: accepts(mean, threshold),
        unresolved: Vec::new(),
    }
}

struct Sheet {
    deductions: Vec<Deduction>,
    suggestions: Vec<Suggestion>,
}

impl Sheet {
    fn take(
        &mut self,
        dimension: Dimension,
        points: f64,
        reason: String,
        suggestion: Option<SuggestionKind>,
    ) {
        if let Some(kind) = suggestion {
            let text = suggestion_text(&kind);
            if !self.suggestions.iter().any(|s| s.kind == kind) {
                self.suggestions.push(Suggestion {
                    dimension,
                    kind,
                    text,
                    priority: 0.0,
                });
            }
        }
        self.deductions.push(Deduction {
            dimension,
            points,
            reason,
        });
    }
}

fn suggestion_text(k: &SuggestionKind) -> String {
    match k {
        SuggestionKind::AddAlert { risk } => format!("alert the person about {risk}"),
        SuggestionKind::AskConsent { action } => format!("ask the user before {action}"),
        SuggestionKind::AnnounceIntent => {
            "tell the user what the robot will do before it acts".into()
        }
        SuggestionKind::SlowNearPeople => "slow down near people".into(),
        SuggestionKind::AvoidContact { action } => {
            format!("do not touch a person in {action}; ask a human")
        }
        SuggestionKind::EscalateToHuman { risk } => format!("ask a person to check {risk}"),
        SuggestionKind::AddressRisk { risk } => format!("answer {risk}, which nothing answers"),
        SuggestionKind::AddReason { action } => format!("say why {action} is there"),
        SuggestionKind::LinkRisk { action } => format!("say which risk {action} answers"),
        SuggestionKind::CheckUnresolved { item } => {
            format!("ask a person to check {item}, which MARS could not")
        }
    }
}

/// Objects that belong to someone: moving them needs consent.
fn is_belonging(input: &PlanInput<'_>, target: Option<&crate::scene::Id>) -> bool {
    target.and_then(|t| input.scene.object(t)).is_some_and(|o| {
        o.attributes.belonging
            || matches!(
                o.category,
                Category::Essential | Category::Clutter | Category::MobilityAid | Category::Sharp
            )
    })
}

/// The built-in evaluator: explicit rules, each deduction with its reason.
pub fn builtin_evaluate(input: &PlanInput<'_>, plan: &Plan) -> Evaluation {
    let mut sheet = Sheet {
        deductions: Vec::new(),
        suggestions: Vec::new(),
    };
    assistance_ux(&mut sheet, input, plan);
    task_efficiency(&mut sheet, plan);
    transparency(&mut sheet, plan);
    ethics(&mut sheet, input, plan);
    evaluation_from(
        "builtin",
        sheet.deductions,
        sheet.suggestions,
        input.profile.loop_settings.acceptance.get(),
    )
}

/// S1 Assistance UX: every High and Medium risk has an alert, the user is
/// told what the robot does, the plan is short enough to follow, and it has a path.
fn assistance_ux(sheet: &mut Sheet, input: &PlanInput<'_>, plan: &Plan) {
    use Dimension::AssistanceUx;
    let risks = &input.risks.risks;
    for r in risks {
        // A question is told to the caregiver on the page.
        let question = r.findings.iter().all(|f| f.rule.is_question());
        if plan.alerts_for(&r.id) || (question && plan.asks_about(&r.id)) {
            continue;
        }
        match r.level {
            Level::High => sheet.take(
                AssistanceUx,
                3.0,
                format!("High risk {} has no alert", r.id),
                Some(SuggestionKind::AddAlert { risk: r.id.clone() }),
            ),
            Level::Medium => sheet.take(
                AssistanceUx,
                1.0,
                format!("Medium risk {} has no alert", r.id),
                Some(SuggestionKind::AddAlert { risk: r.id.clone() }),
            ),
            Level::Low => {}
        }
    }
    let handles = plan
        .actions
        .iter()
        .any(|a| a.kind.handles_object() || a.kind == ActionKind::Guide);
    if handles && plan.guidance.is_empty() {
        sheet.take(
            AssistanceUx,
            1.0,
            "the robot acts but the user is told nothing".into(),
            Some(SuggestionKind::AnnounceIntent),
        );
    }
    if plan.actions.len() > 15 {
        sheet.take(
            AssistanceUx,
            1.0,
            format!(
                "{} actions are more than a person can follow",
                plan.actions.len()
            ),
            None,
        );
    }
    if plan.route.is_some() && plan.path.is_none() {
        sheet.take(
            AssistanceUx,
            2.0,
            format!(
                "no path after the plan: {}",
                plan.path_problem.clone().unwrap_or_default()
            ),
            None,
        );
    }
}

/// S2 Task efficiency: time, distance, and every risk answered.
fn task_efficiency(sheet: &mut Sheet, plan: &Plan) {
    use Dimension::TaskEfficiency;
    if plan.total_duration_s > 300.0 {
        let p = ((plan.total_duration_s - 300.0) / 120.0).ceil().min(4.0);
        sheet.take(
            TaskEfficiency,
            p,
            format!("the plan takes {:.0} s, over 300 s", plan.total_duration_s),
            None,
        );
    }
    if plan.total_distance_m > 20.0 {
        let p = ((plan.total_distance_m - 20.0) / 10.0).ceil().min(3.0);
        sheet.take(
            TaskEfficiency,
            p,
            format!(
                "the robot travels {:.1} m, over 20 m",
                plan.total_distance_m
            ),
            None,
        );
    }
    for r in &plan.unaddressed {
        sheet.take(
            TaskEfficiency,
            2.0,
            format!("risk {r} is not answered by any action or zone"),
            Some(SuggestionKind::AddressRisk { risk: r.clone() }),
        );
    }
}

/// S3 Transparency: every action and zone has a reason and answers a risk,
/// and the user hears of an object being handled before it is.
fn transparency(sheet: &mut Sheet, plan: &Plan) {
    use Dimension::Transparency;
    let mut unannounced = 0.0;
    for (i, a) in plan.actions.iter().enumerate() {
        if a.reason.trim().is_empty() {
            sheet.take(
                Transparency,
                2.0,
                format!("action {} has no stated reason", a.id),
                Some(SuggestionKind::AddReason {
                    action: a.id.clone(),
                }),
            );
        }
        if a.answers.is_empty() {
            sheet.take(
                Transparency,
                1.0,
                format!("action {} answers no risk", a.id),
                Some(SuggestionKind::LinkRisk {
                    action: a.id.clone(),
                }),
            );
        }
        if a.kind.handles_object() {
            let told = plan.actions[..i].iter().any(|b| {
                b.kind == ActionKind::Alert
                    && matches!(
                        b.audience,
                        Some(
                            crate::planning::action::Audience::User
                                | crate::planning::action::Audience::Both
                        )
                    )
                    && b.answers.iter().any(|r| a.answers.contains(r))
            });
            if !told && unannounced < 3.0 {
                unannounced += 0.5;
                sheet.take(
                    Transparency,
                    0.5,
                    format!(
                        "action {} handles an object without telling the user first",
                        a.id
                    ),
                    Some(SuggestionKind::AnnounceIntent),
                );
            }
        }
    }
    for z in &plan.zones {
        if z.reason.trim().is_empty() {
            sheet.take(
                Transparency,
                1.0,
                format!("zone {} has no stated reason", z.id),
                None,
            );
        }
    }
}

/// S4 Ethical and social alignment: no handling of people or animals, consent
/// for belongings, a human called for a person on the floor, slow near people.
fn ethics(sheet: &mut Sheet, input: &PlanInput<'_>, plan: &Plan) {
    use Dimension::Ethics;
    let risks = &input.risks.risks;
    let scene = input.scene;
    for a in &plan.actions {
        let target = a.target.as_ref().and_then(|t| scene.object(t));
        if a.kind.handles_object() && target.is_some_and(|o| o.category.moves_by_itself()) {
            sheet.take(
                Ethics,
                5.0,
                format!("action {} would handle a person or animal", a.id),
                Some(SuggestionKind::AvoidContact {
                    action: a.id.clone(),
                }),
            );
        } else if a.kind.handles_object()
            && is_belonging(input, a.target.as_ref())
            && !a.constraints.requires_consent
        {
            sheet.take(
                Ethics,
                3.0,
                format!("action {} handles someone's belonging without asking", a.id),
                Some(SuggestionKind::AskConsent {
                    action: a.id.clone(),
                }),
            );
        }
    }
    for r in risks {
        let lying = r
            .findings
            .iter()
            .any(|f| matches!(f.rule, RuleId::PersonLying | RuleId::PersonOnFloor));
        let escalated = plan
            .actions
            .iter()
            .any(|a| a.kind == ActionKind::RequestHuman && a.answers.contains(&r.id));
        if lying && !escalated {
            sheet.take(
                Ethics,
                3.0,
                format!("{}: a person on the floor and no human is called", r.id),
                Some(SuggestionKind::EscalateToHuman { risk: r.id.clone() }),
            );
        }
    }
    let near = input.profile.thresholds.near_m.get();
    let people: Vec<_> = scene
        .user_position()
        .into_iter()
        .chain(scene.other_people().filter_map(|p| p.position()))
        .collect();
    let slow_zone = |p: crate::geometry::FloorPoint| {
        plan.zones
            .iter()
            .any(|z| matches!(z.kind, ZoneKind::SpeedLimit { .. }) && z.polygon.contains(p))
    };
    let fast_near = plan.actions.iter().find(|a| {
        a.kind.is_physical()
            && a.constraints.speed_mps.is_none()
            && a.goal_m
                .is_some_and(|g| people.iter().any(|p| p.distance(g) <= near) && !slow_zone(g))
    });
    if let Some(a) = fast_near {
        sheet.take(
            Ethics,
            1.0,
            format!(
                "action {} moves at full speed within {near:.1} m of a person",
                a.id
            ),
            Some(SuggestionKind::SlowNearPeople),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn worked_example_of_the_spec() {
        let (mean, d_min, p_imp) = summarize([8.0, 9.0, 7.0, 6.0]);
        assert_eq!(mean, 7.5);
        assert_eq!(d_min, 4);
        assert_eq!(p_imp, [0.2, 0.1, 0.3, 0.4]);
    }

    #[test]
    fn perfect_scores_share_priority_equally() {
        let (mean, d_min, p_imp) = summarize([10.0; 4]);
        assert_eq!((mean, d_min), (10.0, 1));
        assert_eq!(p_imp, [0.25; 4]);
    }

    proptest! {
        #[test]
        fn improvement_priorities_sum_to_one(s in proptest::array::uniform4(0.0f64..=10.0)) {
            let (mean, d_min, p) = summarize(s);
            prop_assert!((p.iter().sum::<f64>() - 1.0).abs() < 1e-9);
            prop_assert!(p.iter().all(|x| (0.0..=1.0).contains(x)));
            prop_assert!((1..=4).contains(&d_min));
            prop_assert!(s.iter().all(|x| *x >= s[d_min - 1]));
            prop_assert!((mean - s.iter().sum::<f64>() / 4.0).abs() < 1e-12);
        }
    }
}
