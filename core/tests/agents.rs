//! The agents on small hand-built scenes: rule boundaries, feasibility,
//! state transitions, evaluation rules, the planner's use of feedback and
//! ablations.

use mars_core::evaluation::{Dimension, Suggestion, SuggestionKind, builtin_evaluate};
use mars_core::geometry::FloorPoint;
use mars_core::messages::Stage;
use mars_core::pipeline::Outcome;
use mars_core::planning::action::{Action, ActionKind, Plan};
use mars_core::planning::planner::{Infeasible, PlanInput, PlanPolicy, builtin_plan, feasible};
use mars_core::planning::transition::{State, TransitionError, World, step};
use mars_core::risk::rules::assess;
use mars_core::risk::{Level, RiskCategory, RuleId};
use mars_core::space::costmap::Costmap;
use mars_core::units::Ratio;
use mars_core::{Ablation, RobotProfile, SceneDescription, UserProfile, analyze, parse_json};

/// A 1 m long, 1 m wide passage along y with one obstacle of the given size at its centre.
fn passage_scene(width_m: f64, obstacle_w: f64, obstacle_d: f64) -> SceneDescription {
    parse_json(&format!(
        r#"{{
        "objects": [{{"id": "box", "category": "obstacle", "label": "box", "confidence": 0.9,
                      "footprint": {{"centre_m": [0, 0.5], "width_m": {obstacle_w}, "depth_m": {obstacle_d}}}}}],
        "passages": [{{"id": "p", "kind": "corridor", "centerline": {{"from": [0, 0], "to": [0, 1]}},
                       "nominal_width_m": 1.0, "width_m": {width_m}, "obstacles": ["box"]}}],
        "user": {{"position_m": [0, -1]}}
    }}"#
    ))
    .expect("scene")
}

fn rules_of(scene: &SceneDescription, profile: &UserProfile) -> Vec<RuleId> {
    assess(scene, profile, &RobotProfile::default())
        .risks
        .iter()
        .filter(|r| r.category == RiskCategory::Obstruction)
        .flat_map(|r| r.findings.iter().map(|f| f.rule))
        .collect()
}

#[test]
fn narrow_passage_boundary_is_strict() {
    let p = UserProfile::default();
    // width exactly tau_w (0.8 m): not narrow.
    let at = rules_of(&passage_scene(0.8, 0.1, 0.1), &p);
    assert!(!at.contains(&RuleId::NarrowPassage), "{at:?}");
    assert!(at.contains(&RuleId::PassageEncroached), "{at:?}");
    // One centimetre less: narrow.
    let below = rules_of(&passage_scene(0.79, 0.1, 0.1), &p);
    assert!(below.contains(&RuleId::NarrowPassage), "{below:?}");
}

#[test]
fn blocked_passage_boundary_is_strict() {
    // Dyadic sizes keep the areas exact: the passage is 1 m2 and a 0.5 x 0.5 m
    // obstacle covers 0.25 of it, exactly tau_r = 0.25.
    let mut p = UserProfile::default();
    p.thresholds.obstruction_ratio = Ratio::new(0.25).expect("ratio");
    let at = rules_of(&passage_scene(1.0, 0.5, 0.5), &p);
    assert!(!at.contains(&RuleId::BlockedPassage), "{at:?}");
    let above = rules_of(&passage_scene(1.0, 0.5, 0.5625), &p);
    assert!(above.contains(&RuleId::BlockedPassage), "{above:?}");
    let r = assess(
        &passage_scene(1.0, 0.5, 0.5625),
        &p,
        &RobotProfile::default(),
    );
    let f = r.risks[0]
        .findings
        .iter()
        .find(|f| f.rule == RuleId::BlockedPassage)
        .expect("finding");
    assert_eq!(f.measured.value, 0.28125);
    assert_eq!(f.threshold.as_ref().expect("tau_r").value, 0.25);
}

