//! behaviour.md §5, worked by hand: unknown distances are assumed, unsure people
//! are findings, unchecked families hold a plan below acceptance, and the
//! caregiver's corrections resolve them.

use mars_core::correction::{Correction, CorrectionError, Placed, apply};
use mars_core::coverage::CoverageStatus;
use mars_core::geometry::PixelBox;
use mars_core::hazard::HazardFamily;
use mars_core::optics::camera::CameraModel;
use mars_core::optics::projection::PhotoCamera;
use mars_core::perception::detection::{Detection, scene_from_detections};
use mars_core::pipeline::Report;
use mars_core::planning::action::ActionKind;
use mars_core::profile::Mobility;
use mars_core::risk::{Level, RiskCategory, RuleId};
use mars_core::scene::{ImageInfo, Posture, SceneDescription};
use mars_core::sensing::{Sensing, SignalKind};
use mars_core::units::Confidence;
use mars_core::{Ablation, RobotProfile, UserProfile, analyze};

const W: u32 = 640;
const H: u32 = 480;

fn det(label: &str, conf: f64, b: [f64; 4]) -> Detection {
    Detection {
        label: label.into(),
        confidence: Confidence::new(conf).expect("confidence"),
        box_px: PixelBox::new(b[0], b[1], b[2], b[3]).expect("box"),
        mask: None,
    }
}

/// A photo perceived by the COCO detector and the fire-colour rule, no depth:
/// what `mars-perception` records for a plain photo.
fn photo(dets: &[Detection]) -> SceneDescription {
    let mut s = scene_from_detections(
        ImageInfo {
            width_px: W,
            height_px: H,
        },
        dets,
        &CameraModel::assumed(W, H),
        "test detector",
    );
    s.camera = Some(PhotoCamera::assumed(W, H));
    s.sensing = Some(
        Sensing::default()
            .with(SignalKind::ObjectDetector, "yolov3-tiny")
            .with(SignalKind::FireColour, "fire colour"),
    );
    s
}

fn run(scene: &SceneDescription, profile: &UserProfile) -> Report {
    analyze(
        scene,
        profile,
        &RobotProfile::default(),
        Ablation::default(),
    )
}

fn unresolved(r: &Report) -> Vec<String> {
    r.risks
        .as_ref()
        .expect("risks")
        .coverage
        .unresolved
        .iter()
        .map(|u| u.id.to_string())
        .collect()
}

#[test]
fn an_empty_photo_says_what_it_could_not_check_and_is_not_accepted() {
    let r = run(&photo(&[]), &UserProfile::default());
    let cov = &r.risks.as_ref().expect("risks").coverage;
    assert_eq!(cov.families.len(), HazardFamily::ALL.len());
    // The detector and the fire rule looked for people, sharp objects and
    // fire and saw none; but they miss many (lying people, small knives,
    // smoke), so that is "not confirmed", never "checked and clear".
    for f in [
        HazardFamily::People,
        HazardFamily::Sharp,
        HazardFamily::Fire,
    ] {
        let c = cov.family(f).expect("family");
        assert_eq!(c.status, CoverageStatus::NotCheckable, "{f}: {c:?}");
        assert!(
            c.detail.contains("saw none") && c.detail.contains("not confirmed"),
            "{}",
            c.detail
        );
        assert_eq!(c.confidence, Some(0.35));
    }
    assert_eq!(cov.with_status(CoverageStatus::NothingFound).count(), 0);
    // Nothing here sees stairs, wet floors, passage widths or heights either:
    // seven families that can be High for an adult are unresolved.
    assert_eq!(
        unresolved(&r),
        [
            "unchecked:people",
            "unchecked:fire",
            "unchecked:stairs",
            "unchecked:passages",
            "unchecked:wet_floor",
            "unchecked:sharp",
            "unchecked:out_of_reach"
        ]
    );
    // Cables cannot be checked either, but they are at most Medium: asked, not holding.
    assert_eq!(
        cov.family(HazardFamily::Cables).expect("cables").status,
        CoverageStatus::NotCheckable
    );
    // The plan asks about each: what only someone in the room can check
    // (a passage's width, a wet floor, a shelf's height) as `request_human`,
    // the rest as questions on the page.
    let it = r.proposed().expect("plan");
    let asked = |kind: ActionKind| -> Vec<String> {
        it.plan
            .actions
            .iter()
            .filter(|a| a.kind == kind)
            .flat_map(|a| a.answers.iter().map(|x| x.to_string()))
            .collect()
    };
    assert_eq!(
        asked(ActionKind::RequestHuman),
        [
            "unchecked:passages",
            "unchecked:wet_floor",
            "unchecked:out_of_reach"
        ]
    );
    assert_eq!(
        asked(ActionKind::AskCaregiver),
        [
            "unchecked:people",
            "unchecked:fire",
            "unchecked:stairs",
            "unchecked:sharp"
        ]
    );
    // Each item, most severe first, takes 0.3 x s_sev of the points still
    // open (6) off S3 and S4: s_sev 1, 1, 1 (people, fire, stairs), 0.9, 0.9
    // (passages, wet floor), 0.8, 0.8 (sharp, out of reach) leave
    // 6 x 0.7^3 x 0.73^2 x 0.76^2 = 0.6335 open, so 5.3665 off each:
    // [10, 10, 4.6335, 4.6335] -> mean 7.3167, and it is not accepted.
    let e = it.evaluation.as_ref().expect("evaluation");
    let off = 6.0 - 6.0 * 0.7f64.powi(3) * 0.73f64.powi(2) * 0.76f64.powi(2);
    assert!((off - 5.3665).abs() < 1e-4, "{off}");
    assert_eq!(e.scores[..2], [10.0, 10.0]);
    assert!(
        e.scores[2..]
            .iter()
            .all(|s| (s - (10.0 - off)).abs() < 1e-9),
        "{:?}",
        e.scores
    );
    assert!((e.mean - 7.3167).abs() < 1e-4, "{}", e.mean);
    assert!(!e.accepted);
    assert_eq!(e.unresolved.len(), 7);
    assert!(matches!(
        r.outcome,
        mars_core::pipeline::Outcome::BestEffort { .. }
    ));

    // The caregiver answers the seven questions "no": nothing is unresolved, full marks, accepted.
    let answers: Vec<Correction> = [
        HazardFamily::People,
        HazardFamily::Fire,
        HazardFamily::Sharp,
        HazardFamily::Stairs,
        HazardFamily::Passages,
        HazardFamily::WetFloor,
        HazardFamily::OutOfReach,
    ]
    .into_iter()
    .map(|family| Correction::Answer {
        family,
        present: false,
    })
    .collect();
    let fixed = apply(&photo(&[]), &answers, "carol", 1_000).expect("apply");
    let r = run(&fixed.scene, &UserProfile::default());
    assert!(unresolved(&r).is_empty());
    let e = r
        .proposed()
        .expect("plan")
        .evaluation
        .clone()
        .expect("scored");
    assert_eq!(e.scores, [10.0; 4]);
    assert!(e.accepted);
    let stairs = r
        .risks
        .as_ref()
        .expect("risks")
        .coverage
        .family(HazardFamily::Stairs)
        .cloned();
    let stairs = stairs.expect("stairs");
    assert_eq!(stairs.status, CoverageStatus::Answered);
    assert_eq!(
        stairs.answer.as_ref().map(|(p, by)| (*p, by.by.as_str())),
        Some((false, "carol"))
    );
}

