//! `mars doctor`: what `mars serve` would need and what is missing or
//! wrong, each with how to fix it. It reads the same flags, environment and
//! config file as `mars serve` and changes nothing: no database is created
//! or migrated, no port is kept.

use crate::cli::ServeArgs;
use crate::config::ServeConfig;
use mars_perception::models::{MODEL_FILES, ModelFile, SETUP_COMMAND};
use sha2::{Digest, Sha256};
use std::io::Read;
use std::path::Path;

/// One thing looked at.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Check {
    /// What was looked at: `models`, `database`, `site`, `listen`, `alerts`, `config`.
    pub subject: &'static str,
    /// What was found.
    pub finding: Finding,
}

/// What a check found.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Finding {
    /// All is well; what was seen.
    Fine(String),
    /// Something is missing or wrong, and how to fix it.
    Problem {
        /// What is wrong.
        what: String,
        /// What to do about it.
        fix: String,
    },
}

impl Check {
    fn fine(subject: &'static str, seen: impl Into<String>) -> Self {
        Check {
            subject,
            finding: Finding::Fine(seen.into()),
        }
    }

    fn problem(subject: &'static str, what: impl Into<String>, fix: impl Into<String>) -> Self {
        Check {
            subject,
            finding: Finding::Problem {
                what: what.into(),
                fix: fix.into(),
            },
        }
    }

    /// Whether this check found a problem.
    pub fn is_problem(&self) -> bool {
        matches!(self.finding, Finding::Problem { .. })
    }
}

/// Every check, in the order they are printed.
pub async fn examine(args: &ServeArgs) -> Vec<Check> {
    let config = match crate::cmd::serve::config(args) {
        Ok(c) => c,
        Err(e) => {
            return vec![Check::problem(
                "config",
                format!("{e:#}"),
                "correct the config file (an unknown key is an error)",
            )];
        }
    };
    let mut checks = vec![Check::fine(
        "config",
        match &args.config {
            Some(p) => format!("read {}", p.display()),
            None => "no config file: flags, environment and defaults".to_string(),
        },
    )];
    checks.extend(models(&config));
    checks.push(database(&config.database).await);
    checks.push(site(&crate::http::site::SiteFiles::choose(
        args.site.as_deref(),
    )));
    checks.push(listen(&config.listen));
    checks.extend(alerts(&config));
    checks
}

/// Each model file: there and with the setup's checksum.
fn models(c: &ServeConfig) -> Vec<Check> {
    let dir = &c.perception.models;
    let wanted: Vec<&ModelFile> = MODEL_FILES
        .iter()
        .filter(|f| !f.fall_detector || c.perception.fall_detector)
        .collect();
    let mut problems = Vec::new();
    for f in &wanted {
        let path = dir.join(f.path);
        match sha256_of(&path) {
            Ok(hash) if hash == f.sha256 => {}
            Ok(hash) => problems.push(Check::problem(
                "models",
                format!(
                    "{} ({}) has SHA-256 {hash}, not {}: damaged or from another version",
                    path.display(),
                    f.what,
                    f.sha256
                ),
                format!("delete it and run {SETUP_COMMAND}"),
            )),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => problems.push(Check::problem(
                "models",
                format!("{} ({}) is missing", path.display(), f.what),
                format!(
                    "run {SETUP_COMMAND}{}, or point --models (MARS_MODELS_DIR) at a prepared folder",
                    if f.fall_detector { " --fall" } else { "" }
                ),
            )),
            Err(e) => problems.push(Check::problem(
                "models",
                format!("{} ({}) cannot be read: {e}", path.display(), f.what),
                "give this user read access to the models folder",
            )),
        }
    }
    if problems.is_empty() {
        vec![Check::fine(
            "models",
            format!(
                "{} files in {}, each with its SHA-256",
                wanted.len(),
                dir.display()
            ),
        )]
    } else {
        problems
    }
}

