//! `mars analyze`: reads a scene, a profile and a robot, runs the closed
//! loop and prints the report.

use crate::cli::{AnalyzeArgs, LlmArgs};
use crate::llm::client::{ImagePart, ModelClient};
use crate::llm::{AgentBackends, ApiKey, Backend, Endpoint};
use anyhow::{Context, bail};
use mars_core::{Ablation, RobotProfile, SceneDescription, UserProfile, parse_json};
use std::path::Path;
use std::process::ExitCode;

/// Largest scene or profile file read, bytes.
const MAX_INPUT_BYTES: u64 = 16 * 1024 * 1024;

fn read(path: &Path, what: &str) -> anyhow::Result<String> {
    let meta =
        std::fs::metadata(path).with_context(|| format!("reading {what} {}", path.display()))?;
    if meta.len() > MAX_INPUT_BYTES {
        bail!(
            "{what} {} is {} bytes, more than the {} bytes allowed",
            path.display(),
            meta.len(),
            MAX_INPUT_BYTES
        );
    }
    std::fs::read_to_string(path).with_context(|| format!("reading {what} {}", path.display()))
}

/// A preset name, else a JSON file.
pub(crate) fn profile(arg: &str) -> anyhow::Result<UserProfile> {
    if let Ok(p) = UserProfile::preset(arg) {
        return Ok(p);
    }
    let path = Path::new(arg);
    if !path.exists() {
        bail!(
            "unknown profile {arg:?}: not a preset ({}) and no such file",
            mars_core::profile::PRESETS.join(", ")
        );
    }
    let text = read(path, "profile")?;
    parse_json(&text).with_context(|| format!("in profile {}", path.display()))
}

fn robot(arg: &str) -> anyhow::Result<RobotProfile> {
    if let Ok(r) = RobotProfile::preset(arg) {
        return Ok(r);
    }
    let path = Path::new(arg);
    if !path.exists() {
        bail!(
            "unknown robot {arg:?}: not a preset ({}) and no such file",
            mars_core::robot::ROBOT_PRESETS.join(", ")
        );
    }
    let text = read(path, "robot profile")?;
    parse_json(&text).with_context(|| format!("in robot profile {}", path.display()))
}

/// The photo and its projection, kept for the overlay.
type Photo = Option<(image::RgbImage, crate::perception::overlay::Projection)>;

/// What the agents get from the input.
pub(crate) struct Input {
    /// The scene D.
    pub scene: SceneDescription,
    /// The decoded photo and its projection, for the overlay.
    pub photo: Photo,
    /// SHA-256 of the photo's bytes.
    pub hash: Option<String>,
    /// Perception steps the model could not do.
    pub fallbacks: Vec<String>,
}

