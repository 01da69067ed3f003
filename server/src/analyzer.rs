//! The analysis service: the one path from an analysis input (a photo with
//! an optional depth map, or a scene description) and the profiles to a
//! report. It owns how perception is set up (detector, fall detector, image
//! encoder, camera assumptions) and which agents run on a language model,
//! so `mars analyze`, `mars-lab compare`, the HTTP API and the dashboard's
//! forms (which go through the API) see the same scene for the same photo.

use crate::admission::Cancel;
use mars_core::perception::depth::Intrinsics;
use mars_core::perception::detection::Detection;
use mars_core::pipeline::{PerceptionAgent, PerceptionInput};
use mars_core::viewpoint::Viewpoint;
use mars_core::{Ablation, Report, RobotProfile, SceneDescription, UserProfile};
use mars_llm::client::ModelClient;
use mars_llm::{Backend, LlmSettings};
use mars_perception::camera_input::CameraOptions;
use mars_perception::depth_input::{DepthEncoding, DepthFileError, depth_from_bytes};
use mars_perception::{
    DepthInput, ImageError, ModelError, Perception, PerceptionError, decode_image,
};
use std::path::PathBuf;
use std::sync::{Mutex, OnceLock};

/// How perception is set up. The same settings, and the same defaults, for
/// `mars analyze`, `mars-lab compare` and `mars serve`.
#[derive(Debug, Clone, PartialEq)]
pub struct PerceptionSettings {
    /// The models folder (see `scripts/setup-models.sh`).
    pub models: PathBuf,
    /// What is known of the camera for photos without depth.
    pub camera: CameraOptions,
    /// Run the optional fall detector (AGPL-3.0, see [`mars_perception::fall::LICENCE`]).
    pub fall_detector: bool,
    /// A CLIP-style image encoder and its room prototypes, when configured.
    pub encoder: Option<(PathBuf, PathBuf)>,
}

impl Default for PerceptionSettings {
    /// `MARS_MODELS_DIR` (else `./models`), the assumed camera, no fall
    /// detector, the image encoder that `MARS_IMAGE_ENCODER` and
    /// `MARS_ROOM_PROTOTYPES` name.
    fn default() -> Self {
        PerceptionSettings {
            models: mars_perception::models::models_dir(),
            camera: CameraOptions::default(),
            fall_detector: false,
            encoder: mars_perception::encoder::configured(),
        }
    }
}

impl PerceptionSettings {
    /// Loads every model these settings name.
    pub fn load(&self) -> Result<Perception, ModelError> {
        let mut p = Perception::load(&self.models)?.with_camera(self.camera);
        if let Some((model, prototypes)) = &self.encoder {
            p = p.with_image_encoder(&self.models, model, prototypes)?;
        }
        if self.fall_detector {
            p = p.with_fall_detector(&self.models)?;
        }
        Ok(p)
    }

    /// The models in use, in words (for the status endpoint and logs).
    pub fn describe(&self) -> String {
        let mut parts = vec![format!("models from {}", self.models.display())];
        if self.fall_detector {
            parts.push(format!(
                "fall detector on ({})",
                mars_perception::fall::LICENCE
            ));
        }
        if self.encoder.is_some() {
            parts.push("image encoder on".into());
        }
        parts.join(", ")
    }
}

/// A depth map sent with a photo, not yet decoded.
#[derive(Debug, Clone)]
pub struct DepthSource {
    /// The encoded depth file.
    pub bytes: Vec<u8>,
    /// Its name, for messages (a path or a photo hash).
    pub name: String,
    /// How it stores depth.
    pub encoding: DepthEncoding,
    /// The depth camera's matrix, depth pixels.
    pub intrinsics: Intrinsics,
    /// Depth pixels per photo pixel, when the sizes differ.
    pub scale: Option<f64>,
}

/// A photo to analyse.
#[derive(Debug, Clone)]
pub struct PhotoInput {
    /// The encoded photo (JPEG, PNG or WebP).
    pub bytes: Vec<u8>,
    /// A depth map for it.
    pub depth: Option<DepthSource>,
    /// Detections made elsewhere, used instead of the detector.
    pub detections: Option<Vec<Detection>>,
    /// Where a robot's camera stood when it took the photo.
    pub view: Option<Box<RobotView>>,
}

