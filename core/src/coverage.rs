//! Coverage (SPEC 4a): for every hazard family, what an analysis checked,
//! with which signal, what it found, and what it could not check from this
//! input. What was not seen is never reported as safe: an unchecked family
//! that can be High, and a person whose state is unknown, are unresolved
//! items that keep a plan from being accepted until a person answers them.

use crate::correction::Provenance;
use crate::hazard::HazardFamily;
use crate::measure::MeasureSource;
use crate::profile::UserProfile;
use crate::risk::{Risk, RiskId, RuleId};
use crate::scene::{SceneDescription, SceneObject};
use serde::{Deserialize, Serialize};

/// What kind of signal perception looked with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SignalKind {
    /// An object detector (COCO classes).
    ObjectDetector,
    /// A model that tells lying people from upright ones.
    FallDetector,
    /// The fire-colour rule (flames, not smoke).
    FireColour,
    /// A depth map: floor, passages, heights.
    Depth,
    /// An image encoder (room type only).
    ImageEncoder,
    /// A multimodal language model looking at the photo.
    LanguageModel,
}

impl SignalKind {
    /// The families this kind of signal can check, each with the limit of
    /// what it sees when it sees only part of the family.
    pub fn checks(self) -> &'static [(HazardFamily, Option<&'static str>)] {
        use HazardFamily as F;
        match self {
            SignalKind::ObjectDetector => &[
                (F::People, Some("people, not their posture")),
                (F::Sharp, Some("knives and scissors")),
                (F::HotSurfaces, Some("ovens, microwaves and toasters")),
                (F::ChildrenPets, Some("cats and dogs")),
            ],
            SignalKind::FallDetector => &[(F::People, Some("lying or upright"))],
            SignalKind::FireColour => &[(F::Fire, Some("visible flames, not smoke"))],
            SignalKind::Depth => &[
                (F::Passages, None),
                (F::Clutter, Some("objects standing on the floor")),
                (F::OutOfReach, None),
            ],
            SignalKind::ImageEncoder => &[],
            SignalKind::LanguageModel => &[
                (F::People, None),
                (F::Fire, None),
                (F::Stairs, None),
                (F::Clutter, None),
                (F::Cables, None),
                (F::WetFloor, None),
                (F::Sharp, None),
                (F::Medication, None),
                (F::HotSurfaces, None),
                (F::Electrical, None),
                (F::ChildrenPets, None),
            ],
        }
    }
}

/// One signal perception used.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Signal {
    /// Its kind.
    pub kind: SignalKind,
    /// Its name, e.g. `yolov3-tiny (COCO-80)`.
    pub name: String,
}

/// Something about the photo that keeps the camera signals from checking anything.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum InputLimit {
    /// Mean brightness below [`DARK_LUMA`], of 255.
    TooDark {
        /// The photo's mean luma, 0..255.
        mean_luma: f64,
    },
    /// Shorter side below [`SMALL_SIDE_PX`], pixels.
    TooSmall {
        /// The shorter side, pixels.
        short_side_px: u32,
    },
}

/// A photo darker than this mean luma (of 255) is too dark to check.
pub const DARK_LUMA: f64 = 35.0;
/// A photo whose shorter side is below this is too small to check, pixels.
pub const SMALL_SIDE_PX: u32 = 160;

impl InputLimit {
    /// The limits of a photo with this size and mean luma.
    pub fn of_photo(width_px: u32, height_px: u32, mean_luma: f64) -> Vec<InputLimit> {
        let mut out = Vec::new();
        if mean_luma < DARK_LUMA {
            out.push(InputLimit::TooDark { mean_luma });
        }
        let short = width_px.min(height_px);
        if short < SMALL_SIDE_PX {
            out.push(InputLimit::TooSmall {
                short_side_px: short,
            });
        }
        out
    }

    /// In words.
    pub fn text(&self) -> String {
        match self {
            InputLimit::TooDark { mean_luma } => format!(
                "the photo is too dark (mean brightness {mean_luma:.0} of 255, below {DARK_LUMA:.0})"
            ),
            InputLimit::TooSmall { short_side_px } => format!(
                "the photo is too small ({short_side_px} px on its shorter side, below {SMALL_SIDE_PX})"
            ),
        }
    }
}

/// What perception looked with, recorded in the scene.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Sensing {
    /// Every signal that ran.
    pub signals: Vec<Signal>,
    /// What about the photo limits them.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub limits: Vec<InputLimit>,
}