/// The lower-case hex SHA-256 of a file, read in pieces.
fn sha256_of(path: &Path) -> std::io::Result<String> {
    let mut file = std::fs::File::open(path)?;
    let mut hasher = Sha256::new();
    let mut buf = vec![0u8; 1 << 16];
    loop {
        let n = file.read(&mut buf)?;
        if n == 0 {
            break;
        }
        hasher.update(&buf[..n]);
    }
    Ok(hex(&hasher.finalize()))
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// The database: reachable, how far migrated, an administrator to sign in as.
async fn database(url: &str) -> Check {
    let shown = crate::cmd::serve::redact(url);
    match mars_storage::inspect::inspect(url).await {
        Err(e) => Check::problem(
            "database",
            format!("{shown} cannot be reached: {e}"),
            "start the database server, or correct --database (DATABASE_URL)",
        ),
        Ok(i) if !i.exists => Check::problem(
            "database",
            format!("{shown} does not exist yet: nobody can sign in"),
            "run `mars create-admin NAME` with the same --database: it creates the database and the administrator",
        ),
        Ok(i) if i.applied > i.known => Check::problem(
            "database",
            format!(
                "{shown} is at migration {} of {}: a newer MARS has used it",
                i.applied, i.known
            ),
            "run the newer mars, or restore a backup made for this version",
        ),
        Ok(i) if i.admins == 0 => Check::problem(
            "database",
            format!(
                "{shown} (migration {} of {}) has no enabled administrator: nobody can add accounts or robots",
                i.applied, i.known
            ),
            "run `mars create-admin NAME` with the same --database",
        ),
        Ok(i) => Check::fine(
            "database",
            format!(
                "{shown}: reachable, at migration {} of {}{}, {} enabled administrator(s)",
                i.applied,
                i.known,
                if i.applied < i.known {
                    " (mars serve applies the rest at start)"
                } else {
                    ""
                },
                i.admins
            ),
        ),
    }
}

/// The dashboard's browser files.
fn site(files: &crate::http::site::SiteFiles) -> Check {
    if files.has_browser_code() {
        Check::fine(
            "site",
            format!("the dashboard's browser files from {}", files.describe()),
        )
    } else {
        Check::problem(
            "site",
            format!(
                "no dashboard browser code in {}: pages render and forms work, without live updates or sliders",
                files.describe()
            ),
            "build it with `cargo xtask site` (./scripts/setup-dashboard.sh installs binaryen), or point --site (LEPTOS_SITE_ROOT) at a built site",
        )
    }
}

/// The listening address: well-formed and free now.
fn listen(addr: &str) -> Check {
    match std::net::TcpListener::bind(addr) {
        Ok(l) => Check::fine(
            "listen",
            format!(
                "{addr} is free{}",
                match l.local_addr() {
                    Ok(a) if a.ip().is_loopback() => " (this machine only)",
                    Ok(_) => " (reachable from the network: serve behind a TLS proxy)",
                    Err(_) => "",
                }
            ),
        ),
        Err(e) if e.kind() == std::io::ErrorKind::AddrInUse => Check::problem(
            "listen",
            format!("{addr} is in use: another mars serve, or another program, listens there"),
            "stop it, or choose another address with --listen (MARS_LISTEN)",
        ),
        Err(e) => Check::problem(
            "listen",
            format!("cannot listen on {addr}: {e}"),
            "give an address of this machine as HOST:PORT with --listen (MARS_LISTEN)",
        ),
    }
}

/// The alert channels and contacts of the config file, their secrets read
/// from the environment as `mars serve` reads them.
fn alerts(c: &ServeConfig) -> Vec<Check> {
    let a = crate::alerting::channels::check(&c.alerts, |v| std::env::var(v).ok());
    let mut out: Vec<Check> = a
        .problems
        .iter()
        .map(|p| {
            Check::problem(
                "alerts",
                p.clone(),
                "set the secret's variable in the environment mars serve starts with, or correct [alerts] in the config file",
            )
        })
        .collect();
    if out.is_empty() {
        out.push(Check::fine(
            "alerts",
            if a.channels.is_empty() {
                "no channels in the config file (administrators can add them on /settings/alerts)"
                    .to_string()
            } else {
                format!(
                    "{} channel(s), {} contact(s) from the config file",
                    a.channels.len(),
                    a.contacts.len()
                )
            },
        ));
    }
    out
}

/// Prints the checks; exit status 0 only when none found a problem.
pub fn print(checks: &[Check]) -> std::process::ExitCode {
    for c in checks {
        match &c.finding {
            Finding::Fine(seen) => println!("ok       {:<9} {seen}", c.subject),
            Finding::Problem { what, fix } => {
                println!("PROBLEM  {:<9} {what}", c.subject);
                println!("         {:<9} fix: {fix}", "");
            }
        }
    }
    let n = checks.iter().filter(|c| c.is_problem()).count();
    if n == 0 {
        println!("mars doctor: all is well");
        std::process::ExitCode::SUCCESS
    } else {
        println!("mars doctor: {n} problem(s)");
        std::process::ExitCode::FAILURE
    }
}
