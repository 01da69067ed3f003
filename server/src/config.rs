//! `mars serve` settings: flags, then environment, then a TOML file
//! (`--config` or `MARS_CONFIG`), then the embedded defaults. An unknown key
//! in the file is an error, so a typo cannot silently fall back to a default.

use serde::Deserialize;
use std::path::{Path, PathBuf};

/// How old a plan's view of the home may be at delivery by default, seconds.
pub const DEFAULT_MAX_PLAN_AGE_S: u64 = 3600;

/// How long a client may take to send a request's headers by default, seconds.
pub const DEFAULT_HEADER_TIMEOUT_S: u64 = 10;
/// Connections open at once from one client address by default: a few
/// browsers' worth (each opens about six, plus one live stream per tab) and
/// robots, well below a proxy's needs only on a busy site.
pub const DEFAULT_MAX_CONNECTIONS_PER_ADDRESS: u32 = 256;

/// The config file's keys; all optional.
#[derive(Debug, Default, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FileConfig {
    /// sqlite://FILE or postgres://USER:PASS@HOST/DB.
    pub database: Option<String>,
    /// Address to listen on.
    pub listen: Option<String>,
    /// Lease length, seconds.
    pub lease_s: Option<u64>,
    /// How often robots report their state at the latest, seconds.
    pub heartbeat_limit_s: Option<u64>,
    /// A plan whose view of the home is older is held for a new approval, seconds.
    pub max_plan_age_s: Option<u64>,
    /// Observations one robot may file a minute.
    pub observations_per_min: Option<u32>,
    /// Deliveries of a command before it fails.
    pub max_attempts: Option<u32>,
    /// Mark the session cookie Secure (default true).
    pub secure_cookies: Option<bool>,
    /// Host names the server answers to.
    pub allowed_hosts: Option<Vec<String>>,
    /// Longest wait for a request's headers, seconds.
    pub header_timeout_s: Option<u64>,
    /// Connections open at once from one client address.
    pub max_connections_per_address: Option<u32>,
    /// Analyses run at once.
    pub analysis_workers: Option<usize>,
    /// Analyses that may wait beyond those running.
    pub analysis_queue: Option<usize>,
    /// Where the perception models are.
    pub models: Option<PathBuf>,
    /// How perception runs (`[perception]` table).
    pub perception: Option<PerceptionConfig>,
    /// A language-model endpoint for the agents (`[llm]` table).
    pub llm: Option<LlmConfig>,
    /// Where alerts are sent and whom they reach (`[alerts]` table).
    pub alerts: Option<crate::alerting::channels::AlertsConfig>,
    /// What viewers may do beyond looking (`[viewers]` table).
    pub viewers: Option<ViewersConfig>,
    /// How long photos are kept (`[retention]` table).
    pub retention: Option<RetentionConfig>,
}

/// The `[retention]` table: how long photos, analyses and alerts are kept.
#[derive(Debug, Default, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RetentionConfig {
    /// Days a photo is kept after it was stored (default 30; 0 keeps them).
    pub photos_days: Option<u32>,
    /// Days an analysis is kept after its newest version (default 365; 0 keeps them).
    pub analyses_days: Option<u32>,
    /// Days an alert is kept after it was resolved (default 365; 0 keeps them).
    pub alerts_days: Option<u32>,
}

impl RetentionConfig {
    /// The retention, defaults filled in.
    pub fn retention(&self) -> crate::service::retention::Retention {
        use crate::service::retention::{DEFAULT_PHOTOS_DAYS, DEFAULT_RECORDS_DAYS, Retention};
        let days = |set: Option<u32>, default: u32| Some(set.unwrap_or(default)).filter(|d| *d > 0);
        Retention {
            photos_days: days(self.photos_days, DEFAULT_PHOTOS_DAYS),
            analyses_days: days(self.analyses_days, DEFAULT_RECORDS_DAYS),
            alerts_days: days(self.alerts_days, DEFAULT_RECORDS_DAYS),
        }
    }
}

/// The `[viewers]` table: what family members and the person themselves
/// (accounts with only the viewer role) may do beyond looking.
#[derive(Debug, Default, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ViewersConfig {
    /// May acknowledge an alert (default true).
    pub acknowledge: Option<bool>,
    /// May answer an analysis's coverage questions (default false).
    pub answer: Option<bool>,
}