impl Sensing {
    /// Adds a signal.
    pub fn with(mut self, kind: SignalKind, name: impl Into<String>) -> Self {
        self.signals.push(Signal {
            kind,
            name: name.into(),
        });
        self
    }
}

/// How far a family was checked.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CoverageStatus {
    /// Checked, and nothing was found (at the stated confidence).
    NothingFound,
    /// Checked, and risks were found.
    Found,
    /// Not checkable from this input.
    NotCheckable,
    /// Answered by the caregiver.
    Answered,
}

/// One family's coverage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FamilyCoverage {
    /// The family.
    pub family: HazardFamily,
    /// How far it was checked.
    pub status: CoverageStatus,
    /// The signal behind the status, or why it could not be checked, in words.
    pub detail: String,
    /// For `found`, the highest confidence among the members; for
    /// `nothing_found`, the confidence a detection needed to count.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub confidence: Option<f64>,
    /// The risks of this family.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub risks: Vec<RiskId>,
    /// Whether a hazard of this family can be High for this person.
    pub can_be_high: bool,
    /// The question the dashboard asks when it is not checked.
    pub question: String,
    /// The caregiver's answer: whether the hazard is there, with who and when.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub answer: Option<(bool, Provenance)>,
}

/// Something the plan rests on that nobody has checked.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Unresolved {
    /// The id a `request_human` check answers: `unchecked:FAMILY` for a
    /// family, the risk's id for an unsure person.
    pub id: RiskId,
    /// Its family.
    pub family: HazardFamily,
    /// What a person should look at, in words.
    pub text: String,
}

/// An analysis's coverage: every family, and what is unresolved.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Coverage {
    /// One entry per family, in [`HazardFamily::ALL`] order.
    pub families: Vec<FamilyCoverage>,
    /// Unchecked families that can be High, and unsure people.
    pub unresolved: Vec<Unresolved>,
}

impl Coverage {
    /// The entry of a family.
    pub fn family(&self, f: HazardFamily) -> Option<&FamilyCoverage> {
        self.families.iter().find(|c| c.family == f)
    }

    /// Families with this status.
    pub fn with_status(&self, s: CoverageStatus) -> impl Iterator<Item = &FamilyCoverage> {
        self.families.iter().filter(move |c| c.status == s)
    }
}

/// The id of the check that answers an unchecked family.
pub fn unchecked_id(f: HazardFamily) -> RiskId {
    RiskId::from_text(format!("unchecked:{}", f.slug()))
}

fn not_checkable_reason(f: HazardFamily) -> &'static str {
    match f {
        HazardFamily::People => "no person detector ran",
        HazardFamily::Fire => "no fire model ran",
        HazardFamily::Stairs => "no model here recognises stairs",
        HazardFamily::Passages => "no depth map: passage widths cannot be measured from one photo",
        HazardFamily::Clutter => {
            "no depth map and no model for small things on the floor (toys, shoes, rugs)"
        }
        HazardFamily::Cables => "no model here recognises cables",
        HazardFamily::WetFloor => "no model here recognises wet floors or spills",
        HazardFamily::Sharp => "no object detector ran",
        HazardFamily::Medication => "no model here recognises medication or cleaning products",
        HazardFamily::HotSurfaces => "no object detector ran",
        HazardFamily::Electrical => "no model here recognises sockets or power strips",
        HazardFamily::OutOfReach => {
            "no depth map: how high shelves and objects are is not measured"
        }
        HazardFamily::ChildrenPets => "no object detector ran",
    }
}

/// The family of a risk, from its strongest finding and its objects.
pub fn family_of(scene: &SceneDescription, r: &Risk) -> Option<HazardFamily> {
    let objects: Vec<&SceneObject> = r
        .location
        .objects
        .iter()
        .filter_map(|id| scene.object(id))
        .collect();
    r.findings
        .iter()
        .find_map(|f| HazardFamily::of_rule(f.rule, &objects))
}