/// A scene file, or a photo run through perception (built-in, on the model, or both).
pub(crate) fn scene(a: &AnalyzeArgs, client: Option<&ModelClient>) -> anyhow::Result<Input> {
    let meta =
        std::fs::metadata(&a.scene).with_context(|| format!("reading {}", a.scene.display()))?;
    if meta.len() > MAX_INPUT_BYTES.max(crate::perception::image_input::MAX_BYTES as u64) {
        bail!(
            "{} is {} bytes, more than accepted",
            a.scene.display(),
            meta.len()
        );
    }
    let bytes =
        std::fs::read(&a.scene).with_context(|| format!("reading {}", a.scene.display()))?;
    let looks_like_json = bytes.iter().find(|b| !b.is_ascii_whitespace()) == Some(&b'{');
    if looks_like_json {
        let text = String::from_utf8(bytes)
            .with_context(|| format!("scene {} is not UTF-8", a.scene.display()))?;
        let scene = parse_json(&text).with_context(|| format!("in scene {}", a.scene.display()))?;
        return Ok(Input {
            scene,
            photo: None,
            hash: None,
            fallbacks: Vec::new(),
        });
    }
    let hash = crate::storage::photos::content_hash(&bytes);
    let dir = a
        .models
        .clone()
        .unwrap_or_else(crate::perception::models::models_dir);
    // Decoded once: for the depth map's size, the agents and the overlay.
    let image = crate::perception::decode_image(&bytes)
        .with_context(|| format!("in photo {}", a.scene.display()))?;
    let depth = match (&a.depth, &a.intrinsics) {
        (Some(d), Some(k)) => Some(crate::perception::DepthInput {
            map: crate::perception::depth_input::read_depth(
                d,
                a.depth_encoding,
                image.dimensions(),
            )?,
            intrinsics: crate::perception::depth_input::read_intrinsics(k)?,
            scale: a.depth_scale,
        }),
        _ => None,
    };
    let (w, h) = image.dimensions();
    let camera = || crate::perception::camera_input::camera_for(&bytes, w, h, &camera_options(a));
    let mut fallbacks = Vec::new();
    let perceived = match (&a.detections, a.llm.perception_agent, client) {
        (Some(path), _, _) => {
            let text = read(path, "detections")?;
            let detections: Vec<mars_core::detection::Detection> =
                parse_json(&text).with_context(|| format!("in detections {}", path.display()))?;
            crate::perception::scene_for(
                &image,
                detections,
                depth.as_ref(),
                "precomputed detections",
                camera(),
            )
        }
        (None, Backend::Builtin, _) | (None, _, None) => {
            let mut p = crate::perception::Perception::load(&dir)?.with_camera(camera_options(a));
            if let Some((model, prototypes)) = crate::perception::encoder::configured() {
                p = p.with_image_encoder(&dir, &model, &prototypes)?;
            }
            if a.fall_detector {
                eprintln!(
                    "mars: fall detector enabled: {}",
                    crate::perception::fall::LICENCE
                );
                p = p.with_fall_detector(&dir)?;
            }
            p.perceive_image(&image, &bytes, depth.as_ref())
        }
        (None, backend, Some(client)) => {
            let mut p = crate::perception::Perception::load(&dir)?.with_camera(camera_options(a));
            crate::llm::vision::perceive(&mut p, client, backend, &image, &bytes, depth.as_ref())
                .map(|(perceived, fallback)| {
                    fallbacks.extend(fallback);
                    perceived
                })
        }
    }
    .with_context(|| format!("in photo {}", a.scene.display()))?;
    tracing::info!(objects = perceived.detections.len(), "perception done");
    Ok(Input {
        scene: perceived.scene,
        photo: Some((image, perceived.projection)),
        hash: Some(hash),
        fallbacks,
    })
}

/// A client for the endpoint the flags name, when some agent needs one.
pub(crate) fn model_client(
    l: &LlmArgs,
    backends: AgentBackends,
) -> anyhow::Result<Option<ModelClient>> {
    if !backends.uses_model() {
        return Ok(None);
    }
    let url = l
        .llm_url
        .as_deref()
        .context("an mllm or hybrid agent needs --llm-url (or MARS_LLM_URL): the base URL of an OpenAI-compatible server, up to /v1")?;
    let mut ep = Endpoint::new(url, &l.llm_model, ApiKey::from_env(&l.llm_key_env));
    ep.timeout = std::time::Duration::from_secs_f64(l.llm_timeout_s.clamp(0.1, 600.0));
    ep.max_repairs = l.llm_repairs;
    ep.retries = l.llm_retries;
    ep.structured = l.llm_structured;
    ep.max_tokens = l.llm_max_tokens.max(16);
    if l.llm_send_people {
        ep.blur_people = false;
    }
    if l.llm_blur_people {
        ep.blur_people = true;
    }
    if !ep.is_local() {
        eprintln!(
            "mars: scene data{} leave this machine for {} ({})",
            if backends.perception != Backend::Builtin || backends.risk != Backend::Builtin {
                " and photos"
            } else {
                ""
            },
            ep.base_url,
            if ep.blur_people {
                "people pixelated first"
            } else {
                "people NOT blurred: --llm-send-people"
            }
        );
    }
    Ok(Some(ModelClient::new(ep)))
}

