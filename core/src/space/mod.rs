//! Space: the floor grid, its distance transform and A* on it (pure
//! geometry), the grid of a scene, and the per-analysis memo of grids,
//! distance fields and paths that the risk agent, the planner and the
//! depth perception all read.

pub mod costmap;
pub mod distance;
pub mod grid;
pub mod path;
pub mod scene_grid;
