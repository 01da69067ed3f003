//! The exact Euclidean distance transform of an occupancy grid
//! (Felzenszwalb and Huttenlocher, 2012): for every cell, how far it is to the
//! nearest occupied or unknown cell. Inflation and clearance read it.

use crate::grid::{Cell, GridSpec, OccupancyGrid};

/// Stand-in for infinity that keeps the parabola arithmetic finite.
const FAR: f64 = 1e20;

/// Distance from each cell to the nearest obstacle, metres.
#[derive(Debug, Clone, PartialEq)]
pub struct DistanceField {
    spec: GridSpec,
    /// Centre-to-centre distance in metres, row-major.
    dist_m: Vec<f64>,
}

impl DistanceField {
    /// Computes the transform. Everything outside the grid counts as an
    /// obstacle one cell beyond the border (unknown is never free).
    pub fn of(grid: &OccupancyGrid) -> Self {
        let spec = *grid.spec();
        let (w, h) = (spec.width + 2, spec.height + 2);
        // Padded squared distances in cell units.
        let mut f = vec![0.0; w * h];
        for y in 0..spec.height {
            for x in 0..spec.width {
                if !grid.is_occupied((x, y)) {
                    f[(y + 1) * w + x + 1] = FAR;
                }
            }
        }
        let n = w.max(h);
        let mut line = vec![0.0; n];
        let mut out = vec![0.0; n];
        let mut v = vec![0usize; n];
        let mut z = vec![0.0; n + 1];
        // Columns.
        for x in 0..w {
            for y in 0..h {
                line[y] = f[y * w + x];
            }
            edt_1d(&line[..h], &mut out[..h], &mut v, &mut z);
            for y in 0..h {
                f[y * w + x] = out[y];
            }
        }
        // Rows.
        for y in 0..h {
            line[..w].copy_from_slice(&f[y * w..(y + 1) * w]);
            edt_1d(&line[..w], &mut out[..w], &mut v, &mut z);
            f[y * w..(y + 1) * w].copy_from_slice(&out[..w]);
        }
        let res = spec.resolution_m;
        let mut dist_m = Vec::with_capacity(spec.len());
        for y in 0..spec.height {
            for x in 0..spec.width {
                dist_m.push(f[(y + 1) * w + x + 1].sqrt() * res);
            }
        }
        DistanceField { spec, dist_m }
    }

    /// The grid's placement.
    pub fn spec(&self) -> &GridSpec {
        &self.spec
    }

    /// Centre-to-centre distance to the nearest obstacle cell, metres (0 on an obstacle).
    pub fn distance_m(&self, c: Cell) -> f64 {
        self.dist_m[self.spec.index(c)]
    }

    /// Free space between the cell centre and the nearest obstacle's edge, metres:
    /// the centre distance less half a cell, never negative.
    pub fn clearance_m(&self, c: Cell) -> f64 {
        (self.distance_m(c) - self.spec.resolution_m / 2.0).max(0.0)
    }

    /// Whether a disc of `radius_m` centred on the cell fits without touching an obstacle.
    pub fn fits(&self, c: Cell, radius_m: f64) -> bool {
        self.distance_m(c) > 0.0 && self.clearance_m(c) >= radius_m
    }
}

/// Squared distance transform of a sampled function in one dimension.
fn edt_1d(f: &[f64], d: &mut [f64], v: &mut [usize], z: &mut [f64]) {
    let n = f.len();
    if n == 0 {
        return;
    }
    let mut k = 0usize;
    v[0] = 0;
    z[0] = f64::NEG_INFINITY;
    z[1] = f64::INFINITY;
    for q in 1..n {
        let fq = f[q] + (q * q) as f64;
        let mut s;
        loop {
            let p = v[k];
            s = (fq - (f[p] + (p * p) as f64)) / (2.0 * (q as f64 - p as f64));
            // z[0] is -inf and s is finite, so k never drops below 0.
            if s <= z[k] {
                k -= 1;
            } else {
                break;
            }
        }
        k += 1;
        v[k] = q;
        z[k] = s;
        z[k + 1] = f64::INFINITY;
    }
    k = 0;
    for (q, dq) in d.iter_mut().enumerate().take(n) {
        while z[k + 1] < q as f64 {
            k += 1;
        }
        let p = v[k];
        let dx = q as f64 - p as f64;
        *dq = dx * dx + f[p];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{FloorPoint, FloorRect};
    use proptest::prelude::*;

    fn spec(w: usize, h: usize) -> GridSpec {
        GridSpec {
            origin: FloorPoint::new(0.0, 0.0),
            resolution_m: 1.0,
            width: w,
            height: h,
        }
    }

    fn brute(grid: &OccupancyGrid, c: Cell) -> f64 {
        let s = grid.spec();
        let mut best = f64::INFINITY;
        // Border obstacles one cell outside.
        for y in -1..=s.height as i64 {
            for x in -1..=s.width as i64 {
                let inside = x >= 0 && y >= 0 && x < s.width as i64 && y < s.height as i64;
                if inside && !grid.is_occupied((x as usize, y as usize)) {
                    continue;
                }
                let d = ((x - c.0 as i64).pow(2) + (y - c.1 as i64).pow(2)) as f64;
                best = best.min(d.sqrt());
            }
        }
        best
    }

    #[test]
    fn single_obstacle_distances() {
        let mut g = OccupancyGrid::free(spec(9, 9));
        g.fill_rect(&FloorRect {
            min_x: 4.0,
            min_y: 4.0,
            max_x: 5.0,
            max_y: 5.0,
        });
        let d = DistanceField::of(&g);
        assert_eq!(d.distance_m((4, 4)), 0.0);
        assert_eq!(d.distance_m((4, 2)), 2.0);
        assert!((d.distance_m((3, 3)) - 2f64.sqrt()).abs() < 1e-9);
        // Next to the border the border counts.
        assert_eq!(d.distance_m((0, 4)), 1.0);
    }

    proptest! {
        #[test]
        fn matches_brute_force(cells in proptest::collection::vec(proptest::bool::weighted(0.15), 12 * 10)) {
            let g = OccupancyGrid::from_cells(spec(12, 10), cells).unwrap();
            let d = DistanceField::of(&g);
            for y in 0..10 {
                for x in 0..12 {
                    prop_assert!((d.distance_m((x, y)) - brute(&g, (x, y))).abs() < 1e-9);
                }
            }
        }
    }
}
