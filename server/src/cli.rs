//! Command-line arguments.

use clap::{Args, Parser, Subcommand};
use std::path::PathBuf;

/// MARS: safety assessment and robot plans for assisted living.
#[derive(Debug, Parser)]
#[command(name = "mars", version, about)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Analyse a scene: ranked risks, plan iterations with evaluations, alerts.
    Analyze(Box<AnalyzeArgs>),
    /// Serve the robot API (the dashboard comes with its issue).
    Serve(ServeArgs),
    /// Register a robot; prints its token once.
    AddRobot(AddRobotArgs),
    /// A simulated robot that pulls, executes and acks commands.
    Robot(crate::robot_sim::RobotArgs),
}

/// Where the data lives: `--database`, else `DATABASE_URL`, else `sqlite://data/mars.db`.
#[derive(Debug, Args)]
pub struct DatabaseArgs {
    /// sqlite://FILE or postgres://USER:PASS@HOST/DB.
    #[arg(long, env = "DATABASE_URL", default_value = "sqlite://data/mars.db")]
    pub database: String,
}

/// Arguments of `mars serve`.
#[derive(Debug, Args)]
pub struct ServeArgs {
    /// Database.
    #[command(flatten)]
    pub db: DatabaseArgs,
    /// Address to listen on.
    #[arg(long, default_value = "127.0.0.1:8080")]
    pub listen: String,
    /// Lease length, seconds: an unacked command is redelivered after it.
    #[arg(long, default_value_t = 30)]
    pub lease_s: u64,
}

/// Arguments of `mars add-robot`.
#[derive(Debug, Args)]
pub struct AddRobotArgs {
    /// Database.
    #[command(flatten)]
    pub db: DatabaseArgs,
    /// The robot's name.
    pub name: String,
}

/// Arguments of `mars analyze`.
#[derive(Debug, Args)]
pub struct AnalyzeArgs {
    /// A scene description in JSON (see tests/fixtures), or a photo (JPEG, PNG, WebP).
    pub scene: PathBuf,
    /// A depth map for a photo: 16-bit PNG in millimetres (see --depth-encoding).
    #[arg(long, requires = "intrinsics")]
    pub depth: Option<PathBuf>,
    /// The depth camera's 3x3 matrix as text (fx 0 cx / 0 fy cy / 0 0 1).
    #[arg(long, requires = "depth")]
    pub intrinsics: Option<PathBuf>,
    /// How the depth file stores values.
    #[arg(long, value_enum, default_value = "mm")]
    pub depth_encoding: crate::perception::depth_input::DepthEncoding,
    /// Depth pixels per image pixel when the depth map and photo differ in size.
    #[arg(long)]
    pub depth_scale: Option<f64>,
    /// Precomputed detections for a photo (JSON list of {label, confidence, box_px}) instead of the detector.
    #[arg(long)]
    pub detections: Option<PathBuf>,
    /// Camera height above the floor for a photo without depth, metres (default 1.2).
    #[arg(long)]
    pub camera_height: Option<f64>,
    /// Camera tilt below horizontal for a photo without depth, degrees (default 15).
    #[arg(long)]
    pub camera_pitch: Option<f64>,
    /// Horizontal field of view, degrees (default: from EXIF, else 60).
    #[arg(long)]
    pub camera_hfov: Option<f64>,
    /// Draw boxes, risks, passages with widths and the path on the photo, saved as PNG.
    #[arg(long)]
    pub save_overlay: Option<PathBuf>,
    /// Run the optional fall detector (AGPL-3.0 model; prepare with ./scripts/setup-models.sh --fall).
    #[arg(long)]
    pub fall_detector: bool,
    /// Where the models are (default: MARS_MODELS_DIR, else ./models).
    #[arg(long)]
    pub models: Option<PathBuf>,
    /// A profile preset (default, wheelchair, walker, standing, child) or a JSON file.
    #[arg(long, default_value = "default")]
    pub profile: String,
    /// A robot preset (assistant, base) or a JSON file.
    #[arg(long, default_value = "assistant")]
    pub robot: String,
    /// Print the robot commands the proposed plan would become once approved
    /// (a preview: nothing is sent) instead of the JSON report.
    #[arg(long, conflicts_with = "summary")]
    pub commands: bool,
    /// Print a short human summary instead of the JSON report.
    #[arg(long)]
    pub summary: bool,
    /// Switch off the risk agent (ablation).
    #[arg(long)]
    pub no_risk: bool,
    /// Switch off the planning agent (ablation).
    #[arg(long)]
    pub no_planning: bool,
    /// Switch off the evaluation agent (ablation).
    #[arg(long)]
    pub no_evaluation: bool,
}
