//! MARS core: the scene description, user and robot profiles, and the four
//! built-in agents (perception interface, risk, planning, evaluation) in a
//! closed loop. No I/O and no async runtime: it builds for wasm32 so the
//! browser can re-rank risks while thresholds move.

pub mod action;
pub mod camera;
pub mod coco;
pub mod command;
pub mod costmap;
pub mod depth;
pub mod detection;
pub mod distance;
pub mod evaluate;
pub mod fire;
pub mod geometry;
pub mod grid;
pub mod measure;
pub mod path;
pub mod pipeline;
pub mod planner;
pub mod profile;
pub mod projection;
pub mod risk;
pub mod robot;
pub mod rules;
pub mod scene;
pub mod semantic;
pub mod summary;
pub mod transition;
pub mod units;

/// A JSON document that could not be parsed, with the path of the bad field.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {message}")]
pub struct ParseError {
    /// Where in the document, e.g. `passages[0].width_m` (`.` for the whole document).
    pub path: String,
    /// What was wrong, with line and column.
    pub message: String,
}

/// Parses JSON into a domain type, reporting the path of the first bad field.
pub fn parse_json<T: serde::de::DeserializeOwned>(json: &str) -> Result<T, ParseError> {
    let de = &mut serde_json::Deserializer::from_str(json);
    serde_path_to_error::deserialize(de).map_err(|e| {
        let path = e.path().to_string();
        ParseError {
            path: if path.is_empty() { ".".into() } else { path },
            message: e.into_inner().to_string(),
        }
    })
}

pub use pipeline::{Ablation, Report, analyze};
pub use profile::UserProfile;
pub use robot::RobotProfile;
pub use scene::SceneDescription;
