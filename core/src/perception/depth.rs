//! Geometry from a depth map: back-projection with camera intrinsics, a
//! RANSAC fit of the floor plane, the floor frame, metric object sizes,
//! heights and distances, and the walkway passage seen in the view.

use crate::geometry::{FloorPoint, FloorRect, Segment};
use crate::measure::{MeasureSource, Measured};
pub use crate::optics::floor::{FloorFrame, FloorPlane, Intrinsics};
use crate::optics::floor::{cross, dot, norm, scale, sub};
use crate::perception::detection::Detection;
use crate::scene::{Footprint, Id, Passage, PassageKind, SceneDescription};
use crate::space::distance::DistanceField;
use crate::space::grid::{GridSpec, OccupancyGrid};
use crate::space::path::astar_cells;
use crate::units::Metres;

/// RANSAC iterations for the floor plane.
pub const RANSAC_ITERATIONS: usize = 300;
/// A point within this of the plane is on the floor, metres.
pub const FLOOR_INLIER_M: f64 = 0.03;
/// The floor normal is at most this far from the camera's "up", degrees.
pub const MAX_FLOOR_TILT_DEG: f64 = 50.0;
/// Points higher than this above the floor count as obstacles, metres.
pub const OBSTACLE_MIN_HEIGHT_M: f64 = 0.1;
/// Points higher than this do not block the floor (ceilings, lamps), metres.
pub const OBSTACLE_MAX_HEIGHT_M: f64 = 1.9;
/// Cell size of the top-down grid, metres.
pub const TOP_DOWN_RESOLUTION_M: f64 = 0.05;

/// The depth pixels per photo pixel a scale may give: from a depth map 64
/// times smaller than the photo to one 64 times larger.
pub const SCALE_RANGE: (f64, f64) = (1.0 / 64.0, 64.0);

/// Most samples taken along each side of an object's box (the inner half),
/// whatever its size or the scale: what bounds the work per object.
const SAMPLES_PER_SIDE: usize = 25;

/// The largest focal length or principal point an intrinsics matrix may
/// give, pixels (a telephoto lens on a 8192 px sensor is about 50 000).
pub const MAX_FOCAL_PX: f64 = 1.0e6;

/// Checks a scale: finite and within [`SCALE_RANGE`].
pub fn check_scale(s: f64) -> Result<f64, DepthError> {
    if s.is_finite() && (SCALE_RANGE.0..=SCALE_RANGE.1).contains(&s) {
        Ok(s)
    } else {
        Err(DepthError::Scale(s))
    }
}

/// Why depth geometry could not be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DepthError {
    /// The intrinsics text is not a 3x3 matrix.
    #[error("intrinsics must be nine numbers (a 3x3 matrix, row by row): {0}")]
    Intrinsics(String),
    /// Depth and image sizes differ.
    #[error(
        "the depth map is {depth:?} pixels but the image is {image:?}; give a scale or matching sizes"
    )]
    SizeMismatch {
        /// Depth size.
        depth: (u32, u32),
        /// Image size.
        image: (u32, u32),
    },
    /// The scale between photo and depth pixels is not a finite number in
    /// [`SCALE_RANGE`].
    #[error(
        "scale must be depth pixels per photo pixel, a number from {lo} to {hi}; got {0:?}",
        lo = SCALE_RANGE.0,
        hi = SCALE_RANGE.1
    )]
    Scale(f64),
    /// The buffer does not match the size.
    #[error("depth buffer has {got} values for {width}x{height}")]
    Buffer {
        /// Values given.
        got: usize,
        /// Width.
        width: u32,
        /// Height.
        height: u32,
    },
    /// Too few valid depth values.
    #[error("only {valid} of {total} depth pixels are valid")]
    TooFewValid {
        /// Valid pixels.
        valid: usize,
        /// All pixels.
        total: usize,
    },
    /// No plane looked like a floor.
    #[error(
        "no floor plane found: the best candidate had {inliers} inliers of {sampled} sampled points"
    )]
    NoFloor {
        /// Inliers of the best candidate.
        inliers: usize,
        /// Points sampled.
        sampled: usize,
    },
}

