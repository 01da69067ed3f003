//! The exact Euclidean distance transform of an occupancy grid
//! (Felzenszwalb and Huttenlocher, 2012): for every cell, how far it is to the
//! nearest occupied or unknown cell. Inflation and clearance read it.

use crate::space::grid::{Cell, GridSpec, OccupancyGrid};

/// Distance from each cell to the nearest obstacle, metres.
#[derive(Debug, Clone, PartialEq)]
pub struct DistanceField {
    spec: GridSpec,
    /// Squared centre-to-centre distance in cells, row-major.
    d2: Vec<u32>,
}

impl DistanceField {
    /// Computes the transform (Meijster, Roerdink and Hesselink, 2000: two
    /// linear passes, integer arithmetic). Everything outside the grid counts
    /// as an obstacle one cell beyond the border (unknown is never free).
    pub fn of(grid: &OccupancyGrid) -> Self {
        let spec = *grid.spec();
        let (w, h) = (spec.width, spec.height);
        let occ = grid.cells();
        // Phase 1: vertical distance to the nearest obstacle in each column,
        // with virtual obstacles at rows -1 and h. Rows run outer so the scan
        // walks memory in order.
        let mut g = vec![0u32; w * h];
        let mut prev = vec![0u32; w];
        for (grow, orow) in g.chunks_exact_mut(w).zip(occ.chunks_exact(w)) {
            for ((d, o), p) in grow.iter_mut().zip(orow).zip(prev.iter_mut()) {
                *d = if *o { 0 } else { *p + 1 };
                *p = *d;
            }
        }
        prev.fill(0);
        for grow in g.chunks_exact_mut(w).rev() {
            for (d, p) in grow.iter_mut().zip(prev.iter_mut()) {
                let below = *p + 1;
                if below < *d {
                    *d = below;
                }
                *p = *d;
            }
        }
        // Phase 2: per row, the lower envelope of parabolas (x - i)^2 + g(i)^2,
        // with virtual obstacles at columns -1 and w (entries 0 and w + 1),
        // written back in place as squared distances. Grids are at most
        // MAX_SIDE_CELLS wide, so i32 holds every term.
        let n = w + 2;
        let mut sq = vec![0i32; n];
        let mut s = vec![0i32; n];
        let mut t = vec![0i32; n];
        let m = n as i32;
        for row in g.chunks_exact_mut(w) {
            for (dst, v) in sq[1..=w].iter_mut().zip(row.iter()) {
                let v = (*v).min(1 << 15) as i32;
                *dst = v * v;
            }
            let mut q = 0usize;
            s[0] = 0;
            t[0] = 0;
            for u in 1..m {
                let squ = sq[u as usize];
                loop {
                    let (tq, si) = (t[q], s[q]);
                    let here = (tq - si) * (tq - si) + sq[si as usize];
                    let new = (tq - u) * (tq - u) + squ;
                    if here <= new {
                        break;
                    }
                    if q == 0 {
                        // The new parabola is lowest from the start.
                        s[0] = u;
                        break;
                    }
                    q -= 1;
                }
                if s[q] == u {
                    continue;
                }
                let i = s[q];
                // Floor division with a positive divisor.
                let sep = (u * u - i * i + squ - sq[i as usize]).div_euclid(2 * (u - i));
                let wv = 1 + sep;
                if wv < m {
                    q += 1;
                    s[q] = u;
                    t[q] = wv;
                }
            }
            for (u, out) in (1..w as i32 + 1).zip(row.iter_mut()).rev() {
                while q > 0 && u < t[q] {
                    q -= 1;
                }
                let i = s[q];
                *out = ((u - i) * (u - i) + sq[i as usize]) as u32;
            }
        }
        DistanceField { spec, d2: g }
    }

    /// The grid's placement.
    pub fn spec(&self) -> &GridSpec {
        &self.spec
    }

    /// Centre-to-centre distance to the nearest obstacle cell, metres (0 on an obstacle).
    pub fn distance_m(&self, c: Cell) -> f64 {
        f64::from(self.d2[self.spec.index(c)]).sqrt() * self.spec.resolution_m
    }

    /// Squared centre-to-centre distance to the nearest obstacle, in cells squared.
    pub fn squared_cells(&self, c: Cell) -> u32 {
        self.d2[self.spec.index(c)]
    }

    /// Free space between the cell centre and the nearest obstacle's edge, metres:
    /// the centre distance less half a cell, never negative.
    pub fn clearance_m(&self, c: Cell) -> f64 {
        (self.distance_m(c) - self.spec.resolution_m / 2.0).max(0.0)
    }

    /// The smallest squared cell distance at which a disc of `radius_m` fits.
    pub fn fit_threshold(&self, radius_m: f64) -> u32 {
        let cells = (radius_m.max(0.0) + self.spec.resolution_m / 2.0) / self.spec.resolution_m;
        // Guard against rounding: the smallest integer d2 with sqrt(d2) >= cells.
        let mut t = (cells * cells).floor() as u32;
        while f64::from(t).sqrt() < cells - 1e-12 {
            t += 1;
        }
        t.max(1)
    }

    /// Whether a disc fits at the cell, given [`DistanceField::fit_threshold`] for its radius.
    pub fn fits_with(&self, c: Cell, threshold: u32) -> bool {
        self.d2[self.spec.index(c)] >= threshold
    }

    /// Whether a disc of `radius_m` centred on the cell fits without touching an obstacle.
    pub fn fits(&self, c: Cell, radius_m: f64) -> bool {
        self.fits_with(c, self.fit_threshold(radius_m))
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
