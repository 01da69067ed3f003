//! Turns detector output into the scene description D without a depth map:
//! COCO classes become safety categories, image boxes become floor
//! footprints through the flat-floor camera model (the lowest row of a box
//! touches the floor), each metric value marked with its source and a wider
//! uncertainty.

use crate::coco;
use crate::geometry::{PixelBox, PixelPoint};
use crate::measure::{MeasureSource, Measured};
use crate::optics::camera::{CameraModel, FLAT_FLOOR_RELATIVE_UNCERTAINTY};
use crate::scene::{
    Attributes, Category, Footprint, Id, ImageInfo, Posture, SceneDescription, SceneObject,
    UserState,
};
use crate::units::{Confidence, Metres};
use serde::{Deserialize, Serialize};

/// One detected object in image coordinates.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Detection {
    /// Class name, e.g. `chair`.
    pub label: String,
    /// Detector score.
    pub confidence: Confidence,
    /// Box in pixels of the original image.
    pub box_px: PixelBox,
    /// The pixel set S_i, when a mask source exists (user-supplied or a segmentation model).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mask: Option<Mask>,
}

/// A binary mask as row-major run lengths over the whole image, starting
/// with a run of background (which may be 0).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Mask {
    /// Alternating runs of background and object pixels.
    pub counts: Vec<u32>,
}

impl Mask {
    /// The object pixels (x, y) in row-major order, for an image `width` pixels wide.
    pub fn pixels(&self, width: u32) -> impl Iterator<Item = (u32, u32)> + '_ {
        let w = u64::from(width.max(1));
        let mut at = 0u64;
        self.counts.iter().enumerate().flat_map(move |(i, &run)| {
            let start = at;
            at += u64::from(run);
            let on = i % 2 == 1;
            (start..if on { at } else { start }).map(move |p| ((p % w) as u32, (p / w) as u32))
        })
    }

    /// Number of object pixels |S_i| and their centroid (x_i, y_i), pixels.
    pub fn stats(&self, width: u32) -> Option<(u64, PixelPoint)> {
        let (mut n, mut sx, mut sy) = (0u64, 0f64, 0f64);
        for (x, y) in self.pixels(width) {
            n += 1;
            sx += f64::from(x) + 0.5;
            sy += f64::from(y) + 0.5;
        }
        let c = PixelPoint::try_from([sx / n as f64, sy / n as f64]).ok()?;
        (n > 0).then_some((n, c))
    }
}

fn measured(v: f64, source: MeasureSource, rel: f64) -> Option<Measured> {
    Some(Measured {
        value_m: Metres::new(v).ok()?,
        source,
        uncertainty_m: Metres::new((v * rel).abs()).ok()?,
    })
}

