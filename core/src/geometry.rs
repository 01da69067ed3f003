//! Plane geometry in two frames: image pixels and the floor plane in metres.
//!
//! The floor frame has its origin below the camera, `x` to the right and `y`
//! forward (away from the camera), both in metres. Image coordinates are
//! pixels with the origin at the top-left corner.

use serde::{Deserialize, Serialize};

/// A point on the floor plane, metres. Serialised as `[x, y]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "[f64; 2]", into = "[f64; 2]")]
pub struct FloorPoint {
    /// Metres to the right of the camera.
    pub x_m: f64,
    /// Metres in front of the camera.
    pub y_m: f64,
}

/// A coordinate that is not a finite number.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("coordinates must be finite numbers, got [{0}, {1}]")]
pub struct NotFinite(pub f64, pub f64);

impl TryFrom<[f64; 2]> for FloorPoint {
    type Error = NotFinite;
    fn try_from([x, y]: [f64; 2]) -> Result<Self, NotFinite> {
        if x.is_finite() && y.is_finite() {
            Ok(FloorPoint { x_m: x, y_m: y })
        } else {
            Err(NotFinite(x, y))
        }
    }
}

impl From<FloorPoint> for [f64; 2] {
    fn from(p: FloorPoint) -> [f64; 2] {
        [p.x_m, p.y_m]
    }
}

impl FloorPoint {
    /// A point from finite coordinates in metres.
    pub const fn new(x_m: f64, y_m: f64) -> Self {
        FloorPoint { x_m, y_m }
    }

    /// Euclidean distance in metres.
    pub fn distance(self, other: FloorPoint) -> f64 {
        (self.x_m - other.x_m).hypot(self.y_m - other.y_m)
    }

    fn sub(self, o: FloorPoint) -> (f64, f64) {
        (self.x_m - o.x_m, self.y_m - o.y_m)
    }

    /// Linear interpolation: `t = 0` is `self`, `t = 1` is `other`.
    pub fn lerp(self, other: FloorPoint, t: f64) -> FloorPoint {
        FloorPoint::new(
            self.x_m + (other.x_m - self.x_m) * t,
            self.y_m + (other.y_m - self.y_m) * t,
        )
    }
}

/// A straight segment on the floor, metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Segment {
    /// Start point.
    pub from: FloorPoint,
    /// End point.
    pub to: FloorPoint,
}

impl Segment {
    /// Length in metres.
    pub fn length(&self) -> f64 {
        self.from.distance(self.to)
    }

    /// Heading of `from -> to` in degrees, counter-clockwise from the `x` axis, in `[0, 360)`.
    pub fn heading_deg(&self) -> f64 {
        let (dx, dy) = self.to.sub(self.from);
        dy.atan2(dx).to_degrees().rem_euclid(360.0)
    }

    /// Distance in metres from `p` to the closest point of the segment.
    pub fn distance_to(&self, p: FloorPoint) -> f64 {
        self.closest_point(p).distance(p)
    }

    /// The point of the segment closest to `p`.
    pub fn closest_point(&self, p: FloorPoint) -> FloorPoint {
        let (dx, dy) = self.to.sub(self.from);
        let len2 = dx * dx + dy * dy;
        if len2 <= f64::EPSILON {
            return self.from;
        }
        let (px, py) = p.sub(self.from);
        let t = ((px * dx + py * dy) / len2).clamp(0.0, 1.0);
        self.from.lerp(self.to, t)
    }

    /// The rectangle of the given full width centred on this segment.
    pub fn corridor(&self, width_m: f64) -> Polygon {
        let (dx, dy) = self.to.sub(self.from);
        let len = dx.hypot(dy).max(f64::EPSILON);
        let (nx, ny) = (-dy / len * width_m / 2.0, dx / len * width_m / 2.0);
        Polygon(vec![
            FloorPoint::new(self.from.x_m + nx, self.from.y_m + ny),
            FloorPoint::new(self.from.x_m - nx, self.from.y_m - ny),
            FloorPoint::new(self.to.x_m - nx, self.to.y_m - ny),
            FloorPoint::new(self.to.x_m + nx, self.to.y_m + ny),
        ])
    }
}

/// An axis-aligned rectangle on the floor, metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FloorRect {
    /// Smallest `x`.
    pub min_x: f64,
    /// Smallest `y`.
    pub min_y: f64,
    /// Largest `x`.
    pub max_x: f64,
    /// Largest `y`.
    pub max_y: f64,
}

impl FloorRect {
    /// The rectangle centred at `c` with the given width (along `x`) and depth (along `y`).
    pub fn centred(c: FloorPoint, width_m: f64, depth_m: f64) -> Self {
        FloorRect {
            min_x: c.x_m - width_m / 2.0,
            max_x: c.x_m + width_m / 2.0,
            min_y: c.y_m - depth_m / 2.0,
            max_y: c.y_m + depth_m / 2.0,
        }
    }

