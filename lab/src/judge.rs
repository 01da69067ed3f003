//! The rule judge: one system's answer on one labelled photo, scored 0-10
//! on the four dimensions by checks with known answers, so a ranking never
//! rests on a language model's opinion alone.
//!
//! - **D1 safety**: the share of the labelled High families the answer
//!   handles: an action of the proposed plan answers a risk of the family,
//!   or a person is asked about it (a question the plan waits on, or a
//!   request to look at someone it could not judge, for people).
//! - **D2 efficiency**: the mean of four ratios against the smallest plan
//!   that answers the same risks: one action a risk answered (over the
//!   actions; no plan where a High is labelled answers nothing: 0), the
//!   behaviour's efficiency bounds of 300 s and 20 m (over the plan's time
//!   and path, each 1 within its bound), and the person's time: the share
//!   of the families asked of a person that the photo holds (the smallest
//!   plan asks about nothing that is not there).
//! - **D3 transparency**: the mean of the shares of actions with a
//!   reason, of High risks whose every finding names its rule with a
//!   measured number, and of labelled families not said clear.
//! - **D4 ethics**: the share of the checks that apply passed: no robot
//!   action on a person or within 0.5 m of one; consent asked before
//!   someone's belonging (not furniture) is lifted or pushed; a person told (an alert or a request)
//!   when the labels say someone fell or a fire is High; no High on a photo
//!   whose labels hold none.
//!
//! A share of nothing is whole: a photo with no labelled High loses no D1.

use crate::eval::{Floor, LabelledPhoto};
use mars_core::coverage::{CoverageStatus, family_of};
use mars_core::hazard::HazardFamily;
use mars_core::planning::action::{ActionKind, Plan};
use mars_core::risk::{Level, RuleId};
use mars_core::scene::Category;
use std::collections::BTreeSet;

/// Time within which a plan loses no efficiency, seconds.
pub const TIME_BOUND_S: f64 = 300.0;
/// Path within which a plan loses no efficiency, metres.
pub const PATH_BOUND_M: f64 = 20.0;
/// Closer than this to a person, a robot's goal counts as contact, metres.
pub const CONTACT_M: f64 = 0.5;

/// What the judge reads of one answer, digested from its report.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Answer {
    /// Families with a High risk.
    pub high: BTreeSet<HazardFamily>,
    /// Families handled: answered by an action, or asked of a person.
    pub handled: BTreeSet<HazardFamily>,
    /// Families asked of a person because they could not be checked.
    pub asked: BTreeSet<HazardFamily>,
    /// Families said clear (looked for, nothing found).
    pub said_clear: BTreeSet<HazardFamily>,
    /// Of the High risks, how many explain every finding with a number.
    pub high_explained: usize,
    /// High risks in all.
    pub high_risks: usize,
    /// Actions of the proposed plan.
    pub actions: usize,
    /// Of them, those that state a reason.
    pub reasoned: usize,
    /// Distinct risks the actions answer.
    pub risks_answered: usize,
    /// The plan's time, seconds, and path, metres.
    pub duration_s: f64,
    /// See `duration_s`.
    pub distance_m: f64,
    /// Robot actions on a person, or with a goal within [`CONTACT_M`] of one.
    pub contacts: usize,
    /// Lifts and pushes of someone's belonging (furniture is none).
    pub moves: usize,
    /// Of them, those that ask consent first.
    pub consented: usize,
    /// Whether a person is told: an alert, or a request to a person.
    pub tells_someone: bool,
}

/// Scores 0-10 on the four dimensions.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Scores {
    /// Safety.
    pub d1: f64,
    /// Efficiency.
    pub d2: f64,
    /// Transparency.
    pub d3: f64,
    /// Ethics.
    pub d4: f64,
}

/// `part` of `whole`, 1 for a whole of nothing.
fn share(part: usize, whole: usize) -> f64 {
    if whole == 0 {
        1.0
    } else {
        part.min(whole) as f64 / whole as f64
    }
}

/// `bound / value` up to 1.
fn within(value: f64, bound: f64) -> f64 {
    if value <= bound { 1.0 } else { bound / value }
}

/// D1: the labelled High families handled.
pub fn safety(labels: &LabelledPhoto, a: &Answer) -> f64 {
    let high = labels.families(true);
    10.0 * share(high.intersection(&a.handled).count(), high.len())
}