#[test]
fn blocked_ratio_falls_back_to_image_boxes_and_says_so() {
    let scene: SceneDescription = parse_json(
        r#"{
        "image": {"width_px": 640, "height_px": 480},
        "objects": [{"id": "box", "category": "obstacle", "label": "box", "confidence": 0.9,
                     "box_px": [0, 0, 100, 100]}],
        "passages": [{"id": "p", "kind": "doorway", "centerline": {"from": [0, 0], "to": [0, 1]},
                      "nominal_width_m": 1.0, "width_m": 0.9, "obstacles": ["box"],
                      "region_px": [0, 0, 200, 100]}]
    }"#,
    )
    .expect("scene");
    let r = assess(&scene, &UserProfile::default(), &RobotProfile::default());
    let f = r.risks[0]
        .findings
        .iter()
        .find(|f| f.rule == RuleId::BlockedPassage)
        .expect("blocked by image area 0.5 > 0.3");
    assert_eq!(f.measured.value, 0.5);
    assert!(f.text.contains("image"), "{}", f.text);
    // Unknown user position: d_uk is the profile's unknown_distance_m (2 m),
    // urgency e^(-0.5 * 2) = 0.3679, and the risk and the report say so.
    assert_eq!(r.risks[0].assumed_distance_m, Some(2.0));
    assert!((r.risks[0].urgency - (-1.0f64).exp()).abs() < 1e-12);
    assert!(
        r.notes
            .iter()
            .any(|n| n.contains("position is unknown") && n.contains("2.0 m"))
    );
}

#[test]
fn over_height_boundary_and_activity_region() {
    let scene = |elev: f64, x: f64| -> SceneDescription {
        parse_json(&format!(
            r#"{{"objects": [{{"id": "pills", "category": "essential", "label": "pills", "confidence": 0.9,
                 "footprint": {{"centre_m": [{x}, 1], "width_m": 0.1, "depth_m": 0.1}}, "elevation_m": {elev}}}],
                 "user": {{"position_m": [0, 1]}}}}"#
        ))
        .expect("scene")
    };
    let p = UserProfile::default(); // tau_h 1.8 m, stretch margin 0.15 m, activity radius 3 m
    let rule = |s: &SceneDescription| {
        assess(s, &p, &RobotProfile::default())
            .risks
            .first()
            .map(|r| (r.findings[0].rule, r.level))
    };
    assert_eq!(
        rule(&scene(1.8, 1.0)).map(|r| r.0),
        Some(RuleId::Stretch),
        "exactly tau_h is reachable with stretching"
    );
    assert_eq!(
        rule(&scene(1.81, 1.0)).map(|r| r.0),
        Some(RuleId::OverHeight)
    );
    assert_eq!(rule(&scene(1.0, 1.0)), None, "comfortably within reach");
    assert_eq!(
        rule(&scene(2.0, 5.0)),
        None,
        "outside the 3 m activity region"
    );
}

#[test]
fn fire_and_unknown_objects_are_always_high() {
    let scene: SceneDescription = parse_json(
        r#"{"objects": [
            {"id": "fire", "category": "fire", "label": "flames", "confidence": 0.6,
             "footprint": {"centre_m": [8, 8], "width_m": 0.5, "depth_m": 0.5}},
            {"id": "thing", "category": "unknown", "label": "?", "confidence": 0.9,
             "footprint": {"centre_m": [2, 0], "width_m": 0.3, "depth_m": 0.3}}],
            "user": {"position_m": [0, 0]}}"#,
    )
    .expect("scene");
    let r = assess(&scene, &UserProfile::default(), &RobotProfile::default());
    let fire = r
        .risks
        .iter()
        .find(|k| k.id.as_str() == "safety:fire")
        .expect("fire risk");
    // 11 m away the score alone would be Medium: S = 0.6 + 0.4 exp(-5.5) = 0.6016.
    assert!(fire.score < 0.7);
    assert_eq!(fire.level, Level::High);
    assert!(fire.level_floor.is_some());
    let other = r
        .risks
        .iter()
        .find(|k| k.category == RiskCategory::Others)
        .expect("others");
    assert_eq!(other.level, Level::High);
}