impl ViewersConfig {
    /// The rights, defaults filled in.
    pub fn rights(&self) -> crate::service::access::ViewerRights {
        let d = crate::service::access::ViewerRights::default();
        crate::service::access::ViewerRights {
            acknowledge: self.acknowledge.unwrap_or(d.acknowledge),
            answer: self.answer.unwrap_or(d.answer),
        }
    }
}

/// The `[perception]` table: the same settings as `mars analyze`'s flags.
#[derive(Debug, Default, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PerceptionConfig {
    /// Run the optional fall detector (AGPL-3.0), like `--fall-detector`.
    #[serde(default)]
    pub fall_detector: bool,
    /// Camera height above the floor for photos without depth, metres (default 1.2).
    pub camera_height_m: Option<f64>,
    /// Camera tilt below horizontal, degrees (default 15).
    pub camera_pitch_deg: Option<f64>,
    /// Horizontal field of view, degrees (default: from EXIF, else 60).
    pub camera_hfov_deg: Option<f64>,
}

/// The `[llm]` table: where the model is and which agents use it.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LlmConfig {
    /// OpenAI-compatible base URL up to /v1.
    pub url: String,
    /// Model name.
    pub model: String,
    /// Environment variable holding the key (default MARS_LLM_KEY); the key is never in the file.
    #[serde(default)]
    pub key_env: Option<String>,
    /// Longest wait for one answer, seconds (default 30).
    #[serde(default)]
    pub timeout_s: Option<f64>,
    /// Repairs per step (default 2).
    #[serde(default)]
    pub repairs: Option<u32>,
    /// Retries per step (default 1).
    #[serde(default)]
    pub retries: Option<u32>,
    /// Pixelate people before a photo is sent (default: true unless the endpoint is this machine).
    #[serde(default)]
    pub blur_people: Option<bool>,
    /// Backend per agent (default builtin for each).
    #[serde(default)]
    pub agents: mars_llm::AgentBackends,
}

impl LlmConfig {
    /// The endpoint, with the key read from the environment.
    pub fn endpoint(&self) -> mars_llm::Endpoint {
        let key_env = self.key_env.as_deref().unwrap_or("MARS_LLM_KEY");
        let mut ep =
            mars_llm::Endpoint::new(&self.url, &self.model, mars_llm::ApiKey::from_env(key_env));
        if let Some(t) = self.timeout_s {
            ep.timeout = std::time::Duration::from_secs_f64(t.clamp(0.1, 600.0));
        }
        if let Some(r) = self.repairs {
            ep.max_repairs = r;
        }
        if let Some(r) = self.retries {
            ep.retries = r;
        }
        if let Some(b) = self.blur_people {
            ep.blur_people = b;
        }
        ep
    }
}

/// Settings after every source was read.
#[derive(Debug, Clone, PartialEq)]
pub struct ServeConfig {
    /// Database URL.
    pub database: String,
    /// Listen address.
    pub listen: String,
    /// Lease length, seconds (at least 1).
    pub lease_s: u64,
    /// A robot whose last state report is older than this has lost its
    /// connection, seconds (at least 1; default 30, as VDA 5050 asks).
    pub heartbeat_limit_s: u64,
    /// A plan whose view of the home (its photo, or its last approval after
    /// a hold) is older than this is held before delivery, seconds (at
    /// least 1; default 3600).
    pub max_plan_age_s: u64,
    /// Observations one robot may file a minute (at least 1; default 12).
    pub observations_per_min: u32,
    /// Deliveries before a command fails (at least 1).
    pub max_attempts: u32,
    /// Secure cookie flag.
    pub secure_cookies: bool,
    /// Host names answered to; empty: any.
    pub allowed_hosts: Vec<String>,
    /// Longest wait for a request's headers, and for the next request on an
    /// idle kept-alive connection, seconds (at least 1; default 10).
    pub header_timeout_s: u64,
    /// Connections open at once from one client address, an IPv6 /64
    /// counting as one (at least 1; default 256).
    pub max_connections_per_address: u32,
    /// Analyses run at once (at least 1; default one a core, at most 4);
    /// uploaded photos are checked in a line of the same size.
    pub analysis_workers: usize,
    /// Analyses (and uploads) that may wait beyond those running (default 8).
    pub analysis_queue: usize,
    /// Perception's models and camera.
    pub perception: crate::analyzer::PerceptionSettings,
    /// The language-model endpoint, if configured.
    pub llm: Option<LlmConfig>,
    /// Alert channels, contacts and the ladder's times (unchecked).
    pub alerts: crate::alerting::channels::AlertsConfig,
    /// What viewers may do beyond looking.
    pub viewers: crate::service::access::ViewerRights,
    /// How long photos are kept.
    pub retention: crate::service::retention::Retention,
}

