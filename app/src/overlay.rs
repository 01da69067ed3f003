//! What the analysis page draws over the photo, in the photo's pixels:
//! object boxes, passages with their widths, risks by level (shape and rank
//! as well as colour) and the planned path. Floor points are projected with
//! the camera perception recorded with the scene (the assumed flat-floor
//! camera only for analyses stored before cameras were recorded).

use crate::rows::level_style;
use mars_core::geometry::{FloorPoint, PixelBox};
use mars_core::optics::projection::PhotoCamera;
use mars_core::pipeline::Report;

/// A labelled box, pixels.
#[derive(Debug, Clone, PartialEq)]
pub struct Labelled {
    /// `[xmin, ymin, xmax, ymax]`, pixels.
    pub rect: [f64; 4],
    /// What it is, in words.
    pub label: String,
}

/// A passage: its region or its projected walking line, and its width.
#[derive(Debug, Clone, PartialEq)]
pub struct PassageShape {
    /// Region, pixels, when perception gave one.
    pub rect: Option<[f64; 4]>,
    /// The centre line as an SVG `points` list, pixels.
    pub line: Option<String>,
    /// Where the label goes, pixels.
    pub anchor: (f64, f64),
    /// "doorway 0.72 m".
    pub label: String,
}

/// A risk's mark.
#[derive(Debug, Clone, PartialEq)]
pub struct RiskMark {
    /// 1 for the most urgent.
    pub rank: usize,
    /// Box in pixels, when the risk has one.
    pub rect: Option<[f64; 4]>,
    /// The mark's centre, pixels.
    pub at: (f64, f64),
    /// CSS class of the level.
    pub class: &'static str,
    /// "▲ 1 High: trip hazard".
    pub label: String,
}

/// Everything drawn over one photo.
#[derive(Debug, Clone, PartialEq)]
pub struct Overlay {
    /// Photo width, pixels.
    pub width: u32,
    /// Photo height, pixels.
    pub height: u32,
    /// Detected objects.
    pub objects: Vec<Labelled>,
    /// Passages.
    pub passages: Vec<PassageShape>,
    /// Risks, in rank order.
    pub risks: Vec<RiskMark>,
    /// The proposed plan's path as an SVG `points` list, pixels.
    pub path: Option<String>,
    /// The camera floor points were projected with, in words.
    pub camera: String,
}

fn corners(b: PixelBox) -> [f64; 4] {
    b.into()
}

fn points(camera: &PhotoCamera, pts: &[FloorPoint], w: f64, h: f64) -> Option<String> {
    let px: Vec<String> = pts
        .iter()
        .filter_map(|p| camera.pixel(*p))
        .filter(|(u, v)| (-w..2.0 * w).contains(u) && (-h..2.0 * h).contains(v))
        .map(|(u, v)| format!("{u:.1},{v:.1}"))
        .collect();
    (px.len() >= 2).then(|| px.join(" "))
}