#[test]
fn a_child_profile_also_holds_on_medication_sockets_and_hot_surfaces() {
    let child = UserProfile {
        mobility: Mobility::Child,
        ..UserProfile::default()
    };
    let r = run(&photo(&[]), &child);
    let u = unresolved(&r);
    assert!(u.contains(&"unchecked:medication".to_owned()), "{u:?}");
    assert!(u.contains(&"unchecked:electrical".to_owned()), "{u:?}");
    // The detector's "no oven, microwave or toaster" is not confirmed: held too.
    assert!(u.contains(&"unchecked:hot_surfaces".to_owned()), "{u:?}");
    // "Yes, cleaning products within reach" for a child: s_sev 1.0 at the
    // assumed 2 m: S = 0.6 + 0.4 e^-1 = 0.7472, High with one answer.
    let fixed = apply(
        &photo(&[]),
        &[Correction::Answer {
            family: HazardFamily::Medication,
            present: true,
        }],
        "carol",
        0,
    )
    .expect("answer");
    let r = run(&fixed.scene, &child);
    let chem = r
        .risks
        .as_ref()
        .expect("risks")
        .risks
        .iter()
        .find(|x| x.findings[0].rule == RuleId::Chemical)
        .cloned()
        .expect("chemical risk");
    assert!((chem.score - 0.747_151_776).abs() < 1e-6 && chem.level == Level::High);
    // For an adult the same answer is Medium: S = 0.24 + 0.1472 = 0.3872.
    let r = run(&fixed.scene, &UserProfile::default());
    let chem = r.risks.as_ref().expect("risks").risks[0].clone();
    assert_eq!(
        (chem.findings[0].rule, chem.level),
        (RuleId::Chemical, Level::Medium)
    );
}