/// The embedded default database: a SQLite file in the local data folder.
pub const DEFAULT_DATABASE: &str = "sqlite://data/mars.db";
/// The default listen address: this machine only.
pub const DEFAULT_LISTEN: &str = "127.0.0.1:8080";

/// Why the configuration is unusable.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("reading config {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The file is not valid TOML or has unknown keys.
    #[error("in config {path}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// What is wrong and where.
        message: String,
    },
}

/// Reads a config file.
pub fn read_file(path: &Path) -> Result<FileConfig, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
        path: path.into(),
        source,
    })?;
    let config: FileConfig = toml::from_str(&text).map_err(|e| ConfigError::Parse {
        path: path.into(),
        message: e.to_string(),
    })?;
    if let Some(p) = &config.perception {
        mars_perception::camera_input::CameraOptions {
            height_m: p.camera_height_m,
            pitch_deg: p.camera_pitch_deg,
            hfov_deg: p.camera_hfov_deg,
        }
        .check()
        .map_err(|message| ConfigError::Parse {
            path: path.into(),
            message: format!("[perception]: {message}"),
        })?;
    }
    Ok(config)
}

/// Merges the sources: `cli` holds flags and environment (clap reads both), `file` the file.
pub fn resolve(cli: &FileConfig, file: &FileConfig) -> ServeConfig {
    ServeConfig {
        database: cli
            .database
            .clone()
            .or_else(|| file.database.clone())
            .unwrap_or_else(|| DEFAULT_DATABASE.into()),
        listen: cli
            .listen
            .clone()
            .or_else(|| file.listen.clone())
            .unwrap_or_else(|| DEFAULT_LISTEN.into()),
        lease_s: cli.lease_s.or(file.lease_s).unwrap_or(30).max(1),
        heartbeat_limit_s: cli
            .heartbeat_limit_s
            .or(file.heartbeat_limit_s)
            .unwrap_or(30)
            .max(1),
        max_plan_age_s: cli
            .max_plan_age_s
            .or(file.max_plan_age_s)
            .unwrap_or(DEFAULT_MAX_PLAN_AGE_S)
            .max(1),
        observations_per_min: cli
            .observations_per_min
            .or(file.observations_per_min)
            .unwrap_or(12)
            .max(1),
        max_attempts: cli.max_attempts.or(file.max_attempts).unwrap_or(3).max(1),
        secure_cookies: cli.secure_cookies.or(file.secure_cookies).unwrap_or(true),
        allowed_hosts: cli
            .allowed_hosts
            .clone()
            .or_else(|| file.allowed_hosts.clone())
            .unwrap_or_else(|| default_hosts(cli.listen.as_deref().or(file.listen.as_deref()))),
        header_timeout_s: cli
            .header_timeout_s
            .or(file.header_timeout_s)
            .unwrap_or(DEFAULT_HEADER_TIMEOUT_S)
            .max(1),
        max_connections_per_address: cli
            .max_connections_per_address
            .or(file.max_connections_per_address)
            .unwrap_or(DEFAULT_MAX_CONNECTIONS_PER_ADDRESS)
            .max(1),
        analysis_workers: cli
            .analysis_workers
            .or(file.analysis_workers)
            .unwrap_or_else(crate::admission::default_analysis_workers)
            .max(1),
        analysis_queue: cli
            .analysis_queue
            .or(file.analysis_queue)
            .unwrap_or(crate::admission::DEFAULT_ANALYSIS_QUEUE),
        perception: perception(cli, file),
        llm: cli.llm.clone().or_else(|| file.llm.clone()),
        alerts: cli
            .alerts
            .clone()
            .or_else(|| file.alerts.clone())
            .unwrap_or_default(),
        viewers: cli
            .viewers
            .clone()
            .or_else(|| file.viewers.clone())
            .unwrap_or_default()
            .rights(),
        retention: cli
            .retention
            .clone()
            .or_else(|| file.retention.clone())
            .unwrap_or_default()
            .retention(),
    }
}

