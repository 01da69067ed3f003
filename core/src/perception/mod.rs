//! Stage 1, perception: the geometry and vocabulary that turn a photo into
//! the scene description D. The models run outside the core (the server's
//! ort detector, or a language model) behind [`PerceptionAgent`]; what they
//! find becomes a scene here: the flat-floor camera, COCO labels to hazard
//! categories, detections to objects, depth maps to metric geometry, the
//! fire-colour rule, and the camera each photo was measured with.

pub mod camera;
pub mod coco;
pub mod depth;
pub mod detection;
pub mod fire;
pub mod projection;

use crate::pipeline::AgentError;
use crate::scene::SceneDescription;

/// One photo as a perception agent reads it.
#[derive(Debug, Clone, Copy)]
pub struct PerceptionInput<'a> {
    /// RGB pixels, 8 bits a channel, row by row: `width_px * height_px * 3` bytes.
    pub rgb: &'a [u8],
    /// Width, pixels.
    pub width_px: u32,
    /// Height, pixels.
    pub height_px: u32,
    /// The encoded file the pixels came from (for EXIF), when there is one.
    pub encoded: Option<&'a [u8]>,
    /// A depth map of the same view with its camera matrix and the depth
    /// pixels per photo pixel.
    pub depth: Option<(&'a depth::DepthMap, &'a depth::Intrinsics, Option<f64>)>,
}

/// The perception agent: a photo becomes the scene D. The fourth agent
/// beside [`crate::pipeline::RiskAgent`], [`crate::pipeline::PlanningAgent`]
/// and [`crate::pipeline::EvaluationAgent`]; `&mut self` because models keep
/// run-time buffers between photos.
pub trait PerceptionAgent {
    /// A short name for reports, e.g. `yolov3-tiny`.
    fn name(&self) -> &str;
    /// Perceives one photo. The scene records the camera it was measured
    /// with in `scene.camera`.
    fn perceive(&mut self, input: PerceptionInput<'_>) -> Result<SceneDescription, AgentError>;
}