#[test]
fn an_unsure_person_is_a_medium_question_asked_on_the_page() {
    // A fallen man seen as "person 25%", below min_confidence (0.35)
    // and min_confidence_person (0.5): kept as a question, not dropped.
    let scene = photo(&[det("person", 0.25, [200.0, 380.0, 520.0, 470.0])]);
    let r = run(&scene, &UserProfile::default());
    let risks = r.risks.as_ref().expect("risks");
    let unsure = risks
        .risks
        .iter()
        .find(|x| x.findings[0].rule == RuleId::UnsurePerson)
        .expect("unsure person");
    assert_eq!(unsure.category, RiskCategory::Others);
    // s_sev 0.5; the person is the user, so d_uk = 0 (their own place):
    // S = 0.6 * 0.5 + 0.4 * e^0 = 0.70, which would be High, but a question
    // is not evidence: Medium, P = 2 * beta_local 0.8 * 1 = 1.6.
    assert!((unsure.score - 0.70).abs() < 1e-9, "{}", unsure.score);
    assert_eq!(unsure.level, Level::Medium);
    assert!((unsure.priority - 1.6).abs() < 1e-9);
    let f = &unsure.findings[0];
    assert_eq!((f.measured.value, f.comparison.as_str()), (0.25, "<"));
    assert_eq!(f.threshold.as_ref().map(|t| t.value), Some(0.5));
    assert!(
        unsure
            .description
            .contains("could not tell whether they are on the floor")
    );
    // People: found, and unresolved until someone looks.
    assert_eq!(
        risks
            .coverage
            .family(HazardFamily::People)
            .map(|c| c.status),
        Some(CoverageStatus::Found)
    );
    assert!(unresolved(&r).contains(&unsure.id.to_string()));
    // The plan asks the caregiver, who sees the photo, on the page: no
    // robot is sent to look, nobody in the room is told; it is not accepted.
    let it = r.proposed().expect("plan");
    let ask = it
        .plan
        .actions
        .iter()
        .find(|a| a.kind == ActionKind::AskCaregiver && a.answers.contains(&unsure.id))
        .expect("question on the page");
    assert!(
        !it.plan
            .actions
            .iter()
            .any(|a| a.answers.contains(&unsure.id)
                && matches!(a.kind, ActionKind::RequestHuman | ActionKind::Alert)),
        "{:?}",
        it.plan.actions
    );
    let commands = mars_core::command::commands_from_plan(
        &it.plan,
        &r.scene,
        mars_core::geometry::FloorPoint::new(0.0, 0.0),
        0.0,
    );
    assert!(commands.iter().all(|c| c.action_id != ask.id.to_string()));
    assert!(
        ask.message
            .as_deref()
            .unwrap_or_default()
            .contains("Look at the person")
    );
    assert!(!it.evaluation.as_ref().expect("scored").accepted);

    // A sure person (0.9) whose posture nobody determined is unsure too.
    let r = run(
        &photo(&[det("person", 0.9, [300.0, 100.0, 400.0, 460.0])]),
        &UserProfile::default(),
    );
    let f = r.risks.as_ref().expect("risks").risks[0].findings[0].clone();
    assert_eq!(f.rule, RuleId::UnsurePerson);
    assert!(f.text.contains("posture not determined"), "{}", f.text);
}

/// The scene with the caregiver (carol) setting the person's posture.
fn with_posture(scene: &SceneDescription, posture: Posture) -> mars_core::correction::Applied {
    apply(
        scene,
        &[Correction::Posture {
            object: None,
            posture,
        }],
        "carol",
        2_000,
    )
    .expect("posture")
}

/// The top risk of `r`: found by `rule`, High, with nothing left unsure
/// about the person, an alert, and a request to a person in the plan that
/// answers it.
fn high_and_answered(r: &Report, rule: RuleId) -> mars_core::risk::Risk {
    let risks = r.risks.as_ref().expect("risks");
    let top = risks.risks[0].clone();
    assert_eq!(top.findings[0].rule, rule);
    assert_eq!(top.level, Level::High);
    // The caregiver's measurement outranks the model's: no unsure finding is left.
    assert!(
        risks
            .risks
            .iter()
            .all(|x| x.findings[0].rule != RuleId::UnsurePerson)
    );
    assert!(r.alerts.iter().any(|a| a.risk.as_ref() == Some(&top.id)));
    let plan = &r.proposed().expect("plan").plan;
    assert!(
        plan.actions
            .iter()
            .any(|a| a.kind == ActionKind::RequestHuman && a.answers.contains(&top.id))
    );
    top
}

#[test]
fn setting_the_posture_to_lying_makes_a_high_risk_an_alert_and_a_plan_that_answers_it() {
    let scene = photo(&[det("person", 0.25, [200.0, 380.0, 520.0, 470.0])]);
    let fixed = with_posture(&scene, Posture::Lying);
    assert_eq!(fixed.changes, ["person-1 is lying on the floor"]);
    let r = run(&fixed.scene, &UserProfile::default());
    let lying = high_and_answered(&r, RuleId::PersonLying);
    // The finding says whose word the posture rests on.
    assert!(
        lying.findings[0].text.ends_with("(the caregiver said so)"),
        "{}",
        lying.findings[0].text
    );
    let obj = fixed
        .scene
        .object(&lying.location.objects[0])
        .expect("person");
    assert_eq!(obj.caregiver.as_ref().map(|p| p.by.as_str()), Some("carol"));
}