/// Half the side of the floor a robot stands on, metres: the known floor
/// is widened to hold it when the robot stands outside the view.
pub const ROBOT_FOOTPRINT_M: f64 = 0.35;

/// The camera heights from depth and from the robot's pose may differ by
/// this much before the analysis says so, metres (a mounting's tolerance
/// and the floor fit's noise).
pub const HEIGHT_DISAGREES_M: f64 = 0.15;

/// A robot's view: its camera's place in its map, and its own.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct RobotView {
    /// The floor frame's place in the robot's map.
    pub viewpoint: Viewpoint,
    /// The camera's downward tilt, degrees (for a photo without depth).
    pub pitch_deg: f64,
    /// The photo camera's horizontal field of view, degrees, when its matrix was given.
    pub hfov_deg: Option<f64>,
    /// The robot's position in the map, metres.
    pub robot_m: [f64; 2],
}

impl RobotView {
    /// What the view says of the camera for a photo without depth: the
    /// height and tilt the robot gave, its field of view when known.
    fn camera(&self) -> CameraOptions {
        CameraOptions {
            height_m: Some(self.viewpoint.camera_height_m),
            pitch_deg: Some(self.pitch_deg),
            hfov_deg: self.hfov_deg,
        }
    }

    /// Puts the view into the scene: its viewpoint, the robot's position
    /// in the floor frame, and both in words.
    fn apply(&self, scene: &mut SceneDescription) {
        let at = self.viewpoint.to_floor(self.robot_m);
        scene.notes.push(self.viewpoint.describe());
        // Depth finds the floor itself: say so when it disagrees with the
        // height the robot gave (a wrong extrinsic, or not the floor).
        if let Some(mars_core::optics::projection::PhotoCamera::Depth { floor, .. }) = scene.camera
        {
            let given = self.viewpoint.camera_height_m;
            if (floor.d - given).abs() > HEIGHT_DISAGREES_M {
                scene.notes.push(format!(
                    "the depth map puts the camera {:.2} m above the floor, the robot says {given:.2} m: check the camera's mounting or the map's floor",
                    floor.d
                ));
            }
        }
        scene.notes.push(format!(
            "the robot is at ({:.2}, {:.2}) m in its map, ({:.2}, {:.2}) m in this view (x right, y ahead of the camera): plans start from there",
            self.robot_m[0], self.robot_m[1], at.x_m, at.y_m
        ));
        scene
            .notes
            .retain(|n| !n.contains("the robot's position is unknown"));
        // Where the robot stands is floor, seen or not (it stands below or
        // behind its camera, out of view): the known floor reaches it.
        if let Some(e) = scene.floor.extent_m.as_mut() {
            let r = ROBOT_FOOTPRINT_M;
            e.min_x = e.min_x.min(at.x_m - r);
            e.max_x = e.max_x.max(at.x_m + r);
            e.min_y = e.min_y.min(at.y_m - r);
            e.max_y = e.max_y.max(at.y_m + r);
        }
        scene.robot = Some(mars_core::scene::RobotState { position_m: at });
        scene.viewpoint = Some(self.viewpoint.clone());
    }
}

/// What an analysis looks at.
#[derive(Debug, Clone)]
pub enum Subject {
    /// A scene description (a file, a request body, or a stored analysis's scene).
    Scene(Box<SceneDescription>),
    /// A photo, run through perception.
    Photo(PhotoInput),
}

/// One analysis to run.
#[derive(Debug, Clone)]
pub struct AnalysisInput {
    /// What is analysed.
    pub subject: Subject,
    /// The assisted person's profile.
    pub profile: UserProfile,
    /// The robot's profile.
    pub robot: RobotProfile,
    /// Agents switched off.
    pub ablation: Ablation,
    /// The photo's room and its standing facts, applied after perception.
    pub room: Option<RoomContext>,
}

/// A room's name and the facts in force there.
#[derive(Debug, Clone)]
pub struct RoomContext {
    /// The room's name, as reports quote it.
    pub name: String,
    /// Its standing facts.
    pub facts: Vec<mars_core::room::RoomFact>,
}

