//! Where a view was taken from in a robot's map. A photo's scene lives in
//! its floor frame (origin on the floor below the camera, `y` the camera's
//! heading along the floor, `x` to its right); a robot that files an
//! observation says where its camera stood in its own map, so the scene
//! can be read in the map and commands go out in the frame the robot
//! navigates in (REP 103: `x` forward, `y` left, `z` up, yaw
//! counter-clockwise from `x`).

use crate::geometry::FloorPoint;
use serde::{Deserialize, Serialize};

/// Longest map frame name, characters.
pub const MAX_FRAME_ID_CHARS: usize = 64;
/// Farthest a pose may lie from the map's origin, metres (a home, not a city).
pub const MAX_MAP_EXTENT_M: f64 = 10_000.0;

/// A view's place in a robot's map.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Viewpoint {
    /// The map frame's name, as the robot's navigation uses it (`map`).
    pub frame_id: String,
    /// The robot that filed the view.
    pub robot_id: i64,
    /// When the camera captured it, milliseconds since the Unix epoch.
    pub captured_ms: i64,
    /// The floor frame's origin (the floor below the camera) in the map, metres.
    pub origin_m: [f64; 2],
    /// The camera's heading in the map, radians counter-clockwise from the
    /// map's `x`: the floor frame's `y` axis.
    pub heading_rad: f64,
    /// The camera's height above the floor, metres, as the robot gave it.
    pub camera_height_m: f64,
}

impl Viewpoint {
    /// Checks what a robot may have got wrong: a frame name of 1 to
    /// [`MAX_FRAME_ID_CHARS`] characters (letters, digits, `_ / -`), finite
    /// numbers within [`MAX_MAP_EXTENT_M`], a camera above the floor.
    pub fn check(&self) -> Result<(), String> {
        let id_ok = !self.frame_id.is_empty()
            && self.frame_id.chars().count() <= MAX_FRAME_ID_CHARS
            && self
                .frame_id
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "_/-".contains(c));
        if !id_ok {
            return Err(format!(
                "frame_id must be 1 to {MAX_FRAME_ID_CHARS} letters, digits, '_', '/' or '-'; got {:?}",
                self.frame_id
            ));
        }
        let on_map = |v: f64| v.is_finite() && v.abs() <= MAX_MAP_EXTENT_M;
        if !(on_map(self.origin_m[0]) && on_map(self.origin_m[1])) {
            return Err(format!(
                "the camera's position must be finite and within {MAX_MAP_EXTENT_M} m of the map's origin; got {:?}",
                self.origin_m
            ));
        }
        if !self.heading_rad.is_finite() {
            return Err(format!(
                "the camera's yaw must be finite; got {}",
                self.heading_rad
            ));
        }
        if !(self.camera_height_m.is_finite() && (0.05..=5.0).contains(&self.camera_height_m)) {
            return Err(format!(
                "the camera's height above the floor must be from 0.05 to 5 m; got {}",
                self.camera_height_m
            ));
        }
        Ok(())
    }

    /// A floor-frame point in the map, metres.
    pub fn to_map(&self, p: FloorPoint) -> [f64; 2] {
        let (s, c) = self.heading_rad.sin_cos();
        // Floor x (the camera's right) is the heading turned clockwise.
        [
            self.origin_m[0] + p.x_m * s + p.y_m * c,
            self.origin_m[1] - p.x_m * c + p.y_m * s,
        ]
    }

    /// A map point in the floor frame, metres.
    pub fn to_floor(&self, map: [f64; 2]) -> FloorPoint {
        let (s, c) = self.heading_rad.sin_cos();
        let (dx, dy) = (map[0] - self.origin_m[0], map[1] - self.origin_m[1]);
        FloorPoint::new(dx * s - dy * c, dx * c + dy * s)
    }

    /// A floor-frame heading (radians counter-clockwise from floor `x`) in
    /// the map, wrapped to (-pi, pi].
    pub fn yaw_to_map(&self, yaw_rad: f64) -> f64 {
        wrap(yaw_rad + self.heading_rad - std::f64::consts::FRAC_PI_2)
    }

    /// In words, for the scene's notes.
    pub fn describe(&self) -> String {
        format!(
            "filed by robot {}: the camera stood at ({:.2}, {:.2}) m in its {} frame, {:.2} m above the floor, heading {:.0} deg",
            self.robot_id,
            self.origin_m[0],
            self.origin_m[1],
            self.frame_id,
            self.camera_height_m,
            self.heading_rad.to_degrees()
        )
    }
}

/// An angle in (-pi, pi], radians.
pub fn wrap(a: f64) -> f64 {
    use std::f64::consts::PI;
    let r = a.rem_euclid(2.0 * PI);
    if r > PI { r - 2.0 * PI } else { r }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    fn at(x: f64, y: f64, heading: f64) -> Viewpoint {
        Viewpoint {
            frame_id: "map".into(),
            robot_id: 1,
            captured_ms: 0,
            origin_m: [x, y],
            heading_rad: heading,
            camera_height_m: 1.0,
        }
    }

    #[test]
    fn a_camera_facing_the_maps_y_keeps_the_axes() {
        let v = at(0.0, 0.0, FRAC_PI_2);
        let m = v.to_map(FloorPoint::new(1.0, 2.0));
        assert!(
            (m[0] - 1.0).abs() < 1e-12 && (m[1] - 2.0).abs() < 1e-12,
            "{m:?}"
        );
        assert!((v.yaw_to_map(0.3) - 0.3).abs() < 1e-12);
    }

    #[test]
    fn ahead_is_the_heading_and_right_is_clockwise_of_it() {
        // Facing the map's x from (3, 1): 2 m ahead is (5, 1), 1 m right is (3, 0).
        let v = at(3.0, 1.0, 0.0);
        let ahead = v.to_map(FloorPoint::new(0.0, 2.0));
        let right = v.to_map(FloorPoint::new(1.0, 0.0));
        assert!((ahead[0] - 5.0).abs() < 1e-12 && (ahead[1] - 1.0).abs() < 1e-12);
        assert!((right[0] - 3.0).abs() < 1e-12 && right[1].abs() < 1e-12);
        // A pose facing ahead in the floor frame (yaw pi/2) faces the heading.
        assert!(v.yaw_to_map(FRAC_PI_2).abs() < 1e-12);
    }

    #[test]
    fn to_floor_undoes_to_map() {
        for h in [-2.5, -FRAC_PI_2, 0.0, 0.7, PI] {
            let v = at(-4.0, 2.5, h);
            let p = FloorPoint::new(-1.25, 3.5);
            let back = v.to_floor(v.to_map(p));
            assert!(back.distance(p) < 1e-9, "{h}: {back:?}");
        }
    }

    #[test]
    fn angles_wrap_to_one_turn() {
        assert!((wrap(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap(-PI) - PI).abs() < 1e-12);
        assert!((wrap(0.5) - 0.5).abs() < 1e-12);
    }
}
