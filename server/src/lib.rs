//! The MARS server crate: the command line, the analysis service that ties
//! perception (`mars-perception`), the agents (`mars-core`, `mars-llm`) and
//! storage (`mars-storage`) together, and the HTTP server (caregiver and
//! robot APIs, the dashboard's server side).

pub mod admission;
pub mod alerting;
pub mod analyzer;
pub mod bundle;
pub mod changes;
pub mod cli;
pub mod cmd;
pub mod config;
pub mod error;
pub mod files;
pub mod http;
pub mod service;
pub mod state;
pub mod vision;
pub mod watching;
