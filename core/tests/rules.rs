//! Each rule of the risk agent fires on a scene built for it, with its
//! numbers worked by hand from the default profile (thresholds in
//! `profile.rs`): the finding's measured value and threshold, the severity,
//! and the score `S = 0.6 * severity + 0.4 * exp(-0.5 * d)` with `d` the
//! distance from the person to the risk, in metres.

use mars_core::risk::rules::assess;
use mars_core::risk::{Level, Risk, RuleId};
use mars_core::{RobotProfile, SceneDescription, UserProfile, parse_json};

/// A 5 x 6 m room with `objects` (JSON), the person at (0, 4) and, when
/// given, the robot at `robot`.
fn room(objects: &str, robot: Option<[f64; 2]>) -> SceneDescription {
    let robot = robot.map_or(String::new(), |[x, y]| {
        format!(r#", "robot": {{"position_m": [{x}, {y}]}}"#)
    });
    parse_json(&format!(
        r#"{{"floor": {{"extent_m": {{"min_x": -2.5, "min_y": 0.0, "max_x": 2.5, "max_y": 6.0}}}},
            "objects": [{objects}],
            "user": {{"position_m": [0.0, 4.0]}}{robot}}}"#
    ))
    .expect("scene")
}

/// The risks of `scene` under the default profiles.
fn risks(scene: &SceneDescription) -> Vec<Risk> {
    assess(scene, &UserProfile::default(), &RobotProfile::default()).risks
}

/// The risk of `subject` that has a finding of `rule`, with that finding's
/// measured value and threshold.
fn fired(scene: &SceneDescription, subject: &str, rule: RuleId) -> (Risk, f64, Option<f64>) {
    let all = risks(scene);
    let risk = all
        .iter()
        .find(|r| {
            r.location.objects.iter().any(|o| o.as_str() == subject)
                && r.findings.iter().any(|f| f.rule == rule)
        })
        .unwrap_or_else(|| {
            let seen: Vec<String> = all
                .iter()
                .map(|r| {
                    format!(
                        "{:?} {:?}",
                        r.location.objects,
                        r.findings.iter().map(|f| f.rule).collect::<Vec<_>>()
                    )
                })
                .collect();
            panic!("{rule:?} did not fire on {subject}: {seen:?}")
        })
        .clone();
    let f = risk
        .findings
        .iter()
        .find(|f| f.rule == rule)
        .expect("the finding");
    let (measured, threshold) = (f.measured.value, f.threshold.as_ref().map(|t| t.value));
    (risk, measured, threshold)
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-6
}

/// The score of a risk of `severity` at `d` metres from the person.
fn score(severity: f64, d: f64) -> f64 {
    0.6 * severity + 0.4 * (-0.5 * d).exp()
}

#[test]
fn a_needed_object_below_the_lowest_comfortable_reach_is_below_reach() {
    // A cup 0.1 m tall standing 0.1 m up: grasped at 0.15 m, under the
    // 0.3 m the person reaches down to comfortably. Its edge is 0.95 m
    // from the person.
    let cup = r#"{"id": "cup-1", "category": "essential", "label": "cup", "confidence": 0.9,
        "footprint": {"centre_m": [1.0, 4.0], "width_m": 0.1, "depth_m": 0.1},
        "height_m": 0.1, "elevation_m": 0.1, "attributes": {"needed": true}}"#;
    let (risk, h, floor) = fired(&room(cup, None), "cup-1", RuleId::BelowReach);
    assert!(close(h, 0.15), "{h}");
    assert_eq!(floor, Some(0.3));
    assert!(close(risk.severity.get(), 0.5));
    assert!(close(risk.score, score(0.5, 0.95)), "{}", risk.score);
    assert_eq!(risk.level, Level::Medium, "0.549");
    // Raised so it is grasped at exactly 0.3 m: not below reach.
    let raised = cup.replace(r#""elevation_m": 0.1"#, r#""elevation_m": 0.25"#);
    assert!(
        !risks(&room(&raised, None))
            .iter()
            .any(|r| r.findings.iter().any(|f| f.rule == RuleId::BelowReach)),
        "0.25 + 0.05 = 0.30 is not below 0.30"
    );
}

