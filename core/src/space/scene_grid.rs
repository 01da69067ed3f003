//! The occupancy grid of a scene: its walls, the objects that block the
//! floor and keep-out zones drawn into a grid over the scene's extent, with
//! objects left out or moved as a request says.

use crate::geometry::{FloorPoint, FloorRect, Polygon, Segment};
use crate::scene::{Id, SceneDescription};
use crate::space::grid::{GridSpec, OccupancyGrid};

/// Margin around everything in the scene when no extent is given, metres.
const AUTO_MARGIN_M: f64 = 1.0;

/// What to leave out or add when building a grid from a scene.
#[derive(Debug, Clone, Default)]
pub struct GridRequest<'a> {
    /// Objects not drawn (moved away, or the target of the route).
    pub exclude: &'a [Id],
    /// Objects drawn at another position (after a planned move).
    pub moved: &'a [(Id, FloorPoint)],
    /// Keep-out polygons.
    pub keep_out: &'a [Polygon],
    /// Points the grid must cover (start, goal), metres.
    pub cover: &'a [FloorPoint],
}

/// The floor extent of a scene: its given extent, or everything in it plus a margin.
pub fn scene_extent(scene: &SceneDescription, cover: &[FloorPoint]) -> FloorRect {
    if let Some(e) = scene.floor.extent_m {
        return e;
    }
    let mut r: Option<FloorRect> = None;
    let mut add = |b: FloorRect| r = Some(r.map_or(b, |r| r.union(&b)));
    for o in &scene.objects {
        if let Some(f) = &o.footprint {
            add(f.rect());
        }
    }
    for p in &scene.passages {
        add(p.centerline.corridor(p.nominal_width_m.get()).bounds());
    }
    for w in &scene.floor.walls {
        add(FloorRect::centred(w.from, 0.0, 0.0).union(&FloorRect::centred(w.to, 0.0, 0.0)));
    }
    for p in cover
        .iter()
        .chain(scene.user_position().iter())
        .chain(scene.user.as_ref().and_then(|u| u.goal_m).iter())
        .chain(scene.robot.map(|r| r.position_m).iter())
    {
        add(FloorRect::centred(*p, 0.0, 0.0));
    }
    r.unwrap_or(FloorRect::centred(FloorPoint::new(0.0, 0.0), 2.0, 2.0))
        .inflate(AUTO_MARGIN_M)
}

/// Builds the occupancy grid of a scene at `resolution_m`, layer by layer.
pub fn build_grid(
    scene: &SceneDescription,
    req: &GridRequest<'_>,
    resolution_m: f64,
) -> OccupancyGrid {
    let spec = GridSpec::covering(scene_extent(scene, req.cover), resolution_m);
    let mut grid = OccupancyGrid::free(spec);
    for w in &scene.floor.walls {
        let seg = Segment {
            from: w.from,
            to: w.to,
        };
        grid.fill_polygon(&seg.corridor(w.thickness_m.get()));
    }
    for o in &scene.objects {
        if !o.category.blocks_floor() || !o.on_floor() || req.exclude.contains(&o.id) {
            continue;
        }
        let Some(f) = &o.footprint else { continue };
        let mut rect = f.rect();
        if let Some((_, to)) = req.moved.iter().find(|(id, _)| id == &o.id) {
            rect = FloorRect::centred(*to, f.width_m.get(), f.depth_m.get());
        }
        grid.fill_rect(&rect);
    }
    for k in req.keep_out {
        grid.fill_polygon(k);
    }
    grid
}
