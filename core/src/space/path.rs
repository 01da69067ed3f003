//! Path guidance: A* over the inflated occupancy grid, from the robot (or the
//! user) to a goal, with the narrowest clearance along the way read from the
//! distance transform.

use crate::geometry::FloorPoint;
use crate::space::distance::DistanceField;
use crate::space::grid::{Cell, GridSpec};
use serde::{Deserialize, Serialize};
use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// How far a start or goal inside an obstacle may be moved to free space, metres.
pub const SNAP_RADIUS_M: f64 = 1.0;
/// Extra cost near obstacles: paths keep off them where there is room.
const PROXIMITY_WEIGHT: f64 = 1.0;
/// Decay of that extra cost per metre of clearance beyond the inflation radius.
const PROXIMITY_DECAY_PER_M: f64 = 8.0;
/// Beyond this much spare clearance the extra cost is treated as zero, metres.
const PROXIMITY_RANGE_M: f64 = 0.6;

/// A route through free space, in the floor frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PathPlan {
    /// Coordinate frame of the waypoints.
    pub frame: String,
    /// Corner points of the route from start to goal, metres.
    pub waypoints: Vec<FloorPoint>,
    /// Length along the route, metres.
    pub length_m: f64,
    /// Smallest distance from the route's centre line to an obstacle edge, metres.
    pub min_clearance_m: f64,
    /// Where that smallest clearance is.
    pub narrowest_at: FloorPoint,
    /// Obstacles were inflated by this radius, metres.
    pub inflation_radius_m: f64,
    /// Grid cell size, metres.
    pub resolution_m: f64,
    /// The start or goal was inside an obstacle and moved to the nearest free cell.
    pub snapped: bool,
}

/// Why no path was found.
#[derive(Debug, Clone, PartialEq, thiserror::Error, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "reason")]
pub enum PathError {
    /// The start or goal lies outside the observed floor.
    #[error("the {which} ({x:.2}, {y:.2}) m is outside the observed floor")]
    Outside {
        /// "start" or "goal".
        which: String,
        /// x, metres.
        x: f64,
        /// y, metres.
        y: f64,
    },
    /// No free cell within the snap radius of the start or goal.
    #[error(
        "the {which} is enclosed: no free space within {radius_m} m for a {inflation_m:.2} m radius"
    )]
    Enclosed {
        /// "start" or "goal".
        which: String,
        /// The snap radius, metres.
        radius_m: f64,
        /// The inflation radius, metres.
        inflation_m: f64,
    },
    /// Start and goal are not connected through space wide enough.
    #[error("no route {inflation_m:.2} m wide connects start and goal")]
    NoRoute {
        /// The inflation radius, metres.
        inflation_m: f64,
    },
}

#[derive(Clone, Copy, PartialEq)]
struct Open {
    f: f64,
    h: f64,
    idx: usize,
}

impl Eq for Open {}

impl Ord for Open {
    fn cmp(&self, o: &Self) -> Ordering {
        // Min-heap on f, then on h, then on index for determinism.
        o.f.total_cmp(&self.f)
            .then_with(|| o.h.total_cmp(&self.h))
            .then_with(|| o.idx.cmp(&self.idx))
    }
}

impl PartialOrd for Open {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}

fn octile(spec: &GridSpec, a: Cell, b: Cell) -> f64 {
    let dx = a.0.abs_diff(b.0) as f64;
    let dy = a.1.abs_diff(b.1) as f64;
    let (lo, hi) = if dx < dy { (dx, dy) } else { (dy, dx) };
    (hi - lo + lo * std::f64::consts::SQRT_2) * spec.resolution_m
}

/// A* over cells that `free` accepts, 8-connected without cutting corners.
///
/// `step_weight(cell)` (at least 1) multiplies the length of a step into that
/// cell. Returns the cells from `start` to `goal`, or `None` when they are
/// not connected.
pub fn astar_cells(
    spec: &GridSpec,
    free: impl Fn(Cell) -> bool,
    step_weight: impl Fn(Cell) -> f64,
    start: Cell,
    goal: Cell,
) -> Option<Vec<Cell>> {
    if !free(start) || !free(goal) {
        return None;
    }
    let n = spec.len();
    let mut g = vec![f64::INFINITY; n];
    let mut came = vec![u32::MAX; n];
    let mut closed = vec![false; n];
    let mut open = BinaryHeap::new();
    let si = spec.index(start);
    g[si] = 0.0;
    let h0 = octile(spec, start, goal);
    open.push(Open {
        f: h0,
        h: h0,
        idx: si,
    });
    let gi = spec.index(goal);
    let res = spec.resolution_m;
    while let Some(Open { idx, .. }) = open.pop() {
        if closed[idx] {
            continue;
        }
        if idx == gi {
            let mut cells = vec![goal];
            let mut at = idx;
            while at != si {
                at = came[at] as usize;
                cells.push((at % spec.width, at / spec.width));
            }
            cells.reverse();
            return Some(cells);
        }
        closed[idx] = true;
        let (x, y) = (idx % spec.width, idx / spec.width);
        for (dx, dy) in [
            (1i64, 0i64),
            (-1, 0),
            (0, 1),
            (0, -1),
            (1, 1),
            (1, -1),
            (-1, 1),
            (-1, -1),
        ] {
            let (nx, ny) = (x as i64 + dx, y as i64 + dy);
            if nx < 0 || ny < 0 || nx >= spec.width as i64 || ny >= spec.height as i64 {
                continue;
            }
            let nc = (nx as usize, ny as usize);
            let ni = spec.index(nc);
            if closed[ni] || !free(nc) {
                continue;
            }
            let diagonal = dx != 0 && dy != 0;
            if diagonal && !(free((nx as usize, y)) && free((x, ny as usize))) {
                continue;
            }
            let len = if diagonal {
                res * std::f64::consts::SQRT_2
            } else {
                res
            };
            let cand = g[idx] + len * step_weight(nc).max(1.0);
            if cand < g[ni] {
                g[ni] = cand;
                came[ni] = idx as u32;
                let h = octile(spec, nc, goal);
                open.push(Open {
                    f: cand + h,
                    h,
                    idx: ni,
                });
            }
        }
    }
    None
}