/// Builds a scene from detections with a flat-floor camera model.
///
/// The largest person is taken as the user. Objects whose lowest row lies at
/// or above the horizon get no floor position.
pub fn scene_from_detections(
    image: ImageInfo,
    detections: &[Detection],
    camera: &CameraModel,
    detector: &str,
) -> SceneDescription {
    let mut scene = SceneDescription::empty();
    scene.image = Some(image);
    let rel = FLAT_FLOOR_RELATIVE_UNCERTAINTY;
    let mut counts: Vec<(String, usize)> = Vec::new();
    let mut user: Option<(f64, Id)> = None;
    let mut above_horizon = 0;
    for d in detections {
        let slug: String = d
            .label
            .chars()
            .map(|c| if c.is_ascii_alphanumeric() { c } else { '-' })
            .collect();
        let n = match counts.iter_mut().find(|(l, _)| *l == slug) {
            Some((_, n)) => {
                *n += 1;
                *n
            }
            None => {
                counts.push((slug.clone(), 1));
                1
            }
        };
        let Ok(id) = Id::new(format!("{slug}-{n}")) else {
            continue;
        };
        let (category, needed) = coco::category_of(&d.label);
        let b = d.box_px;
        // Only things that stand on the floor get a floor position from the flat-floor model.
        let bottom_mid = if coco::stands_on_floor(&d.label) {
            camera.floor_point((b.xmin() + b.xmax()) / 2.0, b.ymax())
        } else {
            None
        };
        let footprint = bottom_mid.and_then(|c| {
            let left = camera.floor_point(b.xmin(), b.ymax())?;
            let right = camera.floor_point(b.xmax(), b.ymax())?;
            let width = left.distance(right);
            Some(Footprint {
                centre_m: c,
                width_m: measured(width, MeasureSource::CameraModel, rel)?,
                // Depth cannot be seen from one view: the width stands in for it.
                depth_m: measured(width, MeasureSource::ClassPrior, 0.5)?,
            })
        });
        if footprint.is_none() && coco::stands_on_floor(&d.label) {
            above_horizon += 1;
        }
        // Wider on the floor than any real one: not that class, or not on
        // the floor (the flat-floor model puts a raised thing farther and
        // larger than it is). Either way it counts less. Not people: one
        // sitting or lying far off is measured by the pose, not this.
        let mut confidence = d.confidence;
        if category != Category::Person
            && let Some(fp) = &footprint
            && let Some(bad) =
                crate::perception::plausibility::check(&d.label, fp.width_m.value_m.get())
            && let Ok(c) = Confidence::new(d.confidence.get() * bad.factor())
        {
            scene.notes.push(format!(
                "{id}: {:.2} m wide on the floor by the camera model, wider than any {} (at most {:.2} m): confidence {:.2} -> {:.2} (implausible size, or not on the floor)",
                bad.extent_m,
                d.label,
                bad.max_m,
                d.confidence.get(),
                c.get()
            ));
            confidence = c;
        }
        let height = bottom_mid.and_then(|c| {
            measured(
                camera.height_at(c, (b.xmin() + b.xmax()) / 2.0, b.ymin()),
                MeasureSource::CameraModel,
                rel,
            )
        });
        let distance =
            bottom_mid.and_then(|c| measured(camera.range_m(c), MeasureSource::CameraModel, rel));
        // A wide, low box alone is not a fall; the fall detector decides that.
        let posture = (category == Category::Person).then_some(Posture::Unknown);
        if category == Category::Person {
            let area = b.area();
            if user.as_ref().is_none_or(|(a, _)| area > *a) {
                user = Some((area, id.clone()));
            }
        }
        // The centroid is the mean of the pixel set when there is a mask, else the box centre.
        let mask = d.mask.as_ref().and_then(|m| m.stats(image.width_px));
        scene.objects.push(SceneObject {
            id,
            category,
            label: d.label.clone(),
            confidence,
            box_px: Some(b),
            centroid_px: Some(mask.map_or(b.centre(), |(_, c)| c)),
            mask_pixels: mask.map(|(n, _)| n),
            footprint,
            height_m: height,
            // The flat-floor assumption: every box stands on the floor.
            elevation_m: footprint.map(|_| Measured {
                value_m: Metres::ZERO,
                source: MeasureSource::CameraModel,
                uncertainty_m: Metres::ZERO,
            }),
            distance_m: distance,
            mass_kg: None,
            caregiver: None,
            evidence: None,
            attributes: Attributes {
                needed,
                belonging: coco::is_belonging(&d.label),
                posture,
                ..Attributes::default()
            },
        });
    }
    if let Some((_, id)) = user {
        let people = scene
            .objects
            .iter()
            .filter(|o| o.category == Category::Person)
            .count();
        if people > 1 {
            scene.notes.push(format!(
                "{id} is taken to be the assisted person, the largest of {people} people in the photo; the caregiver can choose another"
            ));
        }
        let obj = scene.object(&id);
        scene.user = Some(UserState {
            position_m: obj.and_then(|o| o.position()),
            position_px: obj.and_then(|o| o.centroid()),
            posture: Posture::Unknown,
            mobility_aid: None,
            object: Some(id),
            goal_m: None,
        });
    }
    scene.notes.push(format!(
        "objects from {detector}; geometry from a camera model ({:.1} m high, {:.0} deg down, fx {:.0} px) and the flat-floor assumption: distances carry ±{:.0}%",
        camera.height_m,
        camera.pitch_deg,
        camera.fx,
        rel * 100.0
    ));
    scene.notes.push(
        "room type inferred from the detected objects (no image-text model configured)".into(),
    );
    scene
        .notes
        .push("no depth map: passages and their widths are not measured".into());
    if above_horizon > 0 {
        scene.notes.push(format!(
            "{above_horizon} object(s) end at or above the horizon: no floor position"
        ));
    }
    if detections
        .iter()
        .filter(|d| coco::is_outdoor(&d.label))
        .count()
        * 2
        > detections.len().max(1)
    {
        scene
            .notes
            .push("most objects are outdoor classes: this may not be a room".into());
    }
    scene
}

