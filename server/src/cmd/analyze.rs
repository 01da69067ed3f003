//! `mars analyze`: reads a scene or a photo, a profile and a robot from
//! files, runs them through the analysis service and prints the report.

use crate::analyzer::{
    Analysis, AnalysisInput, Analyzer, DepthSource, PerceptionSettings, PhotoInput, Subject,
};
use crate::cli::{AnalyzeArgs, LlmArgs, PerceptionArgs};
use anyhow::{Context, bail};
use mars_core::{Ablation, RobotProfile, UserProfile, parse_json};
use mars_llm::{AgentBackends, ApiKey, Backend, Endpoint, LlmSettings};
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
pub fn profile(arg: &str) -> anyhow::Result<UserProfile> {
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

/// A scene file, or a photo (without depth or detections), read with limits.
pub fn subject_of(path: &Path) -> anyhow::Result<Subject> {
    let meta = std::fs::metadata(path).with_context(|| format!("reading {}", path.display()))?;
    if meta.len() > MAX_INPUT_BYTES.max(mars_perception::image_input::MAX_BYTES as u64) {
        bail!(
            "{} is {} bytes, more than accepted",
            path.display(),
            meta.len()
        );
    }
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    let looks_like_json = bytes.iter().find(|b| !b.is_ascii_whitespace()) == Some(&b'{');
    if looks_like_json {
        let text = String::from_utf8(bytes)
            .with_context(|| format!("scene {} is not UTF-8", path.display()))?;
        let scene = parse_json(&text).with_context(|| format!("in scene {}", path.display()))?;
        return Ok(Subject::Scene(Box::new(scene)));
    }
    Ok(Subject::Photo(PhotoInput {
        bytes,
        depth: None,
        detections: None,
        view: None,
    }))
}

/// What the flags name: a scene file, or a photo with its depth map and
/// precomputed detections.
fn subject(a: &AnalyzeArgs) -> anyhow::Result<Subject> {
    let mut photo = match subject_of(&a.scene)? {
        Subject::Photo(p) => p,
        scene => return Ok(scene),
    };
    if let (Some(d), Some(k)) = (&a.depth, &a.intrinsics) {
        photo.depth = Some(DepthSource {
            bytes: std::fs::read(d).with_context(|| format!("reading {}", d.display()))?,
            name: d.display().to_string(),
            encoding: a.depth_encoding,
            intrinsics: mars_perception::depth_input::read_intrinsics(k)?,
            scale: a.depth_scale,
        });
    }
    if let Some(path) = &a.detections {
        let text = read(path, "detections")?;
        photo.detections =
            Some(parse_json(&text).with_context(|| format!("in detections {}", path.display()))?);
    }
    Ok(Subject::Photo(photo))
}

/// The analysis service for these flags: perception as they say, the
/// language model they name.
pub fn analyzer(p: &PerceptionArgs, l: &LlmArgs) -> anyhow::Result<Analyzer> {
    let settings = p.over(PerceptionSettings::default());
    if settings.fall_detector {
        eprintln!(
            "mars: fall detector enabled: {}",
            mars_perception::fall::LICENCE
        );
    }
    Ok(Analyzer::new(settings, llm_settings(l)?))
}

/// The endpoint the flags name and the agents that use it, when some agent needs one.
pub fn llm_settings(l: &LlmArgs) -> anyhow::Result<Option<LlmSettings>> {
    let backends = AgentBackends {
        perception: l.perception_agent,
        risk: l.risk_agent,
        planning: l.planning_agent,
        evaluation: l.evaluation_agent,
    };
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
    Ok(Some(LlmSettings {
        endpoint: ep,
        backends,
    }))
}

/// Runs the command.
pub fn run(a: &AnalyzeArgs) -> anyhow::Result<ExitCode> {
    let subject = subject(a)?;
    if a.save_overlay.is_some() && matches!(subject, Subject::Scene(_)) {
        bail!("--save-overlay needs a photo, not a scene file");
    }
    let input = AnalysisInput {
        subject,
        profile: profile(&a.profile)?,
        robot: robot(&a.robot)?,
        ablation: Ablation {
            perception: !a.no_perception,
            risk: !a.no_risk,
            planning: !a.no_planning,
            evaluation: !a.no_evaluation,
        },
        room: None,
    };
    let _span =
        tracing::info_span!("analyze", scene = %a.scene.display(), profile = %input.profile.name)
            .entered();
    let Analysis { report, photo } = analyzer(&a.perception, &a.llm)?
        .analyze(input)
        .with_context(|| format!("in photo {}", a.scene.display()))?;
    if let (Some(out), Some(image)) = (&a.save_overlay, &photo) {
        mars_perception::overlay::draw(image, &report)
            .save(out)
            .with_context(|| format!("writing overlay {}", out.display()))?;
    }
    let scene = &report.scene;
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