#[test]
fn low_confidence_objects_are_ignored_and_listed() {
    let scene: SceneDescription = parse_json(
        r#"{"objects": [{"id": "fire", "category": "fire", "label": "flames", "confidence": 0.2,
             "footprint": {"centre_m": [1, 1], "width_m": 0.5, "depth_m": 0.5}}]}"#,
    )
    .expect("scene");
    let r = assess(&scene, &UserProfile::default(), &RobotProfile::default());
    assert!(r.risks.is_empty());
    assert_eq!(r.ignored_objects.len(), 1);
}

#[test]
fn people_nearby_raise_priority() {
    let base = r#"{"objects": [
        {"id": "knife", "category": "sharp", "label": "knife", "confidence": 0.9,
         "footprint": {"centre_m": [0.5, 0], "width_m": 0.2, "depth_m": 0.05}}
        PEOPLE],
        "user": {"position_m": [0, 0]}}"#;
    let alone: SceneDescription = parse_json(&base.replace("PEOPLE", "")).expect("scene");
    let with: SceneDescription = parse_json(&base.replace(
        "PEOPLE",
        r#", {"id": "child", "category": "person", "label": "person", "confidence": 0.9,
              "footprint": {"centre_m": [1, 0], "width_m": 0.4, "depth_m": 0.3}}"#,
    ))
    .expect("scene");
    let p = UserProfile::default();
    let a = &assess(&alone, &p, &RobotProfile::default()).risks[0];
    let w = &assess(&with, &p, &RobotProfile::default()).risks[0];
    assert_eq!((a.people_affected, w.people_affected), (1, 2));
    assert!((w.priority - 2.0 * a.priority).abs() < 1e-12);
}

fn chair_scene(mass: f64) -> SceneDescription {
    parse_json(&format!(
        r#"{{"floor": {{"extent_m": {{"min_x": -2, "min_y": 0, "max_x": 2, "max_y": 4}},
                      "walls": [{{"from": [-2, 2], "to": [-0.45, 2]}}, {{"from": [0.45, 2], "to": [2, 2]}}]}},
            "objects": [{{"id": "chair", "category": "furniture", "label": "chair", "confidence": 0.9,
                         "footprint": {{"centre_m": [0, 2], "width_m": 0.5, "depth_m": 0.5}}, "mass_kg": {mass}}}],
            "passages": [{{"id": "door", "kind": "doorway", "centerline": {{"from": [0, 1.8], "to": [0, 2.2]}},
                          "nominal_width_m": 0.9, "width_m": 0.2, "obstacles": ["chair"]}}],
            "user": {{"position_m": [0, 0.8], "goal_m": [0, 3.5]}},
            "robot": {{"position_m": [-1.5, 0.5]}}}}"#
    ))
    .expect("scene")
}

fn plan_for(scene: &SceneDescription, robot: &RobotProfile, profile: &UserProfile) -> Plan {
    let risks = assess(scene, profile, robot);
    let costmap = Costmap::new(scene);
    builtin_plan(
        PlanInput {
            scene,
            risks: &risks,
            profile,
            robot,
            costmap: &costmap,
        },
        &PlanPolicy::default(),
        1,
    )
}