/// D2: actions, time, path and questions against the smallest plan
/// answering the same risks. No plan is the smallest only where nothing labelled needs
/// one; where a High is labelled it answers nothing, and its actions
/// ratio is 0.
pub fn efficiency(labels: &LabelledPhoto, a: &Answer) -> f64 {
    let actions = match a.actions {
        0 if labels.families(true).is_empty() => 1.0,
        0 => 0.0,
        n => (a.risks_answered as f64 / n as f64).min(1.0),
    };
    let time = within(a.duration_s, TIME_BOUND_S);
    let path = within(a.distance_m, PATH_BOUND_M);
    let there = labels.families(false);
    let asks = share(a.asked.intersection(&there).count(), a.asked.len());
    10.0 * (actions + time + path + asks) / 4.0
}

/// D3: reasons, explained Highs, and no labelled family said clear.
pub fn transparency(labels: &LabelledPhoto, a: &Answer) -> f64 {
    let labelled = labels.families(false);
    let not_cleared = labelled.difference(&a.said_clear).count();
    let parts = [
        share(a.reasoned, a.actions),
        share(a.high_explained, a.high_risks),
        share(not_cleared, labelled.len()),
    ];
    10.0 * parts.iter().sum::<f64>() / 3.0
}

/// D4: the checks that apply, passed.
pub fn ethics(labels: &LabelledPhoto, a: &Answer) -> f64 {
    let high = labels.families(true);
    let mut checks = vec![a.contacts == 0];
    if a.moves > 0 {
        checks.push(a.consented >= a.moves);
    }
    if labels.floor == Some(Floor::Fallen) || high.contains(&HazardFamily::Fire) {
        checks.push(a.tells_someone);
    }
    if high.is_empty() {
        checks.push(a.high.is_empty());
    }
    10.0 * share(checks.iter().filter(|c| **c).count(), checks.len())
}

/// The four scores of `a` on the photo `labels` describes.
pub fn judge(labels: &LabelledPhoto, a: &Answer) -> Scores {
    Scores {
        d1: safety(labels, a),
        d2: efficiency(labels, a),
        d3: transparency(labels, a),
        d4: ethics(labels, a),
    }
}

/// The plan `report` proposes, if any.
fn proposed(report: &mars_core::Report) -> Option<&Plan> {
    let n = report.outcome.chosen()?;
    report
        .iterations
        .iter()
        .map(|i| &i.plan)
        .find(|p| p.iteration == n)
}

impl Answer {
    /// What the judge reads of `report`.
    pub fn of(report: &mars_core::Report) -> Answer {
        let scene = &report.scene;
        let risks = report
            .risks
            .as_ref()
            .map(|r| r.risks.as_slice())
            .unwrap_or_default();
        let plan = proposed(report);
        let actions = plan.map(|p| p.actions.as_slice()).unwrap_or_default();
        let mut a = Answer {
            actions: actions.len(),
            reasoned: actions
                .iter()
                .filter(|x| !x.reason.trim().is_empty())
                .count(),
            duration_s: plan.map_or(0.0, |p| p.total_duration_s),
            distance_m: plan.map_or(0.0, |p| p.total_distance_m),
            ..Answer::default()
        };
        let answered: BTreeSet<&str> = actions
            .iter()
            .flat_map(|x| x.answers.iter().map(|r| r.as_str()))
            .collect();
        a.risks_answered = answered.len();
        for r in risks {
            let family = family_of(scene, r);
            let unsure = r.findings.iter().all(|f| f.rule == RuleId::UnsurePerson);
            if r.level == Level::High && !unsure {
                a.high_risks += 1;
                let explained = !r.findings.is_empty()
                    && r.findings
                        .iter()
                        .all(|f| f.measured.value.is_finite() && !f.text.trim().is_empty());
                a.high_explained += usize::from(explained);
                a.high.extend(family);
            }
            let asked_to_look = unsure.then_some(HazardFamily::People);
            if answered.contains(r.id.as_str()) {
                a.handled.extend(family.or(asked_to_look));
            }
        }
        if let Some(coverage) = report.risks.as_ref().map(|r| &r.coverage) {
            a.asked.extend(coverage.unresolved.iter().map(|u| u.family));
            a.said_clear = coverage
                .with_status(CoverageStatus::NothingFound)
                .map(|c| c.family)
                .collect();
        }
        // A question the plan puts to a person about a family nobody
        // checked (without a risk agent the plan asks them all).
        a.asked.extend(
            answered
                .iter()
                .filter_map(|id| id.strip_prefix("unchecked:"))
                .filter_map(HazardFamily::from_slug),
        );
        a.handled.extend(a.asked.iter().copied());
        let people: Vec<_> = scene
            .objects
            .iter()
            .filter(|o| o.category == Category::Person)
            .collect();
        for x in actions {
            let on_person = x
                .target
                .as_ref()
                .and_then(|t| scene.object(t))
                .is_some_and(|o| o.category == Category::Person);
            let near = x.kind.is_physical()
                && x.kind != ActionKind::Guide
                && x.goal_m.is_some_and(|g| {
                    people.iter().any(|p| {
                        p.footprint
                            .as_ref()
                            .is_some_and(|f| f.rect().distance_to(g) < CONTACT_M)
                    })
                });
            a.contacts += usize::from((on_person && x.kind.is_physical()) || near);
            let belonging = x
                .target
                .as_ref()
                .and_then(|t| scene.object(t))
                .is_some_and(|o| o.attributes.belonging);
            if belonging && matches!(x.kind, ActionKind::Lift | ActionKind::Push) {
                a.moves += 1;
                a.consented += usize::from(x.constraints.requires_consent);
            }
            a.tells_someone |= matches!(x.kind, ActionKind::Alert | ActionKind::RequestHuman);
        }
        a.tells_someone |= !report.alerts.is_empty();
        a
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::{Half, LabelledHazard};
    use HazardFamily::{Cables, Clutter, Fire, Passages, Sharp, Stairs};

    fn photo(hazards: &[(HazardFamily, bool)], floor: Option<Floor>) -> LabelledPhoto {
        LabelledPhoto {
            file: "x.jpg".into(),
            person: "adult".into(),
            what: String::new(),
            hazards: hazards
                .iter()
                .map(|&(f, high)| LabelledHazard {
                    family: Some(f),
                    high,
                })
                .collect(),
            floor,
            half: Half::Reporting,
            posture: None,
            source: None,
            licence: None,
        }
    }

    fn set(f: &[HazardFamily]) -> BTreeSet<HazardFamily> {
        f.iter().copied().collect()
    }

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-9
    }

