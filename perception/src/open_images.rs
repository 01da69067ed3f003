//! Household things COCO has no class for: an SSD MobileNetV2 detector of 23
//! Open Images V4 classes (Apache-2.0, Google; the TFLite file packed in npm
//! `@mediapipe/objectron` 0.4.1675468480, converted by
//! `./scripts/setup-models.sh`). Of its classes MARS takes footwear (shoes,
//! boots, high heels: clutter on the floor), boxes and bottles; people,
//! furniture and pets are the main detector's. Decoding follows MediaPipe's
//! `object_detection_oid_v4` graph: the photo stretched to 300 x 300 in
//! [-1, 1], 1917 SSD anchors of the TF Object Detection API, sigmoid scores,
//! non-maximum suppression per class. Its accuracy is modest: its
//! detections are hints the risk rules hold to the profile's confidence.

use super::models::{ModelError, require};
use image::RgbImage;
use mars_core::geometry::PixelBox;
use mars_core::perception::detection::Detection;
use mars_core::scene::{Evidence, SceneDescription};
use mars_core::units::Confidence;
use ort::session::Session;
use std::path::Path;

/// The model file inside the models folder.
pub const MODEL: &str = "open-images/ssd_mobilenet_v2_oidv4.onnx";
/// Its class names, one a line, background first.
pub const LABELS: &str = "open-images/labels.txt";
/// The model's name in notes and explanations.
pub const NAME: &str = "SSD MobileNetV2 (Open Images V4, 23 classes)";
/// Its licence.
pub const LICENCE: &str = "SSD MobileNetV2 Open Images V4 by Google (npm @mediapipe/objectron 0.4.1675468480), Apache-2.0";
/// A detection counts from this score up; the risk rules still hold each
/// object to the profile's `min_confidence`.
pub const MIN_SCORE: f32 = 0.3;
/// Detections of one class overlapping more than this are one thing.
const NMS_IOU: f32 = 0.45;
const INPUT_PX: u32 = 300;
const ANCHORS: usize = 1917;
/// Background and the 23 classes.
const CLASS_COUNT: usize = 24;

/// The classes MARS takes (0-based, background at 0) and the label each
/// becomes, a label the risk rules and the hazard vocabulary know.
/// Its people are not added (the main detector's and BlazePose's are
/// surer); they only tell worn shoes from shoes on the floor.
pub const CLASSES: &[(usize, &str, &str)] = &[
    (2, "Boot", "shoes"),
    (4, "Person", "person"),
    (11, "Box", "box"),
    (16, "Bottle", "bottle"),
    (17, "High heels", "shoes"),
    (19, "Footwear", "shoes"),
];

/// One detection of a class MARS takes, in photo pixels.
#[derive(Debug, Clone, PartialEq)]
pub struct Found {
    /// The label it becomes, e.g. `shoes`.
    pub label: &'static str,
    /// The model's class, e.g. `Footwear`.
    pub class: &'static str,
    /// Its score, 0..1.
    pub score: f32,
    /// Its box, pixels.
    pub box_px: PixelBox,
}

/// The detector.
pub struct OpenImagesDetector {
    session: Session,
    anchors: Vec<[f32; 4]>,
}

/// The scale of SSD layer `i` of `n` (TF Object Detection API).
fn layer_scale(i: usize, n: usize) -> f32 {
    const MIN: f32 = 0.2;
    const MAX: f32 = 0.95;
    MIN + (MAX - MIN) * i as f32 / (n - 1) as f32
}

