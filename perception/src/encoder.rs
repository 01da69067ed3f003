//! The model slot for a CLIP-style image encoder: a user-supplied ONNX file
//! that maps a 224 x 224 image to an embedding F_global (512-d for CLIP),
//! and a file of room-type prototypes in the same space (text embeddings of
//! "a photo of a kitchen", ...). With both, the room type comes from the
//! nearest prototype by cosine similarity; without them, from the detected
//! objects. No such model ships here: none can be had offline.

use super::models::ModelError;
use image::{RgbImage, imageops};
use mars_core::scene::{Room, RoomSource, RoomType, SceneDescription};
use ort::session::Session;
use ort::value::TensorRef;
use std::path::{Path, PathBuf};

/// Input side, pixels.
pub const INPUT_PX: u32 = 224;
/// CLIP's per-channel mean and standard deviation (RGB in [0, 1]).
pub const MEAN: [f32; 3] = [0.481_454_66, 0.457_827_5, 0.408_210_73];
/// See [`MEAN`].
pub const STD: [f32; 3] = [0.268_629_54, 0.261_302_6, 0.275_777_1];

/// A loaded encoder with its room prototypes.
pub struct ImageEncoder {
    session: Session,
    name: String,
    prototypes: Vec<(RoomType, Vec<f32>)>,
}

fn unit(v: &[f32]) -> Vec<f32> {
    let n = v.iter().map(|x| x * x).sum::<f32>().sqrt().max(1e-12);
    v.iter().map(|x| x / n).collect()
}

impl ImageEncoder {
    /// Loads `model` (ONNX, input 1x3x224x224) and `prototypes` (JSON object
    /// from room type, e.g. `"kitchen"`, to an embedding).
    pub fn load(models_dir: &Path, model: &Path, prototypes: &Path) -> Result<Self, ModelError> {
        if !model.is_file() {
            return Err(ModelError::Missing(model.to_path_buf()));
        }
        let corrupt = |path: &Path, reason: String| ModelError::Corrupt {
            path: path.to_path_buf(),
            reason,
        };
        let text =
            std::fs::read_to_string(prototypes).map_err(|e| corrupt(prototypes, e.to_string()))?;
        let raw: std::collections::BTreeMap<String, Vec<f32>> =
            serde_json::from_str(&text).map_err(|e| corrupt(prototypes, e.to_string()))?;
        let mut protos = Vec::new();
        for (name, v) in raw {
            let room: RoomType = serde_json::from_value(serde_json::Value::String(name.clone()))
                .map_err(|_| corrupt(prototypes, format!("unknown room type {name:?}")))?;
            protos.push((room, unit(&v)));
        }
        let dim = protos.first().map(|p| p.1.len()).unwrap_or(0);
        if dim == 0 || protos.iter().any(|p| p.1.len() != dim) {
            return Err(corrupt(
                prototypes,
                "prototypes must be non-empty and of one length".into(),
            ));
        }
        let session = super::models::session(models_dir, model)?;
        Ok(ImageEncoder {
            session,
            name: model.file_name().map_or_else(
                || model.display().to_string(),
                |n| n.to_string_lossy().into_owned(),
            ),
            prototypes: protos,
        })
    }

    /// F_global: the embedding of the image, unit length.
    pub fn embed(&mut self, image: &RgbImage) -> Result<Vec<f32>, ModelError> {
        // Shortest side to 224, then the central 224 x 224.
        let (w, h) = image.dimensions();
        let s = INPUT_PX as f32 / w.min(h) as f32;
        let (nw, nh) = (
            ((w as f32 * s).round() as u32).max(INPUT_PX),
            ((h as f32 * s).round() as u32).max(INPUT_PX),
        );
        let resized = crate::resize::resize(image, nw, nh, crate::resize::FilterType::CatmullRom);
        let crop = imageops::crop_imm(
            &resized,
            (nw - INPUT_PX) / 2,
            (nh - INPUT_PX) / 2,
            INPUT_PX,
            INPUT_PX,
        )
        .to_image();
        let input = super::models::nchw(&crop, MEAN, STD);
        let run_err = |e: ort::Error| ModelError::Run {
            model: self.name.clone(),
            reason: e.to_string(),
        };
        let tensor = TensorRef::from_array_view(input.view()).map_err(run_err)?;
        let name = self.name.clone();
        let outputs = self
            .session
            .run(ort::inputs![tensor])
            .map_err(|e| ModelError::Run {
                model: name.clone(),
                reason: e.to_string(),
            })?;
        let (_, data) = outputs[0]
            .try_extract_tensor::<f32>()
            .map_err(|e| ModelError::Run {
                model: name.clone(),
                reason: e.to_string(),
            })?;
        let dim = self.prototypes[0].1.len();
        if data.len() != dim {
            return Err(ModelError::Run {
                model: name,
                reason: format!("embedding has {} values, the prototypes {dim}", data.len()),
            });
        }
        Ok(unit(data))
    }

    /// Sets the scene's room type from the nearest prototype and records F_global.
    pub fn apply(
        &mut self,
        scene: &mut SceneDescription,
        image: &RgbImage,
    ) -> Result<(), ModelError> {
        let e = self.embed(image)?;
        let mut scored: Vec<(f32, RoomType)> = self
            .prototypes
            .iter()
            .map(|(r, p)| (p.iter().zip(&e).map(|(a, b)| a * b).sum::<f32>(), *r))
            .collect();
        scored.sort_by(|a, b| b.0.total_cmp(&a.0));
        let (best, room) = scored[0];
        let next = scored.get(1).map_or(f32::NAN, |s| s.0);
        scene.room = Some(Room {
            room_type: room,
            source: RoomSource::ImageModel,
        });
        scene.global_embedding = Some(e);
        scene.notes.retain(|n| !n.starts_with("room type inferred"));
        scene.notes.push(format!(
            "room type from the image encoder {}: cosine {best:.3} (next best {next:.3})",
            self.name
        ));
        Ok(())
    }
}

/// Where a user keeps their encoder, when set: `MARS_IMAGE_ENCODER` and `MARS_ROOM_PROTOTYPES`.
pub fn configured() -> Option<(PathBuf, PathBuf)> {
    Some((
        std::env::var_os("MARS_IMAGE_ENCODER")?.into(),
        std::env::var_os("MARS_ROOM_PROTOTYPES")?.into(),
    ))
}