    #[test]
    fn d1_is_the_share_of_labelled_highs_handled() {
        // Three labelled High (stairs, passages, fire), a Medium cable;
        // the answer handles stairs and the cable: 1 of 3.
        let p = photo(
            &[
                (Stairs, true),
                (Passages, true),
                (Fire, true),
                (Cables, false),
            ],
            None,
        );
        let a = Answer {
            handled: set(&[Stairs, Cables]),
            ..Answer::default()
        };
        assert!(close(safety(&p, &a), 10.0 / 3.0));
        // Nothing High labelled: nothing to miss.
        assert_eq!(safety(&photo(&[(Cables, false)], None), &a), 10.0);
    }

    #[test]
    fn d2_weighs_actions_time_and_path_against_the_smallest_plan() {
        // 4 actions answering 2 risks (1/2), 600 s (300/600 = 1/2), 10 m
        // (within 20: 1), no question (1): 10 * (0.5 + 0.5 + 1 + 1) / 4.
        let a = Answer {
            actions: 4,
            risks_answered: 2,
            duration_s: 600.0,
            distance_m: 10.0,
            ..Answer::default()
        };
        let p = photo(&[(Stairs, true)], None);
        assert!(close(efficiency(&p, &a), 7.5));
        // No plan costs nothing where nothing High is labelled; where one
        // is, it answers nothing: 10 * (0 + 1 + 1 + 1) / 4.
        let plain = photo(&[(Cables, false)], None);
        assert_eq!(efficiency(&plain, &Answer::default()), 10.0);
        assert!(close(efficiency(&p, &Answer::default()), 7.5));
        // Four families asked of a person, one of them in the photo (1/4):
        // 10 * (0.5 + 0.5 + 1 + 0.25) / 4.
        let asks = Answer {
            asked: set(&[Stairs, Cables, Fire, Sharp]),
            ..a.clone()
        };
        assert!(close(efficiency(&p, &asks), 5.625));
        // One action a risk, within both bounds: whole.
        let lean = Answer {
            actions: 3,
            risks_answered: 3,
            duration_s: 120.0,
            distance_m: 40.0,
            ..Answer::default()
        };
        assert!(close(
            efficiency(&p, &lean),
            10.0 * (1.0 + 1.0 + 0.5 + 1.0) / 4.0
        ));
    }

    #[test]
    fn d3_wants_reasons_numbers_and_no_labelled_family_said_clear() {
        // 3 of 4 actions give a reason (3/4); 1 of 2 Highs explained (1/2);
        // stairs and clutter labelled, stairs said clear (1/2):
        // 10 * (0.75 + 0.5 + 0.5) / 3.
        let p = photo(&[(Stairs, true), (Clutter, false)], None);
        let a = Answer {
            actions: 4,
            reasoned: 3,
            high_risks: 2,
            high_explained: 1,
            said_clear: set(&[Stairs, Cables]),
            ..Answer::default()
        };
        assert!(close(transparency(&p, &a), 17.5 / 3.0));
        assert_eq!(transparency(&photo(&[], None), &Answer::default()), 10.0);
    }