/// The anchors (x, y, w, h in [0, 1]) of MediaPipe's SSD options for this
/// model: 6 layers of strides 16 to 512, scales 0.2 to 0.95, aspect ratios
/// 1, 2, 1/2, 3, 1/3 and one between this layer's scale and the next's; the
/// lowest layer has three (0.1 at 1, and 2 and 1/2).
fn anchors() -> Vec<[f32; 4]> {
    const STRIDES: [u32; 6] = [16, 32, 64, 128, 256, 512];
    let n = STRIDES.len();
    let mut out = Vec::with_capacity(ANCHORS);
    for (layer, stride) in STRIDES.into_iter().enumerate() {
        let scale = layer_scale(layer, n);
        let shapes: Vec<(f32, f32)> = if layer == 0 {
            vec![(1.0, 0.1), (2.0, scale), (0.5, scale)]
        } else {
            let next = if layer == n - 1 {
                1.0
            } else {
                layer_scale(layer + 1, n)
            };
            let mut s: Vec<(f32, f32)> = [1.0, 2.0, 0.5, 3.0, 0.3333]
                .into_iter()
                .map(|r| (r, scale))
                .collect();
            s.push((1.0, (scale * next).sqrt()));
            s
        };
        let cells = INPUT_PX.div_ceil(stride);
        for y in 0..cells {
            for x in 0..cells {
                for &(ratio, s) in &shapes {
                    out.push([
                        (x as f32 + 0.5) / cells as f32,
                        (y as f32 + 0.5) / cells as f32,
                        s * ratio.sqrt(),
                        s / ratio.sqrt(),
                    ]);
                }
            }
        }
    }
    out
}

fn sigmoid(v: f32) -> f32 {
    1.0 / (1.0 + (-v.clamp(-100.0, 100.0)).exp())
}

/// The taken classes' detections in [0, 1] (x0, y0, x1, y1) with their
/// class index and score: TF's box encoding (y, x, h, w over the anchor,
/// scaled by 10, 10, 5, 5), each anchor's best class.
fn decode(boxes: &[f32], logits: &[f32], anchors: &[[f32; 4]]) -> Vec<(usize, f32, [f32; 4])> {
    let mut out = Vec::new();
    for (i, a) in anchors.iter().enumerate() {
        let row = &logits[i * CLASS_COUNT..(i + 1) * CLASS_COUNT];
        let Some((class, &logit)) = row
            .iter()
            .enumerate()
            .skip(1)
            .max_by(|a, b| a.1.total_cmp(b.1))
        else {
            continue;
        };
        let score = sigmoid(logit);
        // A NaN from a broken model file is no detection.
        if score.is_nan() || score < MIN_SCORE || !CLASSES.iter().any(|&(c, ..)| c == class) {
            continue;
        }
        let r = &boxes[i * 4..(i + 1) * 4];
        let cy = r[0] / 10.0 * a[3] + a[1];
        let cx = r[1] / 10.0 * a[2] + a[0];
        let h = (r[2] / 5.0).clamp(-10.0, 10.0).exp() * a[3];
        let w = (r[3] / 5.0).clamp(-10.0, 10.0).exp() * a[2];
        out.push((
            class,
            score,
            [cx - w / 2.0, cy - h / 2.0, cx + w / 2.0, cy + h / 2.0],
        ));
    }
    out
}

/// Non-maximum suppression within each class, surest first.
fn nms(mut raw: Vec<(usize, f32, [f32; 4])>) -> Vec<(usize, f32, [f32; 4])> {
    raw.sort_by(|a, b| b.1.total_cmp(&a.1));
    let mut kept: Vec<(usize, f32, [f32; 4])> = Vec::new();
    for r in raw {
        if !kept
            .iter()
            .any(|k| k.0 == r.0 && super::yolo::iou_xyxy(k.2, r.2) > NMS_IOU)
        {
            kept.push(r);
        }
    }
    kept
}

impl OpenImagesDetector {
    /// Loads the model and checks its label file against [`CLASSES`].
    pub fn load(dir: &Path) -> Result<Self, ModelError> {
        let model = require(dir, MODEL)?;
        super::models::check_labels(
            dir,
            LABELS,
            CLASS_COUNT,
            CLASSES.iter().map(|&(i, name, _)| (i, name)),
        )?;
        Ok(OpenImagesDetector {
            session: super::models::session(dir, &model)?,
            anchors: anchors(),
        })
    }