/// The overlay of a report whose scene came from a photo; `None` for scenes without one.
pub fn overlay(report: &Report) -> Option<Overlay> {
    let image = report.scene.image?;
    let (w, h) = (f64::from(image.width_px), f64::from(image.height_px));
    let camera = PhotoCamera::of_scene(&report.scene)?;
    let objects = report
        .scene
        .objects
        .iter()
        .filter_map(|o| {
            Some(Labelled {
                rect: corners(o.box_px?),
                label: format!("{} {:.0}%", o.label, o.confidence.get() * 100.0),
            })
        })
        .collect();
    let passages = report
        .scene
        .passages
        .iter()
        .filter_map(|p| {
            let rect = p.region_px.map(corners);
            let line = points(&camera, &[p.centerline.from, p.centerline.to], w, h);
            let anchor = match (
                rect,
                camera.pixel(p.centerline.from.lerp(p.centerline.to, 0.5)),
            ) {
                (Some(r), _) => (r[0], r[1]),
                (None, Some(a)) => a,
                (None, None) => return None,
            };
            (rect.is_some() || line.is_some()).then(|| PassageShape {
                rect,
                line,
                anchor,
                label: format!("{:?} {:.2} m", p.kind, p.width_m.get()).to_lowercase(),
            })
        })
        .collect();
    let risks = report
        .risks
        .iter()
        .flat_map(|r| r.risks.iter())
        .enumerate()
        .filter_map(|(i, r)| {
            let (level, marker, class) = level_style(r.level);
            let rect = r.location.image_px.map(corners);
            let at = match rect {
                Some(b) => ((b[0] + b[2]) / 2.0, (b[1] + b[3]) / 2.0),
                None => camera.pixel(r.location.floor_m?)?,
            };
            Some(RiskMark {
                rank: i + 1,
                rect,
                at: (at.0.clamp(0.0, w), at.1.clamp(0.0, h)),
                class,
                label: format!("{marker} {} {level}: {}", i + 1, r.category),
            })
        })
        .collect();
    let path = report
        .proposed()
        .and_then(|it| it.plan.path.as_ref())
        .and_then(|p| points(&camera, &p.waypoints, w, h));
    Some(Overlay {
        width: image.width_px,
        height: image.height_px,
        objects,
        passages,
        risks,
        path,
        camera: camera.describe(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use mars_core::optics::camera::CameraModel;
    use mars_core::optics::projection::{CameraSource, FlatFloorCamera};
    use mars_core::{Ablation, RobotProfile, UserProfile, analyze, parse_json};

    /// A photo taken low and steep (0.6 m, 35 degrees down, 80 degree lens):
    /// nothing like the assumed 1.2 m, 15 degrees, 60 degrees.
    fn low_camera() -> PhotoCamera {
        PhotoCamera::FlatFloor(FlatFloorCamera {
            camera: CameraModel::with_fov(640, 480, 0.6, 35.0, 80.0),
            hfov_deg: 80.0,
            height_from: CameraSource::Given,
            pitch_from: CameraSource::Given,
            hfov_from: CameraSource::Given,
        })
    }

    fn report(camera: Option<PhotoCamera>) -> Report {
        let mut scene: mars_core::SceneDescription = parse_json(
            r#"{"image": {"width_px": 640, "height_px": 480},
                "passages": [{"id": "hall-1", "kind": "corridor",
                  "centerline": {"from": [0.0, 1.0], "to": [0.0, 2.5]},
                  "nominal_width_m": 1.0, "width_m": 0.6}],
                "user": {"position_m": [0.3, 1.0], "posture": "standing", "goal_m": [0.0, 2.5]},
                "robot": {"position_m": [-0.3, 1.2]}}"#,
        )
        .unwrap();
        scene.camera = camera;
        analyze(
            &scene,
            &UserProfile::default(),
            &RobotProfile::default(),
            Ablation::default(),
        )
    }

    fn first_point(points: &str) -> (f64, f64) {
        let (u, v) = points
            .split(' ')
            .next()
            .and_then(|p| p.split_once(','))
            .unwrap();
        (u.parse().unwrap(), v.parse().unwrap())
    }

    #[test]
    fn passages_are_drawn_with_the_camera_perception_recorded() {
        let camera = low_camera();
        let o = overlay(&report(Some(camera))).expect("a photo");
        assert!(o.camera.contains("height 0.60 m (given)"), "{}", o.camera);
        let line = o.passages[0].line.as_deref().expect("a projected line");
        let (u, v) = first_point(line);
        let want = camera.pixel(FloorPoint::new(0.0, 1.0)).unwrap();
        assert!(
            (u - want.0).abs() < 0.06 && (v - want.1).abs() < 0.06,
            "{line}"
        );
        let assumed = PhotoCamera::assumed(640, 480)
            .pixel(FloorPoint::new(0.0, 1.0))
            .unwrap();
        assert!(
            (v - assumed.1).abs() > 20.0,
            "the line must not be where the default camera puts it: {line} vs {assumed:?}"
        );
        // An analysis stored before cameras were recorded is drawn as before.
        let old = overlay(&report(None)).expect("a photo");
        let (_, v_old) = first_point(old.passages[0].line.as_deref().expect("line"));
        assert!((v_old - assumed.1).abs() < 0.06);
    }

    #[test]
    fn the_path_follows_the_recorded_camera() {
        let r = report(Some(low_camera()));
        let Some(path) = r.proposed().and_then(|it| it.plan.path.as_ref()) else {
            panic!("a path from the robot's position: {:?}", r.proposed());
        };
        let o = overlay(&r).expect("a photo");
        let drawn = o.path.expect("the path is drawn");
        let want = low_camera().pixel(path.waypoints[0]).unwrap();
        let (u, v) = first_point(&drawn);
        assert!(
            (u - want.0).abs() < 0.06 && (v - want.1).abs() < 0.06,
            "{drawn}"
        );
    }
}
