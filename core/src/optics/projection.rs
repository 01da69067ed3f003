//! The camera perception used for a photo: how floor points map to the
//! photo's pixels, and where each of its numbers came from. Stored with the
//! scene, so the overlay draws passages and paths with the camera the
//! distances were measured with, not a re-derived default.

use crate::geometry::FloorPoint;
use crate::optics::camera::CameraModel;
use crate::optics::floor::{FloorFrame, FloorPlane, Intrinsics};
use serde::{Deserialize, Serialize};

/// Where one number of the camera came from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CameraSource {
    /// Given by the user (a flag, the server's settings).
    Given,
    /// From the photo's EXIF 35 mm-equivalent focal length, millimetres.
    Exif {
        /// The focal length, millimetres (35 mm equivalent).
        focal_35mm: f64,
    },
    /// A typical value, nobody measured it.
    Assumed,
}

impl std::fmt::Display for CameraSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CameraSource::Given => f.write_str("given"),
            CameraSource::Exif { focal_35mm } => {
                write!(f, "EXIF focal length {focal_35mm:.0} mm (35 mm equivalent)")
            }
            CameraSource::Assumed => f.write_str("assumed"),
        }
    }
}

/// A pinhole camera over a flat floor (a photo without depth map).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FlatFloorCamera {
    /// Height, pitch and intrinsics, metres, degrees and pixels.
    pub camera: CameraModel,
    /// Horizontal field of view, degrees.
    pub hfov_deg: f64,
    /// Where the height came from.
    pub height_from: CameraSource,
    /// Where the pitch came from.
    pub pitch_from: CameraSource,
    /// Where the field of view came from.
    pub hfov_from: CameraSource,
}

/// The camera of one photo, as perception used it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "model", rename_all = "snake_case")]
pub enum PhotoCamera {
    /// A pinhole camera over a flat floor (no depth map).
    FlatFloor(FlatFloorCamera),
    /// The floor plane fitted in a depth map, seen by the depth camera.
    Depth {
        /// The floor plane in the depth camera's frame.
        floor: FloorPlane,
        /// The depth camera's matrix, depth pixels.
        intrinsics: Intrinsics,
        /// Depth pixels per photo pixel.
        scale: f64,
    },
}

impl PhotoCamera {
    /// The assumed flat-floor camera ([`CameraModel::assumed`]) for a photo of this size, pixels.
    pub fn assumed(width_px: u32, height_px: u32) -> PhotoCamera {
        PhotoCamera::FlatFloor(FlatFloorCamera {
            camera: CameraModel::assumed(width_px, height_px),
            hfov_deg: crate::optics::camera::ASSUMED_HFOV_DEG,
            height_from: CameraSource::Assumed,
            pitch_from: CameraSource::Assumed,
            hfov_from: CameraSource::Assumed,
        })
    }

    /// The photo pixel where a floor point appears, if in front of the camera.
    pub fn pixel(&self, p: FloorPoint) -> Option<(f64, f64)> {
        match self {
            PhotoCamera::FlatFloor(f) => f.camera.project(p),
            PhotoCamera::Depth {
                floor,
                intrinsics,
                scale,
            } => intrinsics
                .project(FloorFrame::of(floor).to_camera(p, 0.0))
                .map(|(u, v)| (u / scale, v / scale)),
        }
    }

    /// Where the ray through photo pixel (u, v) meets the floor, metres;
    /// `None` at or above the horizon (the pixel is not on the floor).
    pub fn floor_point(&self, u: f64, v: f64) -> Option<FloorPoint> {
        match self {
            PhotoCamera::FlatFloor(f) => f.camera.floor_point(u, v),
            PhotoCamera::Depth {
                floor,
                intrinsics,
                scale,
            } => {
                let ray = intrinsics.back_project(u * scale, v * scale, 1.0);
                let n = floor.normal;
                let along = n[0] * ray[0] + n[1] * ray[1] + n[2] * ray[2];
                // n . (t ray) + d = 0; the floor is below the camera, so t > 0.
                let t = -floor.d / along;
                if !(t.is_finite() && t > 0.0) {
                    return None;
                }
                let (p, _) = FloorFrame::of(floor).to_floor([ray[0] * t, ray[1] * t, ray[2] * t]);
                Some(p)
            }
        }
    }

    /// The relative uncertainty of a floor position it gives (flat floor ±30%, depth ±5%).
    pub fn relative_uncertainty(&self) -> f64 {
        match self {
            PhotoCamera::FlatFloor(_) => crate::optics::camera::FLAT_FLOOR_RELATIVE_UNCERTAINTY,
            PhotoCamera::Depth { .. } => 0.05,
        }
    }

    /// One line for a reader: the numbers and where they came from.
    pub fn describe(&self) -> String {
        match self {
            PhotoCamera::FlatFloor(f) => format!(
                "flat floor: height {:.2} m ({}), pitch {:.0} deg down ({}), field of view {:.0} deg ({})",
                f.camera.height_m,
                f.height_from,
                f.camera.pitch_deg,
                f.pitch_from,
                f.hfov_deg,
                f.hfov_from
            ),
            PhotoCamera::Depth { floor, scale, .. } => format!(
                "depth map: floor plane fitted {:.2} m below the camera ({:.0}% of points on it), {scale:.2} depth pixels per photo pixel",
                floor.d,
                floor.inlier_fraction * 100.0
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_flat_floor_camera_projects_as_its_model_and_round_trips() {
        let camera = CameraModel::with_fov(640, 480, 0.9, 25.0, 70.0);
        let pc = PhotoCamera::FlatFloor(FlatFloorCamera {
            camera,
            hfov_deg: 70.0,
            height_from: CameraSource::Given,
            pitch_from: CameraSource::Given,
            hfov_from: CameraSource::Exif { focal_35mm: 26.0 },
        });
        let p = FloorPoint::new(0.3, 2.0);
        assert_eq!(pc.pixel(p), camera.project(p));
        assert_ne!(pc.pixel(p), CameraModel::assumed(640, 480).project(p));
        let json = serde_json::to_string(&pc).expect("json");
        assert!(json.contains("\"model\":\"flat_floor\""), "{json}");
        let back: PhotoCamera = serde_json::from_str(&json).expect("back");
        assert_eq!(back, pc);
        assert!(
            pc.describe().contains("height 0.90 m (given)"),
            "{}",
            pc.describe()
        );
        assert!(
            pc.describe().contains("EXIF focal length 26 mm"),
            "{}",
            pc.describe()
        );
    }
}
