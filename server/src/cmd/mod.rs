//! The commands of the `mars` binary, one module each: the server
//! (`serve`, with the account and robot commands and the worker), `analyze`,
//! `doctor`, and `backup` with `restore`. The lab's commands (`mars-lab`) and the simulated robot
//! (`mars-sim`) are crates of their own.

pub mod analyze;
pub mod backup;
pub mod doctor;
pub mod serve;
