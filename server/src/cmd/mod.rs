//! The commands of the `mars` binary, one module each: the server
//! (`serve`, with the account and robot commands and the worker), `analyze`,
//! `doctor`, and the lab's: `compare` (built-in against model agents),
//! `eval` (perception against hand labels) and `robot` (a simulated robot).

pub mod analyze;
pub mod compare;
pub mod doctor;
pub mod eval;
pub mod robot;
pub mod serve;
