//! The MARS server crate: the command line, and perception through ONNX
//! Runtime. The HTTP server, storage and robot queue land here next.

pub mod analyze;
pub mod cli;
pub mod perception;