    /// The taken classes' detections in `image`, surest first.
    pub fn detect(&mut self, image: &RgbImage) -> Result<Vec<Found>, ModelError> {
        let (w, h) = image.dimensions();
        if w == 0 || h == 0 {
            return Ok(Vec::new());
        }
        let input = crate::resize::resize(
            image,
            INPUT_PX,
            INPUT_PX,
            crate::resize::FilterType::Triangle,
        );
        let [boxes, logits] = super::models::run_nhwc(
            &mut self.session,
            &input,
            1.0 / 127.5,
            -1.0,
            NAME,
            ["raw_outputs/box_encodings", "raw_outputs/class_predictions"],
        )?;
        if boxes.len() != ANCHORS * 4 || logits.len() != ANCHORS * CLASS_COUNT {
            return Err(ModelError::Run {
                model: NAME.into(),
                reason: format!(
                    "{} box values and {} scores, expected {} and {}",
                    boxes.len(),
                    logits.len(),
                    ANCHORS * 4,
                    ANCHORS * CLASS_COUNT
                ),
            });
        }
        let (fw, fh) = (f64::from(w), f64::from(h));
        Ok(nms(decode(&boxes, &logits, &self.anchors))
            .into_iter()
            .filter_map(|(class, score, b)| {
                let &(_, name, label) = CLASSES.iter().find(|&&(c, ..)| c == class)?;
                let px = |v: f32, side: f64| (f64::from(v) * side).clamp(0.0, side);
                let box_px =
                    PixelBox::new(px(b[0], fw), px(b[1], fh), px(b[2], fw), px(b[3], fh)).ok()?;
                (box_px.area() > 0.0).then_some(Found {
                    label,
                    class: name,
                    score,
                    box_px,
                })
            })
            .collect())
    }
}

impl Found {
    /// As a detection for the scene; `None` for a score outside 0..1.
    pub fn detection(&self) -> Option<Detection> {
        Some(Detection {
            label: self.label.into(),
            confidence: Confidence::new(f64::from(self.score)).ok()?,
            box_px: self.box_px,
            mask: None,
        })
    }
}

/// What of the detector's finds the scene takes, and a note for each left
/// out: shoes whose box centre is inside a person's box (the main
/// detector's or this one's) are worn, not clutter; a find of a label the
/// main detector already has there (overlapping by half) is the same
/// thing; its own people are never taken.
pub fn taken(found: &[Found], existing: &[Detection]) -> (Vec<Found>, Vec<String>) {
    let mut out = Vec::new();
    let mut notes = Vec::new();
    let people: Vec<PixelBox> = existing
        .iter()
        .filter(|d| d.label == "person")
        .map(|d| d.box_px)
        .chain(
            found
                .iter()
                .filter(|f| f.label == "person")
                .map(|f| f.box_px),
        )
        .collect();
    for f in found.iter().filter(|f| f.label != "person") {
        let worn = f.label == "shoes" && people.iter().any(|p| p.contains(f.box_px.centre()));
        if worn {
            notes.push(format!(
                "{NAME}: \"{}\" ({:.2}) is on a person, worn: not clutter",
                f.class, f.score
            ));
            continue;
        }
        if existing
            .iter()
            .any(|d| d.label == f.label && d.box_px.iou(&f.box_px) > 0.5)
        {
            continue;
        }
        out.push(f.clone());
    }
    (out, notes)
}