impl Intrinsics {
    /// Parses a 3x3 camera matrix, row by row (`fx 0 cx / 0 fy cy / 0 0 1`).
    pub fn parse(text: &str) -> Result<Self, DepthError> {
        let v: Vec<f64> = text
            .split(|c: char| c.is_whitespace() || c == ',')
            .filter(|s| !s.is_empty())
            .map(|s| {
                s.parse::<f64>()
                    .map_err(|e| DepthError::Intrinsics(format!("{s:?}: {e}")))
            })
            .collect::<Result<_, _>>()?;
        if v.len() != 9 {
            return Err(DepthError::Intrinsics(format!("found {} numbers", v.len())));
        }
        let k = Intrinsics {
            fx: v[0],
            fy: v[4],
            cx: v[2],
            cy: v[5],
        };
        let focal = |f: f64| f.is_finite() && f > 0.0 && f <= MAX_FOCAL_PX;
        let centre = |c: f64| c.is_finite() && c.abs() <= MAX_FOCAL_PX;
        if !(focal(k.fx) && focal(k.fy)) {
            return Err(DepthError::Intrinsics(format!(
                "focal lengths fx and fy must be positive and at most {MAX_FOCAL_PX} pixels"
            )));
        }
        if !(centre(k.cx) && centre(k.cy)) {
            return Err(DepthError::Intrinsics(format!(
                "the principal point cx, cy must be finite and within {MAX_FOCAL_PX} pixels"
            )));
        }
        Ok(k)
    }
}

/// Per-pixel depth along the optical axis, metres; 0 where unknown.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthMap {
    width: u32,
    height: u32,
    metres: Vec<f32>,
}

impl DepthMap {
    /// From a 16-bit map in millimetres (0 = unknown).
    pub fn from_millimetres(width: u32, height: u32, mm: &[u16]) -> Result<Self, DepthError> {
        Self::from_metres(
            width,
            height,
            mm.iter().map(|v| f32::from(*v) / 1000.0).collect(),
        )
    }

    /// From metres (0, negative or non-finite = unknown).
    pub fn from_metres(width: u32, height: u32, metres: Vec<f32>) -> Result<Self, DepthError> {
        if metres.len() != (width as usize) * (height as usize) {
            return Err(DepthError::Buffer {
                got: metres.len(),
                width,
                height,
            });
        }
        let metres = metres
            .into_iter()
            .map(|v| if v.is_finite() && v > 0.0 { v } else { 0.0 })
            .collect();
        Ok(DepthMap {
            width,
            height,
            metres,
        })
    }

    /// Size in pixels.
    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// Depth at a pixel, metres, if known.
    pub fn at(&self, u: u32, v: u32) -> Option<f64> {
        if u >= self.width || v >= self.height {
            return None;
        }
        let z = self.metres[(v * self.width + u) as usize];
        (z > 0.0).then_some(f64::from(z))
    }
}

/// Points sampled on a grid of the depth map, camera frame, metres.
fn sample(depth: &DepthMap, k: &Intrinsics, step: u32) -> Vec<[f64; 3]> {
    let mut out = Vec::new();
    for v in (0..depth.height).step_by(step as usize) {
        for u in (0..depth.width).step_by(step as usize) {
            if let Some(z) = depth.at(u, v) {
                out.push(k.back_project(f64::from(u), f64::from(v), z));
            }
        }
    }
    out
}

/// Fits the floor with RANSAC (fixed seed: the same input gives the same plane).
pub fn fit_floor(depth: &DepthMap, k: &Intrinsics) -> Result<FloorPlane, DepthError> {
    let step = (depth.width.max(depth.height) / 160).max(1);
    let pts = sample(depth, k, step);
    let total = (depth.width.div_ceil(step) * depth.height.div_ceil(step)) as usize;
    if pts.len() < 50 || pts.len() * 10 < total {
        return Err(DepthError::TooFewValid {
            valid: pts.len(),
            total,
        });
    }
    let mut seed: u64 = 0x2545_F491_4F6C_DD1D;
    let mut next = |n: usize| {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed % n as u64) as usize
    };
    let up = [0.0, -1.0, 0.0];
    let min_cos = MAX_FLOOR_TILT_DEG.to_radians().cos();
    let mut best: Option<(usize, [f64; 3], f64)> = None;
    for _ in 0..RANSAC_ITERATIONS {
        let (a, b, c) = (
            pts[next(pts.len())],
            pts[next(pts.len())],
            pts[next(pts.len())],
        );
        let n = cross(sub(b, a), sub(c, a));
        let len = norm(n);
        if len < 1e-9 {
            continue;
        }
        let mut n = scale(n, 1.0 / len);
        if dot(n, up) < 0.0 {
            n = scale(n, -1.0);
        }
        if dot(n, up) < min_cos {
            continue;
        }
        let d = -dot(n, a);
        // The camera must be above the floor.
        if d <= 0.05 {
            continue;
        }
        let inliers = pts
            .iter()
            .filter(|p| (dot(n, **p) + d).abs() < FLOOR_INLIER_M)
            .count();
        if best.is_none_or(|(bi, ..)| inliers > bi) {
            best = Some((inliers, n, d));
        }
    }
    match best {
        Some((inliers, n, d)) if inliers * 20 >= pts.len() => Ok(FloorPlane {
            normal: n,
            d,
            inlier_fraction: inliers as f64 / pts.len() as f64,
        }),
        other => Err(DepthError::NoFloor {
            inliers: other.map_or(0, |b| b.0),
            sampled: pts.len(),
        }),
    }
}