#[test]
fn a_sharp_object_within_near_of_the_person_is_high() {
    // A knife 0.2 m long centred 0.4 m from the person: its edge is 0.3 m
    // away, within the 0.5 m that counts as near.
    let knife = r#"{"id": "knife-1", "category": "sharp", "label": "knife", "confidence": 0.9,
        "footprint": {"centre_m": [0.4, 4.0], "width_m": 0.2, "depth_m": 0.05}}"#;
    let (risk, d, near) = fired(&room(knife, None), "knife-1", RuleId::SharpNearUser);
    assert!(close(d, 0.3), "{d}");
    assert_eq!(near, Some(0.5));
    assert!(close(risk.severity.get(), 0.8));
    assert!(close(risk.score, score(0.8, 0.3)), "{}", risk.score);
    assert_eq!(risk.level, Level::High, "0.824");
    // 0.6 m away: a sharp object in the room (Medium), not near.
    let farther = knife.replace("[0.4, 4.0]", "[0.7, 4.0]");
    let (risk, ..) = fired(&room(&farther, None), "knife-1", RuleId::Sharp);
    assert!(close(risk.severity.get(), 0.5));
}

#[test]
fn something_open_that_overlaps_knee_level_is_open_at_knee_level() {
    // A drawer open from 0.4 to 0.6 m overlaps knee level (0.2-0.8 m); its
    // edge is 1.75 m from the person.
    let drawer = r#"{"id": "drawer-1", "category": "furniture", "label": "drawer", "confidence": 0.9,
        "footprint": {"centre_m": [2.0, 4.0], "width_m": 0.5, "depth_m": 0.4},
        "height_m": 0.2, "elevation_m": 0.4, "attributes": {"open": true}}"#;
    let (risk, base, knee) = fired(&room(drawer, None), "drawer-1", RuleId::OpenAtKneeLevel);
    assert!(close(base, 0.4), "{base}");
    assert_eq!(knee, Some(0.2));
    assert!(close(risk.severity.get(), 0.5));
    assert!(close(risk.score, score(0.5, 1.75)), "{}", risk.score);
    assert_eq!(risk.level, Level::Medium, "0.467");
    // Its base at 0.81 m is above knee level; closed, nothing is open.
    for other in [
        drawer.replace(r#""elevation_m": 0.4"#, r#""elevation_m": 0.81"#),
        drawer.replace(r#""open": true"#, r#""open": false"#),
    ] {
        assert!(
            !risks(&room(&other, None))
                .iter()
                .any(|r| r.findings.iter().any(|f| f.rule == RuleId::OpenAtKneeLevel)),
            "{other}"
        );
    }
}

#[test]
fn objects_by_the_robots_way_to_the_person_are_on_moving_near_or_near_it() {
    // The robot at (0, 0) goes straight to the person at (0, 4). The safety
    // buffer is 0.3 m and near is 0.5 m more: 0.8 m.
    let objects = r#"
        {"id": "box-on", "category": "obstacle", "label": "box", "confidence": 0.9,
         "footprint": {"centre_m": [0.2, 2.0], "width_m": 0.2, "depth_m": 0.2}},
        {"id": "cat-1", "category": "pet", "label": "cat", "confidence": 0.9,
         "footprint": {"centre_m": [0.7, 1.0], "width_m": 0.2, "depth_m": 0.2}},
        {"id": "box-near", "category": "obstacle", "label": "box", "confidence": 0.9,
         "footprint": {"centre_m": [-0.6, 1.0], "width_m": 0.2, "depth_m": 0.2}},
        {"id": "box-far", "category": "obstacle", "label": "box", "confidence": 0.9,
         "footprint": {"centre_m": [-1.5, 1.0], "width_m": 0.2, "depth_m": 0.2}}"#;
    let scene = room(objects, Some([0.0, 0.0]));
    // Its near edge 0.1 m from the path: inside the buffer.
    let (risk, d, buffer) = fired(&scene, "box-on", RuleId::OnTrajectory);
    assert!(close(d, 0.1), "{d}");
    assert_eq!(buffer, Some(0.3));
    assert!(close(risk.severity.get(), 0.8));
    // The cat 0.6 m from it moves: Medium.
    let (risk, d, near) = fired(&scene, "cat-1", RuleId::MovingNearTrajectory);
    assert!(close(d, 0.6), "{d}");
    assert_eq!(near, Some(0.8));
    assert!(close(risk.severity.get(), 0.5));
    // A box 0.5 m from it stands still: Low.
    let (risk, d, near) = fired(&scene, "box-near", RuleId::NearTrajectory);
    assert!(close(d, 0.5), "{d}");
    assert_eq!(near, Some(0.8));
    assert!(close(risk.severity.get(), 0.2));
    // 1.4 m away: off the robot's way.
    let trajectory = [
        RuleId::OnTrajectory,
        RuleId::MovingNearTrajectory,
        RuleId::NearTrajectory,
    ];
    assert!(!risks(&scene).iter().any(|r| {
        r.location.objects.iter().any(|o| o.as_str() == "box-far")
            && r.findings.iter().any(|f| trajectory.contains(&f.rule))
    }));
}

#[test]
fn a_wall_of_what_cannot_be_moved_across_the_room_leaves_no_route() {
    // A kitchen counter (an appliance: not moved aside) from wall to wall
    // between the robot and the person.
    let counter = r#"{"id": "counter-1", "category": "appliance", "label": "counter", "confidence": 0.9,
        "footprint": {"centre_m": [0.0, 2.0], "width_m": 5.0, "depth_m": 0.4}, "height_m": 0.9}"#;
    let all = risks(&room(counter, Some([0.0, 0.5])));
    let no_route = all
        .iter()
        .find(|r| r.findings.iter().any(|f| f.rule == RuleId::NoRoute))
        .unwrap_or_else(|| panic!("no NoRoute: {all:?}"));
    assert!(close(no_route.severity.get(), 0.9));
    assert_eq!(no_route.level, Level::High);
    // The same wall of boxes can be cleared: the route needs clearing.
    let boxes = counter.replace(r#""category": "appliance""#, r#""category": "obstacle""#);
    let all = risks(&room(&boxes, Some([0.0, 0.5])));
    assert!(
        all.iter().any(|r| r
            .findings
            .iter()
            .any(|f| f.rule == RuleId::RouteNeedsClearing)),
        "{all:?}"
    );
    assert!(
        !all.iter()
            .any(|r| r.findings.iter().any(|f| f.rule == RuleId::NoRoute))
    );
}

#[test]
fn scores_levels_and_priorities_are_the_hand_worked_ones() {
    use mars_core::risk::{Scope, score as scored};
    let p = UserProfile::default();
    // Severity 0.8 at 0.3 m: urgency e^-0.15 = 0.8607, S = 0.48 + 0.3443 =
    // 0.8243, High; a local risk's priority is 3 (High) x 0.8 x 1 person.
    let s = scored(&p, 0.8, Some(0.3), Scope::Local, 1, None);
    assert!(close(s.urgency, 0.860_707_976), "{}", s.urgency);
    assert!(close(s.score, 0.824_283_190), "{}", s.score);
    assert_eq!(s.level, Level::High);
    assert!(close(s.priority, 2.4), "{}", s.priority);
    assert_eq!(s.assumed_distance_m, None);
    // No distance: 2 m is assumed, urgency e^-1 = 0.3679, S = 0.48 + 0.1472
    // = 0.6272, Medium; on a passage, for two people, 2 x 1.2 x 2 = 4.8.
    let s = scored(&p, 0.8, None, Scope::Passage, 2, None);
    assert_eq!(s.assumed_distance_m, Some(2.0));
    assert!(close(s.score, 0.627_151_776), "{}", s.score);
    assert_eq!(s.level, Level::Medium);
    assert!(close(s.priority, 4.8), "{}", s.priority);
    // A floor of High raises the level, not the score.
    let s = scored(&p, 0.8, None, Scope::Passage, 2, Some(Level::High));
    assert!(close(s.score, 0.627_151_776));
    assert_eq!(s.level, Level::High);
    // At the boundaries: S = 0.3 is Medium, just under is Low.
    let at = |severity: f64| scored(&p, severity, Some(1000.0), Scope::Local, 1, None);
    assert_eq!(at(0.5).level, Level::Medium, "0.6 x 0.5 = 0.30");
    assert_eq!(at(0.49).level, Level::Low, "0.294");
}