#[test]
fn an_adult_on_the_floor_is_high_and_answered_and_a_child_there_is_not_a_fall() {
    let scene = photo(&[det("person", 0.8, [200.0, 300.0, 360.0, 470.0])]);
    let fixed = with_posture(&scene, Posture::OnFloor);
    assert_eq!(
        fixed.changes,
        ["person-1 is sitting or crouching on the floor"]
    );
    // The default (adult) profile: High, a person is asked, the plan answers it.
    let r = run(&fixed.scene, &UserProfile::default());
    let down = high_and_answered(&r, RuleId::PersonOnFloor);
    assert_eq!(
        down.findings[0].text,
        "the user's posture is down on the floor (sitting or crouching there) (the caregiver said so)"
    );
    // A child sitting on the floor is where children play: no fall, and
    // nothing to ask about either (the posture is known).
    let child = UserProfile::preset("child").expect("child");
    let r = run(&fixed.scene, &child);
    let risks = r.risks.as_ref().expect("risks");
    assert!(
        risks.risks.iter().all(|x| !matches!(
            x.findings[0].rule,
            RuleId::PersonOnFloor | RuleId::PersonLying | RuleId::UnsurePerson
        )),
        "{:?}",
        risks.risks
    );
    // The coverage says whom it saw there, not "none".
    let people = risks.coverage.family(HazardFamily::People).expect("people");
    assert!(
        people
            .detail
            .contains("saw person-1 on the floor and no one lying"),
        "{}",
        people.detail
    );
    // Lying stays High for a child too.
    let r = run(&with_posture(&scene, Posture::Lying).scene, &child);
    let top = &r.risks.as_ref().expect("risks").risks[0];
    assert_eq!(top.findings[0].rule, RuleId::PersonLying);
    assert_eq!(top.level, Level::High);
}

#[test]
fn three_knives_are_one_risk_one_alert_and_one_request() {
    // Stair spindles read as knives.
    let knives = [
        det("knife", 0.6, [100.0, 50.0, 120.0, 200.0]),
        det("knife", 0.5, [140.0, 50.0, 160.0, 200.0]),
        det("knife", 0.45, [180.0, 50.0, 200.0, 200.0]),
    ];
    let r = run(&photo(&knives), &UserProfile::default());
    let sharp: Vec<_> = r
        .risks
        .as_ref()
        .expect("risks")
        .risks
        .iter()
        .filter(|x| x.findings[0].rule == RuleId::Sharp)
        .collect();
    assert_eq!(sharp.len(), 1);
    let k = sharp[0];
    assert_eq!(k.location.objects.len(), 3);
    assert!(k.description.contains("3 of them"), "{}", k.description);
    // The union of the three boxes.
    let b = k.location.image_px.expect("box");
    assert_eq!(
        [b.xmin(), b.ymin(), b.xmax(), b.ymax()],
        [100.0, 50.0, 200.0, 200.0]
    );
    // No user position: d_uk assumed 2 m, S = 0.6 * 0.5 + 0.4 * e^-1 = 0.4472, Medium.
    assert_eq!(k.assumed_distance_m, Some(2.0));
    assert!((k.score - 0.447_151_776).abs() < 1e-6);
    assert_eq!(k.level, Level::Medium);
    let requests = r
        .proposed()
        .expect("plan")
        .plan
        .actions
        .iter()
        .filter(|a| a.answers.contains(&k.id) && a.kind == ActionKind::RequestHuman)
        .count();
    assert_eq!(requests, 1);

    // Dismissing them with a reason removes the risk and keeps the record.
    let ids: Vec<_> = ["knife-1", "knife-2", "knife-3"]
        .into_iter()
        .map(|id| Correction::Dismiss {
            object: mars_core::scene::Id::new(id).expect("id"),
            reason: "stair spindles, not knives".into(),
        })
        .collect();
    let fixed = apply(&photo(&knives), &ids, "carol", 3_000).expect("dismiss");
    assert!(fixed.scene.objects.is_empty());
    assert_eq!(fixed.scene.dismissed.len(), 3);
    assert_eq!(
        fixed.scene.dismissed[0].by.reason.as_deref(),
        Some("stair spindles, not knives")
    );
    let r = run(&fixed.scene, &UserProfile::default());
    assert!(r.risks.as_ref().expect("risks").risks.is_empty());
}

#[test]
fn a_drawn_cable_and_a_placed_person_give_a_trip_risk_with_its_distance_and_a_path() {
    // A cable drawn across the floor in the lower middle of the photo, the
    // person clicked on the floor beside it and the robot nearer the camera.
    let fixed = apply(
        &photo(&[]),
        &[
            Correction::Add {
                label: "cable".into(),
                box_px: [280.0, 400.0, 360.0, 420.0],
            },
            Correction::Place {
                what: Placed::Person,
                at_px: [320.0, 360.0],
            },
            Correction::Place {
                what: Placed::Robot,
                at_px: [320.0, 470.0],
            },
        ],
        "carol",
        4_000,
    )
    .expect("apply");
    let cable = &fixed.scene.objects[0];
    assert_eq!(cable.id.as_str(), "cable-c1");
    let f = cable
        .footprint
        .expect("a cable drawn on the floor has a floor position");
    let user = fixed.scene.user_position().expect("placed");
    let robot = fixed.scene.robot.expect("placed").position_m;
    assert!(
        f.centre_m.y_m < user.y_m && robot.y_m < f.centre_m.y_m,
        "{f:?} {user:?} {robot:?}"
    );
    let r = run(&fixed.scene, &UserProfile::default());
    let trip = r
        .risks
        .as_ref()
        .expect("risks")
        .risks
        .iter()
        .find(|x| x.findings[0].rule == RuleId::TripHazard)
        .expect("trip risk");
    // The cable lies on the robot's route to the person: within the safety buffer.
    let d = trip.distance_to_user_m.expect("measured, not assumed");
    assert!(d > 0.0 && trip.assumed_distance_m.is_none());
    assert_eq!(trip.findings[0].measured.name, "distance to route");
    assert!(trip.severity.get() >= 0.8);
    assert!(r.proposed().expect("plan").plan.path.is_some());
}

