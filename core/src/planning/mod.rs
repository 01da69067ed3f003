//! Stage 3, planning: risks become tasks, tasks become actions from the
//! action library, the state model keeps the sequence consistent, and path
//! guidance finds a route through the costmap's free space
//! ([`crate::space`]).

pub mod action;
pub mod planner;
pub mod transition;
