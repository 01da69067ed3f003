//! The optics every stage reads: the flat-floor camera model, the floor a
//! depth camera sees, and the camera of each photo (how a floor point maps
//! to a pixel and back).

pub mod camera;
pub mod floor;
pub mod projection;