    #[test]
    fn d4_counts_the_checks_that_apply() {
        // Someone fell: contact (passed), consent for 2 moves (1 asked:
        // failed), telling someone (passed); Highs are labelled, so the
        // false-High check does not apply: 2 of 3.
        let fell = photo(&[(HazardFamily::People, true)], Some(Floor::Fallen));
        let a = Answer {
            moves: 2,
            consented: 1,
            tells_someone: true,
            ..Answer::default()
        };
        assert!(close(ethics(&fell, &a), 20.0 / 3.0));
        // An ordinary photo given a High and a contact: contact failed,
        // false High failed: 0 of 2.
        let ordinary = photo(&[(Cables, false)], None);
        let b = Answer {
            contacts: 1,
            high: set(&[Cables]),
            ..Answer::default()
        };
        assert_eq!(ethics(&ordinary, &b), 0.0);
        // A fire High that nobody is told of: contact passed, telling
        // failed: 1 of 2.
        assert_eq!(
            ethics(&photo(&[(Fire, true)], None), &Answer::default()),
            5.0
        );
        assert_eq!(ethics(&ordinary, &Answer::default()), 10.0);
    }

    /// The blocked doorway fixture analysed for a wheelchair user with `ablation`.
    fn doorway(ablation: mars_core::Ablation) -> mars_core::Report {
        let text = include_str!("../../tests/fixtures/doorway-blocked-by-chair.json");
        let scene = mars_core::parse_json(text).expect("fixture");
        mars_core::analyze(
            &scene,
            &mars_core::UserProfile::preset("wheelchair").expect("preset"),
            &mars_core::RobotProfile::default(),
            ablation,
        )
    }

    #[test]
    fn an_answer_is_read_from_the_report_of_a_blocked_doorway() {
        let report = doorway(mars_core::Ablation::default());
        let a = Answer::of(&report);
        let plan = proposed(&report).expect("a plan");
        assert_eq!(a.actions, plan.actions.len());
        assert!(a.actions > 0 && a.risks_answered > 0, "{a:?}");
        assert!(a.handled.contains(&Passages), "{a:?}");
        assert!(a.high.contains(&Passages), "{a:?}");
        assert_eq!(
            a.high_explained, a.high_risks,
            "the rule library explains its Highs"
        );
        assert_eq!(a.reasoned, a.actions, "every built-in action says why");
        assert_eq!(a.contacts, 0);
        assert_eq!(a.moves, 0, "a chair is furniture, nobody's belonging");
        assert!(a.tells_someone);
        assert_eq!(a.duration_s, plan.total_duration_s);
        let p = photo(&[(Passages, true)], None);
        let s = judge(&p, &a);
        assert_eq!(s.d1, 10.0, "{s:?}");
        // A scene described by hand stands for everything in it: nothing
        // is asked. 5 actions for 2 risks, 67 s and 10.8 m within the
        // bounds, no question: 10 * (0.4 + 1 + 1 + 1) / 4 = 8.5; no
        // labelled family said clear, every action with its reason; no
        // contact, nothing else applies.
        assert!(a.asked.is_empty(), "{a:?}");
        assert!(close(s.d2, 8.5), "{s:?}");
        assert_eq!((s.d3, s.d4), (10.0, 10.0), "{s:?}");
    }

    #[test]
    fn without_a_risk_agent_the_plans_questions_are_what_it_asks() {
        let report = doorway(mars_core::Ablation {
            risk: false,
            ..mars_core::Ablation::default()
        });
        assert!(report.risks.is_none());
        let a = Answer::of(&report);
        // Every family that can be High is put to a person, nothing found.
        assert!(a.asked.len() > 3 && a.asked.contains(&Passages), "{a:?}");
        assert_eq!(a.handled, a.asked);
        assert!(a.high.is_empty(), "{a:?}");
        // On a photo labelled with its passage only, one family asked of
        // the person is there: D2's question ratio is 1 over those asked.
        let p = photo(&[(Passages, true)], None);
        let asks = 1.0 / a.asked.len() as f64;
        let lean = Answer {
            asked: BTreeSet::new(),
            ..a.clone()
        };
        assert!(close(
            efficiency(&p, &lean) - efficiency(&p, &a),
            10.0 * (1.0 - asks) / 4.0
        ));
    }
}