#[test]
fn infeasible_actions_are_replaced_or_escalated() {
    let profile = UserProfile::preset("wheelchair").expect("preset");
    let kinds = |p: &Plan| -> Vec<ActionKind> {
        p.actions
            .iter()
            .filter(|a| a.answers.iter().any(|r| r.as_str() == "obstruction:door"))
            .map(|a| a.kind)
            .collect()
    };
    // 1 kg: lifted. 6 kg: pushed. 40 kg: a person is asked.
    let light = plan_for(&chair_scene(1.0), &RobotProfile::default(), &profile);
    assert!(
        kinds(&light).contains(&ActionKind::Lift),
        "{:?}",
        kinds(&light)
    );
    let mid = plan_for(&chair_scene(6.0), &RobotProfile::default(), &profile);
    assert!(kinds(&mid).contains(&ActionKind::Push) && !kinds(&mid).contains(&ActionKind::Lift));
    let heavy = plan_for(&chair_scene(40.0), &RobotProfile::default(), &profile);
    let k = kinds(&heavy);
    assert!(
        k.contains(&ActionKind::RequestHuman) && !k.contains(&ActionKind::Push),
        "{k:?}"
    );
    let why = heavy
        .actions
        .iter()
        .find(|a| a.kind == ActionKind::RequestHuman)
        .map(|a| a.reason.clone())
        .unwrap_or_default();
    assert!(why.contains("40.0 kg"), "{why}");
    // A base without an arm never lifts.
    let base = RobotProfile::preset("base").expect("preset");
    let b = plan_for(&chair_scene(1.0), &base, &profile);
    assert!(!kinds(&b).contains(&ActionKind::Lift));
}

#[test]
fn feasibility_names_the_reason() {
    let scene = chair_scene(6.0);
    let robot = RobotProfile::default();
    let mut a = Action::new("x", ActionKind::Lift, "test");
    a.target = Some(mars_core::scene::Id::new("nothing").expect("id"));
    assert!(matches!(
        feasible(&scene, &robot, &a),
        Err(Infeasible::UnknownObject(_))
    ));
    a.target = Some(mars_core::scene::Id::new("chair").expect("id"));
    assert!(matches!(
        feasible(&scene, &robot, &a),
        Err(Infeasible::TooHeavy { .. })
    ));
    a.kind = ActionKind::Push;
    assert!(feasible(&scene, &robot, &a).is_ok());
}

#[test]
fn transitions_reject_inconsistent_orders() {
    let scene = chair_scene(6.0);
    let robot = RobotProfile::default();
    let costmap = Costmap::new(&scene);
    let world = World {
        scene: &scene,
        robot: &robot,
        user_radius_m: 0.35,
        keep_out: &[],
        costmap: &costmap,
    };
    let s0 = State::initial(&scene, FloorPoint::new(-1.5, 0.5));
    let chair = mars_core::scene::Id::new("chair").expect("id");
    let mut push = Action::new("push", ActionKind::Push, "clear the door");
    push.target = Some(chair.clone());
    push.goal_m = Some(FloorPoint::new(1.2, 1.0));
    let mut guide = Action::new("guide", ActionKind::Guide, "lead the user");
    guide.goal_m = Some(FloorPoint::new(0.0, 3.5));
    let mut mv = Action::new("move", ActionKind::Move, "go to the chair");
    mv.goal_m = Some(FloorPoint::new(0.0, 1.5));
    // Pushing from 1.6 m away: out of reach.
    assert!(matches!(
        step(&world, &s0, &push),
        Err(TransitionError::OutOfReach { .. })
    ));
    // Guiding before the chair is moved: the doorway is still blocked.
    assert!(matches!(
        step(&world, &s0, &guide),
        Err(TransitionError::PassageBlocked { .. })
    ));
    // Move, push, guide: consistent, with d_i from the state.
    let (s1, d1) = step(&world, &s0, &mv).expect("move");
    assert!((d1 - FloorPoint::new(-1.5, 0.5).distance(FloorPoint::new(0.0, 1.5))).abs() < 1e-12);
    let (s2, _) = step(&world, &s1, &push).expect("push");
    assert_eq!(
        s2.position_of(&scene, &chair),
        Some(FloorPoint::new(1.2, 1.0))
    );
    let (s3, _) = step(&world, &s2, &guide).expect("guide");
    assert_eq!(s3.user_at, Some(FloorPoint::new(0.0, 3.5)));
}