fn percentile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    let i = ((v.len() - 1) as f64 * q).round() as usize;
    v[i]
}

/// Depth uncertainty of a structured-light or stereo sensor at range z, metres.
fn sigma(z: f64) -> f64 {
    0.01 + 0.005 * z * z
}

fn measured(v: f64, u: f64) -> Option<Measured> {
    Some(Measured {
        value_m: Metres::new(v.max(0.0)).ok()?,
        source: MeasureSource::Depth,
        uncertainty_m: Metres::new(u.max(0.0)).ok()?,
    })
}

/// Replaces the flat-floor geometry of a scene built from `detections` with
/// geometry from the depth map, and adds the walkway passage.
///
/// `scale` maps image pixels to depth pixels when the sizes differ (for a
/// depth map at half resolution, 0.5); without it the sizes must match.
pub fn apply_depth(
    scene: &mut SceneDescription,
    detections: &[Detection],
    depth: &DepthMap,
    k: &Intrinsics,
    scale_px: Option<f64>,
) -> Result<FloorPlane, DepthError> {
    let image = scene
        .image
        .map_or(depth.size(), |i| (i.width_px, i.height_px));
    let s = match scale_px {
        Some(s) => check_scale(s)?,
        None if image == depth.size() => 1.0,
        None => {
            return Err(DepthError::SizeMismatch {
                depth: depth.size(),
                image,
            });
        }
    };
    let plane = fit_floor(depth, k)?;
    let frame = FloorFrame::of(&plane);
    let mut implausible = Vec::new();
    for (o, d) in scene.objects.iter_mut().zip(detections) {
        let b = d.box_px;
        // With a mask, its pixels; else the inner half of the box, in depth pixels.
        let masked: Vec<(f64, f64, f64)> = d
            .mask
            .as_ref()
            .map(|m| {
                // Counted, not collected: a mask may cover a whole photo.
                let stride = (m.pixels(image.0).count() / 600).max(1);
                m.pixels(image.0)
                    .step_by(stride)
                    .filter_map(|(x, y)| {
                        let (u, v) = (f64::from(x) * s, f64::from(y) * s);
                        depth.at(u as u32, v as u32).map(|z| (u, v, z))
                    })
                    .collect()
            })
            .unwrap_or_default();
        let (bw, bh) = (b.xmax() - b.xmin(), b.ymax() - b.ymin());
        let (u0, u1) = ((b.xmin() + bw * 0.25) * s, (b.xmax() - bw * 0.25) * s);
        let (v0, v1) = ((b.ymin() + bh * 0.25) * s, (b.ymax() - bh * 0.25) * s);
        let step = (((u1 - u0).max(v1 - v0)) / (SAMPLES_PER_SIDE - 1) as f64).max(1.0);
        // Samples along a side: at most SAMPLES_PER_SIDE by construction,
        // none for an empty (or not finite) side.
        let count = |lo: f64, hi: f64| {
            if hi >= lo && step.is_finite() {
                (((hi - lo) / step).floor() as usize + 1).min(SAMPLES_PER_SIDE)
            } else {
                0
            }
        };
        let mut zs = masked;
        if zs.is_empty() {
            for j in 0..count(v0, v1) {
                let v = v0 + j as f64 * step;
                for i in 0..count(u0, u1) {
                    let u = u0 + i as f64 * step;
                    if let Some(z) = depth.at(u as u32, v as u32) {
                        zs.push((u, v, z));
                    }
                }
            }
        }
        if zs.len() < 4 {
            continue;
        }
        let mut only_z: Vec<f64> = zs.iter().map(|p| p.2).collect();
        let median = percentile(&mut only_z, 0.5);
        let mut xs = Vec::new();
        let mut ys = Vec::new();
        let mut hs = Vec::new();
        let mut ranges = Vec::new();
        for (u, v, z) in zs {
            // Keep the object, not what shows behind it.
            if (z - median).abs() > 0.35 + 0.1 * median {
                continue;
            }
            // Intrinsics describe the depth map's pixels.
            let p = k.back_project(u, v, z);
            let (fp, h) = frame.to_floor(p);
            xs.push(fp.x_m);
            ys.push(fp.y_m);
            hs.push(h);
            ranges.push(norm(p));
        }
        if xs.len() < 4 {
            continue;
        }
        let (x0, x1) = (percentile(&mut xs, 0.1), percentile(&mut xs, 0.9));
        let (y0, y1) = (percentile(&mut ys, 0.1), percentile(&mut ys, 0.9));
        let top = percentile(&mut hs, 0.95);
        let bottom = percentile(&mut hs, 0.05);
        let range = percentile(&mut ranges, 0.5);
        let u = sigma(range);
        let centre = FloorPoint::new((x0 + x1) / 2.0, (y0 + y1) / 2.0);
        o.footprint = match (
            measured((x1 - x0).max(0.05), u),
            measured((y1 - y0).max(0.05), u),
        ) {
            (Some(w), Some(dd)) => Some(Footprint {
                centre_m: centre,
                width_m: w,
                depth_m: dd,
            }),
            _ => o.footprint,
        };
        // The visible surface starts above the base of what stands on the floor.
        let elevation = if bottom < 0.15 { 0.0 } else { bottom };
        o.elevation_m = measured(elevation, u);
        o.height_m = measured(top - elevation, u);
        o.distance_m = measured(range, u);
        // The box's longest side in the world, at the object's depth.
        let extent = (bw * s * median / k.fx).max(bh * s * median / k.fy);
        if let Some(bad) = crate::perception::plausibility::check(&o.label, extent)
            && let Ok(c) = crate::units::Confidence::new(o.confidence.get() * bad.factor())
        {
            implausible.push(format!(
                "{}: {:.2} m across at {:.1} m, larger than any {} (at most {:.2} m): confidence {:.2} -> {:.2} (implausible size)",
                o.id,
                bad.extent_m,
                range,
                o.label,
                bad.max_m,
                o.confidence.get(),
                c.get()
            ));
            o.confidence = c;
        }
    }
    scene.notes.extend(implausible);
    if let Some(id) = scene.user.as_ref().and_then(|u| u.object.clone()) {
        let at = scene.object(&id).and_then(|o| o.position());
        if let Some(u) = scene.user.as_mut() {
            u.position_m = at.or(u.position_m);
        }
    }
    scene.notes.retain(|n| {
        !n.contains("flat-floor") && !n.contains("no depth map") && !n.contains("without depth")
    });
    scene.notes.push(format!(
        "geometry from the depth map: floor plane by RANSAC ({:.0}% of points within {:.0} cm), camera {:.2} m above it",
        plane.inlier_fraction * 100.0,
        FLOOR_INLIER_M * 100.0,
        plane.d
    ));
    if let Some(p) = walkway(depth, k, &frame, scene) {
        scene.passages.push(p);
    }
    Ok(plane)
}