fn snap(
    field: &DistanceField,
    p: FloorPoint,
    radius_m: f64,
    which: &str,
) -> Result<(Cell, bool), PathError> {
    let spec = field.spec();
    let c = spec.cell_of(p).ok_or_else(|| PathError::Outside {
        which: which.into(),
        x: p.x_m,
        y: p.y_m,
    })?;
    let threshold = field.fit_threshold(radius_m);
    if field.fits_with(c, threshold) {
        return Ok((c, false));
    }
    let reach = (SNAP_RADIUS_M / spec.resolution_m).ceil() as i64;
    let mut best: Option<(f64, Cell)> = None;
    for dy in -reach..=reach {
        for dx in -reach..=reach {
            let (x, y) = (c.0 as i64 + dx, c.1 as i64 + dy);
            if x < 0 || y < 0 || x >= spec.width as i64 || y >= spec.height as i64 {
                continue;
            }
            let d = ((dx * dx + dy * dy) as f64).sqrt() * spec.resolution_m;
            let cell = (x as usize, y as usize);
            if d <= SNAP_RADIUS_M
                && field.fits_with(cell, threshold)
                && best.is_none_or(|(bd, _)| d < bd)
            {
                best = Some((d, cell));
            }
        }
    }
    best.map(|(_, c)| (c, true))
        .ok_or_else(|| PathError::Enclosed {
            which: which.into(),
            radius_m: SNAP_RADIUS_M,
            inflation_m: radius_m,
        })
}

/// Plans a route for a body of `radius_m` from `start` to `goal`.
pub fn plan_path(
    field: &DistanceField,
    start: FloorPoint,
    goal: FloorPoint,
    radius_m: f64,
) -> Result<PathPlan, PathError> {
    let spec = *field.spec();
    let (s, snapped_s) = snap(field, start, radius_m, "start")?;
    let (g, snapped_g) = snap(field, goal, radius_m, "goal")?;
    let threshold = field.fit_threshold(radius_m);
    let free = |c: Cell| field.fits_with(c, threshold);
    // The proximity cost depends only on the squared cell distance: tabulate
    // it for the few values within range and treat the rest as free.
    let res = spec.resolution_m;
    let cap = field.fit_threshold(radius_m + PROXIMITY_RANGE_M);
    let table: Vec<f64> = (0..cap)
        .map(|d2| {
            let clearance = (f64::from(d2).sqrt() * res - res / 2.0).max(0.0);
            let spare = (clearance - radius_m).max(0.0);
            1.0 + PROXIMITY_WEIGHT * (-PROXIMITY_DECAY_PER_M * spare).exp()
        })
        .collect();
    let weight = |c: Cell| {
        let d2 = field.squared_cells(c);
        if d2 >= cap { 1.0 } else { table[d2 as usize] }
    };
    let cells = astar_cells(&spec, free, weight, s, g).ok_or(PathError::NoRoute {
        inflation_m: radius_m,
    })?;
    Ok(describe(field, &cells, radius_m, snapped_s || snapped_g))
}