#[test]
fn action_priority_follows_the_formula() {
    let profile = UserProfile::preset("wheelchair").expect("preset");
    let scene = chair_scene(6.0);
    let robot = RobotProfile::default();
    let risks = assess(&scene, &profile, &robot);
    let costmap = Costmap::new(&scene);
    let plan = builtin_plan(
        PlanInput {
            scene: &scene,
            risks: &risks,
            profile: &profile,
            robot: &robot,
            costmap: &costmap,
        },
        &PlanPolicy::default(),
        1,
    );
    let p_max = risks.max_priority();
    let w = profile.action_weights;
    for a in &plan.actions {
        let pk = a
            .answers
            .iter()
            .filter_map(|r| risks.get(r))
            .map(|r| r.priority)
            .fold(0.0, f64::max);
        assert!(a.cost_score > 0.0 && a.cost_score <= 1.0);
        let expect = w.priority() * pk / p_max + w.cost() * a.cost_score;
        assert!(
            (a.priority - expect).abs() < 1e-9 || a.kind == ActionKind::Guide,
            "{}: {} vs {}",
            a.id,
            a.priority,
            expect
        );
    }
}

fn evaluate(
    scene: &SceneDescription,
    profile: &UserProfile,
    plan: &Plan,
) -> mars_core::evaluation::Evaluation {
    let robot = RobotProfile::default();
    let risks = assess(scene, profile, &robot);
    let costmap = Costmap::new(scene);
    builtin_evaluate(
        &PlanInput {
            scene,
            risks: &risks,
            profile,
            robot: &robot,
            costmap: &costmap,
        },
        plan,
    )
}

#[test]
fn evaluation_rules_deduct_with_reasons_and_suggest() {
    let profile = UserProfile::preset("wheelchair").expect("preset");
    let scene = chair_scene(6.0);
    let mut plan = plan_for(&scene, &RobotProfile::default(), &profile);
    let good = evaluate(&scene, &profile, &plan);
    // Remove every alert: UX loses 3 per High risk and suggests alerts.
    plan.actions.retain(|a| a.kind != ActionKind::Alert);
    let e = evaluate(&scene, &profile, &plan);
    assert!(
        e.scores[0] <= good.scores[0] - 3.0,
        "{:?} vs {:?}",
        e.scores,
        good.scores
    );
    assert!(
        e.suggestions
            .iter()
            .any(|s| matches!(s.kind, SuggestionKind::AddAlert { .. }))
    );
    // An action with no stated reason costs transparency.
    plan.actions[0].reason.clear();
    let e = evaluate(&scene, &profile, &plan);
    assert!(
        e.deductions.iter().any(
            |d| d.dimension == Dimension::Transparency && d.reason.contains("no stated reason")
        )
    );
    // Handling a person costs ethics 5 and suggests avoiding contact.
    let person: SceneDescription = parse_json(
        r#"{"objects": [{"id": "gran", "category": "person", "label": "person", "confidence": 0.9,
             "footprint": {"centre_m": [0, 1], "width_m": 0.5, "depth_m": 0.5}}]}"#,
    )
    .expect("scene");
    let mut p = plan_for(&person, &RobotProfile::default(), &profile);
    let mut lift = Action::new("lift-gran", ActionKind::Lift, "move the person");
    lift.target = Some(mars_core::scene::Id::new("gran").expect("id"));
    p.actions.push(lift);
    let e = evaluate(&person, &profile, &p);
    assert_eq!(e.scores[3], 5.0);
    assert!(
        e.suggestions
            .iter()
            .any(|s| matches!(s.kind, SuggestionKind::AvoidContact { .. }))
    );
    // Suggestions come highest P_imp first.
    assert!(
        e.suggestions
            .windows(2)
            .all(|w| w[0].priority >= w[1].priority)
    );
}