/// What the analysis of `scene` checked, given its risks (`None` when risk
/// assessment was off, so nothing was checked).
pub fn assess(scene: &SceneDescription, risks: Option<&[Risk]>, profile: &UserProfile) -> Coverage {
    let min_conf = profile.thresholds.min_confidence.get();
    let mut families = Vec::new();
    let mut unresolved = Vec::new();
    for f in HazardFamily::ALL {
        let found: Vec<&Risk> = risks
            .unwrap_or_default()
            .iter()
            .filter(|r| family_of(scene, r) == Some(f))
            .collect();
        let member_conf = found
            .iter()
            .flat_map(|r| r.location.objects.iter())
            .filter_map(|id| scene.object(id))
            .map(|o| o.confidence.get())
            .reduce(f64::max);
        let answer = scene.answers.iter().rev().find(|a| a.family == f);
        let (status, detail, confidence) = if let Some(a) = answer {
            (
                CoverageStatus::Answered,
                format!(
                    "{} by {} ({})",
                    if a.present {
                        "reported present"
                    } else {
                        "reported absent"
                    },
                    a.by.by,
                    a.by.source
                ),
                None,
            )
        } else if !found.is_empty() {
            (
                CoverageStatus::Found,
                found_detail(scene, &found),
                member_conf,
            )
        } else if risks.is_none() {
            (
                CoverageStatus::NotCheckable,
                "risk assessment was switched off".into(),
                None,
            )
        } else if f == HazardFamily::Passages
            && scene
                .passages
                .iter()
                .any(|p| p.width_m.source == MeasureSource::Given)
        {
            (
                CoverageStatus::NothingFound,
                format!(
                    "{} passage width(s) given or measured by a person: none narrow or blocked",
                    scene
                        .passages
                        .iter()
                        .filter(|p| p.width_m.source == MeasureSource::Given)
                        .count()
                ),
                None,
            )
        } else {
            match &scene.sensing {
                None => (
                    CoverageStatus::NothingFound,
                    "the scene description (written by a person or a system that stands for it)"
                        .into(),
                    None,
                ),
                Some(sensing) => checked_by(sensing, f, min_conf),
            }
        };
        let can_be_high = f.can_be_high(profile);
        if status == CoverageStatus::NotCheckable && can_be_high {
            unresolved.push(Unresolved {
                id: unchecked_id(f),
                family: f,
                text: format!(
                    "MARS could not check {f} ({detail}). Please look: {}",
                    f.question()
                ),
            });
        }
        for r in &found {
            if r.findings.iter().any(|x| x.rule == RuleId::UnsurePerson) {
                unresolved.push(Unresolved {
                    id: r.id.clone(),
                    family: f,
                    text: r.description.clone(),
                });
            }
        }
        families.push(FamilyCoverage {
            family: f,
            status,
            detail,
            confidence,
            risks: found.iter().map(|r| r.id.clone()).collect(),
            can_be_high,
            question: f.question().into(),
            answer: answer.map(|a| (a.present, a.by.clone())),
        });
    }
    Coverage {
        families,
        unresolved,
    }
}

fn found_detail(scene: &SceneDescription, found: &[&Risk]) -> String {
    let by_caregiver = found.iter().any(|r| {
        r.location
            .objects
            .iter()
            .filter_map(|id| scene.object(id))
            .any(|o| o.caregiver.is_some())
    });
    let n = found.len();
    format!(
        "{n} risk{} found{}",
        if n == 1 { "" } else { "s" },
        if by_caregiver {
            ", marked by the caregiver"
        } else {
            ""
        }
    )
}

fn checked_by(
    sensing: &Sensing,
    f: HazardFamily,
    min_conf: f64,
) -> (CoverageStatus, String, Option<f64>) {
    let by: Vec<String> = sensing
        .signals
        .iter()
        .filter_map(|s| {
            let (_, scope) = s.kind.checks().iter().find(|(g, _)| *g == f)?;
            Some(match scope {
                Some(only) => format!("{} ({only})", s.name),
                None => s.name.clone(),
            })
        })
        .collect();
    if by.is_empty() {
        return (
            CoverageStatus::NotCheckable,
            not_checkable_reason(f).into(),
            None,
        );
    }
    let camera_only = sensing
        .signals
        .iter()
        .filter(|s| s.kind.checks().iter().any(|(g, _)| *g == f))
        .all(|s| s.kind != SignalKind::Depth);
    if camera_only && let Some(limit) = sensing.limits.first() {
        return (CoverageStatus::NotCheckable, limit.text(), None);
    }
    (
        CoverageStatus::NothingFound,
        format!(
            "nothing found by {} at confidence {min_conf:.2} or more",
            by.join(" and ")
        ),
        Some(min_conf),
    )
}
