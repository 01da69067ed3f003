//! Stage 1, perception: the geometry and vocabulary that turn a photo into
//! the scene description D. The models run outside the core (the server's
//! ort detector, or a language model) behind [`crate::pipeline::PerceptionAgent`]; what they
//! find becomes a scene here: the flat-floor camera, COCO labels to hazard
//! categories, detections to objects, depth maps to metric geometry, the
//! fire-colour rule, size priors, stair rails read as knives, and the camera each photo was measured with. The
//! agent's trait, [`crate::pipeline::PerceptionAgent`], sits with the other three.

pub mod depth;
pub mod detection;
pub mod fire;
pub mod plausibility;
pub mod posture;
pub mod rails;