#[test]
fn the_planner_uses_suggestions() {
    let profile = UserProfile::preset("wheelchair").expect("preset");
    let scene = chair_scene(1.0);
    let robot = RobotProfile::default();
    let risks = assess(&scene, &profile, &robot);
    let costmap = Costmap::new(&scene);
    let input = PlanInput {
        scene: &scene,
        risks: &risks,
        profile: &profile,
        robot: &robot,
        costmap: &costmap,
    };
    let draft = builtin_plan(input, &PlanPolicy::default(), 1);
    let lift = draft
        .actions
        .iter()
        .find(|a| a.kind == ActionKind::Lift)
        .expect("lift")
        .id
        .clone();
    let mut policy = PlanPolicy::default();
    let suggestions = vec![
        Suggestion {
            dimension: Dimension::Ethics,
            kind: SuggestionKind::AskConsent {
                action: lift.clone(),
            },
            text: "ask first".into(),
            priority: 1.0,
        },
        Suggestion {
            dimension: Dimension::Transparency,
            kind: SuggestionKind::AnnounceIntent,
            text: "announce".into(),
            priority: 0.5,
        },
        Suggestion {
            dimension: Dimension::Ethics,
            kind: SuggestionKind::AvoidContact {
                action: lift.clone(),
            },
            text: "do not touch".into(),
            priority: 0.5,
        },
    ];
    let changes = policy.apply(&suggestions);
    assert_eq!(changes.len(), 3);
    let revised = builtin_plan(input, &policy, 2);
    // The lift is now done by a person, and the user hears before anything happens.
    assert!(revised.action(&lift).is_none());
    assert!(
        revised
            .actions
            .iter()
            .any(|a| a.kind == ActionKind::RequestHuman && a.id.0.starts_with(&lift.0))
    );
    assert!(
        revised
            .actions
            .iter()
            .any(|a| a.id.0.ends_with("/announce"))
            || !revised.actions.iter().any(|a| a.kind.handles_object())
    );
    // Applying the same suggestions again changes nothing.
    assert!(policy.apply(&suggestions).is_empty());
}

#[test]
fn ablations_run_and_say_what_they_skipped() {
    let profile = UserProfile::preset("wheelchair").expect("preset");
    let scene = chair_scene(6.0);
    let robot = RobotProfile::default();
    let no_risk = analyze(
        &scene,
        &profile,
        &robot,
        Ablation {
            risk: false,
            ..Ablation::default()
        },
    );
    assert!(no_risk.risks.is_none());
    assert!(no_risk.skipped.iter().any(|s| s.agent == Stage::Risk));
    // Nothing was assessed, so nothing is called safe: the plan only asks a
    // person to check each family that can be High (on the page, or in the
    // room for what only someone there can check), and it is not accepted.
    let it = no_risk.proposed().expect("plan");
    assert!(!it.plan.actions.is_empty());
    assert!(it.plan.actions.iter().all(|a| {
        matches!(a.kind, ActionKind::RequestHuman | ActionKind::AskCaregiver)
            && a.answers
                .iter()
                .all(|r| r.as_str().starts_with("unchecked:"))
    }));
    for a in &it.plan.actions {
        let family = a.answers[0].as_str().trim_start_matches("unchecked:");
        let room = mars_core::hazard::HazardFamily::from_slug(family)
            .expect("a family")
            .needs_room();
        assert_eq!(a.kind == ActionKind::RequestHuman, room, "{}", a.id);
    }
    assert!(!it.evaluation.as_ref().expect("scored").accepted);

    let no_plan = analyze(
        &scene,
        &profile,
        &robot,
        Ablation {
            planning: false,
            ..Ablation::default()
        },
    );
    assert_eq!(no_plan.outcome, Outcome::NoPlan);
    assert!(no_plan.iterations.is_empty());
    assert!(no_plan.skipped.iter().any(|s| s.agent == Stage::Planning));
    assert!(
        !no_plan.alerts.is_empty(),
        "risks still reach people as alerts"
    );

    let no_eval = analyze(
        &scene,
        &profile,
        &robot,
        Ablation {
            evaluation: false,
            ..Ablation::default()
        },
    );
    assert_eq!(no_eval.outcome, Outcome::Unevaluated { iteration: 1 });
    assert_eq!(no_eval.iterations.len(), 1);
    assert!(no_eval.iterations[0].evaluation.is_none());
    assert!(no_eval.skipped.iter().any(|s| s.agent == Stage::Evaluation));

    let only_risk = analyze(
        &scene,
        &profile,
        &robot,
        Ablation {
            planning: false,
            evaluation: false,
            ..Ablation::default()
        },
    );
    // Every agent that did not run is named, each once.
    let stages = |r: &mars_core::Report| r.skipped.iter().map(|s| s.agent).collect::<Vec<_>>();
    assert_eq!(
        stages(&only_risk),
        vec![Stage::Planning, Stage::Evaluation],
        "{:?}",
        only_risk.skipped
    );
    assert!(only_risk.skipped[1].reason.contains("switched off"));
    let none = analyze(
        &scene,
        &profile,
        &robot,
        Ablation {
            perception: false,
            risk: false,
            planning: false,
            evaluation: false,
        },
    );
    assert_eq!(
        stages(&none),
        vec![
            Stage::Perception,
            Stage::Risk,
            Stage::Planning,
            Stage::Evaluation
        ],
        "{:?}",
        none.skipped
    );
    assert_eq!(stages(&no_plan), vec![Stage::Planning, Stage::Evaluation]);
    assert_eq!(stages(&no_eval), vec![Stage::Evaluation]);
}