/// The visible walkway: the route from the nearest to the farthest seen floor,
/// with its narrowest free width between obstacles seen in depth.
fn walkway(
    depth: &DepthMap,
    k: &Intrinsics,
    frame: &FloorFrame,
    scene: &mut SceneDescription,
) -> Option<Passage> {
    let step = (depth.width.max(depth.height) / 200).max(1);
    let mut floor = Vec::new();
    let mut blocked = Vec::new();
    for v in (0..depth.height).step_by(step as usize) {
        for u in (0..depth.width).step_by(step as usize) {
            let Some(z) = depth.at(u, v) else { continue };
            let (p, h) = frame.to_floor(k.back_project(f64::from(u), f64::from(v), z));
            if h.abs() < FLOOR_INLIER_M {
                floor.push(p);
            } else if (OBSTACLE_MIN_HEIGHT_M..OBSTACLE_MAX_HEIGHT_M).contains(&h) {
                blocked.push(p);
            }
        }
    }
    if floor.len() < 20 {
        return None;
    }
    let mut fx: Vec<f64> = floor.iter().map(|p| p.x_m).collect();
    let mut fy: Vec<f64> = floor.iter().map(|p| p.y_m).collect();
    let extent = FloorRect {
        min_x: percentile(&mut fx, 0.01) - 0.5,
        max_x: percentile(&mut fx, 0.99) + 0.5,
        min_y: percentile(&mut fy, 0.01).min(0.0),
        max_y: percentile(&mut fy, 0.99) + 0.2,
    };
    scene.floor.extent_m = Some(extent);
    let spec = GridSpec::covering(extent, TOP_DOWN_RESOLUTION_M);
    let mut seen = vec![false; spec.len()];
    for p in &floor {
        if let Some(c) = spec.cell_of(*p) {
            seen[spec.index(c)] = true;
        }
    }
    // Close the holes that sparse sampling leaves far away: a cell next to seen floor counts as seen.
    let mut closed = seen.clone();
    for y in 0..spec.height {
        for x in 0..spec.width {
            if seen[spec.index((x, y))] {
                for (dx, dy) in [
                    (-1i64, 0i64),
                    (1, 0),
                    (0, -1),
                    (0, 1),
                    (-1, -1),
                    (1, 1),
                    (-1, 1),
                    (1, -1),
                ] {
                    let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                    if nx >= 0
                        && ny >= 0
                        && (nx as usize) < spec.width
                        && (ny as usize) < spec.height
                    {
                        closed[spec.index((nx as usize, ny as usize))] = true;
                    }
                }
            }
        }
    }
    let seen = closed;
    // A cell is an obstacle when several points stand in it: lone points are sensor noise.
    let mut hits = vec![0u16; spec.len()];
    for p in &blocked {
        if let Some(c) = spec.cell_of(*p) {
            let i = spec.index(c);
            hits[i] = hits[i].saturating_add(1);
        }
    }
    let occ = OccupancyGrid::from_cells(spec, hits.iter().map(|h| *h >= 3).collect())?;
    let field = DistanceField::of(&occ);
    let walkable = |c: (usize, usize)| seen[spec.index(c)] && !occ.is_occupied(c);
    // Ends with room around them: the walkway starts and ends in open floor,
    // not against the wall where the view ends.
    let cells: Vec<(usize, usize)> = (0..spec.height)
        .flat_map(|y| (0..spec.width).map(move |x| (x, y)))
        .filter(|c| walkable(*c) && field.clearance_m(*c) >= 0.3)
        .collect();
    let near = *cells.iter().min_by(|a, b| {
        let (pa, pb) = (spec.centre_of(**a), spec.centre_of(**b));
        (pa.y_m + pa.x_m.abs()).total_cmp(&(pb.y_m + pb.x_m.abs()))
    })?;
    // The far end: the farthest open cell reachable from the near one.
    let mut reach = vec![false; spec.len()];
    let mut queue = std::collections::VecDeque::from([near]);
    reach[spec.index(near)] = true;
    while let Some((x, y)) = queue.pop_front() {
        for (dx, dy) in [(-1i64, 0i64), (1, 0), (0, -1), (0, 1)] {
            let (nx, ny) = (x as i64 + dx, y as i64 + dy);
            if nx < 0 || ny < 0 || nx as usize >= spec.width || ny as usize >= spec.height {
                continue;
            }
            let c = (nx as usize, ny as usize);
            if !reach[spec.index(c)] && walkable(c) {
                reach[spec.index(c)] = true;
                queue.push_back(c);
            }
        }
    }
    let far = *cells
        .iter()
        .filter(|c| reach[spec.index(**c)])
        .max_by(|a, b| {
            let (pa, pb) = (spec.centre_of(**a), spec.centre_of(**b));
            (pa.y_m - pa.x_m.abs()).total_cmp(&(pb.y_m - pb.x_m.abs()))
        })?;
    // Keep to the middle of the free space, so the narrowest point is the real bottleneck.
    let path = astar_cells(
        &spec,
        walkable,
        |c| 1.0 + 2.0 * (-4.0 * field.clearance_m(c)).exp(),
        near,
        far,
    )?;
    let mut clear: Vec<f64> = path.iter().map(|c| field.clearance_m(*c)).collect();
    let narrow = clear.iter().copied().fold(f64::INFINITY, f64::min);
    let typical = percentile(&mut clear, 0.5);
    // The grid errs on the narrow side, by up to a cell each side and half
    // a cell of the route's offset, and near the route's ends it counts
    // what lies ahead as well as what lies beside. The width is the free
    // span across the route, between the obstacle points themselves, at
    // its tightest point: searched from the tightest grid clearance up,
    // as a cell's span is never under twice its clearance.
    let solid: Vec<FloorPoint> = blocked
        .iter()
        .copied()
        .filter(|p| spec.cell_of(*p).is_some_and(|c| hits[spec.index(c)] >= 3))
        .collect();
    let mut order: Vec<usize> = (0..path.len()).collect();
    order.sort_by(|a, b| {
        field
            .clearance_m(path[*a])
            .total_cmp(&field.clearance_m(path[*b]))
    });
    let mut tightest = f64::INFINITY;
    for i in order {
        let floor = 2.0 * field.clearance_m(path[i]);
        if floor >= tightest {
            break;
        }
        if let Some(span) = across(&spec, &path, i, &solid) {
            tightest = tightest.min(span.clamp(floor, floor + 3.0 * TOP_DOWN_RESOLUTION_M));
        }
    }
    let width = if tightest.is_finite() {
        tightest
    } else {
        2.0 * narrow
    }
    .min(4.0);
    let (from, to) = (spec.centre_of(near), spec.centre_of(far));
    if from.distance(to) < 0.5 {
        return None;
    }
    let seg = Segment { from, to };
    let obstacles: Vec<Id> = scene
        .objects
        .iter()
        .filter(|o| o.category.blocks_floor() && o.on_floor())
        .filter(|o| {
            o.footprint
                .is_some_and(|f| f.rect().distance_to_segment(&seg) < 0.3)
        })
        .map(|o| o.id.clone())
        .collect();
    scene.notes.push(format!(
        "walkway-1 is the route from the nearest to the farthest open floor seen; its width is the free span across it at its tightest point, between obstacles seen in depth ({:.2} m)",
        width
    ));
    Some(Passage {
        id: Id::new("walkway-1").ok()?,
        kind: PassageKind::Corridor,
        centerline: seg,
        nominal_width_m: Metres::new((2.0 * typical).clamp(width, 4.0)).ok()?,
        width_m: Measured {
            value_m: Metres::new(width).ok()?,
            source: MeasureSource::Depth,
            uncertainty_m: Metres::new(TOP_DOWN_RESOLUTION_M + sigma(from.distance(to))).ok()?,
        },
        obstacles,
        main: true,
        alternative_route: false,
        region_px: None,
    })
}

