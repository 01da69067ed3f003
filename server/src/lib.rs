//! The MARS server crate: the command line, perception through ONNX
//! Runtime, storage through sqlx with the durable robot command queue, and
//! the HTTP server (caregiver and robot APIs).

pub mod analyze;
pub mod analyzer;
pub mod cli;
pub mod compare;
pub mod config;
pub mod http;
pub mod robot_sim;
pub mod serve;
pub mod vision;