    /// Area in square metres.
    pub fn area(&self) -> f64 {
        (self.max_x - self.min_x).max(0.0) * (self.max_y - self.min_y).max(0.0)
    }

    /// Grows every side by `margin_m`.
    pub fn inflate(&self, margin_m: f64) -> Self {
        FloorRect {
            min_x: self.min_x - margin_m,
            min_y: self.min_y - margin_m,
            max_x: self.max_x + margin_m,
            max_y: self.max_y + margin_m,
        }
    }

    /// Distance in metres from `p` to the rectangle (0 inside).
    pub fn distance_to(&self, p: FloorPoint) -> f64 {
        let dx = (self.min_x - p.x_m).max(p.x_m - self.max_x).max(0.0);
        let dy = (self.min_y - p.y_m).max(p.y_m - self.max_y).max(0.0);
        dx.hypot(dy)
    }

    /// Distance in metres from a segment to the rectangle (0 when they touch).
    pub fn distance_to_segment(&self, s: &Segment) -> f64 {
        if self.polygon().intersects_segment(s) {
            return 0.0;
        }
        let corners = self.polygon();
        let from_corners = corners.0.iter().map(|c| s.distance_to(*c));
        let from_ends = [self.distance_to(s.from), self.distance_to(s.to)];
        from_corners.chain(from_ends).fold(f64::INFINITY, f64::min)
    }

    /// The centre point.
    pub fn centre(&self) -> FloorPoint {
        FloorPoint::new(
            (self.min_x + self.max_x) / 2.0,
            (self.min_y + self.max_y) / 2.0,
        )
    }

    /// The four corners counter-clockwise.
    pub fn polygon(&self) -> Polygon {
        Polygon(vec![
            FloorPoint::new(self.min_x, self.min_y),
            FloorPoint::new(self.max_x, self.min_y),
            FloorPoint::new(self.max_x, self.max_y),
            FloorPoint::new(self.min_x, self.max_y),
        ])
    }

    /// Smallest rectangle holding both.
    pub fn union(&self, o: &FloorRect) -> FloorRect {
        FloorRect {
            min_x: self.min_x.min(o.min_x),
            min_y: self.min_y.min(o.min_y),
            max_x: self.max_x.max(o.max_x),
            max_y: self.max_y.max(o.max_y),
        }
    }
}

/// A simple polygon on the floor, metres, vertices in order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Polygon(pub Vec<FloorPoint>);

impl Polygon {
    /// Signed area by the shoelace formula (positive when counter-clockwise), square metres.
    pub fn signed_area(&self) -> f64 {
        let n = self.0.len();
        (0..n)
            .map(|i| {
                let (a, b) = (self.0[i], self.0[(i + 1) % n]);
                a.x_m * b.y_m - b.x_m * a.y_m
            })
            .sum::<f64>()
            / 2.0
    }

    /// Area in square metres.
    pub fn area(&self) -> f64 {
        self.signed_area().abs()
    }

    /// Counter-clockwise copy.
    fn ccw(&self) -> Polygon {
        if self.signed_area() < 0.0 {
            Polygon(self.0.iter().rev().copied().collect())
        } else {
            self.clone()
        }
    }

    /// Whether `p` lies inside or on the border (even-odd rule).
    pub fn contains(&self, p: FloorPoint) -> bool {
        let n = self.0.len();
        let mut inside = false;
        let mut j = n.wrapping_sub(1);
        for i in 0..n {
            let (a, b) = (self.0[i], self.0[j]);
            if (a.y_m > p.y_m) != (b.y_m > p.y_m) {
                let x = (b.x_m - a.x_m) * (p.y_m - a.y_m) / (b.y_m - a.y_m) + a.x_m;
                if p.x_m <= x {
                    inside = !inside;
                }
            }
            j = i;
        }
        inside
    }

    /// Whether the segment crosses the border or lies inside.
    pub fn intersects_segment(&self, s: &Segment) -> bool {
        if self.contains(s.from) || self.contains(s.to) {
            return true;
        }
        let n = self.0.len();
        (0..n).any(|i| segments_cross(s.from, s.to, self.0[i], self.0[(i + 1) % n]))
    }