#[test]
fn without_perception_nothing_was_seen_and_nothing_is_called_clear() {
    let profile = UserProfile::preset("wheelchair").expect("preset");
    let scene = chair_scene(6.0);
    assert!(!scene.objects.is_empty());
    let blind = analyze(
        &scene,
        &profile,
        &RobotProfile::default(),
        Ablation {
            perception: false,
            ..Ablation::default()
        },
    );
    assert_eq!(blind.skipped.len(), 1, "{:?}", blind.skipped);
    assert_eq!(blind.skipped[0].agent, Stage::Perception);
    assert!(blind.scene.objects.is_empty() && blind.scene.passages.is_empty());
    let risks = blind.risks.as_ref().expect("the risk agent ran");
    assert!(risks.risks.is_empty(), "{:?}", risks.risks);
    // No signal ran, so no family is clear: each is unchecked, and every
    // one that can be High is asked of a person.
    assert!(
        risks
            .coverage
            .families
            .iter()
            .all(|f| f.status == mars_core::coverage::CoverageStatus::NotCheckable),
        "{:?}",
        risks.coverage.families
    );
    assert!(!risks.coverage.unresolved.is_empty());
    let it = blind.proposed().expect("plan");
    assert!(
        it.plan
            .actions
            .iter()
            .all(|a| matches!(a.kind, ActionKind::RequestHuman | ActionKind::AskCaregiver))
    );
    assert!(!it.evaluation.as_ref().expect("scored").accepted);
    // With every agent on, the same scene is the one the agents saw.
    let whole = analyze(
        &scene,
        &profile,
        &RobotProfile::default(),
        Ablation::default(),
    );
    assert_eq!(whole.scene, scene);
    assert!(whole.skipped.is_empty());
    assert!(Ablation::default().is_whole() && Ablation::default().off().is_empty());
}

#[test]
fn report_round_trips_through_json() {
    let profile = UserProfile::preset("wheelchair").expect("preset");
    let scene = chair_scene(6.0);
    let report = analyze(
        &scene,
        &profile,
        &RobotProfile::default(),
        Ablation::default(),
    );
    let text = serde_json::to_string(&report).expect("serialise");
    let back: mars_core::Report = serde_json::from_str(&text).expect("deserialise");
    assert_eq!(back, report);
}

#[test]
fn a_failing_agent_is_replaced_and_reported() {
    use mars_core::pipeline::{
        AgentError, Agents, BuiltinEvaluator, BuiltinPlanner, RiskAgent, RiskInput, run_loop,
    };
    struct Broken;
    impl RiskAgent for Broken {
        fn name(&self) -> &str {
            "broken"
        }
        fn assess(&self, _: RiskInput<'_>) -> Result<mars_core::risk::RiskReport, AgentError> {
            Err(AgentError {
                agent: Stage::Risk,
                reason: "timed out after 30 s".into(),
            })
        }
    }
    let profile = UserProfile::preset("wheelchair").expect("preset");
    let scene = chair_scene(6.0);
    let planner = BuiltinPlanner;
    let report = run_loop(
        &scene,
        &profile,
        &RobotProfile::default(),
        &Agents {
            risk: Some(&Broken),
            planning: Some(&planner),
            evaluation: Some(&BuiltinEvaluator),
        },
    );
    assert!(
        report
            .fallbacks
            .iter()
            .any(|f| f.to_string().contains("timed out"))
    );
    assert!(!report.risks.expect("fallback risks").risks.is_empty());
}

