//! `mars analyze`: reads a scene, a profile and a robot, runs the closed
//! loop and prints the report.

use crate::cli::AnalyzeArgs;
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
fn profile(arg: &str) -> anyhow::Result<UserProfile> {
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

/// Runs the command.
pub fn run(a: &AnalyzeArgs) -> anyhow::Result<ExitCode> {
    let text = read(&a.scene, "scene")?;
    let scene: SceneDescription =
        parse_json(&text).with_context(|| format!("in scene {}", a.scene.display()))?;
    let profile = profile(&a.profile)?;
    let robot = robot(&a.robot)?;
    let ablation = Ablation {
        risk: !a.no_risk,
        planning: !a.no_planning,
        evaluation: !a.no_evaluation,
    };
    let _span = tracing::info_span!("analyze", scene = %a.scene.display(), profile = %profile.name)
        .entered();
    let report = mars_core::analyze(&scene, &profile, &robot, ablation);
    if a.summary {
        print!("{}", mars_core::summary::summary(&report));
    } else {
        println!(
            "{}",
            serde_json::to_string_pretty(&report).context("serialising the report")?
        );
    }
    Ok(ExitCode::SUCCESS)
}
