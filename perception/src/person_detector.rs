//! People in any orientation: BlazePose's person detector (Apache-2.0, from
//! the PyPI package `mediapipe` 0.10.21, its sparse weights folded and
//! converted by `./scripts/setup-models.sh`). It finds a person by the face
//! and predicts two alignment points, the hips' midpoint and a point beyond
//! the head, so it sees people lying on the floor or upside down on stairs,
//! whom YOLOv3-tiny (trained on upright people) mostly misses. Decoding
//! follows MediaPipe's `pose_detection_cpu` graph: a 224 x 224 letterbox in
//! [-1, 1], 2254 SSD anchors, sigmoid scores, weighted non-maximum
//! suppression.

use super::models::{ModelError, require};
use image::{Rgb, RgbImage, imageops};
use mars_core::geometry::{PixelBox, PixelPoint};
use ort::session::Session;
use std::path::Path;

/// The model file inside the models folder.
pub const MODEL: &str = "pose/pose_detection.onnx";
/// The model's name in notes.
pub const NAME: &str = "BlazePose person detector";
/// A detection counts from this score up (MediaPipe's threshold).
pub const MIN_SCORE: f32 = 0.5;
/// Detections whose face boxes overlap more than this are one person.
const NMS_IOU: f32 = 0.3;
const INPUT_PX: u32 = 224;
const ANCHORS: usize = 2254;
const COORDS: usize = 12;

/// One person the detector found, in photo pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PersonFound {
    /// Detection score, 0..1.
    pub score: f32,
    /// The face box, pixels.
    pub face: PixelBox,
    /// The hips' midpoint, pixels.
    pub hips: PixelPoint,
    /// Radius of the circle around the hips that holds the whole body, pixels.
    pub radius_px: f64,
    /// The body's direction, hips to head, from the photo's upward vertical,
    /// degrees in (-180, 180], positive clockwise (90: head to the right).
    pub up_deg: f64,
}

/// The detector.
pub struct PersonDetector {
    session: Session,
    anchors: Vec<(f32, f32)>,
}

/// Anchor centres in [0, 1] of MediaPipe's SSD options for this model:
/// 5 layers with strides 8, 16, 32, 32, 32, two anchors a layer per cell
/// (layers of one stride share cells), fixed size.
fn anchors() -> Vec<(f32, f32)> {
    let strides = [8u32, 16, 32, 32, 32];
    let mut out = Vec::with_capacity(ANCHORS);
    let mut layer = 0;
    while layer < strides.len() {
        let same = strides[layer..]
            .iter()
            .take_while(|&&s| s == strides[layer])
            .count();
        let cells = INPUT_PX.div_ceil(strides[layer]);
        for y in 0..cells {
            for x in 0..cells {
                for _ in 0..2 * same {
                    out.push((
                        (x as f32 + 0.5) / cells as f32,
                        (y as f32 + 0.5) / cells as f32,
                    ));
                }
            }
        }
        layer += same;
    }
    out
}

/// A decoded detection in input coordinates [0, 1].
#[derive(Debug, Clone, Copy)]
struct Raw {
    score: f32,
    face: [f32; 4],
    hips: (f32, f32),
    beyond_head: (f32, f32),
}

fn sigmoid(v: f32) -> f32 {
    1.0 / (1.0 + (-v.clamp(-100.0, 100.0)).exp())
}

fn decode(boxes: &[f32], scores: &[f32], anchors: &[(f32, f32)]) -> Vec<Raw> {
    let n = f32::from(INPUT_PX as u16);
    let mut out = Vec::new();
    for (i, &(ax, ay)) in anchors.iter().enumerate() {
        let score = sigmoid(scores[i]);
        if score.is_nan() || score < MIN_SCORE {
            continue;
        }
        let r = &boxes[i * COORDS..(i + 1) * COORDS];
        let (cx, cy) = (r[0] / n + ax, r[1] / n + ay);
        let (w, h) = (r[2] / n, r[3] / n);
        out.push(Raw {
            score,
            face: [cx - w / 2.0, cy - h / 2.0, cx + w / 2.0, cy + h / 2.0],
            hips: (r[4] / n + ax, r[5] / n + ay),
            beyond_head: (r[6] / n + ax, r[7] / n + ay),
        });
    }
    out
}

/// MediaPipe's weighted suppression: each group of overlapping detections
/// becomes one, its points the score-weighted mean of the group's, its
/// score the best.
fn weighted_nms(mut raw: Vec<Raw>) -> Vec<Raw> {
    raw.sort_by(|a, b| b.score.total_cmp(&a.score));
    let mut out = Vec::new();
    while let Some(best) = raw.first().copied() {
        let (group, rest): (Vec<Raw>, Vec<Raw>) = raw
            .into_iter()
            .partition(|r| super::yolo::iou_xyxy(best.face, r.face) > NMS_IOU);
        raw = rest;
        let total: f32 = group.iter().map(|r| r.score).sum();
        let mean =
            |f: &dyn Fn(&Raw) -> f32| group.iter().map(|r| f(r) * r.score).sum::<f32>() / total;
        out.push(Raw {
            score: best.score,
            face: [
                mean(&|r| r.face[0]),
                mean(&|r| r.face[1]),
                mean(&|r| r.face[2]),
                mean(&|r| r.face[3]),
            ],
            hips: (mean(&|r| r.hips.0), mean(&|r| r.hips.1)),
            beyond_head: (mean(&|r| r.beyond_head.0), mean(&|r| r.beyond_head.1)),
        });
    }
    out
}