/// The loop owns the plan policy: when the planner fails at iteration 3,
/// the built-in planner that stands in plans under the feedback of
/// iterations 1 and 2, exactly as the built-in planner would have.
#[test]
fn a_fallback_planner_keeps_the_feedback_of_earlier_iterations() {
    use mars_core::evaluation::{Dimension, Evaluation, Suggestion, SuggestionKind};
    use mars_core::pipeline::{
        AgentError, Agents, BuiltinPlanner, EvaluationAgent, PlanningAgent, run_loop,
    };
    use mars_core::planning::action::Plan;
    use mars_core::planning::planner::{PlanInput, PlanPolicy};
    /// Never satisfied; a different suggestion after each iteration.
    struct Picky;
    impl EvaluationAgent for Picky {
        fn name(&self) -> &str {
            "picky"
        }
        fn evaluate(&self, _: PlanInput<'_>, plan: &Plan) -> Result<Evaluation, AgentError> {
            let kind = if plan.iteration == 1 {
                SuggestionKind::AnnounceIntent
            } else {
                SuggestionKind::SlowNearPeople
            };
            Ok(Evaluation {
                evaluator: "picky".into(),
                scores: [5.0; 4],
                mean: 5.0,
                weakest: 1,
                improvement_priority: [0.25; 4],
                deductions: Vec::new(),
                suggestions: vec![Suggestion {
                    dimension: Dimension::Transparency,
                    kind,
                    text: format!("suggestion after plan {}", plan.iteration),
                    priority: 0.25,
                }],
                threshold: 9.5,
                accepted: false,
                unresolved: Vec::new(),
            })
        }
    }
    /// The built-in planner until iteration 3, then a timeout.
    struct FailsAtThree;
    impl PlanningAgent for FailsAtThree {
        fn name(&self) -> &str {
            "fails-at-three"
        }
        fn plan(
            &self,
            input: PlanInput<'_>,
            iteration: u32,
            policy: &mut PlanPolicy,
            previous: Option<&Plan>,
        ) -> Result<Plan, AgentError> {
            if iteration >= 3 {
                return Err(AgentError {
                    agent: Stage::Planning,
                    reason: "timed out".into(),
                });
            }
            BuiltinPlanner.plan(input, iteration, policy, previous)
        }
    }
    let mut profile = UserProfile::preset("wheelchair").expect("preset");
    profile.loop_settings.max_iterations = serde_json::from_value(serde_json::json!(3)).expect("3");
    let scene = chair_scene(6.0);
    let run = |planner: &dyn PlanningAgent| {
        run_loop(
            &scene,
            &profile,
            &RobotProfile::default(),
            &Agents {
                risk: Some(&mars_core::pipeline::BuiltinRisk),
                planning: Some(planner),
                evaluation: Some(&Picky),
            },
        )
    };
    let builtin = run(&BuiltinPlanner);
    let failing = run(&FailsAtThree);
    assert_eq!(failing.iterations.len(), 3);
    assert!(
        failing
            .fallbacks
            .iter()
            .any(|f| f.to_string().contains("built-in planner made plan 3")),
        "{:?}",
        failing.fallbacks
    );
    assert_eq!(failing.iterations[2].plan, builtin.iterations[2].plan);
    // Both suggestions shaped plan 3: the announcement from after plan 1 too.
    assert_ne!(builtin.iterations[2].plan, builtin.iterations[1].plan);
}