/// What perception made of one photo.
struct Seen {
    scene: SceneDescription,
    image: image::RgbImage,
    /// Why the built-in detector stood in for a model that failed.
    fallback: Option<mars_core::fallback::Fallback>,
    /// People the built-in detector found beyond the scene's, px; why they
    /// could not be looked for, when they were asked for and no detector
    /// runs.
    people: Result<Vec<[f64; 4]>, String>,
}

/// An analysis's result.
#[derive(Debug, Clone)]
pub struct Analysis {
    /// The report, with the camera perception used in `report.scene.camera`.
    pub report: Report,
    /// The decoded photo, when the subject was one (for an overlay).
    pub photo: Option<image::RgbImage>,
}

/// Why an analysis could not run. Nothing is stored when it fails.
#[derive(Debug, thiserror::Error)]
pub enum AnalysisError {
    /// The perception models are not there or do not load.
    #[error(
        "photo analysis needs the perception models, which could not be loaded ({0}): run ./scripts/setup-models.sh"
    )]
    NoPerception(String),
    /// The photo is not a usable image.
    #[error("photo: {0}")]
    Image(#[from] ImageError),
    /// The depth map is unusable or does not fit the photo.
    #[error(transparent)]
    DepthFile(#[from] DepthFileError),
    /// Perception failed on a usable photo (a model failed, the depth map shows no floor).
    #[error("perception: {0}")]
    Perception(#[from] PerceptionError),
    /// The perception agent failed (a model failed, the depth map shows no floor).
    #[error(transparent)]
    Agent(#[from] mars_core::pipeline::AgentError),
    /// The asker went away before the analysis ended: it stopped at a stage's end.
    #[error("the analysis was stopped: its request is gone")]
    Cancelled,
}

/// Loaded perception, and what it runs in words (fixed once loaded, so the
/// status never waits for the lock an analysis holds).
struct Loaded {
    perception: Mutex<Perception>,
    note: String,
}

impl Loaded {
    fn new(settings: &PerceptionSettings, perception: Perception) -> Self {
        Loaded {
            note: format!("{}, {}", settings.describe(), perception.describe_models()),
            perception: Mutex::new(perception),
        }
    }
}

/// The analysis service. Perception's models load once, on first use (or
/// at [`Analyzer::load`]), and one photo at a time runs through them.
pub struct Analyzer {
    settings: PerceptionSettings,
    perception: OnceLock<Result<Loaded, String>>,
    llm: Option<LlmSettings>,
}

impl std::fmt::Debug for Analyzer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Analyzer")
            .field("settings", &self.settings)
            .field("llm", &self.llm)
            .finish_non_exhaustive()
    }
}

impl Analyzer {
    /// A service with these perception settings and language-model agents.
    pub fn new(settings: PerceptionSettings, llm: Option<LlmSettings>) -> Self {
        Analyzer {
            settings,
            perception: OnceLock::new(),
            llm,
        }
    }

    /// A service that analyses scenes (and photos with precomputed
    /// detections) but has no models for photos.
    pub fn without_models(llm: Option<LlmSettings>) -> Self {
        let a = Analyzer::new(PerceptionSettings::default(), llm);
        let _ = a.perception.set(Err("no models loaded".into()));
        a
    }

    /// A service around perception that is already loaded (tests and
    /// benchmarks share one across many servers).
    pub fn with_perception(
        settings: PerceptionSettings,
        perception: Perception,
        llm: Option<LlmSettings>,
    ) -> Self {
        let a = Analyzer::new(settings, llm);
        let _ = a.perception.set(Ok(Loaded::new(&a.settings, perception)));
        a
    }

    /// Loads the models now, if not yet; says why photos cannot be analysed when they cannot.
    pub fn load(&self) -> Result<(), String> {
        match self.perception() {
            Ok(_) => Ok(()),
            Err(e) => Err(e.to_owned()),
        }
    }

    /// Whether photos can be analysed (loads the models if not yet tried).
    pub fn has_perception(&self) -> bool {
        self.perception().is_ok()
    }

    /// The perception settings.
    pub fn settings(&self) -> &PerceptionSettings {
        &self.settings
    }

    /// The language model and the agents that use it, when configured.
    pub fn llm(&self) -> Option<&LlmSettings> {
        self.llm.as_ref()
    }

    /// What perception runs, or why it cannot.
    pub fn perception_note(&self) -> String {
        match self.loaded() {
            Ok(l) => l.note.clone(),
            Err(e) => e.to_owned(),
        }
    }

    fn perception(&self) -> Result<&Mutex<Perception>, &str> {
        self.loaded().map(|l| &l.perception)
    }

    fn loaded(&self) -> Result<&Loaded, &str> {
        self.perception
            .get_or_init(|| {
                self.settings
                    .load()
                    .map(|p| Loaded::new(&self.settings, p))
                    .map_err(|e| {
                        tracing::warn!(error = %e, "perception models did not load");
                        e.to_string()
                    })
            })
            .as_ref()
            .map_err(String::as_str)
    }

    /// Runs perception (for a photo) and the closed loop. Blocking: call it
    /// off the async threads. The agents configured for a language model use
    /// one client for the whole analysis, so every call is in the report.
    pub fn analyze(&self, input: AnalysisInput) -> Result<Analysis, AnalysisError> {
        self.analyze_unless(input, &Cancel::default())
    }

    /// [`Self::analyze`], stopped at the next stage (after the photo is
    /// decoded, when the models' turn comes, before the agents) once `cancel`
    /// is set, so work whose request is gone frees its worker early.
    pub fn analyze_unless(
        &self,
        input: AnalysisInput,
        cancel: &Cancel,
    ) -> Result<Analysis, AnalysisError> {
        let go_on = || {
            if cancel.is_set() {
                Err(AnalysisError::Cancelled)
            } else {
                Ok(())
            }
        };
        go_on()?;
        let llm = self.llm.as_ref().filter(|l| l.backends.uses_model());
        let client = llm.map(|l| ModelClient::new(l.endpoint.clone()));
        let backends = llm.map(|l| l.backends).unwrap_or_default();
        // A photo for a model risk agent, people pixelated: the detector
        // finds them whatever perception ran.
        let sends_blurred = backends.risk != Backend::Builtin
            && client.as_ref().is_some_and(|c| c.endpoint().blur_people);
        let (mut scene, photo, mut fallbacks) = match input.subject {
            Subject::Scene(scene) => (*scene, None, Vec::new()),
            Subject::Photo(photo) => {
                let hash = mars_storage::photos::content_hash(&photo.bytes);
                let seen = self.perceive(
                    &photo,
                    &hash,
                    backends.perception,
                    client.as_ref(),
                    sends_blurred,
                    &go_on,
                )?;
                let mut scene = seen.scene;
                if let Some(v) = &photo.view {
                    v.apply(&mut scene);
                }
                tracing::info!(objects = scene.objects.len(), "perception done");
                let fallbacks = seen.fallback.into_iter().collect();
                (scene, Some((seen.image, hash, seen.people)), fallbacks)
            }
        };
        go_on()?;
        // The room's standing facts, between perception and the agents.
        let mut from_room = Vec::new();
        if let Some(room) = &input.room {
            let w = mars_core::room::apply_facts(&scene, &room.name, &room.facts);
            scene = w.scene;
            scene.notes.extend(w.skipped);
            from_room = w.changes;
        }
        // The risk agent sees the photo, people pixelated as configured:
        // the scene's and every one the detector found. Without a detector
        // to find them, the photo stays here.
        let image = match (&client, &photo) {
            (Some(_), Some((img, hash, people))) if backends.risk != Backend::Builtin => {
                match (sends_blurred, people) {
                    (true, Err(why)) => {
                        fallbacks.push(mars_core::fallback::Fallback::PhotoKept {
                            why: why.to_string(),
                        });
                        None
                    }
                    (blur, people) => mars_llm::image::for_scene(
                        &scene,
                        people.as_deref().unwrap_or_default(),
                        img,
                        hash,
                        blur,
                    ),
                }
            }
            _ => None,
        };
        let mut report = crate::service::agents::run(
            &scene,
            &input.profile,
            &input.robot,
            input.ablation,
            backends,
            client.as_ref(),
            image,
        );
        report.fallbacks.splice(0..0, fallbacks);
        report.changes = from_room;
        Ok(Analysis {
            report,
            photo: photo.map(|(img, ..)| img),
        })
    }

    /// Perception of one photo: precomputed detections, the built-in
    /// models, or a language model (alone or merged with the detector).
    /// With `find_people`, the built-in detector's people are found too,
    /// whatever else perceives.
    fn perceive(
        &self,
        photo: &PhotoInput,
        hash: &str,
        backend: Backend,
        client: Option<&ModelClient>,
        find_people: bool,
        go_on: &dyn Fn() -> Result<(), AnalysisError>,
    ) -> Result<Seen, AnalysisError> {
        // Decoded once: for the depth map's size, the agents and the overlay.
        let image = decode_image(&photo.bytes)?;
        go_on()?;
        let depth = photo
            .depth
            .as_ref()
            .map(|d| {
                Ok::<_, DepthFileError>(DepthInput {
                    map: depth_from_bytes(&d.bytes, &d.name, d.encoding, image.dimensions())?,
                    intrinsics: d.intrinsics,
                    scale: d.scale,
                })
            })
            .transpose()?;
        let (w, h) = image.dimensions();
        if let Some(detections) = &photo.detections {
            let options = photo.view.as_ref().map(|v| v.camera());
            let camera = mars_perception::camera_input::camera_for(
                &photo.bytes,
                w,
                h,
                options.as_ref().unwrap_or(&self.settings.camera),
            );
            let perceived = mars_perception::scene_for(
                &image,
                detections.clone(),
                depth.as_ref(),
                "precomputed detections",
                camera,
            )?;
            // The robot's own detections may miss people the photo shows.
            let people = if find_people {
                self.perception().map_err(str::to_owned).and_then(|p| {
                    let mut p = p.lock().unwrap_or_else(|e| e.into_inner());
                    p.detect(&image)
                        .map(|d| crate::vision::people_in(&d))
                        .map_err(|e| e.to_string())
                })
            } else {
                Ok(Vec::new())
            };
            return Ok(Seen {
                scene: perceived.scene,
                image,
                fallback: None,
                people,
            });
        }
        let perception = self
            .perception()
            .map_err(|e| AnalysisError::NoPerception(e.to_owned()))?;
        // A poisoned lock only means an earlier photo panicked mid-way; the
        // models themselves hold no state between photos.
        let mut p = perception.lock().unwrap_or_else(|e| e.into_inner());
        go_on()?;
        // A robot's camera is known: its height and tilt for this photo
        // only, the loaded options back before the lock is given up.
        let usual = *p.camera();
        if let Some(v) = &photo.view {
            p.set_camera(v.camera());
        }
        let seen =
            Self::perceive_locked(&mut p, photo, image, hash, backend, client, depth.as_ref());
        p.set_camera(usual);
        seen
    }

    /// Perception with the models' lock held.
    fn perceive_locked(
        p: &mut Perception,
        photo: &PhotoInput,
        image: image::RgbImage,
        hash: &str,
        backend: Backend,
        client: Option<&ModelClient>,
        depth: Option<&DepthInput>,
    ) -> Result<Seen, AnalysisError> {
        let (w, h) = image.dimensions();
        let (scene, fallback, people) = match client {
            Some(client) if backend != Backend::Builtin => {
                let m =
                    crate::vision::perceive(p, client, backend, &image, &photo.bytes, hash, depth)?;
                (m.perceived.scene, m.fallback, m.people)
            }
            _ => {
                let input = PerceptionInput {
                    rgb: image.as_raw(),
                    width_px: w,
                    height_px: h,
                    encoded: Some(&photo.bytes),
                    depth: depth.map(|d| (&d.map, &d.intrinsics, d.scale)),
                };
                // The scene's people are the detector's own.
                (PerceptionAgent::perceive(p, input)?, None, Vec::new())
            }
        };
        Ok(Seen {
            scene,
            image,
            fallback,
            people: Ok(people),
        })
    }
}
