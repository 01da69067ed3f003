//! Perception on a model: the model's objects alone (mllm) or merged with
//! the built-in detector's (hybrid). The detector also runs to find the
//! people to pixelate before a photo leaves the machine. A model that fails
//! hands the step to the detector, and the caller reports it.

use image::RgbImage;
use mars_llm::Backend;
use mars_llm::client::ModelClient;
use mars_perception::{DepthInput, Perceived, Perception, PerceptionError};

/// What perception on a model saw.
pub struct ModelPerceived {
    /// The scene and what it was perceived from.
    pub perceived: Perceived,
    /// Why the detector was used, when the model failed.
    pub fallback: Option<mars_core::fallback::Fallback>,
    /// The boxes of the people the built-in detector found, px (empty when
    /// it did not run): pixelated in every later image that leaves, even
    /// when the model did not list them.
    pub people: Vec<[f64; 4]>,
}

/// The boxes of the people among `detections`, px.
pub fn people_in(detections: &[mars_core::perception::detection::Detection]) -> Vec<[f64; 4]> {
    detections
        .iter()
        .filter(|d| d.label == "person")
        .map(|d| d.box_px.into())
        .collect()
}

/// Perceives a decoded photo with the model as `backend` says.
pub fn perceive(
    perception: &mut Perception,
    client: &ModelClient,
    backend: Backend,
    image: &RgbImage,
    bytes: &[u8],
    hash: &str,
    depth: Option<&DepthInput>,
) -> Result<ModelPerceived, PerceptionError> {
    let (w, h) = image.dimensions();
    let need_detector = backend == Backend::Hybrid || client.endpoint().blur_people;
    let detected = if need_detector {
        Some(perception.detect(image)?)
    } else {
        None
    };
    let people = detected.as_deref().map(people_in).unwrap_or_default();
    let mut fallback = None;
    let model = mars_llm::image::prepare(image, hash, &people, client.endpoint().blur_people)
        .map_err(|e| mars_core::pipeline::AgentError {
            agent: mars_core::messages::Stage::Perception,
            reason: e,
        })
        .and_then(|part| mars_llm::agents::perceive(client, &part, w, h));
    let detections = match (model, detected) {
        (Ok(m), Some(d)) if backend == Backend::Hybrid => mars_llm::agents::merge_detections(d, m),
        (Ok(m), _) => m,
        (Err(e), d) => {
            fallback = Some(mars_core::fallback::Fallback::Detector { why: e.reason });
            match d {
                Some(d) => d,
                None => perception.detect(image)?,
            }
        }
    };
    let camera = mars_perception::camera_input::camera_for(bytes, w, h, perception.camera());
    let mut perceived = mars_perception::scene_for(
        image,
        detections,
        depth,
        &format!("{} ({backend} perception)", client.source()),
        camera,
    )?;
    // What looked at the photo: the model unless it failed, the detector in hybrid or on failure.
    if let Some(sensing) = perceived.scene.sensing.as_mut() {
        let model = fallback.is_none();
        let detector = backend == Backend::Hybrid || !model;
        for s in &mut sensing.signals {
            if s.kind == mars_core::sensing::SignalKind::ObjectDetector {
                s.name = perception.detector_name().to_owned();
            }
        }
        if !detector {
            sensing
                .signals
                .retain(|s| s.kind != mars_core::sensing::SignalKind::ObjectDetector);
        }
        if model {
            sensing.signals.push(mars_core::sensing::Signal {
                kind: mars_core::sensing::SignalKind::LanguageModel,
                name: client.source(),
            });
        }
    }
    Ok(ModelPerceived {
        perceived,
        fallback,
        people,
    })
}
