//! The floor seen by a depth camera: the pinhole intrinsics, the floor
//! plane in the camera's frame and the floor frame built on it (the
//! geometry both depth perception and the photo's projection read).
//! Reading intrinsics from text is `Intrinsics::parse`, in
//! [`crate::perception::depth`], whose errors it gives.

use crate::geometry::FloorPoint;
use serde::{Deserialize, Serialize};

/// Pinhole intrinsics in pixels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    /// Focal length x, pixels.
    pub fx: f64,
    /// Focal length y, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
}

impl Intrinsics {
    /// The pixel of a camera-frame point, if in front of the camera.
    pub fn project(&self, p: [f64; 3]) -> Option<(f64, f64)> {
        (p[2] > 1e-6).then(|| {
            (
                self.cx + self.fx * p[0] / p[2],
                self.cy + self.fy * p[1] / p[2],
            )
        })
    }

    /// The camera-frame point (x right, y down, z forward), metres, of pixel (u, v) at depth z.
    pub fn back_project(&self, u: f64, v: f64, z: f64) -> [f64; 3] {
        [(u - self.cx) * z / self.fx, (v - self.cy) * z / self.fy, z]
    }
}

/// The floor plane n . p + d = 0 in the camera frame, n a unit vector pointing up (towards the camera).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FloorPlane {
    /// Unit normal, camera frame.
    pub normal: [f64; 3],
    /// Offset: the camera's height above the floor, metres.
    pub d: f64,
    /// Share of sampled points within [`FLOOR_INLIER_M`](crate::perception::depth::FLOOR_INLIER_M) of it.
    pub inlier_fraction: f64,
}

/// The floor frame: origin below the camera, `y` the camera's forward
/// direction along the floor, `x` to its right, heights along the normal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FloorFrame {
    origin: [f64; 3],
    right: [f64; 3],
    forward: [f64; 3],
    up: [f64; 3],
}

impl FloorFrame {
    /// The frame of a floor plane.
    pub fn of(plane: &FloorPlane) -> Self {
        let n = plane.normal;
        let z = [0.0, 0.0, 1.0];
        let f = sub(z, scale(n, dot(z, n)));
        let f = scale(f, 1.0 / norm(f).max(1e-12));
        FloorFrame {
            origin: scale(n, -plane.d),
            right: cross(f, n),
            forward: f,
            up: n,
        }
    }

    /// The camera-frame point of a floor point at a height above the floor, metres.
    pub fn to_camera(&self, p: FloorPoint, height_m: f64) -> [f64; 3] {
        let mut out = self.origin;
        for (i, o) in out.iter_mut().enumerate() {
            *o += self.right[i] * p.x_m + self.forward[i] * p.y_m + self.up[i] * height_m;
        }
        out
    }

    /// A camera-frame point on the floor plane and its height above it, metres.
    pub fn to_floor(&self, p: [f64; 3]) -> (FloorPoint, f64) {
        let v = sub(p, self.origin);
        (
            FloorPoint::new(dot(v, self.right), dot(v, self.forward)),
            dot(v, self.up),
        )
    }
}

pub(crate) fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

pub(crate) fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

pub(crate) fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

pub(crate) fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}

pub(crate) fn scale(a: [f64; 3], s: f64) -> [f64; 3] {
    [a[0] * s, a[1] * s, a[2] * s]
}
