//! YOLOv3-tiny (COCO-80) through ONNX Runtime: letterbox to 416 x 416, run,
//! decode both heads (sigmoid, anchors), class-aware non-maximum suppression,
//! and boxes back in the original image's pixels.

use super::models::{ModelError, UNIT, require};
use image::{Rgb, RgbImage, imageops};
use mars_core::geometry::PixelBox;
use mars_core::perception::detection::Detection;
use mars_core::units::Confidence;
use ndarray::Array4;
use ort::session::Session;
use ort::value::TensorRef;
use std::path::Path;

/// Network input side, pixels.
pub const INPUT_PX: u32 = 416;
/// Detections below this score are dropped (Darknet's default).
pub const SCORE_THRESHOLD: f32 = 0.25;
/// Same-class boxes overlapping more than this are suppressed.
pub const NMS_IOU: f32 = 0.45;
/// Anchor boxes of the cfg, input pixels.
const ANCHORS: [(f32, f32); 6] = [
    (10., 14.),
    (23., 27.),
    (37., 58.),
    (81., 82.),
    (135., 169.),
    (344., 319.),
];
/// Heads: output name, grid size and anchor mask.
const HEADS: [(&str, usize, [usize; 3]); 2] =
    [("head_13", 13, [3, 4, 5]), ("head_26", 26, [0, 1, 2])];
const CLASSES: usize = 80;

/// The COCO detector.
pub struct Detector {
    session: Session,
    names: Vec<String>,
}

impl Detector {
    /// Loads `yolov3-tiny.onnx`, `coco.names` and ONNX Runtime from the models folder.
    pub fn load(dir: &Path) -> Result<Self, ModelError> {
        let model = require(dir, "yolov3-tiny.onnx")?;
        let names_path = require(dir, "coco.names")?;
        let names: Vec<String> = std::fs::read_to_string(&names_path)
            .map_err(|e| ModelError::Corrupt {
                path: names_path.clone(),
                reason: e.to_string(),
            })?
            .lines()
            .map(|l| l.trim().to_owned())
            .filter(|l| !l.is_empty())
            .collect();
        if names.len() != CLASSES {
            return Err(ModelError::Corrupt {
                path: names_path,
                reason: format!("{} class names, expected {CLASSES}", names.len()),
            });
        }
        let session = super::models::session(dir, &model)?;
        let outputs: Vec<&str> = session.outputs().iter().map(|o| o.name()).collect();
        for (name, ..) in HEADS {
            if !outputs.contains(&name) {
                return Err(ModelError::Corrupt {
                    path: model,
                    reason: format!("output {name} missing (has {outputs:?})"),
                });
            }
        }
        Ok(Detector { session, names })
    }

    /// The model's name for reports.
    pub fn name(&self) -> &'static str {
        "yolov3-tiny (COCO-80, ONNX Runtime)"
    }

    /// Detects objects; boxes are in the pixels of `image`.
    pub fn detect(&mut self, image: &RgbImage) -> Result<Vec<Detection>, ModelError> {
        let (input, lb) = letterbox(image);
        let run_err = |e: ort::Error| ModelError::Run {
            model: "yolov3-tiny".into(),
            reason: e.to_string(),
        };
        let tensor = TensorRef::from_array_view(input.view()).map_err(run_err)?;
        let outputs = self.session.run(ort::inputs![tensor]).map_err(run_err)?;
        let mut raw = Vec::new();
        for (name, grid, mask) in HEADS {
            let (shape, data) = outputs[name].try_extract_tensor::<f32>().map_err(run_err)?;
            let expect = [1i64, (3 * (5 + CLASSES)) as i64, grid as i64, grid as i64];
            if shape.as_ref() != expect {
                return Err(ModelError::Run {
                    model: "yolov3-tiny".into(),
                    reason: format!("{name} has shape {shape:?}, expected {expect:?}"),
                });
            }
            decode_head(data, grid, mask, &mut raw);
        }
        let kept = nms(raw);
        let (w, h) = image.dimensions();
        Ok(kept
            .into_iter()
            .filter_map(|r| {
                let map =
                    |x: f32, pad: f32, max: u32| ((x - pad) / lb.scale).clamp(0.0, max as f32);
                let b = PixelBox::new(
                    f64::from(map(r.x0, lb.pad_x, w)),
                    f64::from(map(r.y0, lb.pad_y, h)),
                    f64::from(map(r.x1, lb.pad_x, w)),
                    f64::from(map(r.y1, lb.pad_y, h)),
                )
                .ok()?;
                Some(Detection {
                    label: self.names.get(r.class)?.clone(),
                    confidence: Confidence::new(f64::from(r.score)).ok()?,
                    box_px: b,
                    mask: None,
                })
            })
            .collect())
    }
}

/// How the image was fitted into the square input.
#[derive(Debug, Clone, Copy)]
struct Letterbox {
    scale: f32,
    pad_x: f32,
    pad_y: f32,
}

