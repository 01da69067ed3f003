//! What perception looked with, recorded in the scene: the signals that ran
//! (each kind with the hazard families it can check and whether its seeing
//! nothing counts as evidence), and what about the photo limits them.

use crate::hazard::HazardFamily;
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
    /// An image classifier run on parts of the photo (ImageNet classes
    /// mapped to hazard labels).
    Classifier,
    /// A pose model on each person: posture from the joints.
    Pose,
    /// A detector of household things COCO has no class for (footwear,
    /// boxes, bottles).
    HouseholdDetector,
}

/// What one kind of signal can say about one family.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Check {
    /// The family.
    pub family: HazardFamily,
    /// The part of the family it sees, when it sees only part.
    pub scope: Option<&'static str>,
    /// Whether its seeing nothing is evidence of absence. Only a signal
    /// whose misses on this family were measured to be rare earns it; the
    /// built-in detector and colour rule did not (on the 60 labelled
    /// household photos, YOLOv3-tiny's "nothing" was wrong for a family in
    /// the photo on 25 of 53: lying people, knives, scissors, smoke), so
    /// their "nothing" is "not confirmed", never "checked and clear".
    pub conclusive: bool,
}

const fn check(family: HazardFamily, scope: Option<&'static str>, conclusive: bool) -> Check {
    Check {
        family,
        scope,
        conclusive,
    }
}

const OBJECT_DETECTOR_CHECKS: &[Check] = &[
    check(
        HazardFamily::People,
        Some("people; it misses many lying on the floor"),
        false,
    ),
    check(
        HazardFamily::Sharp,
        Some("knives and scissors; it misses small ones"),
        false,
    ),
    check(
        HazardFamily::HotSurfaces,
        Some("ovens, microwaves and toasters"),
        false,
    ),
    check(HazardFamily::ChildrenPets, Some("cats and dogs"), false),
];
const FALL_DETECTOR_CHECKS: &[Check] =
    &[check(HazardFamily::People, Some("lying or upright"), false)];
const FIRE_COLOUR_CHECKS: &[Check] = &[check(
    HazardFamily::Fire,
    Some("visible flames, not smoke"),
    false,
)];
const DEPTH_CHECKS: &[Check] = &[
    check(HazardFamily::Passages, None, true),
    check(
        HazardFamily::Clutter,
        Some("objects standing on the floor"),
        false,
    ),
    check(HazardFamily::OutOfReach, None, true),
];
const IMAGE_ENCODER_CHECKS: &[Check] = &[];
const HOUSEHOLD_DETECTOR_CHECKS: &[Check] = &[check(
    HazardFamily::Clutter,
    Some("shoes and boxes on the floor; it misses clothes, toys and small things"),
    false,
)];
const POSE_CHECKS: &[Check] = &[check(
    HazardFamily::People,
    Some("standing, lying or on the floor, from the joints of each detected person"),
    false,
)];
const CLASSIFIER_CHECKS: &[Check] = &[
    check(
        HazardFamily::HotSurfaces,
        Some("stoves, pans, heaters, candles, irons, toasters, matches"),
        false,
    ),
    check(HazardFamily::Stairs, Some("bannisters"), false),
    check(
        HazardFamily::Medication,
        Some("pill bottles, syringes, medicine cabinets, lotion, soap and spray bottles"),
        false,
    ),
];
const LANGUAGE_MODEL_CHECKS: &[Check] = &[
    check(HazardFamily::People, None, true),
    check(HazardFamily::Fire, None, true),
    check(HazardFamily::Stairs, None, true),
    check(HazardFamily::Clutter, None, true),
    check(HazardFamily::Cables, None, true),
    check(HazardFamily::WetFloor, None, true),
    check(HazardFamily::Sharp, None, true),
    check(HazardFamily::Medication, None, true),
    check(HazardFamily::HotSurfaces, None, true),
    check(HazardFamily::Electrical, None, true),
    check(HazardFamily::ChildrenPets, None, true),
];

impl SignalKind {
    /// The families this kind of signal looks at, with what it sees of each.
    pub fn checks(self) -> &'static [Check] {
        match self {
            SignalKind::ObjectDetector => OBJECT_DETECTOR_CHECKS,
            SignalKind::FallDetector => FALL_DETECTOR_CHECKS,
            SignalKind::FireColour => FIRE_COLOUR_CHECKS,
            SignalKind::Depth => DEPTH_CHECKS,
            SignalKind::ImageEncoder => IMAGE_ENCODER_CHECKS,
            SignalKind::LanguageModel => LANGUAGE_MODEL_CHECKS,
            SignalKind::Classifier => CLASSIFIER_CHECKS,
            SignalKind::Pose => POSE_CHECKS,
            SignalKind::HouseholdDetector => HOUSEHOLD_DETECTOR_CHECKS,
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
