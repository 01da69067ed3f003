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
    Analyze(AnalyzeArgs),
}

/// Arguments of `mars analyze`.
#[derive(Debug, Args)]
pub struct AnalyzeArgs {
    /// A scene description in JSON (see tests/fixtures), or a photo (JPEG, PNG, WebP).
    pub scene: PathBuf,
    /// Where the models are (default: MARS_MODELS_DIR, else ./models).
    #[arg(long)]
    pub models: Option<PathBuf>,
    /// A profile preset (default, wheelchair, walker, standing, child) or a JSON file.
    #[arg(long, default_value = "default")]
    pub profile: String,
    /// A robot preset (assistant, base) or a JSON file.
    #[arg(long, default_value = "assistant")]
    pub robot: String,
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