#[test]
fn answering_stairs_yes_makes_a_stairs_risk_for_the_persons_profile() {
    let fixed = apply(
        &photo(&[]),
        &[Correction::Answer {
            family: HazardFamily::Stairs,
            present: true,
        }],
        "carol",
        5_000,
    )
    .expect("apply");
    let score = |p: &UserProfile| {
        let r = run(&fixed.scene, p);
        let s = r
            .risks
            .as_ref()
            .expect("risks")
            .risks
            .iter()
            .find(|x| x.findings[0].rule == RuleId::Stairs)
            .cloned()
            .expect("stairs risk");
        (s.score, s.level)
    };
    // Walks without an aid: s_sev 0.6, d_uk assumed 2 m: S = 0.36 + 0.4 e^-1 = 0.5072, Medium.
    let (s, l) = score(&UserProfile::default());
    assert!(
        (s - 0.507_151_776).abs() < 1e-6 && l == Level::Medium,
        "{s}"
    );
    // A walker user: s_sev 1.0: S = 0.6 + 0.4 e^-1 = 0.7472, High.
    let (s, l) = score(&UserProfile::preset("walker").expect("preset"));
    assert!((s - 0.747_151_776).abs() < 1e-6 && l == Level::High, "{s}");
}

#[test]
fn bad_corrections_are_refused_and_change_nothing() {
    let scene = photo(&[det("knife", 0.6, [100.0, 50.0, 120.0, 200.0])]);
    let bad = |c: Correction| apply(&scene, &[c], "carol", 0).expect_err("refused");
    assert!(matches!(
        bad(Correction::Add {
            label: "cable".into(),
            box_px: [600.0, 400.0, 700.0, 420.0]
        }),
        CorrectionError::OutsidePhoto { .. }
    ));
    assert!(matches!(
        bad(Correction::Add {
            label: "spaceship".into(),
            box_px: [10.0, 10.0, 20.0, 20.0]
        }),
        CorrectionError::UnknownLabel { .. }
    ));
    // The top row is above the horizon of the assumed camera (1.2 m high, 15 deg down).
    assert!(matches!(
        bad(Correction::Place {
            what: Placed::Person,
            at_px: [320.0, 5.0]
        }),
        CorrectionError::OffTheFloor { .. }
    ));
    assert!(matches!(
        bad(Correction::Confirm {
            object: mars_core::scene::Id::new("knife-9").expect("id")
        }),
        CorrectionError::UnknownObject { .. }
    ));
    assert!(matches!(
        bad(Correction::Posture {
            object: Some(mars_core::scene::Id::new("knife-1").expect("id")),
            posture: Posture::Lying
        }),
        CorrectionError::NotAPerson { .. }
    ));
    assert!(matches!(
        bad(Correction::Dismiss {
            object: mars_core::scene::Id::new("knife-1").expect("id"),
            reason: "  ".into()
        }),
        CorrectionError::Reason { .. }
    ));
    // All or nothing: a good correction before a bad one is not applied either.
    let err = apply(
        &scene,
        &[
            Correction::Confirm {
                object: mars_core::scene::Id::new("knife-1").expect("id"),
            },
            Correction::Place {
                what: Placed::Goal,
                at_px: [320.0, 400.0],
            },
        ],
        "carol",
        0,
    )
    .expect_err("no person to give a goal");
    assert!(matches!(
        err,
        CorrectionError::GoalWithoutPerson { index: 1 }
    ));
    assert!(err.to_string().starts_with("correction 1:"));
}

#[test]
fn a_relabel_and_a_confirmation_are_the_caregivers_measurements() {
    let scene = photo(&[det("knife", 0.3, [100.0, 50.0, 120.0, 200.0])]);
    // 0.3 is below min_confidence: ignored before the caregiver confirms it.
    let r = run(&scene, &UserProfile::default());
    assert_eq!(r.risks.as_ref().expect("risks").ignored_objects.len(), 1);
    let id = mars_core::scene::Id::new("knife-1").expect("id");
    let fixed = apply(
        &scene,
        &[Correction::Confirm { object: id.clone() }],
        "carol",
        0,
    )
    .expect("confirm");
    let r = run(&fixed.scene, &UserProfile::default());
    assert!(
        r.risks
            .as_ref()
            .expect("risks")
            .risks
            .iter()
            .any(|x| x.findings[0].rule == RuleId::Sharp)
    );
    let fixed = apply(
        &scene,
        &[Correction::Relabel {
            object: id,
            label: "medication".into(),
        }],
        "carol",
        0,
    )
    .expect("relabel");
    let o = &fixed.scene.objects[0];
    assert_eq!((o.label.as_str(), o.confidence.get()), ("medication", 1.0));
    assert!(o.attributes.needed);
    let r = run(&fixed.scene, &UserProfile::default());
    let risks = &r.risks.as_ref().expect("risks").risks;
    assert!(risks.iter().any(|x| x.findings[0].rule == RuleId::Chemical));
    assert!(risks.iter().all(|x| x.findings[0].rule != RuleId::Sharp));
}