/// The names a server listening on `listen` answers to by default, so that
/// the Host check is always on (a page rebound to this machine's address
/// through another name reaches nothing): the loopback names; when it
/// listens wider, also the name or address it listens on, this machine's
/// host name, that name under `.local` (as mDNS gives it) and the
/// addresses the host name resolves to. Any other name (a LAN name, a TLS
/// proxy's) is added with `allowed_hosts`.
pub fn default_hosts(listen: Option<&str>) -> Vec<String> {
    let addr = listen.unwrap_or(DEFAULT_LISTEN);
    let mut names: Vec<String> = ["localhost", "127.0.0.1", "::1"].map(String::from).to_vec();
    let (loopback, listened) = match addr.parse::<std::net::SocketAddr>() {
        Ok(a) => (
            a.ip().is_loopback(),
            (!a.ip().is_unspecified()).then(|| a.ip().to_string()),
        ),
        Err(_) => {
            let host = addr.rsplit_once(':').map_or(addr, |(h, _)| h);
            (
                host.eq_ignore_ascii_case("localhost"),
                Some(host.to_ascii_lowercase()),
            )
        }
    };
    if loopback {
        return names;
    }
    names.extend(listened);
    if let Some(host) = this_host_name() {
        use std::net::ToSocketAddrs;
        if let Ok(addrs) = (host.as_str(), 0).to_socket_addrs() {
            names.extend(addrs.map(|a| a.ip().to_string()));
        }
        names.push(format!("{host}.local"));
        names.push(host);
    }
    names.sort();
    names.dedup();
    names
}

/// This machine's host name, lower case, if the system says it.
fn this_host_name() -> Option<String> {
    ["/proc/sys/kernel/hostname", "/etc/hostname"]
        .iter()
        .find_map(|p| std::fs::read_to_string(p).ok())
        .map(|s| s.trim().to_ascii_lowercase())
        .filter(|s| !s.is_empty())
}

