//! The MARS server crate: the command line, and perception through ONNX
//! Runtime, and storage with the durable robot command queue. The HTTP
//! server lands here next.

pub mod analyze;
pub mod cli;
pub mod http;
pub mod perception;
pub mod robot_sim;
pub mod serve;
pub mod storage;
