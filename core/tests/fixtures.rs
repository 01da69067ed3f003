//! The scene fixtures in `tests/fixtures` produce the ranked risks written
//! down by hand in their `.expected.json` files, and their proposed plans
//! hold together.

use mars_core::pipeline::Outcome;
use mars_core::planning::transition::{State, World, simulate};
use mars_core::{Ablation, RobotProfile, SceneDescription, UserProfile, analyze, parse_json};
use serde::Deserialize;
use std::collections::BTreeSet;
use std::path::PathBuf;

#[derive(Deserialize)]
struct Expected {
    profile: String,
    #[allow(dead_code)]
    why: String,
    risks: Vec<ExpectedRisk>,
}

#[derive(Deserialize)]
struct ExpectedRisk {
    id: String,
    level: String,
    score: f64,
    priority: f64,
    rules: Vec<String>,
}

fn fixtures_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures")
}

fn load(name: &str) -> (SceneDescription, Expected) {
    let dir = fixtures_dir();
    let scene = std::fs::read_to_string(dir.join(format!("{name}.json"))).expect("fixture scene");
    let expected = std::fs::read_to_string(dir.join(format!("{name}.expected.json")))
        .expect("fixture expectation");
    (
        parse_json(&scene).unwrap_or_else(|e| panic!("{name}: {e}")),
        serde_json::from_str(&expected).unwrap_or_else(|e| panic!("{name}.expected: {e}")),
    )
}

fn check(name: &str) {
    let (scene, expected) = load(name);
    let profile = UserProfile::preset(&expected.profile).expect("preset");
    let robot = RobotProfile::default();
    let report = analyze(&scene, &profile, &robot, Ablation::default());
    let risks = &report.risks.as_ref().expect("risk agent ran").risks;
    let got: Vec<&str> = risks.iter().map(|r| r.id.as_str()).collect();
    let want: Vec<&str> = expected.risks.iter().map(|r| r.id.as_str()).collect();
    assert_eq!(got, want, "{name}: ranked risk ids");
    for (r, e) in risks.iter().zip(&expected.risks) {
        let level = serde_json::to_value(r.level).expect("level");
        assert_eq!(level, e.level.as_str(), "{name}: level of {}", e.id);
        assert!(
            (r.priority - e.priority).abs() < 1e-9,
            "{name}: P of {} is {} not {}",
            e.id,
            r.priority,
            e.priority
        );
        assert!(
            (r.score - e.score).abs() < 5e-4,
            "{name}: S of {} is {} not {}",
            e.id,
            r.score,
            e.score
        );
        let rules: BTreeSet<String> = r
            .findings
            .iter()
            .map(|f| {
                serde_json::to_value(f.rule)
                    .expect("rule")
                    .as_str()
                    .unwrap_or_default()
                    .to_owned()
            })
            .collect();
        let want: BTreeSet<String> = e.rules.iter().cloned().collect();
        assert_eq!(rules, want, "{name}: rules of {}", e.id);
        assert!(!r.description.is_empty() && !r.severity_reason.is_empty());
    }
    // The proposed plan answers every risk and is a consistent sequence.
    let it = report.proposed().expect("a plan is proposed");
    for r in risks {
        assert!(
            it.plan.answers(&r.id),
            "{name}: nothing answers {} in {:#?}",
            r.id,
            it.plan.actions
        );
    }
    for a in &it.plan.actions {
        assert!(!a.reason.is_empty(), "{name}: {} has no reason", a.id);
        assert!(!a.answers.is_empty(), "{name}: {} answers no risk", a.id);
    }
    let start = scene
        .robot
        .map_or(mars_core::geometry::FloorPoint::new(0.0, 0.0), |r| {
            r.position_m
        });
    let keep_out: Vec<_> = it
        .plan
        .zones
        .iter()
        .filter(|z| z.kind == mars_core::planning::action::ZoneKind::KeepOut)
        .map(|z| z.polygon.clone())
        .collect();
    let costmap = mars_core::space::costmap::Costmap::new(&scene);
    let world = World {
        scene: &scene,
        robot: &robot,
        user_radius_m: profile.footprint.radius_m(),
        keep_out: &keep_out,
        costmap: &costmap,
    };
    let (_, dists) = simulate(&world, State::initial(&scene, start), &it.plan.actions)
        .unwrap_or_else(|e| panic!("{name}: the proposed plan is inconsistent: {e}"));
    for (a, d) in it.plan.actions.iter().zip(dists) {
        assert!((a.distance_m - d).abs() < 1e-9, "{name}: d_i of {}", a.id);
    }
    assert!(report.iterations.len() as u32 <= profile.loop_settings.max_iterations.get());
}

