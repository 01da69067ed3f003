//! MARS core: the scene description, user and robot profiles, and the four
//! agents' stages (`perception`, `risk`, `planning`, `evaluation`, each with
//! its agent trait and built-in implementation) in a closed loop
//! (`pipeline`). No I/O and no async runtime: it builds for wasm32 so the
//! browser can re-rank risks while thresholds move.

// The four agents' stages, in the order data flows through them.
pub mod evaluation;
pub mod perception;
pub mod pipeline;
pub mod planning;
pub mod risk;

// The shared model the stages read and write.
pub mod clock;
pub mod coco;
pub mod correction;
pub mod coverage;
pub mod geometry;
pub mod hazard;
pub mod measure;
pub mod messages;
pub mod optics;
pub mod profile;
pub mod robot;
pub mod room;
pub mod scene;
pub mod sensing;
pub mod space;
pub mod units;
pub mod viewpoint;
pub mod watch;

// What leaves the loop: language-model answers checked, robot commands, summaries.
pub mod command;
pub mod fallback;
pub mod semantic;
pub mod summary;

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
