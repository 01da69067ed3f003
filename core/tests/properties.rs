//! Properties over random scenes: ranking by P_k, the score formulas, the
//! loop bound, and that every proposed plan is a consistent sequence.

use mars_core::planning::transition::{State, World, simulate};
use mars_core::profile::Iterations;
use mars_core::risk::{Level, Scope};
use mars_core::units::Score;
use mars_core::{Ablation, RobotProfile, SceneDescription, UserProfile, analyze};
use proptest::prelude::*;
use serde_json::{Value, json};

const CATEGORIES: &[&str] = &[
    "furniture",
    "obstacle",
    "person",
    "pet",
    "mobility_aid",
    "sharp",
    "appliance",
    "essential",
    "liquid",
    "fire",
    "clutter",
    "door",
    "unknown",
];

fn object() -> impl Strategy<Value = Value> {
    (
        0..CATEGORIES.len(),
        (-4.5f64..4.5, 0.2f64..9.5),
        (0.05f64..1.5, 0.05f64..1.5),
        0.0f64..2.2,
        0.0f64..1.0,
        proptest::option::of(0.1f64..40.0),
        (any::<bool>(), any::<bool>(), any::<bool>(), any::<bool>(), any::<bool>(), any::<bool>()),
    )
        .prop_map(|(c, (x, y), (w, d), elev, conf, mass, (moving, unstable, open, belonging, needed, lying))| {
            let mut o = json!({
                "id": "x", "category": CATEGORIES[c], "label": CATEGORIES[c], "confidence": conf,
                "footprint": {"centre_m": [x, y], "width_m": w, "depth_m": d},
                "elevation_m": if elev < 0.6 { 0.0 } else { elev },
                "attributes": {"moving": moving, "unstable": unstable, "open": open,
                               "belonging": belonging, "needed": needed,
                               "posture": if lying { "lying" } else { "standing" }}
            });
            if let Some(m) = mass {
                o["mass_kg"] = json!(m);
            }
            o
        })
}

