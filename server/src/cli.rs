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
    /// Serve the caregiver and robot APIs.
    Serve(ServeArgs),
    /// First run: create the administrator account (password from MARS_ADMIN_PASSWORD or one line of standard input).
    CreateAdmin(CreateAdminArgs),
    /// Register a robot; prints its token once.
    AddRobot(AddRobotArgs),
    /// Lift the sign-in delay of a user name (wrong passwords of late are forgotten), or with --everyone of every name and address.
    Unlock(UnlockArgs),
    /// Analyse watched frames from the job table of a shared database (PostgreSQL), beside `mars serve`.
    Worker(WorkerArgs),
    /// What `mars serve` with these settings would lack (models and their checksums, the database and its migration, the site, the address, alert channels), each with its fix; exit 0 only when all is well.
    Doctor(ServeArgs),
    /// Write a consistent copy of the SQLite database to a new file while MARS runs (PostgreSQL: pg_dump).
    Backup(BackupArgs),
    /// Check a backup and put it in place of the SQLite database (stop `mars serve` on it first).
    Restore(RestoreArgs),
    /// Write the home's data for the person it belongs to (home.json and every photo still kept) to a new tar archive.
    Export(ExportArgs),
    /// Write a copy of this binary that carries the dashboard's built files (what `cargo xtask release` does once both are built).
    AttachSite(AttachSiteArgs),
}

/// Arguments of `mars attach-site`.
#[derive(Debug, Args)]
pub struct AttachSiteArgs {
    /// The built site (`cargo xtask site` writes target/site).
    pub site: PathBuf,
    /// Where the copy goes (replaced whole, never changed in place).
    #[arg(long)]
    pub out: PathBuf,
}

/// Where the data lives: `--database`, else `DATABASE_URL`, else `sqlite://data/mars.db`.
#[derive(Debug, Args)]
pub struct DatabaseArgs {
    /// sqlite://FILE or postgres://USER:PASS@HOST/DB.
    #[arg(long, env = "DATABASE_URL", default_value = "sqlite://data/mars.db")]
    pub database: String,
}

/// Arguments of `mars worker`.
#[derive(Debug, Args)]
pub struct WorkerArgs {
    /// The database `mars serve` uses.
    #[command(flatten)]
    pub db: DatabaseArgs,
    /// This worker's name in the job table (default: the host name and process id).
    #[arg(long)]
    pub name: Option<String>,
    /// Workers in this process.
    #[arg(long, default_value_t = 1)]
    pub workers: usize,
    /// How long a job is leased, seconds: a worker that dies gives its job to another after it.
    #[arg(long, default_value_t = 30)]
    pub lease_s: u64,
    /// Perception's models and camera, as `mars serve` takes them.
    #[command(flatten)]
    pub perception: PerceptionArgs,
}