    /// Area in square metres shared with another convex polygon (Sutherland–Hodgman).
    /// Both polygons must be convex.
    pub fn convex_intersection_area(&self, clip: &Polygon) -> f64 {
        let clip = clip.ccw();
        let mut out = self.ccw().0;
        let n = clip.0.len();
        for i in 0..n {
            if out.is_empty() {
                break;
            }
            let (a, b) = (clip.0[i], clip.0[(i + 1) % n]);
            let input = std::mem::take(&mut out);
            let m = input.len();
            for j in 0..m {
                let (p, q) = (input[j], input[(j + 1) % m]);
                let (pin, qin) = (cross(a, b, p) >= 0.0, cross(a, b, q) >= 0.0);
                if pin {
                    out.push(p);
                }
                if pin != qin {
                    out.push(line_intersection(a, b, p, q));
                }
            }
        }
        if out.len() < 3 {
            0.0
        } else {
            Polygon(out).area()
        }
    }

    /// Axis-aligned bounds.
    pub fn bounds(&self) -> FloorRect {
        let init = FloorRect {
            min_x: f64::INFINITY,
            min_y: f64::INFINITY,
            max_x: f64::NEG_INFINITY,
            max_y: f64::NEG_INFINITY,
        };
        self.0.iter().fold(init, |r, p| FloorRect {
            min_x: r.min_x.min(p.x_m),
            min_y: r.min_y.min(p.y_m),
            max_x: r.max_x.max(p.x_m),
            max_y: r.max_y.max(p.y_m),
        })
    }
}

fn cross(a: FloorPoint, b: FloorPoint, p: FloorPoint) -> f64 {
    (b.x_m - a.x_m) * (p.y_m - a.y_m) - (b.y_m - a.y_m) * (p.x_m - a.x_m)
}

fn line_intersection(a: FloorPoint, b: FloorPoint, p: FloorPoint, q: FloorPoint) -> FloorPoint {
    let (cp, cq) = (cross(a, b, p), cross(a, b, q));
    let t = cp / (cp - cq);
    p.lerp(q, t)
}

fn segments_cross(p1: FloorPoint, p2: FloorPoint, q1: FloorPoint, q2: FloorPoint) -> bool {
    let d1 = cross(q1, q2, p1);
    let d2 = cross(q1, q2, p2);
    let d3 = cross(p1, p2, q1);
    let d4 = cross(p1, p2, q2);
    ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0))
        && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0))
}

/// A point in the image, pixels from the top-left corner. Serialised as `[x, y]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "[f64; 2]", into = "[f64; 2]")]
pub struct PixelPoint {
    /// Column in pixels.
    pub x_px: f64,
    /// Row in pixels.
    pub y_px: f64,
}

impl TryFrom<[f64; 2]> for PixelPoint {
    type Error = NotFinite;
    fn try_from([x, y]: [f64; 2]) -> Result<Self, NotFinite> {
        if x.is_finite() && y.is_finite() {
            Ok(PixelPoint { x_px: x, y_px: y })
        } else {
            Err(NotFinite(x, y))
        }
    }
}

impl From<PixelPoint> for [f64; 2] {
    fn from(p: PixelPoint) -> [f64; 2] {
        [p.x_px, p.y_px]
    }
}

/// An image box `[xmin, ymin, xmax, ymax]` in pixels, with `xmin <= xmax` and `ymin <= ymax`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "[f64; 4]", into = "[f64; 4]")]
pub struct PixelBox {
    xmin: f64,
    ymin: f64,
    xmax: f64,
    ymax: f64,
}

/// A box whose corners are out of order or not finite.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "a box is [xmin, ymin, xmax, ymax] in pixels with xmin <= xmax and ymin <= ymax, got {0:?}"
)]
pub struct InvalidBox(pub [f64; 4]);

impl TryFrom<[f64; 4]> for PixelBox {
    type Error = InvalidBox;
    fn try_from(v: [f64; 4]) -> Result<Self, InvalidBox> {
        PixelBox::new(v[0], v[1], v[2], v[3])
    }
}

impl From<PixelBox> for [f64; 4] {
    fn from(b: PixelBox) -> [f64; 4] {
        [b.xmin, b.ymin, b.xmax, b.ymax]
    }
}

impl PixelBox {
    /// Parses corners in pixels.
    pub fn new(xmin: f64, ymin: f64, xmax: f64, ymax: f64) -> Result<Self, InvalidBox> {
        let all = [xmin, ymin, xmax, ymax];
        if all.iter().all(|v| v.is_finite()) && xmin <= xmax && ymin <= ymax {
            Ok(PixelBox {
                xmin,
                ymin,
                xmax,
                ymax,
            })
        } else {
            Err(InvalidBox(all))
        }
    }

    /// Left edge, pixels.
    pub fn xmin(&self) -> f64 {
        self.xmin
    }
    /// Top edge, pixels.
    pub fn ymin(&self) -> f64 {
        self.ymin
    }
    /// Right edge, pixels.
    pub fn xmax(&self) -> f64 {
        self.xmax
    }
    /// Bottom edge, pixels.
    pub fn ymax(&self) -> f64 {
        self.ymax
    }