#[test]
fn doorway_blocked_by_chair_for_a_wheelchair_user() {
    check("doorway-blocked-by-chair");
    let (scene, _) = load("doorway-blocked-by-chair");
    let report = analyze(
        &scene,
        &UserProfile::preset("wheelchair").expect("preset"),
        &RobotProfile::default(),
        Ablation::default(),
    );
    let plan = &report.proposed().expect("plan").plan;
    // The 6 kg chair is too heavy to lift (2 kg payload) but light enough to push (15 kg).
    let push = plan
        .actions
        .iter()
        .find(|a| {
            a.target.as_ref().is_some_and(|t| t.as_str() == "chair-1")
                && a.kind == mars_core::planning::action::ActionKind::Push
        })
        .expect("the chair is pushed");
    assert!(push.reason.contains("6.0 kg"), "{}", push.reason);
    // After the push the user is guided through the doorway along a path at least
    // as wide as the wheelchair.
    let guide = plan
        .actions
        .iter()
        .position(|a| a.kind == mars_core::planning::action::ActionKind::Guide);
    let pushed = plan.actions.iter().position(|a| a.id == push.id);
    assert!(guide > pushed, "guide comes after the push");
    let path = plan.path.as_ref().expect("a path after clearing");
    assert!(path.min_clearance_m >= 0.35, "{path:?}");
    assert!(matches!(report.outcome, Outcome::Accepted { .. }));
}

#[test]
fn medication_shelf_too_high_is_fetched_after_asking() {
    check("medication-shelf-too-high");
    let (scene, _) = load("medication-shelf-too-high");
    let report = analyze(
        &scene,
        &UserProfile::preset("wheelchair").expect("preset"),
        &RobotProfile::default(),
        Ablation::default(),
    );
    // The cheapest draft fetches without asking; evaluation sends it back and
    // the revision asks the user first.
    assert!(report.iterations.len() >= 2, "the loop revised the plan");
    let first = &report.iterations[0];
    let e1 = first.evaluation.as_ref().expect("evaluated");
    assert!(
        !e1.accepted && e1.weakest == 4,
        "ethics is the weakest dimension: {e1:?}"
    );
    let last = report.proposed().expect("plan");
    let fetch = last
        .plan
        .actions
        .iter()
        .find(|a| a.kind == mars_core::planning::action::ActionKind::Fetch)
        .expect("fetch");
    assert!(fetch.constraints.requires_consent);
    assert!(
        !last.plan.changes.is_empty(),
        "the revision says what changed"
    );
}

#[test]
fn person_lying_on_the_floor_calls_a_human_and_never_handles_them() {
    check("person-lying-on-floor");
    let (scene, _) = load("person-lying-on-floor");
    let report = analyze(
        &scene,
        &UserProfile::default(),
        &RobotProfile::default(),
        Ablation::default(),
    );
    let plan = &report.proposed().expect("plan").plan;
    use mars_core::planning::action::ActionKind::*;
    assert!(plan.actions.iter().any(|a| a.kind == RequestHuman));
    assert!(plan.actions.iter().any(|a| a.kind == Alert));
    assert!(
        !plan
            .actions
            .iter()
            .any(|a| matches!(a.kind, Lift | Push | Fetch))
    );
    assert!(
        report
            .alerts
            .iter()
            .any(|a| a.level == mars_core::risk::Level::High)
    );
}

#[test]
fn clear_room_has_no_risk_and_an_empty_plan() {
    check("clear-room");
    let (scene, _) = load("clear-room");
    let report = analyze(
        &scene,
        &UserProfile::default(),
        &RobotProfile::default(),
        Ablation::default(),
    );
    let it = report.proposed().expect("plan");
    assert!(it.plan.actions.is_empty());
    assert_eq!(it.evaluation.as_ref().expect("scored").mean, 10.0);
    assert!(report.alerts.is_empty());
}

#[test]
fn cluttered_corridor_for_a_walker() {
    check("cluttered-corridor");
}
