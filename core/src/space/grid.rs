//! A 2-D occupancy grid of the floor, built from the scene in named layers
//! (walls, objects, keep-out zones) that combine by "occupied wins". Cells
//! outside the observed extent are unknown, and unknown is never free.

use crate::geometry::{FloorPoint, FloorRect, Polygon};
use serde::{Deserialize, Serialize};

/// Default cell size, metres.
pub const DEFAULT_RESOLUTION_M: f64 = 0.05;
/// Largest grid side in cells; larger extents get coarser cells.
pub const MAX_SIDE_CELLS: usize = 400;
/// A cell index `(column, row)`; row 0 is the smallest `y`.
pub type Cell = (usize, usize);

/// The grid's placement on the floor.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GridSpec {
    /// Floor position of the corner of cell (0, 0), metres.
    pub origin: FloorPoint,
    /// Cell side, metres.
    pub resolution_m: f64,
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
}

impl GridSpec {
    /// A grid covering `extent` with cells of `resolution_m`, coarsened so no
    /// side exceeds [`MAX_SIDE_CELLS`].
    pub fn covering(extent: FloorRect, resolution_m: f64) -> GridSpec {
        let w_m = (extent.max_x - extent.min_x).max(resolution_m);
        let h_m = (extent.max_y - extent.min_y).max(resolution_m);
        let res = resolution_m.max(w_m.max(h_m) / MAX_SIDE_CELLS as f64);
        GridSpec {
            origin: FloorPoint::new(extent.min_x, extent.min_y),
            resolution_m: res,
            width: ((w_m / res).round() as usize).max(1),
            height: ((h_m / res).round() as usize).max(1),
        }
    }

    /// The cell holding a floor point, if inside the grid.
    pub fn cell_of(&self, p: FloorPoint) -> Option<Cell> {
        let cx = ((p.x_m - self.origin.x_m) / self.resolution_m).floor();
        let cy = ((p.y_m - self.origin.y_m) / self.resolution_m).floor();
        if cx < 0.0 || cy < 0.0 || cx >= self.width as f64 || cy >= self.height as f64 {
            return None;
        }
        Some((cx as usize, cy as usize))
    }

    /// Floor position of a cell's centre, metres.
    pub fn centre_of(&self, (x, y): Cell) -> FloorPoint {
        FloorPoint::new(
            self.origin.x_m + (x as f64 + 0.5) * self.resolution_m,
            self.origin.y_m + (y as f64 + 0.5) * self.resolution_m,
        )
    }

    /// Linear index of a cell.
    pub fn index(&self, (x, y): Cell) -> usize {
        y * self.width + x
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.width * self.height
    }

    /// Whether the grid has no cells.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The cell range (inclusive) whose centres may lie in `r`, clipped to the grid.
    fn cells_in(&self, r: &FloorRect) -> Option<(Cell, Cell)> {
        let to = |v: f64, o: f64| ((v - o) / self.resolution_m - 0.5).ceil();
        let from_x = to(r.min_x, self.origin.x_m).max(0.0);
        let from_y = to(r.min_y, self.origin.y_m).max(0.0);
        let upto = |v: f64, o: f64| ((v - o) / self.resolution_m - 0.5).floor();
        let to_x = upto(r.max_x, self.origin.x_m).min(self.width as f64 - 1.0);
        let to_y = upto(r.max_y, self.origin.y_m).min(self.height as f64 - 1.0);
        if from_x > to_x || from_y > to_y {
            return None;
        }
        Some((
            (from_x as usize, from_y as usize),
            (to_x as usize, to_y as usize),
        ))
    }
}

/// The occupancy grid: `true` is occupied.
#[derive(Debug, Clone, PartialEq)]
pub struct OccupancyGrid {
    spec: GridSpec,
    occupied: Vec<bool>,
}

impl OccupancyGrid {
    /// An all-free grid.
    pub fn free(spec: GridSpec) -> Self {
        OccupancyGrid {
            spec,
            occupied: vec![false; spec.len()],
        }
    }

    /// A grid from explicit cells, row-major (`occupied[y * width + x]`).
    ///
    /// Returns `None` when the length does not match the spec.
    pub fn from_cells(spec: GridSpec, occupied: Vec<bool>) -> Option<Self> {
        (occupied.len() == spec.len()).then_some(OccupancyGrid { spec, occupied })
    }

    /// The grid's placement.
    pub fn spec(&self) -> &GridSpec {
        &self.spec
    }

    /// Whether a cell is occupied.
    pub fn is_occupied(&self, c: Cell) -> bool {
        self.occupied[self.spec.index(c)]
    }

    /// Row-major cells.
    pub fn cells(&self) -> &[bool] {
        &self.occupied
    }

    /// Marks an axis-aligned rectangle occupied.
    pub fn fill_rect(&mut self, r: &FloorRect) {
        if let Some(((x0, y0), (x1, y1))) = self.spec.cells_in(r) {
            for y in y0..=y1 {
                let row = y * self.spec.width;
                self.occupied[row + x0..=row + x1].fill(true);
            }
        }
    }

    /// Marks a polygon occupied (cells whose centre lies inside).
    pub fn fill_polygon(&mut self, poly: &Polygon) {
        if let Some(((x0, y0), (x1, y1))) = self.spec.cells_in(&poly.bounds()) {
            for y in y0..=y1 {
                for x in x0..=x1 {
                    if poly.contains(self.spec.centre_of((x, y))) {
                        let i = self.spec.index((x, y));
                        self.occupied[i] = true;
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cells_and_centres_agree() {
        let spec = GridSpec::covering(
            FloorRect {
                min_x: -1.0,
                min_y: 0.0,
                max_x: 1.0,
                max_y: 2.0,
            },
            0.1,
        );
        assert_eq!((spec.width, spec.height), (20, 20));
        let c = spec.cell_of(FloorPoint::new(0.05, 0.05)).unwrap();
        assert_eq!(c, (10, 0));
        let back = spec.centre_of(c);
        assert!((back.x_m - 0.05).abs() < 1e-9 && (back.y_m - 0.05).abs() < 1e-9);
        assert!(spec.cell_of(FloorPoint::new(1.5, 0.0)).is_none());
    }

    #[test]
    fn rect_fills_only_cells_whose_centres_are_inside() {
        let spec = GridSpec::covering(
            FloorRect {
                min_x: 0.0,
                min_y: 0.0,
                max_x: 1.0,
                max_y: 1.0,
            },
            0.1,
        );
        let mut g = OccupancyGrid::free(spec);
        g.fill_rect(&FloorRect {
            min_x: 0.2,
            min_y: 0.2,
            max_x: 0.4,
            max_y: 0.4,
        });
        let n = g.cells().iter().filter(|c| **c).count();
        assert_eq!(n, 4);
        assert!(g.is_occupied((2, 2)) && g.is_occupied((3, 3)) && !g.is_occupied((4, 4)));
    }
}
