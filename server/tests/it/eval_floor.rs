//! A regression floor under `mars-lab eval-perception`: the default signals on
//! the labelled shared photos (household, robot frames), both halves. No
//! labelled hazard is said clear, no ordinary photo gets a High risk, and
//! High found, and High found or handed to a person, are no lower than the
//! figures in docs/perception.md. The labels' counts are held too, so a
//! change of labels is a change of this floor, made on purpose.

use mars_lab::eval::{Figures, Half, figures_per_half, found_all, read_labels};

/// One half's floor: photos, labelled High, at least found High, at least
/// found High or handed to a person, ordinary photos.
struct Floor {
    half: Half,
    photos: usize,
    high: usize,
    found: usize,
    found_or_handed: usize,
    ordinary: usize,
}

const HOUSEHOLD: [Floor; 2] = [
    Floor {
        half: Half::Tuning,
        photos: 30,
        high: 17,
        found: 8,
        found_or_handed: 16,
        ordinary: 13,
    },
    Floor {
        half: Half::Reporting,
        photos: 30,
        high: 19,
        found: 7,
        found_or_handed: 19,
        ordinary: 14,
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
    },
    Floor {
        half: Half::Reporting,
        photos: 9,
        high: 1,
        found: 0,
        found_or_handed: 1,
        ordinary: 8,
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
        got.ordinary_high == 0,
        format!(
            "a High risk on {} of {} ordinary photos",
            got.ordinary_high, got.ordinary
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
            return;
        };
        let labels = read_labels(&root.join(labels)).expect("labels");
        let all = found_all(&analyzer, &labels, &photos).expect("every photo analysed");
        for ((half, got), floor) in figures_per_half(&all).iter().zip(floors) {
            assert_eq!(*half, floor.half);
            eprintln!("{set}, {half:?} half: {got:?}");
            failures.extend(below(set, floor, got));
        }
    }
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
    assert!(why[1].contains("High risk on 1 of 14"), "{why:?}");
    assert!(why[2].contains("High found on 6 of 19, below 7"), "{why:?}");
    assert!(
        why[3].contains("found or handed on 18 of 19, below 19"),
        "{why:?}"
    );
    let relabelled = Figures { high: 20, ..held };
    assert!(below("household", floor, &relabelled)[0].contains("labels changed"));
}