impl PersonDetector {
    /// Loads the model (prepared by `./scripts/setup-models.sh`).
    pub fn load(dir: &Path) -> Result<Self, ModelError> {
        let model = require(dir, MODEL)?;
        Ok(PersonDetector {
            session: super::models::session(dir, &model)?,
            anchors: anchors(),
        })
    }

    /// The people in `image`, surest first.
    pub fn detect(&mut self, image: &RgbImage) -> Result<Vec<PersonFound>, ModelError> {
        let err = |reason: String| ModelError::Run {
            model: NAME.into(),
            reason,
        };
        let (w, h) = image.dimensions();
        if w == 0 || h == 0 {
            return Ok(Vec::new());
        }
        // Letterbox: the longer side to 224, centred, zero (mid-grey in
        // [-1, 1]) around it.
        let scale = f64::from(INPUT_PX) / f64::from(w.max(h));
        let nw = ((f64::from(w) * scale).round() as u32).clamp(1, INPUT_PX);
        let nh = ((f64::from(h) * scale).round() as u32).clamp(1, INPUT_PX);
        let resized = crate::resize::resize(image, nw, nh, crate::resize::FilterType::Triangle);
        let mut canvas = RgbImage::from_pixel(INPUT_PX, INPUT_PX, Rgb([128, 128, 128]));
        let (ox, oy) = ((INPUT_PX - nw) / 2, (INPUT_PX - nh) / 2);
        imageops::overlay(&mut canvas, &resized, i64::from(ox), i64::from(oy));
        let [boxes, scores] = super::models::run_nhwc(
            &mut self.session,
            &canvas,
            1.0 / 127.5,
            -1.0,
            NAME,
            ["Identity", "Identity_1"],
        )?;
        if boxes.len() != ANCHORS * COORDS || scores.len() != ANCHORS {
            return Err(err(format!(
                "{} box values and {} scores, expected {} and {ANCHORS}",
                boxes.len(),
                scores.len(),
                ANCHORS * COORDS
            )));
        }
        let n = f64::from(INPUT_PX);
        let to_px = |(x, y): (f32, f32)| {
            (
                (f64::from(x) * n - f64::from(ox)) / scale,
                (f64::from(y) * n - f64::from(oy)) / scale,
            )
        };
        Ok(weighted_nms(decode(&boxes, &scores, &self.anchors))
            .into_iter()
            .filter_map(|r| {
                let (hx, hy) = to_px(r.hips);
                let (tx, ty) = to_px(r.beyond_head);
                let (fx0, fy0) = to_px((r.face[0], r.face[1]));
                let (fx1, fy1) = to_px((r.face[2], r.face[3]));
                let radius_px = (tx - hx).hypot(ty - hy);
                Some(PersonFound {
                    score: r.score,
                    face: PixelBox::new(fx0, fy0, fx1.max(fx0), fy1.max(fy0)).ok()?,
                    hips: PixelPoint::try_from([hx, hy]).ok()?,
                    radius_px: radius_px.is_finite().then_some(radius_px)?,
                    up_deg: (tx - hx).atan2(hy - ty).to_degrees(),
                })
            })
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_anchors_are_mediapipes_2254() {
        let a = anchors();
        assert_eq!(a.len(), ANCHORS);
        // The first of the 28 x 28 stride-8 cells, twice; the last of the 7 x 7 cells, six times.
        assert_eq!(a[0], (0.5 / 28.0, 0.5 / 28.0));
        assert_eq!(a[1], a[0]);
        assert_eq!(a[ANCHORS - 1], (6.5 / 7.0, 6.5 / 7.0));
        assert_eq!(a[ANCHORS - 6], a[ANCHORS - 1]);
    }

    #[test]
    fn overlapping_detections_become_one_weighted_by_score() {
        let raw = |score: f32, x: f32| Raw {
            score,
            face: [x, 0.0, x + 0.1, 0.1],
            hips: (x, 0.5),
            beyond_head: (x, 0.0),
        };
        let kept = weighted_nms(vec![raw(0.6, 0.0), raw(0.9, 0.01), raw(0.7, 0.5)]);
        assert_eq!(kept.len(), 2);
        assert_eq!(kept[0].score, 0.9);
        let x = (0.6 * 0.0 + 0.9 * 0.01) / 1.5;
        assert!((kept[0].hips.0 - x).abs() < 1e-6, "{:?}", kept[0]);
        assert_eq!(kept[1].score, 0.7);
    }
}