#[cfg(test)]
mod tests {
    use super::*;

    fn det(label: &str, conf: f64, b: [f64; 4]) -> Detection {
        Detection {
            label: label.into(),
            confidence: Confidence::new(conf).unwrap(),
            box_px: PixelBox::new(b[0], b[1], b[2], b[3]).unwrap(),
            mask: None,
        }
    }

    #[test]
    fn a_mask_gives_the_pixel_count_and_centroid() {
        // A 10-wide image: pixels 12..=14 and 22..=24 form a 3 x 2 block at x 2..4, y 1..2.
        let m = Mask {
            counts: vec![12, 3, 7, 3, 75],
        };
        let px: Vec<(u32, u32)> = m.pixels(10).collect();
        assert_eq!(px, vec![(2, 1), (3, 1), (4, 1), (2, 2), (3, 2), (4, 2)]);
        let (n, c) = m.stats(10).unwrap();
        assert_eq!(n, 6);
        assert!((c.x_px - 3.5).abs() < 1e-12 && (c.y_px - 2.0).abs() < 1e-12);
        assert!(Mask { counts: vec![100] }.stats(10).is_none());
    }

    #[test]
    fn vocabulary_things_stand_on_the_floor_and_an_implausibly_wide_one_counts_less() {
        let img = ImageInfo {
            width_px: 640,
            height_px: 480,
        };
        let cam = CameraModel::assumed(640, 480);
        let dets = [
            // Shoes near the bottom of the photo: about 0.2 m wide.
            det("shoes", 0.5, [300.0, 440.0, 340.0, 470.0]),
            // "Shoes" spanning half the photo near the horizon: metres wide.
            det("shoes", 0.5, [100.0, 200.0, 420.0, 260.0]),
            det("box", 0.5, [400.0, 380.0, 500.0, 460.0]),
        ];
        let s = scene_from_detections(img, &dets, &cam, "test");
        let near = &s.objects[0];
        assert_eq!(near.category, Category::Clutter);
        let w = near.footprint.expect("on the floor").width_m.value_m.get();
        assert!(w < 0.6, "{w}");
        assert_eq!(near.confidence.get(), 0.5);
        let far = &s.objects[1];
        let w = far.footprint.expect("on the floor").width_m.value_m.get();
        assert!(w > 0.6, "{w}");
        assert!(
            (far.confidence.get() - 0.5 * 0.6 / w).abs() < 1e-9,
            "{far:?}"
        );
        assert!(
            s.notes
                .iter()
                .any(|n| n.starts_with("shoes-2:") && n.contains("implausible size")),
            "{:?}",
            s.notes
        );
        assert_eq!(s.objects[2].category, Category::Obstacle);
        assert!(s.objects[2].footprint.is_some());
    }

    #[test]
    fn boxes_become_floor_objects_and_the_largest_person_the_user() {
        let img = ImageInfo {
            width_px: 640,
            height_px: 480,
        };
        let cam = CameraModel::assumed(640, 480);
        let dets = [
            det("chair", 0.9, [100.0, 250.0, 200.0, 420.0]),
            det("person", 0.8, [300.0, 100.0, 400.0, 460.0]),
            det("person", 0.6, [500.0, 20.0, 520.0, 80.0]),
            det("cup", 0.5, [10.0, 10.0, 20.0, 20.0]),
        ];
        let s = scene_from_detections(img, &dets, &cam, "test");
        assert_eq!(s.objects.len(), 4);
        let chair = &s.objects[0];
        assert_eq!(chair.id.as_str(), "chair-1");
        let f = chair.footprint.unwrap();
        assert!(f.centre_m.y_m > 0.0 && f.centre_m.x_m < 0.0, "{f:?}");
        assert_eq!(f.width_m.source, MeasureSource::CameraModel);
        assert_eq!(
            s.user.as_ref().unwrap().object.as_ref().unwrap().as_str(),
            "person-1"
        );
        // A cup may stand on a table: no floor position without depth.
        assert!(s.objects[3].footprint.is_none() && s.objects[3].elevation_m.is_none());
        // The second person's feet are above the horizon: no floor position, and a note.
        assert!(s.objects[2].footprint.is_none());
        assert!(s.notes.iter().any(|n| n.contains("horizon")));
        assert!(s.check().is_ok());
    }
}
