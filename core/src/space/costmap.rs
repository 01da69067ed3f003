//! Memoised floor grids, distance fields and paths for one scene, shared by
//! the agents of one analysis: the risk agent's route checks, the planner's
//! placements and every plan iteration's route reuse what was computed.

use crate::geometry::FloorPoint;
use crate::scene::{Id, SceneDescription};
use crate::space::distance::DistanceField;
use crate::space::grid::DEFAULT_RESOLUTION_M;
use crate::space::path::{PathError, PathPlan, plan_path};
use crate::space::scene_grid::{GridRequest, build_grid};
use std::cell::RefCell;
use std::rc::Rc;

/// What makes two grids of the same scene equal.
#[derive(Debug, Clone, PartialEq)]
struct GridKey {
    exclude: Vec<Id>,
    moved: Vec<(Id, u64, u64)>,
    keep_out: Vec<Vec<(u64, u64)>>,
    cover: Vec<(u64, u64)>,
}

#[derive(Debug, Clone, PartialEq)]
struct PathKey {
    grid: GridKey,
    from: (u64, u64),
    to: (u64, u64),
    radius: u64,
}

fn bits(p: FloorPoint) -> (u64, u64) {
    (p.x_m.to_bits(), p.y_m.to_bits())
}

/// A memo of grids and paths over one scene. Not shared between threads.
#[derive(Debug)]
pub struct Costmap<'a> {
    scene: &'a SceneDescription,
    fields: RefCell<Vec<(GridKey, Rc<DistanceField>)>>,
    paths: RefCell<Vec<(PathKey, Result<PathPlan, PathError>)>>,
}

impl<'a> Costmap<'a> {
    /// An empty memo for `scene`.
    pub fn new(scene: &'a SceneDescription) -> Self {
        Costmap {
            scene,
            fields: RefCell::new(Vec::new()),
            paths: RefCell::new(Vec::new()),
        }
    }

    /// The scene it covers.
    pub fn scene(&self) -> &'a SceneDescription {
        self.scene
    }

    fn key(&self, req: &GridRequest<'_>) -> GridKey {
        // Only objects that are drawn change the grid.
        let drawn = |id: &Id| {
            self.scene
                .object(id)
                .is_some_and(|o| o.category.blocks_floor() && o.on_floor() && o.footprint.is_some())
        };
        let mut exclude: Vec<Id> = req.exclude.iter().filter(|i| drawn(i)).cloned().collect();
        exclude.sort();
        exclude.dedup();
        let mut moved: Vec<(Id, u64, u64)> = req
            .moved
            .iter()
            .filter(|(i, _)| drawn(i) && !exclude.contains(i))
            .map(|(i, p)| {
                let (x, y) = bits(*p);
                (i.clone(), x, y)
            })
            .collect();
        moved.sort();
        GridKey {
            exclude,
            moved,
            keep_out: req
                .keep_out
                .iter()
                .map(|k| k.0.iter().map(|p| bits(*p)).collect())
                .collect(),
            // Cover points only matter when the extent is not given, and not
            // when the scene's own user, goal or robot already lie there.
            cover: if self.scene.floor.extent_m.is_some() {
                Vec::new()
            } else {
                let own: Vec<FloorPoint> = [
                    self.scene.user_position(),
                    self.scene.user.as_ref().and_then(|u| u.goal_m),
                    self.scene.robot.map(|r| r.position_m),
                ]
                .into_iter()
                .flatten()
                .collect();
                req.cover
                    .iter()
                    .filter(|p| !own.contains(p))
                    .map(|p| bits(*p))
                    .collect()
            },
        }
    }

    /// The distance field of the grid for `req`, computed once.
    pub fn field(&self, req: &GridRequest<'_>) -> Rc<DistanceField> {
        let key = self.key(req);
        if let Some((_, f)) = self.fields.borrow().iter().find(|(k, _)| *k == key) {
            return Rc::clone(f);
        }
        let grid = build_grid(self.scene, req, DEFAULT_RESOLUTION_M);
        let field = Rc::new(DistanceField::of(&grid));
        self.fields.borrow_mut().push((key, Rc::clone(&field)));
        field
    }

    /// A path for a body of `radius_m` from `from` to `to` on the grid for `req`, computed once.
    pub fn path(
        &self,
        req: &GridRequest<'_>,
        from: FloorPoint,
        to: FloorPoint,
        radius_m: f64,
    ) -> Result<PathPlan, PathError> {
        let key = PathKey {
            grid: self.key(req),
            from: bits(from),
            to: bits(to),
            radius: radius_m.to_bits(),
        };
        if let Some((_, p)) = self.paths.borrow().iter().find(|(k, _)| *k == key) {
            return p.clone();
        }
        let field = self.field(req);
        let p = plan_path(&field, from, to, radius_m);
        self.paths.borrow_mut().push((key, p.clone()));
        p
    }
}