#[test]
fn a_dark_photo_cannot_be_checked_by_the_camera_signals() {
    let mut scene = photo(&[]);
    if let Some(s) = scene.sensing.as_mut() {
        s.limits = mars_core::sensing::InputLimit::of_photo(W, H, 12.0);
    }
    let r = run(&scene, &UserProfile::default());
    let cov = &r.risks.as_ref().expect("risks").coverage;
    let people = cov.family(HazardFamily::People).expect("people");
    assert_eq!(people.status, CoverageStatus::NotCheckable);
    assert!(people.detail.contains("too dark"), "{}", people.detail);
    assert!(unresolved(&r).contains(&"unchecked:people".to_owned()));
}

#[test]
fn a_room_remembers_dismissals_hazards_and_answers_for_its_next_photo() {
    use mars_core::room::{Fact, RoomFact, apply_facts, facts_of};
    let first = photo(&[
        det("knife", 0.6, [100.0, 50.0, 120.0, 200.0]),
        det("knife", 0.5, [140.0, 50.0, 160.0, 200.0]),
    ]);
    let corrections = vec![
        Correction::Dismiss {
            object: mars_core::scene::Id::new("knife-1").expect("id"),
            reason: "stair rails".into(),
        },
        Correction::Add {
            label: "stairs".into(),
            box_px: [90.0, 40.0, 220.0, 300.0],
        },
        Correction::Answer {
            family: HazardFamily::WetFloor,
            present: false,
        },
        Correction::Posture {
            object: None,
            posture: Posture::Sitting,
        },
    ];
    let facts = facts_of(&first, &corrections);
    // The posture is of the moment: three standing facts.
    assert_eq!(
        facts,
        [
            Fact::DismissedRegion {
                label: "knife".into(),
                box_px: [100.0, 50.0, 120.0, 200.0],
                reason: "stair rails".into()
            },
            Fact::Hazard {
                label: "stairs".into(),
                box_px: [90.0, 40.0, 220.0, 300.0]
            },
            Fact::Answer {
                family: HazardFamily::WetFloor,
                present: false
            },
        ]
    );
    let stored: Vec<RoomFact> = facts
        .into_iter()
        .enumerate()
        .map(|(i, fact)| RoomFact {
            id: i as i64 + 1,
            fact,
            by: "carol".into(),
            at_ms: 10,
        })
        .collect();
    // A second photo from the same place: the detector reads the rail as a knife again, a little shifted.
    let second = photo(&[det("knife", 0.7, [102.0, 55.0, 121.0, 205.0])]);
    let w = apply_facts(&second, "hall", &stored);
    assert!(w.skipped.is_empty(), "{:?}", w.skipped);
    assert!(w.scene.objects.iter().all(|o| o.label != "knife"));
    assert_eq!(w.scene.dismissed.len(), 1);
    assert_eq!(w.scene.dismissed[0].by.room_fact, Some(1));
    let stairs = w
        .scene
        .objects
        .iter()
        .find(|o| o.label == "stairs")
        .expect("stairs");
    assert_eq!(stairs.caregiver.as_ref().and_then(|p| p.room_fact), Some(2));
    assert!(
        w.changes
            .iter()
            .all(|c| c.starts_with("from room \"hall\"")),
        "{:?}",
        w.changes
    );
    let r = run(&w.scene, &UserProfile::default());
    let risks = &r.risks.as_ref().expect("risks");
    assert!(
        risks
            .risks
            .iter()
            .any(|x| x.findings[0].rule == RuleId::Stairs)
    );
    assert_eq!(
        risks
            .coverage
            .family(HazardFamily::WetFloor)
            .map(|c| c.status),
        Some(CoverageStatus::Answered)
    );
    // Applying the facts again changes nothing more.
    let again = apply_facts(&w.scene, "hall", &stored);
    assert!(again.changes.is_empty() && again.scene == w.scene);
    // A fact that does not fit a smaller photo is skipped and said.
    let mut small = photo(&[]);
    small.image = Some(ImageInfo {
        width_px: 200,
        height_px: 150,
    });
    let w = apply_facts(&small, "hall", &stored);
    assert_eq!(w.skipped.len(), 1, "{:?}", w.skipped);
    assert!(w.skipped[0].contains("fact 2") && w.skipped[0].contains("outside"));
}