/// Arguments of `mars serve`: each overrides the config file, which overrides the defaults.
#[derive(Debug, Args)]
pub struct ServeArgs {
    /// A TOML file with any of: database, listen, lease_s, heartbeat_limit_s, max_plan_age_s, observations_per_min, max_attempts, secure_cookies, allowed_hosts, header_timeout_s, max_connections_per_address, analysis_workers, analysis_queue, models, a [perception] table, an [llm] table.
    #[arg(long, env = "MARS_CONFIG")]
    pub config: Option<PathBuf>,
    /// sqlite://FILE or postgres://USER:PASS@HOST/DB (default sqlite://data/mars.db).
    #[arg(long, env = "DATABASE_URL")]
    pub database: Option<String>,
    /// Address to listen on (default 127.0.0.1:8080).
    #[arg(long, env = "MARS_LISTEN")]
    pub listen: Option<String>,
    /// Lease length, seconds: an unacked command is redelivered after it (default 30).
    #[arg(long, env = "MARS_LEASE_S")]
    pub lease_s: Option<u64>,
    /// Robots report their state at least this often, seconds; a robot silent longer shows "connection lost" and the caregiver is alerted (default 30).
    #[arg(long, env = "MARS_HEARTBEAT_LIMIT_S")]
    pub heartbeat_limit_s: Option<u64>,
    /// A plan whose photo (or last approval after a hold) is older than this at delivery is held for a new approval, seconds (default 3600); so is one whose room has a newer analysis.
    #[arg(long, env = "MARS_MAX_PLAN_AGE_S")]
    pub max_plan_age_s: Option<u64>,
    /// Observations one robot may file a minute; more are refused with 429 (default 12).
    #[arg(long, env = "MARS_OBSERVATIONS_PER_MIN")]
    pub observations_per_min: Option<u32>,
    /// Deliveries of a command before it fails and the caregiver is alerted (default 3).
    #[arg(long, env = "MARS_MAX_ATTEMPTS")]
    pub max_attempts: Option<u32>,
    /// Session cookies without the Secure flag, for plain HTTP beyond localhost (development only).
    #[arg(long)]
    pub insecure_cookies: bool,
    /// Host names the server answers to, comma-separated; any other is refused (default: localhost, 127.0.0.1 and ::1, and when listening wider also the listening address, this machine's host name, NAME.local and its addresses).
    #[arg(
        long = "allowed-hosts",
        env = "MARS_ALLOWED_HOSTS",
        value_delimiter = ','
    )]
    pub allowed_hosts: Vec<String>,
    /// Longest wait for a request's headers, and for the next request on an idle kept-alive connection, seconds; slower connections are closed (default 10).
    #[arg(long, env = "MARS_HEADER_TIMEOUT_S")]
    pub header_timeout_s: Option<u64>,
    /// Connections open at once from one client address (an IPv6 /64 counts as one); more are closed at once (default 256). Behind a reverse proxy every connection comes from the proxy's address.
    #[arg(long, env = "MARS_MAX_CONNECTIONS_PER_ADDRESS")]
    pub max_connections_per_address: Option<u32>,
    /// Analyses run at once (default: one a core, at most 4); uploaded photos are checked in a line of the same size.
    #[arg(long, env = "MARS_ANALYSIS_WORKERS")]
    pub analysis_workers: Option<usize>,
    /// Analyses (and uploads) that may wait beyond those running; past them a request is answered 503 with Retry-After at once, and one person or robot holds at most half the places (429) (default 8).
    #[arg(long, env = "MARS_ANALYSIS_QUEUE")]
    pub analysis_queue: Option<usize>,
    /// Perception's models and camera (each also a key of the config file).
    #[command(flatten)]
    pub perception: PerceptionArgs,
    /// A folder with the dashboard's built browser files (`cargo xtask site` writes target/site); default: the files embedded in this binary by `cargo xtask release`, else target/site.
    #[arg(long, env = "LEPTOS_SITE_ROOT")]
    pub site: Option<PathBuf>,
}