/// Marks the scene's objects made from `taken` (same label and box) with
/// the model, class and score behind them.
pub fn apply_evidence(scene: &mut SceneDescription, taken: &[Found]) {
    for f in taken {
        let Ok(score) = Confidence::new(f64::from(f.score)) else {
            continue;
        };
        if let Some(o) = scene
            .objects
            .iter_mut()
            .find(|o| o.label == f.label && o.box_px == Some(f.box_px) && o.evidence.is_none())
        {
            o.evidence = Some(Evidence {
                model: NAME.into(),
                class: f.class.into(),
                score,
                region: "the box it drew".into(),
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_anchors_are_the_ssd_layout_of_1917() {
        let a = anchors();
        assert_eq!(a.len(), ANCHORS);
        // The first 19 x 19 cell: 0.1 square, then 2:1 and 1:2 at 0.2.
        let c = 0.5 / 19.0;
        assert_eq!(a[0], [c, c, 0.1, 0.1]);
        let s2 = 2f32.sqrt();
        assert!((a[1][2] - 0.2 * s2).abs() < 1e-6 && (a[1][3] - 0.2 / s2).abs() < 1e-6);
        // The last, the single 1 x 1 cell: between 0.95 and 1.
        let last = a[ANCHORS - 1];
        assert_eq!((last[0], last[1]), (0.5, 0.5));
        assert!((last[2] - 0.95f32.sqrt()).abs() < 1e-6, "{last:?}");
    }

    #[test]
    fn an_encoded_box_decodes_over_its_anchor_and_other_classes_are_ignored() {
        let anchors = [[0.5, 0.5, 0.2, 0.4], [0.2, 0.2, 0.1, 0.1]];
        // Anchor 0: shifted right by a tenth of its width, twice as tall.
        let boxes = [0.0, 1.0, 5.0 * 2f32.ln(), 0.0, 0.0, 0.0, 0.0, 0.0];
        let mut logits = [-9.0f32; 2 * CLASS_COUNT];
        logits[19] = 2.0; // Footwear, sigmoid 0.88
        logits[CLASS_COUNT + 3] = 5.0; // Laptop: not taken
        let d = decode(&boxes, &logits, &anchors);
        assert_eq!(d.len(), 1);
        let (class, score, b) = d[0];
        assert_eq!(class, 19);
        assert!((score - 0.8808).abs() < 1e-3);
        let want = [0.52 - 0.1, 0.5 - 0.4, 0.52 + 0.1, 0.5 + 0.4];
        for (g, w) in b.iter().zip(want) {
            assert!((g - w).abs() < 1e-5, "{b:?}");
        }
        // A broken model's NaN is no detection.
        logits[19] = f32::NAN;
        assert!(decode(&boxes, &logits, &anchors).is_empty());
    }

    #[test]
    fn worn_shoes_its_own_people_and_the_main_detectors_bottles_are_left_out() {
        let bx = |x0: f64, y0: f64, x1: f64, y1: f64| PixelBox::new(x0, y0, x1, y1).expect("box");
        let person = Detection {
            label: "person".into(),
            confidence: Confidence::of(0.9),
            box_px: bx(100.0, 0.0, 200.0, 400.0),
            mask: None,
        };
        let bottle = Detection {
            label: "bottle".into(),
            confidence: Confidence::of(0.6),
            box_px: bx(300.0, 300.0, 340.0, 380.0),
            mask: None,
        };
        let found = |label, class, b| Found {
            label,
            class,
            score: 0.5,
            box_px: b,
        };
        let (kept, notes) = taken(
            &[
                found("shoes", "Footwear", bx(120.0, 370.0, 160.0, 400.0)),
                found("shoes", "Boot", bx(400.0, 380.0, 450.0, 410.0)),
                found("bottle", "Bottle", bx(302.0, 300.0, 340.0, 382.0)),
                found("box", "Box", bx(0.0, 300.0, 90.0, 390.0)),
                // Someone only this detector saw, and the shoes on their feet.
                found("person", "Person", bx(500.0, 100.0, 600.0, 400.0)),
                found("shoes", "Footwear", bx(530.0, 380.0, 570.0, 400.0)),
            ],
            &[person, bottle],
        );
        let labels: Vec<(&str, f64)> = kept.iter().map(|d| (d.label, d.box_px.xmin())).collect();
        assert_eq!(labels, vec![("shoes", 400.0), ("box", 0.0)]);
        assert_eq!(notes.len(), 2);
        assert!(notes.iter().all(|n| n.contains("worn")), "{notes:?}");
    }
}