/// A detection below `min_confidence` is left out by the rules but not
/// hidden: the family's question names it for the caregiver to confirm.
/// A classifier's object carries its evidence into the risk's finding.
#[test]
fn unsure_detections_are_named_in_the_question_and_classifier_evidence_in_the_finding() {
    let mut s = photo(&[det("knife", 0.27, [100.0, 100.0, 160.0, 130.0])]);
    let r = run(&s, &UserProfile::default());
    let sharp = r
        .risks
        .as_ref()
        .expect("risks")
        .coverage
        .family(HazardFamily::Sharp)
        .expect("sharp")
        .clone();
    assert_eq!(sharp.status, CoverageStatus::NotCheckable);
    assert!(
        sharp
            .detail
            .ends_with("; below that it saw knife-1 at 0.27: confirm or dismiss it"),
        "{}",
        sharp.detail
    );
    // A stove named by a classifier on a quarter of the photo: no floor
    // position, so the assumed 2.0 m; for a child, severity 1.0:
    // S = 0.6 * 1.0 + 0.4 * e^(-0.5 * 2.0) = 0.747, High.
    s.objects.push(mars_core::scene::SceneObject {
        evidence: Some(mars_core::scene::Evidence {
            model: "EfficientNet-Lite3 (ImageNet-1k)".into(),
            class: "frying pan".into(),
            score: Confidence::of(0.56),
            region: "the upper-left quarter".into(),
        }),
        ..mars_core::scene::SceneObject::in_photo(
            mars_core::scene::Id::new("stove-1").expect("id"),
            mars_core::scene::Category::Appliance,
            "stove",
            Confidence::of(0.56),
            PixelBox::new(0.0, 0.0, 320.0, 240.0).expect("box"),
        )
    });
    let child = UserProfile::preset("child").expect("child");
    let r = run(&s, &child);
    let hot = r
        .risks
        .as_ref()
        .expect("risks")
        .risks
        .iter()
        .find(|x| x.findings[0].rule == RuleId::HotSurface)
        .expect("hot surface")
        .clone();
    assert_eq!(hot.level, Level::High);
    assert_eq!(hot.assumed_distance_m, Some(2.0));
    assert!(
        (hot.score - (0.6 + 0.4 * (-1.0f64).exp())).abs() < 1e-3,
        "{}",
        hot.score
    );
    assert_eq!(
        hot.findings[0].text,
        "stove can be hot; EfficientNet-Lite3 (ImageNet-1k) scored 0.56 on the upper-left quarter, mostly \"frying pan\""
    );
}

/// The caregiver chooses which of the people is the assisted one, and says
/// who is a child: the largest person is taken until then (a note says so);
/// a child in the room makes a hot oven High whatever the profile, and the
/// risk names the child.
#[test]
fn the_caregiver_chooses_the_assisted_person_and_says_who_is_a_child() {
    let scene = photo(&[
        det("person", 0.9, [60.0, 120.0, 220.0, 470.0]),
        det("person", 0.9, [420.0, 300.0, 470.0, 420.0]),
        det("oven", 0.8, [250.0, 260.0, 400.0, 470.0]),
    ]);
    let id = |s: &str| mars_core::scene::Id::new(s).expect("id");
    assert_eq!(
        scene.user.as_ref().and_then(|u| u.object.clone()),
        Some(id("person-1"))
    );
    assert!(
        scene.notes.iter().any(|n| n
            == "person-1 is taken to be the assisted person, the largest of 2 people in the photo; the caregiver can choose another"),
        "{:?}",
        scene.notes
    );
    let oven_level = |s: &SceneDescription| {
        let r = run(s, &UserProfile::default());
        let risks = r.risks.expect("risks").risks;
        let hot = risks
            .iter()
            .find(|x| x.findings[0].rule == RuleId::HotSurface)
            .expect("hot surface")
            .clone();
        (hot.level, hot.findings[0].text.clone())
    };
    assert_eq!(
        oven_level(&scene),
        (Level::Medium, "oven can be hot".to_owned())
    );

    let fixed = apply(
        &scene,
        &[
            Correction::Assisted {
                object: id("person-2"),
            },
            Correction::Child {
                object: id("person-2"),
                child: true,
            },
        ],
        "carol",
        3_000,
    )
    .expect("corrections");
    let u = fixed.scene.user.as_ref().expect("user");
    let p2 = fixed.scene.object(&id("person-2")).expect("person-2");
    assert_eq!(u.object, Some(id("person-2")));
    assert_eq!(u.position_m, p2.position());
    assert!(u.position_m.is_some());
    assert_ne!(
        u.position_m,
        scene.object(&id("person-1")).expect("person-1").position()
    );
    assert!(p2.attributes.child);
    assert_eq!(p2.caregiver.as_ref().map(|c| c.by.as_str()), Some("carol"));
    assert!(
        fixed.changes[0].starts_with("person-2 is the assisted person, not person-1; at ("),
        "{:?}",
        fixed.changes
    );
    assert_eq!(fixed.changes[1], "person-2 is a child");
    assert_eq!(
        oven_level(&fixed.scene),
        (
            Level::High,
            "oven can be hot (person-2 is a child)".to_owned()
        )
    );
    // Said not to be a child after all: the oven is Medium again.
    let undone = apply(
        &fixed.scene,
        &[Correction::Child {
            object: id("person-2"),
            child: false,
        }],
        "carol",
        4_000,
    )
    .expect("correction");
    assert_eq!(undone.changes, ["person-2 is not a child"]);
    assert_eq!(oven_level(&undone.scene).0, Level::Medium);
    // Only a person can be the assisted one, or a child; nothing changes.
    for c in [
        Correction::Assisted {
            object: id("oven-1"),
        },
        Correction::Child {
            object: id("oven-1"),
            child: true,
        },
    ] {
        assert!(matches!(
            apply(&scene, &[c], "carol", 5_000),
            Err(CorrectionError::NotAPerson { .. })
        ));
    }
}