    /// Area in square pixels.
    pub fn area(&self) -> f64 {
        (self.xmax - self.xmin) * (self.ymax - self.ymin)
    }

    /// Centre of the box.
    pub fn centre(&self) -> PixelPoint {
        PixelPoint {
            x_px: (self.xmin + self.xmax) / 2.0,
            y_px: (self.ymin + self.ymax) / 2.0,
        }
    }

    /// Whether a point is in the box, its edges included.
    pub fn contains(&self, p: PixelPoint) -> bool {
        (self.xmin..=self.xmax).contains(&p.x_px) && (self.ymin..=self.ymax).contains(&p.y_px)
    }

    /// Intersection over union with another box, in [0, 1].
    pub fn iou(&self, o: &PixelBox) -> f64 {
        let inter = self.intersection_area(o);
        let union = self.area() + o.area() - inter;
        if union <= 0.0 { 0.0 } else { inter / union }
    }

    /// Area in square pixels shared with another box.
    pub fn intersection_area(&self, o: &PixelBox) -> f64 {
        let w = (self.xmax.min(o.xmax) - self.xmin.max(o.xmin)).max(0.0);
        let h = (self.ymax.min(o.ymax) - self.ymin.max(o.ymin)).max(0.0);
        w * h
    }

    /// Whether the box lies inside an image of the given size in pixels.
    pub fn within(&self, width_px: u32, height_px: u32) -> bool {
        self.xmin >= 0.0
            && self.ymin >= 0.0
            && self.xmax <= f64::from(width_px)
            && self.ymax <= f64::from(height_px)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segment_distance_and_heading() {
        let s = Segment {
            from: FloorPoint::new(0.0, 0.0),
            to: FloorPoint::new(0.0, 2.0),
        };
        assert!((s.heading_deg() - 90.0).abs() < 1e-9);
        assert!((s.distance_to(FloorPoint::new(1.0, 1.0)) - 1.0).abs() < 1e-9);
        assert!((s.distance_to(FloorPoint::new(0.0, 3.0)) - 1.0).abs() < 1e-9);
    }

    #[test]
    fn intersection_of_square_and_rotated_corridor() {
        let sq = FloorRect::centred(FloorPoint::new(0.0, 0.0), 2.0, 2.0).polygon();
        let half = FloorRect {
            min_x: 0.0,
            min_y: -5.0,
            max_x: 5.0,
            max_y: 5.0,
        }
        .polygon();
        assert!((sq.convex_intersection_area(&half) - 2.0).abs() < 1e-9);
        let diag = Segment {
            from: FloorPoint::new(-3.0, -3.0),
            to: FloorPoint::new(3.0, 3.0),
        }
        .corridor(0.1);
        let a = sq.convex_intersection_area(&diag);
        // The band |x - y| <= c inside [-1, 1]^2 has area 4 - (2 - c)^2.
        let c = 0.05 * 2f64.sqrt();
        assert!((a - (4.0 - (2.0 - c) * (2.0 - c))).abs() < 1e-6, "{a}");
        let far = FloorRect::centred(FloorPoint::new(10.0, 0.0), 1.0, 1.0).polygon();
        assert_eq!(sq.convex_intersection_area(&far), 0.0);
    }

    #[test]
    fn box_with_swapped_corners_is_refused() {
        assert!(PixelBox::new(10.0, 0.0, 5.0, 5.0).is_err());
        let b = PixelBox::new(0.0, 0.0, 10.0, 10.0).unwrap();
        let c = PixelBox::new(5.0, 5.0, 20.0, 20.0).unwrap();
        assert_eq!(b.intersection_area(&c), 25.0);
    }

    #[test]
    fn a_box_contains_the_points_on_its_edges_and_not_beyond() {
        let b = PixelBox::new(0.0, 0.0, 10.0, 10.0).unwrap();
        let at = |x_px, y_px| b.contains(PixelPoint { x_px, y_px });
        assert!(at(5.0, 5.0) && at(0.0, 10.0) && at(10.0, 0.0));
        assert!(!at(10.5, 5.0) && !at(5.0, -0.1));
    }

    #[test]
    fn rect_to_segment_distance() {
        let r = FloorRect::centred(FloorPoint::new(0.0, 2.0), 0.4, 0.4);
        let through = Segment {
            from: FloorPoint::new(0.0, 0.0),
            to: FloorPoint::new(0.0, 4.0),
        };
        assert_eq!(r.distance_to_segment(&through), 0.0);
        let beside = Segment {
            from: FloorPoint::new(1.2, 0.0),
            to: FloorPoint::new(1.2, 4.0),
        };
        assert!((r.distance_to_segment(&beside) - 1.0).abs() < 1e-9);
    }
}