/// The agents' backends from the flags.
pub(crate) fn backends(l: &LlmArgs) -> AgentBackends {
    AgentBackends {
        perception: l.perception_agent,
        risk: l.risk_agent,
        planning: l.planning_agent,
        evaluation: l.evaluation_agent,
    }
}

/// The photo for the risk agent, people blurred as the endpoint says.
pub(crate) fn image_for_model(input: &Input, client: &ModelClient) -> Option<ImagePart> {
    let ((image, _), hash) = (input.photo.as_ref()?, input.hash.as_ref()?);
    crate::llm::image::for_scene(&input.scene, image, hash, client.endpoint().blur_people)
}

fn camera_options(a: &AnalyzeArgs) -> crate::perception::camera_input::CameraOptions {
    let d = crate::perception::camera_input::CameraOptions::default();
    crate::perception::camera_input::CameraOptions {
        height_m: a.camera_height.unwrap_or(d.height_m),
        pitch_deg: a.camera_pitch.unwrap_or(d.pitch_deg),
        hfov_deg: a.camera_hfov,
    }
}

/// Runs the command.
pub fn run(a: &AnalyzeArgs) -> anyhow::Result<ExitCode> {
    let backends = backends(&a.llm);
    let client = model_client(&a.llm, backends)?;
    let input = scene(a, client.as_ref())?;
    let image = client
        .as_ref()
        .filter(|_| backends.risk != Backend::Builtin)
        .and_then(|c| image_for_model(&input, c));
    let Input {
        scene,
        photo,
        fallbacks,
        ..
    } = input;
    if a.save_overlay.is_some() && photo.is_none() {
        bail!("--save-overlay needs a photo, not a scene file");
    }
    let profile = profile(&a.profile)?;
    let robot = robot(&a.robot)?;
    let ablation = Ablation {
        risk: !a.no_risk,
        planning: !a.no_planning,
        evaluation: !a.no_evaluation,
    };
    let _span = tracing::info_span!("analyze", scene = %a.scene.display(), profile = %profile.name)
        .entered();
    let mut report = crate::llm::analyze(
        &scene,
        &profile,
        &robot,
        ablation,
        backends,
        client.as_ref(),
        image,
    );
    if !fallbacks.is_empty() {
        let mut all = fallbacks;
        all.append(&mut report.fallbacks);
        report.fallbacks = all;
    }
    if let (Some(out), Some((image, projection))) = (&a.save_overlay, &photo) {
        crate::perception::overlay::draw(image, &report, projection)
            .save(out)
            .with_context(|| format!("writing overlay {}", out.display()))?;
    }
    let text = if a.summary {
        mars_core::summary::summary(&report)
    } else if a.commands {
        let start = scene
            .robot
            .map_or(mars_core::geometry::FloorPoint::new(0.0, 0.0), |r| {
                r.position_m
            });
        let commands = report.proposed().map_or_else(Vec::new, |it| {
            let stamp = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0.0, |d| d.as_secs_f64());
            mars_core::command::commands_from_plan(&it.plan, &report.scene, start, stamp)
        });
        serde_json::to_string_pretty(&serde_json::json!({
            "preview": "not sent: commands reach a robot only after a caregiver approves the plan",
            "commands": commands,
        }))
        .context("serialising the commands")?
            + "\n"
    } else {
        serde_json::to_string_pretty(&report).context("serialising the report")? + "\n"
    };
    use std::io::Write;
    match std::io::stdout().lock().write_all(text.as_bytes()) {
        // A reader that stops early (`| head`) is not an error.
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(ExitCode::SUCCESS),
        other => other
            .context("writing the report")
            .map(|()| ExitCode::SUCCESS),
    }
}