fn describe(field: &DistanceField, cells: &[Cell], radius_m: f64, snapped: bool) -> PathPlan {
    let spec = field.spec();
    let mut length = 0.0;
    let mut narrow = (f64::INFINITY, cells[0]);
    let mut waypoints = vec![spec.centre_of(cells[0])];
    for (i, c) in cells.iter().enumerate() {
        let cl = field.clearance_m(*c);
        if cl < narrow.0 {
            narrow = (cl, *c);
        }
        if i > 0 {
            let prev = cells[i - 1];
            length += spec.centre_of(prev).distance(spec.centre_of(*c));
            let turn = cells.get(i + 1).is_some_and(|next| {
                let d1 = (c.0 as i64 - prev.0 as i64, c.1 as i64 - prev.1 as i64);
                let d2 = (next.0 as i64 - c.0 as i64, next.1 as i64 - c.1 as i64);
                d1 != d2
            });
            if turn || i + 1 == cells.len() {
                waypoints.push(spec.centre_of(*c));
            }
        }
    }
    PathPlan {
        frame: "floor".into(),
        waypoints,
        length_m: length,
        min_clearance_m: narrow.0,
        narrowest_at: spec.centre_of(narrow.1),
        inflation_radius_m: radius_m,
        resolution_m: spec.resolution_m,
        snapped,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::FloorRect;
    use crate::space::grid::OccupancyGrid;
    use proptest::prelude::*;
    use std::collections::VecDeque;

    fn spec(w: usize, h: usize) -> GridSpec {
        GridSpec {
            origin: FloorPoint::new(0.0, 0.0),
            resolution_m: 0.1,
            width: w,
            height: h,
        }
    }

    /// Breadth-first reachability with the same moves as A*.
    fn reachable(spec: &GridSpec, free: &dyn Fn(Cell) -> bool, s: Cell, g: Cell) -> bool {
        if !free(s) || !free(g) {
            return false;
        }
        let mut seen = vec![false; spec.len()];
        let mut q = VecDeque::from([s]);
        seen[spec.index(s)] = true;
        while let Some((x, y)) = q.pop_front() {
            if (x, y) == g {
                return true;
            }
            for dx in -1i64..=1 {
                for dy in -1i64..=1 {
                    let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                    if (dx, dy) == (0, 0)
                        || nx < 0
                        || ny < 0
                        || nx >= spec.width as i64
                        || ny >= spec.height as i64
                    {
                        continue;
                    }
                    let n = (nx as usize, ny as usize);
                    if seen[spec.index(n)] || !free(n) {
                        continue;
                    }
                    if dx != 0 && dy != 0 && !(free((nx as usize, y)) && free((x, ny as usize))) {
                        continue;
                    }
                    seen[spec.index(n)] = true;
                    q.push_back(n);
                }
            }
        }
        false
    }

    #[test]
    fn goes_around_a_wall_through_the_gap() {
        let sp = spec(40, 40);
        let mut g = OccupancyGrid::free(sp);
        // A wall across y = 2 m with a 1 m gap on the right.
        g.fill_rect(&FloorRect {
            min_x: 0.0,
            min_y: 1.95,
            max_x: 2.8,
            max_y: 2.05,
        });
        let field = DistanceField::of(&g);
        let p = plan_path(
            &field,
            FloorPoint::new(1.0, 0.5),
            FloorPoint::new(1.0, 3.5),
            0.25,
        )
        .unwrap();
        assert!(p.waypoints.iter().any(|w| w.x_m > 2.8), "{:?}", p.waypoints);
        assert!(p.min_clearance_m >= 0.25);
        assert!(p.length_m > 3.0);
        // Too wide for the gap: no route.
        let err = plan_path(
            &field,
            FloorPoint::new(1.0, 0.5),
            FloorPoint::new(1.0, 3.5),
            0.6,
        );
        assert!(matches!(err, Err(PathError::NoRoute { .. })), "{err:?}");
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]

        /// A* finds a path exactly when breadth-first search says one exists,
        /// and the path never enters an inflated obstacle or cuts a corner.
        #[test]
        fn astar_is_complete_and_stays_in_free_space(
            cells in proptest::collection::vec(proptest::bool::weighted(0.25), 30 * 30),
            radius_cells in 0usize..3,
            s in (0usize..30, 0usize..30),
            g in (0usize..30, 0usize..30),
        ) {
            let sp = spec(30, 30);
            let grid = OccupancyGrid::from_cells(sp, cells).unwrap();
            let field = DistanceField::of(&grid);
            let r = radius_cells as f64 * sp.resolution_m;
            let free = |c: Cell| field.fits(c, r);
            let found = astar_cells(&sp, free, |_| 1.0, s, g);
            prop_assert_eq!(found.is_some(), reachable(&sp, &free, s, g));
            if let Some(path) = found {
                prop_assert_eq!(path[0], s);
                prop_assert_eq!(*path.last().unwrap(), g);
                for w in path.windows(2) {
                    let (a, b) = (w[0], w[1]);
                    prop_assert!(a.0.abs_diff(b.0) <= 1 && a.1.abs_diff(b.1) <= 1);
                    prop_assert!(free(b));
                    if a.0 != b.0 && a.1 != b.1 {
                        prop_assert!(free((b.0, a.1)) && free((a.0, b.1)));
                    }
                }
                // Every cell of the path keeps the inflation radius from every obstacle.
                for c in &path {
                    for y in 0..30 {
                        for x in 0..30 {
                            if grid.is_occupied((x, y)) {
                                let d = ((x as f64 - c.0 as f64).hypot(y as f64 - c.1 as f64)) * sp.resolution_m;
                                prop_assert!(d - sp.resolution_m / 2.0 >= r - 1e-9);
                            }
                        }
                    }
                }
            }
        }
    }
}