fn scene() -> impl Strategy<Value = SceneDescription> {
    (
        proptest::collection::vec(object(), 0..25),
        proptest::collection::vec(
            (
                (-4.0f64..4.0, 0.5f64..9.0),
                (-4.0f64..4.0, 0.5f64..9.0),
                0.3f64..2.0,
                0.0f64..1.0,
                any::<u8>(),
                any::<bool>(),
            ),
            0..3,
        ),
        proptest::option::of((
            (-4.0f64..4.0, 0.5f64..9.0),
            0usize..4,
            proptest::option::of((-4.0f64..4.0, 0.5f64..9.0)),
        )),
        proptest::option::of((-4.0f64..4.0, 0.5f64..9.0)),
    )
        .prop_map(|(objects, passages, user, robot)| {
            let objects: Vec<Value> = objects
                .into_iter()
                .enumerate()
                .map(|(i, mut o)| {
                    o["id"] = json!(format!("o{i}"));
                    o
                })
                .collect();
            let n = objects.len();
            let passages: Vec<Value> = passages
                .into_iter()
                .enumerate()
                .filter(|(_, ((x0, y0), (x1, y1), ..))| (x0 - x1).hypot(y0 - y1) > 0.1)
                .map(|(i, (from, to, nominal, frac, pick, alt))| {
                    let obstacles: Vec<String> = (0..n)
                        .filter(|k| (pick as usize + k).is_multiple_of(4))
                        .map(|k| format!("o{k}"))
                        .collect();
                    json!({
                        "id": format!("p{i}"), "kind": "corridor",
                        "centerline": {"from": [from.0, from.1], "to": [to.0, to.1]},
                        "nominal_width_m": nominal, "width_m": nominal * frac,
                        "obstacles": obstacles, "alternative_route": alt
                    })
                })
                .collect();
            let postures = ["standing", "sitting", "lying", "unknown"];
            let mut s = json!({
                "floor": {"extent_m": {"min_x": -5.0, "min_y": 0.0, "max_x": 5.0, "max_y": 10.0}},
                "objects": objects,
                "passages": passages,
            });
            if let Some(((x, y), p, goal)) = user {
                s["user"] = json!({"position_m": [x, y], "posture": postures[p]});
                if let Some(g) = goal {
                    s["user"]["goal_m"] = json!([g.0, g.1]);
                }
            }
            if let Some(r) = robot {
                s["robot"] = json!({"position_m": [r.0, r.1]});
            }
            mars_core::parse_json(&s.to_string()).expect("generated scenes are valid")
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn risks_are_ranked_by_priority_and_scored_by_the_formulas(s in scene(), preset in 0usize..5) {
        let profile = UserProfile::preset(mars_core::profile::PRESETS[preset]).expect("preset");
        let r = mars_core::risk::rules::assess(&s, &profile, &RobotProfile::default());
        for w in r.risks.windows(2) {
            prop_assert!(w[0].priority >= w[1].priority);
            if w[0].priority == w[1].priority {
                prop_assert!(w[0].score >= w[1].score);
            }
        }
        let wt = profile.risk_weights;
        for k in &r.risks {
            prop_assert!(!k.findings.is_empty());
            let s_k = wt.severity() * k.severity.get() + wt.urgency() * k.urgency;
            prop_assert!((k.score - s_k).abs() < 1e-12);
            if k.findings.iter().all(|f| f.rule.is_question()) {
                // A question is Medium, whatever its score (behaviour.md §5).
                prop_assert_eq!(k.level, Level::Medium);
            } else {
                prop_assert!(k.level >= Level::of_score(k.score));
            }
            let beta = match k.scope { Scope::Passage => profile.beta.passage.get(), Scope::Local => profile.beta.local.get() };
            let p = f64::from(k.level.quantised()) * beta * f64::from(k.people_affected);
            prop_assert!((k.priority - p).abs() < 1e-12);
            if let Some(d) = k.distance_to_user_m {
                prop_assert!((k.urgency - (-profile.thresholds.alpha_per_m.get() * d).exp()).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn the_loop_ends_within_its_bound_and_plans_are_consistent(
        s in scene(),
        max in 1u32..=6,
        acceptance in 0.0f64..=10.0,
        robot in 0usize..2,
    ) {
        let mut profile = UserProfile::preset("wheelchair").expect("preset");
        profile.loop_settings.max_iterations = Iterations::new(max).expect("bound");
        profile.loop_settings.acceptance = Score::new(acceptance).expect("score");
        let robot = RobotProfile::preset(mars_core::robot::ROBOT_PRESETS[robot]).expect("robot");
        let report = analyze(&s, &profile, &robot, Ablation::default());
        prop_assert!(!report.iterations.is_empty());
        prop_assert!(report.iterations.len() as u32 <= max);
        for (i, it) in report.iterations.iter().enumerate() {
            prop_assert_eq!(it.plan.iteration as usize, i + 1);
            let e = it.evaluation.as_ref().expect("evaluated");
            prop_assert!(e.scores.iter().all(|x| (0.0..=10.0).contains(x)));
            prop_assert!((e.improvement_priority.iter().sum::<f64>() - 1.0).abs() < 1e-9);
        }
        // Accepted means the first plan that reached the threshold.
        if let mars_core::pipeline::Outcome::Accepted { iteration, .. } = report.outcome {
            prop_assert_eq!(iteration as usize, report.iterations.len());
            prop_assert!(report.iterations[..iteration as usize - 1].iter().all(|it| !it.evaluation.as_ref().is_some_and(|e| e.accepted)));
        }
        let it = report.proposed().expect("proposed");
        let start = s.robot.map_or(mars_core::geometry::FloorPoint::new(0.0, 0.0), |r| r.position_m);
        let keep_out: Vec<_> = it.plan.zones.iter()
            .filter(|z| z.kind == mars_core::planning::action::ZoneKind::KeepOut)
            .map(|z| z.polygon.clone()).collect();
        let costmap = mars_core::space::costmap::Costmap::new(&s);
        let world = World { scene: &s, robot: &robot, user_radius_m: profile.footprint.radius_m(), keep_out: &keep_out, costmap: &costmap };
        let sim = simulate(&world, State::initial(&s, start), &it.plan.actions);
        prop_assert!(sim.is_ok(), "{:?}", sim.err());
        for a in &it.plan.actions {
            prop_assert!(!a.answers.is_empty(), "{} answers nothing", a.id);
            prop_assert!(mars_core::planning::planner::feasible(&s, &robot, a).is_ok(), "{} infeasible", a.id);
        }
        let risks = report.risks.as_ref().expect("risks");
        for r in &risks.risks {
            prop_assert!(it.plan.answers(&r.id) || it.plan.unaddressed.contains(&r.id));
        }
    }
}