/// The free span across the route at its `i`-th cell, metres: from the
/// nearest obstacle point on its left to the nearest on its right, among
/// the points within a cell and a half of that cell along the route.
/// `None` when one side shows no obstacle (the view ends there).
fn across(
    spec: &GridSpec,
    path: &[(usize, usize)],
    i: usize,
    obstacles: &[FloorPoint],
) -> Option<f64> {
    let at = spec.centre_of(*path.get(i)?);
    let (a, b) = (
        spec.centre_of(path[i.saturating_sub(2)]),
        spec.centre_of(path[(i + 2).min(path.len() - 1)]),
    );
    let (dx, dy) = (b.x_m - a.x_m, b.y_m - a.y_m);
    let len = dx.hypot(dy);
    if len < 1e-9 {
        return None;
    }
    let (tx, ty) = (dx / len, dy / len);
    let band = 1.5 * spec.resolution_m;
    let (mut left, mut right) = (f64::INFINITY, f64::INFINITY);
    for p in obstacles {
        let (ox, oy) = (p.x_m - at.x_m, p.y_m - at.y_m);
        if (ox * tx + oy * ty).abs() > band {
            continue;
        }
        let lateral = ox * -ty + oy * tx;
        if lateral >= 0.0 {
            left = left.min(lateral);
        } else {
            right = right.min(-lateral);
        }
    }
    (left.is_finite() && right.is_finite()).then_some(left + right)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::PixelBox;
    use crate::optics::camera::CameraModel;
    use crate::perception::detection::scene_from_detections;
    use crate::scene::ImageInfo;
    use crate::units::Confidence;

    const W: u32 = 320;
    const H: u32 = 240;

    fn k() -> Intrinsics {
        Intrinsics::parse("300 0 160\n0 300 120\n0 0 1").unwrap()
    }

    /// A camera 1.2 m above a flat floor, pitched 20 degrees down, with a
    /// 0.6 m wide, 0.8 m tall box standing 2.5 m ahead (its front face).
    fn synthetic() -> DepthMap {
        let k = k();
        let (s, c) = 20f64.to_radians().sin_cos();
        let mut m = vec![0f32; (W * H) as usize];
        for v in 0..H {
            for u in 0..W {
                // Ray in camera frame, then in world (x right, up, forward).
                let (xc, yc) = ((f64::from(u) - k.cx) / k.fx, (f64::from(v) - k.cy) / k.fy);
                let down = yc * c + s;
                let fwd = c - yc * s;
                let mut t = f64::INFINITY;
                if down > 1e-6 {
                    t = 1.2 / down; // floor
                }
                // Box front face at forward = 2.5, |x| <= 0.3, height <= 0.8.
                if fwd > 1e-6 {
                    let tb = 2.5 / fwd;
                    let (x, h) = (xc * tb, 1.2 - down * tb);
                    if x.abs() <= 0.3 && (0.0..=0.8).contains(&h) && tb < t {
                        t = tb;
                    }
                }
                if t.is_finite() && t < 20.0 {
                    // Depth along the optical axis is t (the ray has z = 1 in camera frame).
                    m[(v * W + u) as usize] = t as f32;
                }
            }
        }
        DepthMap::from_metres(W, H, m).unwrap()
    }

    /// Where the synthetic box appears, (u0, v0, u1, v1) pixels: those
    /// nearer than the floor behind them, at 2.5 m forward.
    /// The scene of one detection in the synthetic photo, measured by `depth`.
    fn measured(det: &Detection, depth: &DepthMap) -> SceneDescription {
        let mut scene = scene_from_detections(
            ImageInfo {
                width_px: W,
                height_px: H,
            },
            std::slice::from_ref(det),
            &CameraModel::assumed(W, H),
            "test",
        );
        apply_depth(&mut scene, std::slice::from_ref(det), depth, &k(), None).unwrap();
        scene
    }

    fn box_pixels(depth: &DepthMap) -> (u32, u32, u32, u32) {
        let (s, c) = 20f64.to_radians().sin_cos();
        let (mut u0, mut u1, mut v0, mut v1) = (W, 0, H, 0);
        for v in 0..H {
            for u in 0..W {
                let z = depth.at(u, v).unwrap_or(0.0);
                let fwd = c - (f64::from(v) - 120.0) / 300.0 * s;
                if z > 0.0 && (z * fwd - 2.5).abs() < 1e-3 {
                    (u0, u1, v0, v1) = (u0.min(u), u1.max(u), v0.min(v), v1.max(v));
                }
            }
        }
        (u0, v0, u1, v1)
    }

    #[test]
    fn floor_frame_round_trips() {
        let plane = fit_floor(&synthetic(), &k()).unwrap();
        let f = FloorFrame::of(&plane);
        let p = f.to_camera(FloorPoint::new(0.4, 2.0), 0.5);
        let (q, h) = f.to_floor(p);
        assert!((q.x_m - 0.4).abs() < 1e-9 && (q.y_m - 2.0).abs() < 1e-9 && (h - 0.5).abs() < 1e-9);
    }

    #[test]
    fn intrinsics_parse_and_refuse() {
        let k = k();
        assert_eq!((k.fx, k.fy, k.cx, k.cy), (300.0, 300.0, 160.0, 120.0));
        assert!(Intrinsics::parse("1 2 3").is_err());
        assert!(Intrinsics::parse("a 0 0 0 1 0 0 0 1").is_err());
    }

    #[test]
    fn ransac_finds_the_floor_and_the_camera_height() {
        let plane = fit_floor(&synthetic(), &k()).unwrap();
        assert!((plane.d - 1.2).abs() < 0.03, "{plane:?}");
        let tilt = plane.normal[1].abs().acos().to_degrees();
        assert!((tilt - 20.0).abs() < 2.0, "{plane:?}");
    }

    /// A camera 1.0 m up, 25 degrees down, facing a partition 2.0-2.5 m
    /// ahead and 1.2 m high with a gap `gap_m` wide centred `offset_m` to
    /// the right: depth along the optical axis.
    fn doorway(gap_m: f64, offset_m: f64) -> DepthMap {
        let k = k();
        let (s, c) = 25f64.to_radians().sin_cos();
        let boxes = [
            ([-4.0, 2.0], [offset_m - gap_m / 2.0, 2.5]),
            ([offset_m + gap_m / 2.0, 2.0], [4.0, 2.5]),
        ];
        let mut m = vec![0f32; (W * H) as usize];
        for v in 0..H {
            for u in 0..W {
                let (xc, yc) = ((f64::from(u) - k.cx) / k.fx, (f64::from(v) - k.cy) / k.fy);
                // The ray per unit of optical depth: right, ahead, down.
                let d = [xc, c - yc * s, yc * c + s];
                let mut t = if d[2] > 1e-6 {
                    1.0 / d[2]
                } else {
                    f64::INFINITY
                };
                for (lo, hi) in boxes {
                    // Slabs in x and y; the top at 1.2 m (0.2 m above the camera).
                    let mut t0 = 0.0f64;
                    let mut t1 = f64::INFINITY;
                    for a in 0..2 {
                        let (n, f) = ((lo[a]) / d[a], (hi[a]) / d[a]);
                        t0 = t0.max(n.min(f));
                        t1 = t1.min(n.max(f));
                    }
                    let h = 1.0 - d[2] * t0;
                    if t0 <= t1 && (0.0..=1.2).contains(&h) && t0 < t {
                        t = t0;
                    }
                }
                if t < 20.0 {
                    m[(v * W + u) as usize] = t as f32;
                }
            }
        }
        DepthMap::from_metres(W, H, m).unwrap()
    }

    #[test]
    fn a_doorways_width_is_measured_across_its_tightest_point() {
        // Widths a wheelchair user meets, the gap off the camera's axis by
        // different amounts: the grid alone read these up to 15 cm narrow.
        for gap in [0.7, 0.8, 0.95, 1.2] {
            for offset in [-0.13, 0.0, 0.21] {
                let mut scene = SceneDescription::empty();
                scene.image = Some(ImageInfo {
                    width_px: W,
                    height_px: H,
                });
                apply_depth(&mut scene, &[], &doorway(gap, offset), &k(), None).unwrap();
                let walk = scene.passages.first().expect("a walkway");
                let w = walk.width_m.get();
                assert!(
                    (w - gap).abs() <= 0.05,
                    "gap {gap} m at {offset} m: measured {w:.3} m"
                );
                // The route runs through the gap.
                let seg = walk.centerline;
                assert!(seg.to.y_m > 2.5, "{seg:?}");
            }
        }
    }

    #[test]
    fn objects_get_metric_size_and_distance_from_depth() {
        let depth = synthetic();
        let (u0, v0, u1, v1) = box_pixels(&depth);
        let det = Detection {
            label: "suitcase".into(),
            confidence: Confidence::new(0.9).unwrap(),
            box_px: PixelBox::new(f64::from(u0), f64::from(v0), f64::from(u1), f64::from(v1))
                .unwrap(),
            mask: None,
        };
        let scene = measured(&det, &depth);
        let o = &scene.objects[0];
        let d = o.distance_m.unwrap();
        assert_eq!(d.source, MeasureSource::Depth);
        // The front face's centre is 2.5 m ahead and 0.8 m below the camera: about 2.62 m away.
        assert!(
            (d.get() - (2.5f64.powi(2) + 0.8f64.powi(2)).sqrt()).abs() < 0.15,
            "{d:?}"
        );
        let f = o.footprint.unwrap();
        assert!(
            (f.centre_m.y_m - 2.5).abs() < 0.1 && f.centre_m.x_m.abs() < 0.05,
            "{f:?}"
        );
        assert!(scene.notes.iter().any(|n| n.contains("RANSAC")));
        // The same object given as a mask of its box pixels: distance from the mask's pixels.
        let mut counts = Vec::new();
        let mut last = 0u32;
        for v in v0..=v1 {
            counts.push(v * W + u0 - last);
            counts.push(u1 - u0 + 1);
            last = v * W + u1 + 1;
        }
        let masked = Detection {
            mask: Some(crate::perception::detection::Mask { counts }),
            ..det.clone()
        };
        let scene2 = measured(&masked, &depth);
        let d2 = scene2.objects[0].distance_m.unwrap().get();
        assert!((d2 - d.get()).abs() < 0.1, "{d2} vs {}", d.get());
        assert!(scene2.objects[0].mask_pixels.is_some());
        // The walkway runs beside the box, which stands within 0.3 m of it.
        let walk = scene.passages.first().expect("a walkway");
        assert!(
            walk.width_m.get() > 0.0 && walk.width_m.source == MeasureSource::Depth,
            "{walk:?}"
        );
    }

    /// The synthetic box (0.6 m wide, 0.8 m tall, 2.5 m ahead) called a
    /// knife is larger than any knife: its confidence scales by 0.45 m over
    /// its measured extent, and the note says so; called a suitcase it stands.
    #[test]
    fn a_detection_larger_than_its_class_counts_less_with_the_reason() {
        let depth = synthetic();
        let (u0, v0, u1, v1) = box_pixels(&depth);
        let b = PixelBox::new(f64::from(u0), f64::from(v0), f64::from(u1), f64::from(v1)).unwrap();
        let run = |label: &str| {
            let det = Detection {
                label: label.into(),
                confidence: Confidence::new(0.9).unwrap(),
                box_px: b,
                mask: None,
            };
            measured(&det, &depth)
        };
        let knife = run("knife");
        let note = knife
            .notes
            .iter()
            .find(|n| n.contains("implausible size"))
            .expect("a note");
        // The box is about 0.8 m tall at a depth of about 2.6 m along the axis.
        let extent: f64 = note
            .split(": ")
            .nth(1)
            .and_then(|t| t.split(" m across").next())
            .and_then(|t| t.parse().ok())
            .expect("extent in the note");
        assert!((extent - 0.8).abs() < 0.1, "{note}");
        let want = 0.9 * 0.45 / extent;
        assert!(
            (knife.objects[0].confidence.get() - want).abs() < 0.01,
            "{} vs {want}: {note}",
            knife.objects[0].confidence.get()
        );
        assert!(
            note.starts_with("knife-1: ")
                && note.contains("larger than any knife (at most 0.45 m)"),
            "{note}"
        );
        let suitcase = run("suitcase");
        assert_eq!(suitcase.objects[0].confidence.get(), 0.9);
        assert!(!suitcase.notes.iter().any(|n| n.contains("implausible")));
    }

    #[test]
    fn mismatched_sizes_are_an_error_unless_scaled() {
        let depth = synthetic();
        let mut scene = SceneDescription::empty();
        scene.image = Some(ImageInfo {
            width_px: 640,
            height_px: 480,
        });
        let err = apply_depth(&mut scene, &[], &depth, &k(), None).unwrap_err();
        assert!(matches!(err, DepthError::SizeMismatch { .. }), "{err}");
        assert!(apply_depth(&mut scene, &[], &depth, &k(), Some(0.5)).is_ok());
        // A scale that is not a sane ratio is refused before any sampling
        // (1e308 once sampled forever, -1e308 until memory ran out).
        for bad in [
            1e308,
            -1e308,
            0.0,
            -1.0,
            f64::NAN,
            f64::INFINITY,
            65.0,
            1e-3,
        ] {
            let err = apply_depth(&mut scene, &[], &depth, &k(), Some(bad)).unwrap_err();
            assert!(matches!(err, DepthError::Scale(_)), "{bad}: {err}");
        }
    }

    #[test]
    fn too_little_depth_is_an_error() {
        let empty = DepthMap::from_metres(W, H, vec![0.0; (W * H) as usize]).unwrap();
        assert!(matches!(
            fit_floor(&empty, &k()),
            Err(DepthError::TooFewValid { .. })
        ));
        assert!(DepthMap::from_metres(2, 2, vec![1.0; 3]).is_err());
    }
}