/// Perception from the file's keys over the defaults (the flags go on top,
/// see [`crate::cli::PerceptionArgs::over`]).
fn perception(cli: &FileConfig, file: &FileConfig) -> crate::analyzer::PerceptionSettings {
    let d = crate::analyzer::PerceptionSettings::default();
    let table = cli
        .perception
        .clone()
        .or_else(|| file.perception.clone())
        .unwrap_or_default();
    crate::analyzer::PerceptionSettings {
        models: cli
            .models
            .clone()
            .or_else(|| file.models.clone())
            .unwrap_or(d.models),
        camera: mars_perception::camera_input::CameraOptions {
            height_m: table.camera_height_m,
            pitch_deg: table.camera_pitch_deg,
            hfov_deg: table.camera_hfov_deg,
        },
        fall_detector: table.fall_detector,
        encoder: d.encoder,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_host_check_is_on_whatever_the_server_listens_on() {
        let loopback = default_hosts(Some("127.0.0.1:8080"));
        assert_eq!(loopback, ["localhost", "127.0.0.1", "::1"]);
        for listen in [
            "0.0.0.0:8080",
            "[::]:8080",
            "192.168.1.20:8080",
            "mars.home:8080",
        ] {
            let names = default_hosts(Some(listen));
            assert!(
                names.iter().any(|n| n == "localhost") && names.iter().any(|n| n == "127.0.0.1"),
                "{listen}: {names:?}"
            );
            assert!(
                !names.iter().any(|n| n == "0.0.0.0" || n == "::"),
                "{listen}: an unspecified address is no name: {names:?}"
            );
            if let Some(host) = this_host_name() {
                assert!(names.contains(&host), "{listen}: {names:?}");
                assert!(
                    names.contains(&format!("{host}.local")),
                    "{listen}: {names:?}"
                );
            }
            assert!(!names.iter().any(|n| n == "rebind.example"), "{names:?}");
        }
        assert!(default_hosts(Some("192.168.1.20:8080")).contains(&"192.168.1.20".to_string()));
        assert!(default_hosts(Some("mars.home:8080")).contains(&"mars.home".to_string()));
        // Configured names replace the defaults.
        let cli = FileConfig {
            listen: Some("0.0.0.0:8080".into()),
            allowed_hosts: Some(vec!["mars.example.org".into()]),
            ..FileConfig::default()
        };
        assert_eq!(
            resolve(&cli, &FileConfig::default()).allowed_hosts,
            ["mars.example.org"]
        );
    }

    #[test]
    fn viewers_acknowledge_but_do_not_answer_unless_the_file_says_so() {
        let c = resolve(&FileConfig::default(), &FileConfig::default());
        assert!(c.viewers.acknowledge && !c.viewers.answer);
        let file: FileConfig =
            toml::from_str("[viewers]\nacknowledge = false\nanswer = true\n").expect("valid");
        let c = resolve(&FileConfig::default(), &file);
        assert!(!c.viewers.acknowledge && c.viewers.answer);
        let e = toml::from_str::<FileConfig>("[viewers]\napprove = true\n").expect_err("unknown");
        assert!(e.to_string().contains("approve"), "{e}");
    }

    #[test]
    fn photos_are_kept_thirty_days_and_records_a_year_unless_the_file_says_otherwise() {
        let c = resolve(&FileConfig::default(), &FileConfig::default());
        assert_eq!(c.retention.photos_days, Some(30));
        let file: FileConfig = toml::from_str("[retention]\nphotos_days = 7\n").expect("valid");
        assert_eq!(
            resolve(&FileConfig::default(), &file).retention.photos_days,
            Some(7)
        );
        let file: FileConfig = toml::from_str("[retention]\nphotos_days = 0\n").expect("valid");
        assert_eq!(
            resolve(&FileConfig::default(), &file).retention.photos_days,
            None
        );
        assert_eq!(c.retention.analyses_days, Some(365));
        assert_eq!(c.retention.alerts_days, Some(365));
        let file: FileConfig =
            toml::from_str("[retention]\nanalyses_days = 0\nalerts_days = 90\n").expect("valid");
        let r = resolve(&FileConfig::default(), &file).retention;
        assert_eq!(
            (r.photos_days, r.analyses_days, r.alerts_days),
            (Some(30), None, Some(90))
        );
        let e = toml::from_str::<FileConfig>("[retention]\naudit_days = 1\n").expect_err("unknown");
        assert!(e.to_string().contains("audit_days"), "{e}");
    }

    #[test]
    fn flags_beat_the_file_which_beats_defaults() {
        let file: FileConfig =
            toml::from_str("database = \"sqlite://x.db\"\nlease_s = 9\nsecure_cookies = false\n")
                .expect("valid");
        let cli = FileConfig {
            lease_s: Some(5),
            ..FileConfig::default()
        };
        let c = resolve(&cli, &file);
        assert_eq!(c.database, "sqlite://x.db");
        assert_eq!(c.lease_s, 5);
        assert!(!c.secure_cookies);
        assert_eq!(c.listen, DEFAULT_LISTEN);
        assert_eq!(c.max_attempts, 3);
    }

    #[test]
    fn the_llm_table_names_the_endpoint_and_the_agents() {
        let file: FileConfig = toml::from_str(
            "[llm]\nurl = \"https://api.openai.com/v1\"\nmodel = \"gpt-4o\"\n[llm.agents]\nrisk = \"hybrid\"\n",
        )
        .expect("valid");
        let c = resolve(&FileConfig::default(), &file);
        let llm = c.llm.expect("llm");
        assert_eq!(llm.agents.risk, mars_llm::Backend::Hybrid);
        assert_eq!(llm.agents.evaluation, mars_llm::Backend::Builtin);
        assert!(
            llm.endpoint().blur_people,
            "remote endpoints blur by default"
        );
    }

    #[test]
    fn the_perception_table_sets_what_the_analyze_flags_set() {
        let file: FileConfig = toml::from_str(
            "models = \"/m\"\n[perception]\nfall_detector = true\ncamera_height_m = 0.9\ncamera_hfov_deg = 75.0\n",
        )
        .expect("valid");
        let p = resolve(&FileConfig::default(), &file).perception;
        assert_eq!(p.models, PathBuf::from("/m"));
        assert!(p.fall_detector);
        assert_eq!(p.camera.height_m, Some(0.9));
        assert_eq!(p.camera.pitch_deg, None, "not given: assumed at analysis");
        assert_eq!(p.camera.hfov_deg, Some(75.0));
        let e = toml::from_str::<FileConfig>("[perception]\nfall = true\n").expect_err("unknown");
        assert!(e.to_string().contains("fall"), "{e}");
    }

    #[test]
    fn an_unknown_key_is_an_error_naming_it() {
        let e = toml::from_str::<FileConfig>("lease_seconds = 3\n").expect_err("unknown key");
        assert!(e.to_string().contains("lease_seconds"), "{e}");
    }
}