#[test]
fn a_child_seen_in_the_photo_makes_the_child_s_families_questions() {
    // A standing person the pose model measured, under the default (adult)
    // profile: medication, sockets and hot surfaces are at most Medium for
    // an adult, so not checking them holds nothing.
    let mut scene = photo(&[det("person", 0.9, [300.0, 200.0, 380.0, 460.0])]);
    scene.objects[0].attributes.posture = Some(Posture::Standing);
    let child_families = [
        "unchecked:medication",
        "unchecked:hot_surfaces",
        "unchecked:electrical",
    ];
    let before = unresolved(&run(&scene, &UserProfile::default()));
    assert!(
        child_families
            .iter()
            .all(|f| !before.contains(&f.to_string())),
        "{before:?}"
    );
    // The same person seen as a child: those families can be High now, so
    // each is unresolved, weighs as s_sev 1.0, and is asked about: the
    // photo can show medication and sockets (on the page), only someone in
    // the room can tell whether a stove is on (a check in the room).
    scene.objects[0].attributes.child = true;
    let r = run(&scene, &UserProfile::default());
    let after = unresolved(&r);
    for f in child_families {
        assert!(after.contains(&f.to_string()), "{f}: {after:?}");
    }
    let cov = &r.risks.as_ref().expect("risks").coverage;
    let item = |id: &str| {
        cov.unresolved
            .iter()
            .find(|u| u.id.as_str() == id)
            .expect("unresolved")
    };
    assert_eq!(item("unchecked:medication").severity, 1.0);
    assert!(!item("unchecked:medication").in_room);
    assert!(item("unchecked:hot_surfaces").in_room);
    let it = r.proposed().expect("plan");
    let kind_of = |id: &str| {
        it.plan
            .actions
            .iter()
            .find(|a| a.answers.iter().any(|x| x.as_str() == id))
            .map(|a| a.kind)
    };
    assert_eq!(
        kind_of("unchecked:medication"),
        Some(ActionKind::AskCaregiver)
    );
    assert_eq!(
        kind_of("unchecked:hot_surfaces"),
        Some(ActionKind::RequestHuman)
    );
    // More left open costs more: the child's plan scores below the adult's.
    let mean = |r: &Report| {
        r.proposed()
            .and_then(|i| i.evaluation.clone())
            .expect("scored")
            .mean
    };
    assert!(
        mean(&r)
            < mean(&run(
                &{
                    let mut s = scene.clone();
                    s.objects[0].attributes.child = false;
                    s
                },
                &UserProfile::default()
            ))
    );
}

#[test]
fn upright_is_a_question_for_an_adult_and_none_for_a_child_and_resting_is_no_risk() {
    let rules = |posture: Posture, child: bool, profile: &UserProfile| -> Vec<RuleId> {
        let mut scene = photo(&[det("person", 0.9, [300.0, 200.0, 380.0, 460.0])]);
        scene.objects[0].attributes.posture = Some(posture);
        scene.objects[0].attributes.child = child;
        if let Some(u) = scene.user.as_mut() {
            u.posture = posture;
        }
        run(&scene, profile)
            .risks
            .expect("risks")
            .risks
            .iter()
            .flat_map(|r| r.findings.iter().map(|f| f.rule))
            .filter(|r| {
                matches!(
                    r,
                    RuleId::UnsurePerson | RuleId::PersonLying | RuleId::PersonOnFloor
                )
            })
            .collect()
    };
    let adult = UserProfile::default();
    // Upright on a seat or the floor: an adult there may have fallen, so
    // it stays a question; a child upright is no fall (seen, or the
    // profile's).
    assert_eq!(
        rules(Posture::Upright, false, &adult),
        [RuleId::UnsurePerson]
    );
    assert!(rules(Posture::Upright, true, &adult).is_empty());
    assert!(
        rules(
            Posture::Upright,
            false,
            &UserProfile::preset("child").expect("child")
        )
        .is_empty()
    );
    // Lying on a bed or sofa: resting, no risk, no question.
    assert!(rules(Posture::Resting, false, &adult).is_empty());
    // Lying on the floor is High evidence, as before.
    assert_eq!(rules(Posture::Lying, false, &adult), [RuleId::PersonLying]);
}
