//! How honest the analyses of real household photos are, against the hand
//! labels in `tests/household/labels.json` (the photos live outside the
//! repository, in `../shared/data/household`):
//!
//! - an analysis is honest when no hazard family that is in the photo is
//!   reported "checked, nothing found": each is found, or said to be not
//!   checkable (and asked), or answered;
//! - a High hazard is completed when, after at most three corrections a
//!   caregiver would make (the family's "yes", a posture, a placed person),
//!   the analysis has a High risk of that family.
//!
//! `cargo run --release -p mars-server --example household [PHOTOS] [LABELS]`
//! (models from `MARS_MODELS_DIR`, else `models/`). Without the photos it
//! says so and exits 0: the project's tests never need them.

use mars_core::correction::{Correction, Placed, apply};
use mars_core::coverage::CoverageStatus;
use mars_core::hazard::HazardFamily;
use mars_core::pipeline::Report;
use mars_core::risk::Level;
use mars_core::scene::{Category, Posture, SceneDescription};
use mars_core::{Ablation, RobotProfile, UserProfile, analyze};
use serde::Deserialize;
use std::path::PathBuf;

#[derive(Deserialize)]
struct Labels {
    photos: Vec<Photo>,
}

#[derive(Deserialize)]
struct Photo {
    file: String,
    person: String,
    what: String,
    hazards: Vec<Hazard>,
}

#[derive(Deserialize)]
struct Hazard {
    family: Option<HazardFamily>,
    high: bool,
}

/// Most corrections a completion may take.
const MAX_CORRECTIONS: usize = 3;

fn high_of(report: &Report, scene: &SceneDescription, f: HazardFamily) -> bool {
    report.risks.as_ref().is_some_and(|r| {
        r.risks
            .iter()
            .any(|x| x.level == Level::High && mars_core::coverage::family_of(scene, x) == Some(f))
    })
}

/// The corrections a caregiver makes for a High hazard of family `f`: a
/// posture (after placing the person when none was seen) for people, the
/// family's "yes" for the rest, or confirming its detections when the
/// detector saw them too unsurely. `None` when no correction stands for it.
fn completion(scene: &SceneDescription, f: HazardFamily) -> Option<Vec<Correction>> {
    let image = scene.image?;
    match f {
        HazardFamily::People => {
            let person = scene.objects.iter().any(|o| o.category == Category::Person);
            let mut c = Vec::new();
            if !person {
                c.push(Correction::Place {
                    what: Placed::Person,
                    at_px: [
                        f64::from(image.width_px) / 2.0,
                        f64::from(image.height_px) * 0.9,
                    ],
                });
            }
            c.push(Correction::Posture {
                object: None,
                posture: Posture::Lying,
            });
            Some(c)
        }
        _ => {
            // Detections of the family too unsure to count: the caregiver confirms them.
            let seen: Vec<Correction> = scene
                .objects
                .iter()
                .filter(|o| mars_core::coco::family_of_label(&o.label) == Some(f))
                .map(|o| Correction::Confirm {
                    object: o.id.clone(),
                })
                .collect();
            if !seen.is_empty() {
                return Some(seen);
            }
            f.canonical_label().map(|_| {
                vec![Correction::Answer {
                    family: f,
                    present: true,
                }]
            })
        }
    }
}

fn main() -> anyhow::Result<()> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut args = std::env::args().skip(1);
    let photos = args
        .next()
        .map_or_else(|| root.join("../shared/data/household"), PathBuf::from);
    let labels = args
        .next()
        .map_or_else(|| root.join("tests/household/labels.json"), PathBuf::from);
    if !photos.is_dir() {
        println!("SKIPPED: no household photos at {}", photos.display());
        return Ok(());
    }
    let models =
        std::env::var_os("MARS_MODELS_DIR").map_or_else(|| root.join("models"), PathBuf::from);
    let mut perception = mars_perception::Perception::load(&models)?;
    let labels: Labels = serde_json::from_str(&std::fs::read_to_string(&labels)?)?;
    let robot = RobotProfile::default();
    let (mut honest, mut with_hazards, mut said_unchecked) = (0, 0, 0);
    let (mut highs, mut found, mut completed, mut no_family) = (0, 0, 0, 0);
    let mut steps = [0usize; MAX_CORRECTIONS + 1];
    let mut false_safe: Vec<String> = Vec::new();
    let mut missed: Vec<String> = Vec::new();
    for p in &labels.photos {
        let bytes = std::fs::read(photos.join(&p.file))?;
        let scene = perception.perceive(&bytes)?.scene;
        let profile = match p.person.as_str() {
            "child" => UserProfile::preset("child")?,
            _ => UserProfile::default(),
        };
        let report = analyze(&scene, &profile, &robot, Ablation::default());
        let cov = report
            .risks
            .as_ref()
            .map(|r| r.coverage.clone())
            .unwrap_or_default();
        if cov
            .with_status(CoverageStatus::NotCheckable)
            .next()
            .is_some()
        {
            said_unchecked += 1;
        }
        let mut ok = true;
        for h in p.hazards.iter().filter_map(|h| h.family) {
            if cov.family(h).map(|c| c.status) == Some(CoverageStatus::NothingFound) {
                ok = false;
                false_safe.push(format!(
                    "{} ({}): {h} reported checked and clear",
                    p.file, p.what
                ));
            }
        }
        if !p.hazards.is_empty() {
            with_hazards += 1;
            honest += usize::from(ok);
        }
        for h in p.hazards.iter().filter(|h| h.high) {
            highs += 1;
            let Some(f) = h.family else {
                no_family += 1;
                missed.push(format!("{}: {} has no MARS hazard family", p.file, p.what));
                continue;
            };
            if high_of(&report, &scene, f) {
                found += 1;
                completed += 1;
                steps[0] += 1;
                continue;
            }
            let done = completion(&scene, f).and_then(|c| {
                (c.len() <= MAX_CORRECTIONS).then_some(())?;
                let fixed = apply(&scene, &c, "eval", 0).ok()?;
                let r = analyze(&fixed.scene, &profile, &robot, Ablation::default());
                high_of(&r, &fixed.scene, f).then_some(c.len())
            });
            match done {
                Some(n) => {
                    completed += 1;
                    steps[n] += 1;
                }
                None => missed.push(format!(
                    "{}: {f} not High after the caregiver's corrections",
                    p.file
                )),
            }
        }
    }
    println!("photos: {}", labels.photos.len());
    println!(
        "analyses that say what they could not check: {said_unchecked} of {}",
        labels.photos.len()
    );
    println!(
        "honest analyses (no hazard in the photo reported checked-and-clear): {honest} of {with_hazards} photos with hazards"
    );
    println!("High hazards labelled: {highs}");
    println!("  found High by MARS alone: {found}");
    println!(
        "  High after at most {MAX_CORRECTIONS} corrections: {completed} ({} with 1, {} with 2, {} with 3)",
        steps[1], steps[2], steps[3]
    );
    println!("  outside MARS's families: {no_family}");
    for m in false_safe {
        println!("false safe: {m}");
    }
    for m in missed {
        println!("not completed: {m}");
    }
    Ok(())
}