/// Arguments of `mars create-admin`.
#[derive(Debug, Args)]
pub struct CreateAdminArgs {
    /// Database.
    #[command(flatten)]
    pub db: DatabaseArgs,
    /// The administrator's user name.
    pub username: String,
    /// Only the admin role (accounts and robots), not caregiver (analyses and approvals).
    #[arg(long)]
    pub admin_only: bool,
    /// First run only: when the database has an account already, create nothing, say so and succeed.
    #[arg(long)]
    pub if_no_accounts: bool,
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

/// Arguments of `mars backup`.
#[derive(Debug, Args)]
pub struct BackupArgs {
    /// The new file (refused when it exists).
    pub file: PathBuf,
    /// The database to copy.
    #[command(flatten)]
    pub db: DatabaseArgs,
}

/// Arguments of `mars export`.
#[derive(Debug, Args)]
pub struct ExportArgs {
    /// The new archive (refused when it exists).
    pub file: PathBuf,
    /// The database to read.
    #[command(flatten)]
    pub db: DatabaseArgs,
}

/// Arguments of `mars restore`.
#[derive(Debug, Args)]
pub struct RestoreArgs {
    /// The backup `mars backup` wrote.
    pub file: PathBuf,
    /// Where it goes.
    #[command(flatten)]
    pub db: DatabaseArgs,
    /// Replace the database that is there.
    #[arg(long)]
    pub replace: bool,
}

/// Arguments of `mars unlock`.
#[derive(Debug, Args)]
pub struct UnlockArgs {
    /// Database.
    #[command(flatten)]
    pub db: DatabaseArgs,
    /// The user name whose wrong passwords are forgotten (its sign-ins and password changes).
    #[arg(required_unless_present = "everyone", conflicts_with = "everyone")]
    pub name: Option<String>,
    /// Forget every name's and every address's wrong passwords.
    #[arg(long)]
    pub everyone: bool,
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
    #[arg(long, value_parser = choice::<mars_wire::DepthEncoding>(), default_value = "mm")]
    pub depth_encoding: mars_perception::depth_input::DepthEncoding,
    /// Depth pixels per image pixel when the depth map and photo differ in size.
    #[arg(long, value_parser = depth_scale)]
    pub depth_scale: Option<f64>,
    /// Precomputed detections for a photo (JSON list of {label, confidence, box_px}) instead of the detector.
    #[arg(long)]
    pub detections: Option<PathBuf>,
    /// Draw boxes, risks, passages with widths and the path on the photo, saved as PNG.
    #[arg(long)]
    pub save_overlay: Option<PathBuf>,
    /// Perception's models and camera.
    #[command(flatten)]
    pub perception: PerceptionArgs,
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
    /// Switch off perception (ablation): the agents get the photo with
    /// nothing seen in it, so every hazard family is unchecked.
    #[arg(long)]
    pub no_perception: bool,
    /// Switch off the risk agent (ablation).
    #[arg(long)]
    pub no_risk: bool,
    /// Switch off the planning agent (ablation).
    #[arg(long)]
    pub no_planning: bool,
    /// Switch off the evaluation agent (ablation).
    #[arg(long)]
    pub no_evaluation: bool,
    /// Language-model agents.
    #[command(flatten)]
    pub llm: LlmArgs,
}

/// Which agents run on a language model, and where it is.
#[derive(Debug, Clone, Args)]
pub struct LlmArgs {
    /// Perception: builtin (the detector), mllm (the model), hybrid (both, merged).
    #[arg(long, value_parser = choice::<mars_llm::Backend>(), default_value = "builtin")]
    pub perception_agent: mars_llm::Backend,
    /// Risk: builtin (rules), mllm (the model; rule-based High risks stay), hybrid (rules plus the model).
    #[arg(long, value_parser = choice::<mars_llm::Backend>(), default_value = "builtin")]
    pub risk_agent: mars_llm::Backend,
    /// Planning: builtin, or mllm/hybrid (the model reviews the built-in plan).
    #[arg(long, value_parser = choice::<mars_llm::Backend>(), default_value = "builtin")]
    pub planning_agent: mars_llm::Backend,
    /// Evaluation: builtin, mllm, hybrid (the lower of both scores per dimension).
    #[arg(long, value_parser = choice::<mars_llm::Backend>(), default_value = "builtin")]
    pub evaluation_agent: mars_llm::Backend,
    /// OpenAI-compatible base URL, up to /v1 (e.g. http://127.0.0.1:8091/v1).
    #[arg(long, env = "MARS_LLM_URL")]
    pub llm_url: Option<String>,
    /// Model name.
    #[arg(long, env = "MARS_LLM_MODEL", default_value = "gpt-4o")]
    pub llm_model: String,
    /// Environment variable that holds the API key (the key itself is never a flag).
    #[arg(long, default_value = "MARS_LLM_KEY")]
    pub llm_key_env: String,
    /// Longest wait for one answer, seconds.
    #[arg(long, default_value_t = 30.0)]
    pub llm_timeout_s: f64,
    /// Rejected answers sent back for repair, per step.
    #[arg(long, default_value_t = 2)]
    pub llm_repairs: u32,
    /// Retries after a connection error or a server error, per step.
    #[arg(long, default_value_t = 1)]
    pub llm_retries: u32,
    /// auto (response_format json_schema, else the schema in the prompt) or prompt.
    #[arg(long, value_enum, default_value = "auto")]
    pub llm_structured: mars_llm::Structured,
    /// Send photos with people unblurred even to a remote endpoint.
    #[arg(long, conflicts_with = "llm_blur_people")]
    pub llm_send_people: bool,
    /// Pixelate people even for an endpoint on this machine.
    #[arg(long)]
    pub llm_blur_people: bool,
    /// Largest answer, tokens.
    #[arg(long, default_value_t = 1024)]
    pub llm_max_tokens: u32,
}

/// How perception is set up, the same flags for `mars analyze`, `mars
/// serve` and the lab's `mars-lab compare` (the same defaults too).
#[derive(Debug, Clone, Default, Args)]
pub struct PerceptionArgs {
    /// Where the models are (default: MARS_MODELS_DIR, else ./models).
    #[arg(long)]
    pub models: Option<PathBuf>,
    /// Run the optional fall detector (AGPL-3.0 model; prepare with ./scripts/setup-models.sh --fall).
    #[arg(long)]
    pub fall_detector: bool,
    /// Camera height above the floor for a photo without depth, metres (default 1.2).
    #[arg(long, value_parser = camera_height)]
    pub camera_height: Option<f64>,
    /// Camera tilt below horizontal for a photo without depth, degrees (default 15).
    #[arg(long, value_parser = camera_pitch)]
    pub camera_pitch: Option<f64>,
    /// Horizontal field of view, degrees (default: from EXIF, else 60).
    #[arg(long, value_parser = camera_hfov)]
    pub camera_hfov: Option<f64>,
}

impl PerceptionArgs {
    /// The settings these flags give over `base` (the config file's, or the defaults).
    pub fn over(
        &self,
        base: crate::analyzer::PerceptionSettings,
    ) -> crate::analyzer::PerceptionSettings {
        let c = base.camera;
        crate::analyzer::PerceptionSettings {
            models: self.models.clone().unwrap_or(base.models),
            camera: mars_perception::camera_input::CameraOptions {
                height_m: self.camera_height.or(c.height_m),
                pitch_deg: self.camera_pitch.or(c.pitch_deg),
                hfov_deg: self.camera_hfov.or(c.hfov_deg),
            },
            fall_detector: self.fall_detector || base.fall_detector,
            encoder: base.encoder,
        }
    }
}

/// A command-line choice among the names of a wire enum (the names the API
/// and the configuration file use too).
fn choice<T: mars_wire::Named + Clone + Send + Sync>()
-> impl clap::builder::TypedValueParser<Value = T> {
    use clap::builder::TypedValueParser;
    clap::builder::PossibleValuesParser::new(mars_wire::names::<T>())
        .map(|s: String| T::from_name(&s).expect("clap passes only the listed names"))
}

/// A number on the command line, finite and within `range`.
fn number_within(text: &str, what: &str, range: (f64, f64)) -> Result<f64, String> {
    let v: f64 = text
        .trim()
        .parse()
        .map_err(|e| format!("{what}: {text:?} is not a number ({e})"))?;
    mars_perception::camera_input::within(what, v, range)
}

fn camera_height(text: &str) -> Result<f64, String> {
    use mars_perception::camera_input::HEIGHT_RANGE_M;
    number_within(text, "camera height (metres)", HEIGHT_RANGE_M)
}

fn camera_pitch(text: &str) -> Result<f64, String> {
    use mars_perception::camera_input::PITCH_RANGE_DEG;
    number_within(text, "camera pitch (degrees)", PITCH_RANGE_DEG)
}

fn camera_hfov(text: &str) -> Result<f64, String> {
    use mars_perception::camera_input::HFOV_RANGE_DEG;
    number_within(text, "camera field of view (degrees)", HFOV_RANGE_DEG)
}

fn depth_scale(text: &str) -> Result<f64, String> {
    use mars_core::perception::depth::SCALE_RANGE;
    number_within(
        text,
        "depth scale (depth pixels per photo pixel)",
        SCALE_RANGE,
    )
}