/// Resizes keeping the aspect ratio, centres on grey, and lays out as NCHW RGB in [0, 1].
fn letterbox(image: &RgbImage) -> (Array4<f32>, Letterbox) {
    let (w, h) = image.dimensions();
    let scale = (INPUT_PX as f32 / w as f32).min(INPUT_PX as f32 / h as f32);
    let nw = ((w as f32 * scale).round() as u32).clamp(1, INPUT_PX);
    let nh = ((h as f32 * scale).round() as u32).clamp(1, INPUT_PX);
    let resized = crate::resize::resize(image, nw, nh, crate::resize::FilterType::Triangle);
    let mut canvas = RgbImage::from_pixel(INPUT_PX, INPUT_PX, Rgb([127, 127, 127]));
    let (ox, oy) = ((INPUT_PX - nw) / 2, (INPUT_PX - nh) / 2);
    imageops::overlay(&mut canvas, &resized, i64::from(ox), i64::from(oy));
    (
        super::models::nchw(&canvas, UNIT.0, UNIT.1),
        Letterbox {
            scale,
            pad_x: ox as f32,
            pad_y: oy as f32,
        },
    )
}

/// A box in input pixels with its class and score.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Raw {
    x0: f32,
    y0: f32,
    x1: f32,
    y1: f32,
    class: usize,
    score: f32,
}

fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

/// Decodes one head laid out as [anchor][5 + classes][grid][grid].
fn decode_head(data: &[f32], grid: usize, mask: [usize; 3], out: &mut Vec<Raw>) {
    let cells = grid * grid;
    let stride = INPUT_PX as f32 / grid as f32;
    for (a, &anchor) in mask.iter().enumerate() {
        let (aw, ah) = ANCHORS[anchor];
        let base = a * (5 + CLASSES) * cells;
        for cell in 0..cells {
            let at = |k: usize| data[base + k * cells + cell];
            let objectness = sigmoid(at(4));
            if objectness < SCORE_THRESHOLD {
                continue;
            }
            let (gx, gy) = ((cell % grid) as f32, (cell / grid) as f32);
            let cx = (sigmoid(at(0)) + gx) * stride;
            let cy = (sigmoid(at(1)) + gy) * stride;
            let w = at(2).exp() * aw;
            let h = at(3).exp() * ah;
            for class in 0..CLASSES {
                let score = objectness * sigmoid(at(5 + class));
                if score >= SCORE_THRESHOLD {
                    out.push(Raw {
                        x0: cx - w / 2.0,
                        y0: cy - h / 2.0,
                        x1: cx + w / 2.0,
                        y1: cy + h / 2.0,
                        class,
                        score,
                    });
                }
            }
        }
    }
}

/// Intersection over union of two `[x0, y0, x1, y1]` boxes.
pub(crate) fn iou_xyxy(a: [f32; 4], b: [f32; 4]) -> f32 {
    let iw = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let ih = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let inter = iw * ih;
    let union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter;
    if union <= 0.0 { 0.0 } else { inter / union }
}

fn iou(a: &Raw, b: &Raw) -> f32 {
    iou_xyxy([a.x0, a.y0, a.x1, a.y1], [b.x0, b.y0, b.x1, b.y1])
}

/// Class-aware non-maximum suppression, highest score first.
fn nms(mut boxes: Vec<Raw>) -> Vec<Raw> {
    boxes.sort_by(|a, b| b.score.total_cmp(&a.score));
    let mut kept: Vec<Raw> = Vec::new();
    for b in boxes {
        if !kept
            .iter()
            .any(|k| k.class == b.class && iou(k, &b) > NMS_IOU)
        {
            kept.push(b);
        }
    }
    kept
}

#[cfg(test)]
mod tests {
    use super::*;

    fn raw(x0: f32, class: usize, score: f32) -> Raw {
        Raw {
            x0,
            y0: 0.0,
            x1: x0 + 10.0,
            y1: 10.0,
            class,
            score,
        }
    }

    #[test]
    fn nms_is_class_aware() {
        let kept = nms(vec![
            raw(0.0, 0, 0.9),
            raw(1.0, 0, 0.8),
            raw(1.0, 1, 0.7),
            raw(50.0, 0, 0.6),
        ]);
        assert_eq!(kept.len(), 3);
        assert_eq!(kept[0].score, 0.9);
        assert!(kept.iter().any(|k| k.class == 1));
    }

    #[test]
    fn letterbox_keeps_aspect_and_centres() {
        let img = RgbImage::from_pixel(640, 480, Rgb([255, 0, 0]));
        let (input, lb) = letterbox(&img);
        assert!((lb.scale - 0.65).abs() < 1e-6);
        assert_eq!((lb.pad_x, lb.pad_y), (0.0, 52.0));
        // Red inside, grey in the padding, channels RGB.
        assert_eq!(input[[0, 0, 200, 200]], 1.0);
        assert_eq!(input[[0, 1, 200, 200]], 0.0);
        assert!((input[[0, 0, 10, 200]] - 127.0 / 255.0).abs() < 1e-6);
    }
}
