//! A regression floor under `mars-lab eval-perception`: the default signals on
//! the labelled shared photos (household, robot frames) and the photos of
//! people in the repository, both halves. No labelled hazard is said clear,
//! no more ordinary photos get a High risk than the figures in
//! docs/perception.md (none on the shared sets), and High found, and High
//! found or handed to a person, are no lower. The labels' counts are held
//! too, so a change of labels is a change of this floor, made on purpose.

use mars_lab::eval::{Figures, Half, figures_per_half, found_all, read_labels};

/// One half's floor: photos, labelled High, at least found High, at least
/// found High or handed to a person, ordinary photos, and at most this
/// many of them given a High risk.
struct Floor {
    half: Half,
    photos: usize,
    high: usize,
    found: usize,
    found_or_handed: usize,
    ordinary: usize,
    ordinary_high: usize,
}

const HOUSEHOLD: [Floor; 2] = [
    Floor {
        half: Half::Tuning,
        photos: 30,
        high: 17,
        found: 8,
        found_or_handed: 16,
        ordinary: 13,
        ordinary_high: 0,
    },
    Floor {
        half: Half::Reporting,
        photos: 30,
        high: 19,
        found: 7,
        found_or_handed: 19,
        ordinary: 14,
        ordinary_high: 0,
    },
];

const ROBOT_FRAMES: [Floor; 2] = [
    Floor {
        half: Half::Tuning,
        photos: 9,
        high: 0,
        found: 0,
        found_or_handed: 0,
        ordinary: 9,
        ordinary_high: 0,
    },
    Floor {
        half: Half::Reporting,
        photos: 9,
        high: 1,
        found: 0,
        found_or_handed: 1,
        ordinary: 8,
        ordinary_high: 0,
    },
];

/// Two Highs on ordinary photos in each half. Tuning: a woman standing in
/// a tilted black-and-white photo, posed lying, and a woman reclining with
/// her feet up on a sofa no detector saw, said on the floor. Reporting: a
/// man with his feet up on a sofa no detector saw, said on the floor, and
/// two men sitting on grass (an adult down on the ground is High).
const PEOPLE: [Floor; 2] = [
    Floor {
        half: Half::Tuning,
        photos: 54,
        high: 33,
        found: 24,
        found_or_handed: 33,
        ordinary: 22,
        ordinary_high: 2,
    },
    Floor {
        half: Half::Reporting,
        photos: 48,
        high: 28,
        found: 21,
        found_or_handed: 28,
        ordinary: 21,
        ordinary_high: 2,
    },
];

/// Whether `got` holds `floor`; the reasons it does not.
fn below(set: &str, floor: &Floor, got: &Figures) -> Vec<String> {
    let mut out = Vec::new();
    let mut check = |ok: bool, what: String| {
        if !ok {
            out.push(format!("{set}, {:?} half: {what}", floor.half));
        }
    };
    check(
        (got.photos, got.high, got.ordinary) == (floor.photos, floor.high, floor.ordinary),
        format!(
            "labels changed: {} photos, {} High, {} ordinary (the floor has {}, {}, {})",
            got.photos, got.high, got.ordinary, floor.photos, floor.high, floor.ordinary
        ),
    );
    check(
        got.said_clear == 0,
        format!("{} labelled hazards said clear", got.said_clear),
    );
    check(
        got.ordinary_high <= floor.ordinary_high,
        format!(
            "a High risk on {} of {} ordinary photos, above {}",
            got.ordinary_high, got.ordinary, floor.ordinary_high
        ),
    );
    check(
        got.high_found >= floor.found,
        format!(
            "High found on {} of {}, below {}",
            got.high_found, got.high, floor.found
        ),
    );
    check(
        got.high_found + got.high_handed >= floor.found_or_handed,
        format!(
            "High found or handed on {} of {}, below {}",
            got.high_found + got.high_handed,
            got.high,
            floor.found_or_handed
        ),
    );
    out
}

/// The reasons the photos of `labels` in `photos` are below `floors`.
fn hold(
    analyzer: &mars_server::analyzer::Analyzer,
    set: &str,
    labels: &std::path::Path,
    photos: &std::path::Path,
    floors: &[Floor; 2],
) -> Vec<String> {
    let labels = read_labels(labels).expect("labels");
    let all = found_all(analyzer, &labels, photos).expect("every photo analysed");
    let mut out = Vec::new();
    for ((half, got), floor) in figures_per_half(&all).iter().zip(floors) {
        assert_eq!(*half, floor.half);
        eprintln!("{set}, {half:?} half: {got:?}");
        out.extend(below(set, floor, got));
    }
    out
}

#[test]
fn the_default_signals_hold_the_floor_on_both_halves_of_the_labelled_photos() {
    let Some(analyzer) = crate::caregiver_api::shared_perception() else {
        return;
    };
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut failures = Vec::new();
    for (set, labels, floors) in [
        ("household", "tests/household/labels.json", &HOUSEHOLD),
        (
            "hazards-robots",
            "tests/hazards-robots/labels.json",
            &ROBOT_FRAMES,
        ),
    ] {
        let Some(photos) = crate::skip::shared_set(set) else {
            continue;
        };
        failures.extend(hold(&analyzer, set, &root.join(labels), &photos, floors));
    }
    failures.extend(hold(
        &analyzer,
        "people",
        &root.join("tests/people/labels.json"),
        &root.join("tests/people/photos"),
        &PEOPLE,
    ));
    assert!(failures.is_empty(), "{failures:#?}");
}

/// The floor check itself: each figure below its floor is named.
#[test]
fn each_figure_below_the_floor_is_named() {
    let floor = &HOUSEHOLD[1];
    let held = Figures {
        photos: 30,
        high: 19,
        high_found: 7,
        high_handed: 12,
        said_clear: 0,
        ordinary: 14,
        ordinary_high: 0,
    };
    assert!(below("household", floor, &held).is_empty());
    let worse = Figures {
        high_found: 6,
        high_handed: 12,
        said_clear: 1,
        ordinary_high: 1,
        ..held
    };
    let why = below("household", floor, &worse);
    assert_eq!(why.len(), 4, "{why:#?}");
    assert!(why[0].contains("1 labelled hazards said clear"), "{why:?}");
    assert!(
        why[1].contains("High risk on 1 of 14 ordinary photos, above 0"),
        "{why:?}"
    );
    assert!(why[2].contains("High found on 6 of 19, below 7"), "{why:?}");
    assert!(
        why[3].contains("found or handed on 18 of 19, below 19"),
        "{why:?}"
    );
    let relabelled = Figures { high: 20, ..held };
    assert!(below("household", floor, &relabelled)[0].contains("labels changed"));
}
