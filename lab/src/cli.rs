//! The arguments of `mars-lab`.

use clap::{Args, Parser, Subcommand};
use mars_server::cli::{LlmArgs, PerceptionArgs};
use std::path::PathBuf;

/// The MARS lab: how well the analyses do, measured outside the product.
#[derive(Debug, Parser)]
#[command(name = "mars-lab", version)]
pub struct Cli {
    #[command(subcommand)]
    /// What to run.
    pub command: Command,
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// The same photos or scenes through builtin, mllm and hybrid risk agents: a table of the risks each found.
    Compare(CompareArgs),
    /// Per-family recall and precision of photo analyses against hand labels, per set of perception signals.
    EvalPerception(EvalArgs),
    /// The paper's ranking tables: the built-in agents against their ablations on labelled photos, by level and dimension.
    EvalPaper(PaperArgs),
    /// A photo drawn in a seeded stylised look (the evaluation's stylised level), written as PNG.
    Cartoon(CartoonArgs),
}

/// Arguments of `mars-lab eval-paper`.
#[derive(Debug, Args)]
pub struct PaperArgs {
    /// The hand labels (JSON: photos with their person and hazards by family).
    #[arg(long, default_value = "tests/household/labels.json")]
    pub labels: PathBuf,
    /// The folder of the labelled photos (not in the repository).
    #[arg(long, default_value = "../shared/data/household")]
    pub photos: PathBuf,
    /// The first this many photos of the labels.
    #[arg(long, default_value_t = usize::MAX)]
    pub limit: usize,
    /// The first this many systems of the grid (the built-in agents first).
    #[arg(long, default_value_t = usize::MAX)]
    pub systems: usize,
    /// Picks the stylised level's drawing style.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Also write the tables, extras and every case's scores here as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// An OpenAI-compatible base URL, up to /v1: adds the systems with
    /// agents on that language model (alone and hybrid).
    #[arg(long, env = "MARS_LLM_URL")]
    pub llm_url: Option<String>,
    /// The model's name.
    #[arg(long, env = "MARS_LLM_MODEL", default_value = "smollm2")]
    pub llm_model: String,
    /// Environment variable that holds the API key (the key itself is never a flag).
    #[arg(long, default_value = "MARS_LLM_KEY")]
    pub llm_key_env: String,
    /// Longest wait for one answer, seconds.
    #[arg(long, default_value_t = 60.0)]
    pub llm_timeout_s: f64,
    /// Rejected answers sent back for repair, per step.
    #[arg(long, default_value_t = 1)]
    pub llm_repairs: u32,
    /// With --llm-url: the first this many photos (as taken) the model
    /// judge also ranks, to measure its agreement with the rule judge.
    #[arg(long, default_value_t = 6)]
    pub judge_photos: usize,
    /// Also score every system 1-7 on each labelled set of the repository
    /// (household, its fire photos, hazards-robots), their photos in this
    /// folder's `household/` and `hazards-robots/`.
    #[arg(long, value_name = "DATA")]
    pub generalisation: Option<PathBuf>,
    /// Perception's models and camera.
    #[command(flatten)]
    pub perception: PerceptionArgs,
}

/// Arguments of `mars-lab cartoon`.
#[derive(Debug, Args)]
pub struct CartoonArgs {
    /// The photo (JPEG, PNG, WebP).
    pub photo: PathBuf,
    /// Where the drawing goes (PNG; never written over).
    pub out: PathBuf,
    /// Picks the style: the same seed always draws the same picture.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

/// Arguments of `mars-lab compare`.
#[derive(Debug, Args)]
pub struct CompareArgs {
    /// Photos (JPEG, PNG, WebP) or scene JSON files.
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
    /// A profile preset or JSON file.
    #[arg(long, default_value = "default")]
    pub profile: String,
    /// Perception's models and camera.
    #[command(flatten)]
    pub perception: PerceptionArgs,
    /// Also run perception on the model for photos (mllm and hybrid columns).
    #[arg(long)]
    pub model_perception: bool,
    /// The model endpoint (the agent choices are ignored: compare runs all three).
    #[command(flatten)]
    pub llm: LlmArgs,
}

/// Arguments of `mars-lab eval-perception`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// The hand labels (JSON: photos with their person and hazards by family).
    #[arg(long, default_value = "tests/household/labels.json")]
    pub labels: PathBuf,
    /// The folder of the labelled photos (not in the repository).
    #[arg(long, default_value = "../shared/data/household")]
    pub photos: PathBuf,
    /// Also list, per signal set, each photo whose labelled High families were not found High, and each given a High not labelled there.
    #[arg(long)]
    pub misses: bool,
    /// Perception's models and camera (each signal set is run; --fall-detector is ignored).
    #[command(flatten)]
    pub perception: PerceptionArgs,
}
