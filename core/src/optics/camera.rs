//! A pinhole camera over a flat floor: where an image pixel meets the floor,
//! and how far and how large things are, when there is no depth map.

use crate::geometry::FloorPoint;
use serde::{Deserialize, Serialize};

/// Relative one-sigma uncertainty of distances from the flat-floor model.
pub const FLAT_FLOOR_RELATIVE_UNCERTAINTY: f64 = 0.3;

/// A typical phone or robot camera's height above the floor, metres.
pub const ASSUMED_HEIGHT_M: f64 = 1.2;
/// A typical downward tilt, degrees.
pub const ASSUMED_PITCH_DEG: f64 = 15.0;
/// A typical horizontal field of view, degrees.
pub const ASSUMED_HFOV_DEG: f64 = 60.0;

/// An assumed or calibrated camera: height above the floor, downward pitch
/// and intrinsics in pixels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CameraModel {
    /// Height of the optical centre above the floor, metres.
    pub height_m: f64,
    /// Downward tilt of the optical axis from horizontal, degrees.
    pub pitch_deg: f64,
    /// Focal length, pixels (x).
    pub fx: f64,
    /// Focal length, pixels (y).
    pub fy: f64,
    /// Principal point, pixels (x).
    pub cx: f64,
    /// Principal point, pixels (y).
    pub cy: f64,
}

impl CameraModel {
    /// A typical phone or robot camera for an image of this size: 1.2 m up,
    /// tilted 15 degrees down, 60 degrees horizontal field of view.
    pub fn assumed(width_px: u32, height_px: u32) -> Self {
        Self::with_fov(
            width_px,
            height_px,
            ASSUMED_HEIGHT_M,
            ASSUMED_PITCH_DEG,
            ASSUMED_HFOV_DEG,
        )
    }

    /// A camera `height_m` above the floor, tilted `pitch_deg` down, with a
    /// horizontal field of view of `hfov_deg`, square pixels, centred.
    pub fn with_fov(
        width_px: u32,
        height_px: u32,
        height_m: f64,
        pitch_deg: f64,
        hfov_deg: f64,
    ) -> Self {
        let f = f64::from(width_px) / 2.0 / (hfov_deg.clamp(1.0, 179.0) / 2.0).to_radians().tan();
        CameraModel {
            height_m,
            pitch_deg,
            fx: f,
            fy: f,
            cx: f64::from(width_px) / 2.0,
            cy: f64::from(height_px) / 2.0,
        }
    }

    /// Horizontal field of view of a lens with this 35 mm-equivalent focal length, degrees.
    pub fn hfov_from_35mm(focal_35mm: f64) -> f64 {
        2.0 * (36.0 / (2.0 * focal_35mm)).atan().to_degrees()
    }

    /// Where the ray through pixel (u, v) meets the floor, in the floor frame
    /// (origin below the camera, `x` right, `y` forward), metres. `None` at or
    /// above the horizon.
    pub fn floor_point(&self, u: f64, v: f64) -> Option<FloorPoint> {
        let (s, c) = self.pitch_deg.to_radians().sin_cos();
        // Camera ray (x right, y down, z forward), rotated by the pitch into
        // world axes (x right, up, forward).
        let (xc, yc) = ((u - self.cx) / self.fx, (v - self.cy) / self.fy);
        let down = yc * c + s;
        let forward = c - yc * s;
        if down <= 1e-6 {
            return None;
        }
        let t = self.height_m / down;
        let p = FloorPoint::new(xc * t, forward * t);
        (p.y_m > 0.0).then_some(p)
    }

    /// The pixel where a floor point appears, if in front of the camera.
    pub fn project(&self, p: FloorPoint) -> Option<(f64, f64)> {
        let (s, c) = self.pitch_deg.to_radians().sin_cos();
        let z = p.y_m * c + self.height_m * s;
        if z <= 1e-6 {
            return None;
        }
        let y = self.height_m * c - p.y_m * s;
        Some((self.cx + self.fx * p.x_m / z, self.cy + self.fy * y / z))
    }

    /// Distance from the camera's centre to a floor point, metres.
    pub fn range_m(&self, p: FloorPoint) -> f64 {
        (p.x_m * p.x_m + p.y_m * p.y_m + self.height_m * self.height_m).sqrt()
    }

    /// Height in metres of an upright object whose base is at `base` and whose
    /// top appears at image row `v_top`: where the ray through the top meets
    /// the vertical plane through the base.
    pub fn height_at(&self, base: FloorPoint, u: f64, v_top: f64) -> f64 {
        let (s, c) = self.pitch_deg.to_radians().sin_cos();
        let (_, yc) = ((u - self.cx) / self.fx, (v_top - self.cy) / self.fy);
        let down = yc * c + s;
        let forward = c - yc * s;
        if forward <= 1e-6 {
            return 0.0;
        }
        let t = base.y_m / forward;
        (self.height_m - down * t).max(0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn principal_ray_meets_the_floor_at_height_over_tan_pitch() {
        let cam = CameraModel::assumed(640, 480);
        let p = cam.floor_point(320.0, 240.0).unwrap();
        let expect = 1.2 / 15f64.to_radians().tan();
        assert!((p.y_m - expect).abs() < 1e-9 && p.x_m.abs() < 1e-12);
        // Lower in the image is nearer; above the horizon there is no floor.
        assert!(cam.floor_point(320.0, 470.0).unwrap().y_m < p.y_m);
        assert!(cam.floor_point(320.0, 0.0).is_none());
    }

    #[test]
    fn field_of_view_from_a_35mm_focal_length() {
        // A 36 mm wide frame behind an 18 mm lens sees 90 degrees.
        assert!((CameraModel::hfov_from_35mm(18.0) - 90.0).abs() < 1e-9);
        assert!((CameraModel::hfov_from_35mm(75.0) - 27.0).abs() < 0.1);
        let c = CameraModel::with_fov(640, 480, 1.0, 10.0, 90.0);
        assert!((c.fx - 320.0).abs() < 1e-9);
    }

    #[test]
    fn projection_inverts_floor_point() {
        let cam = CameraModel::assumed(640, 480);
        for (u, v) in [(100.0, 300.0), (320.0, 240.0), (600.0, 470.0)] {
            let p = cam.floor_point(u, v).unwrap();
            let (u2, v2) = cam.project(p).unwrap();
            assert!(
                (u - u2).abs() < 1e-6 && (v - v2).abs() < 1e-6,
                "{u},{v} -> {u2},{v2}"
            );
        }
    }

    #[test]
    fn height_of_an_object_from_its_top_row() {
        let cam = CameraModel::assumed(640, 480);
        let base = cam.floor_point(320.0, 400.0).unwrap();
        // An object as tall as the camera has its top on the horizon row.
        let horizon = cam.cy - cam.fy * 15f64.to_radians().tan();
        assert!((cam.height_at(base, 320.0, horizon) - 1.2).abs() < 1e-9);
        assert!(cam.height_at(base, 320.0, 400.0) < 1e-9);
    }
}
