//! `mars serve` and `mars add-robot`: the server process and its admin
//! commands. The pool is built once and shared; shutdown is graceful on
//! Ctrl+C and SIGTERM.

use crate::cli::{AddRobotArgs, CreateAdminArgs, ServeArgs};
use crate::config::{FileConfig, ServeConfig};
use crate::http::{AppState, Settings, SharedPerception};
use crate::storage::Store;
use crate::storage::users::Role;
use anyhow::Context;
use std::process::ExitCode;

fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .context("starting the async runtime")
}

/// The SQLite file's folder must exist before the database is created.
fn prepare(url: &str) -> anyhow::Result<()> {
    if let Some(path) = url.strip_prefix("sqlite://")
        && let Some(dir) = std::path::Path::new(path.split('?').next().unwrap_or(path)).parent()
        && !dir.as_os_str().is_empty()
    {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    Ok(())
}

/// The settings from flags, environment and the config file.
pub fn config(a: &ServeArgs) -> anyhow::Result<ServeConfig> {
    let file = match &a.config {
        Some(p) => crate::config::read_file(p)?,
        None => FileConfig::default(),
    };
    let cli = FileConfig {
        database: a.database.clone(),
        listen: a.listen.clone(),
        lease_s: a.lease_s,
        max_attempts: a.max_attempts,
        secure_cookies: a.insecure_cookies.then_some(false),
        models: a.models.clone(),
        llm: None,
    };
    Ok(crate::config::resolve(&cli, &file))
}

/// Loads perception if its models are there; photo analyses are refused (503) if not.
fn perception(dir: &std::path::Path) -> (Option<SharedPerception>, String) {
    match crate::perception::Perception::load(dir) {
        Ok(p) => (
            Some(SharedPerception(std::sync::Arc::new(
                std::sync::Mutex::new(p),
            ))),
            format!("models from {}", dir.display()),
        ),
        Err(e) => {
            eprintln!("mars: perception is off: {e}");
            (None, e.to_string())
        }
    }
}

/// Runs the server until Ctrl+C or SIGTERM.
pub fn serve(a: &ServeArgs) -> anyhow::Result<ExitCode> {
    let c = config(a)?;
    prepare(&c.database)?;
    runtime()?.block_on(async {
        let store = Store::connect(&c.database)
            .await
            .with_context(|| format!("opening {}", redact(&c.database)))?;
        if store.user_count().await? == 0 {
            eprintln!(
                "mars: no accounts yet: create the administrator with `mars create-admin NAME`"
            );
        }
        let (perception, models_note) = perception(&c.models);
        let mut state = AppState::new(
            store,
            Settings {
                lease_ms: (c.lease_s * 1000) as i64,
                max_attempts: c.max_attempts,
                secure_cookies: c.secure_cookies,
                models_note,
                llm: c.llm.as_ref().map(|l| crate::http::LlmSettings {
                    endpoint: l.endpoint(),
                    backends: l.agents,
                }),
            },
        );
        state.perception = perception;
        if let Some(l) = &state.settings.llm {
            eprintln!(
                "mars: language model {} at {} for {:?}{}",
                l.endpoint.model,
                l.endpoint.base_url,
                l.backends,
                if l.endpoint.is_local() {
                    String::new()
                } else {
                    format!(
                        "; NOT this machine: scene data and photos leave it ({})",
                        if l.endpoint.blur_people {
                            "people pixelated"
                        } else {
                            "people not blurred"
                        }
                    )
                }
            );
        }
        let wakers = state.wakers.clone();
        let listener_task = Store::listen_robots(&c.database, move |robot| wakers.wake(robot))
            .await
            .context("listening for robot wake-ups on PostgreSQL")?;
        if listener_task.is_some() {
            tracing::info!("robot long polls wake on approvals from every instance");
        }
        if !crate::http::site::has_browser_code(&a.site) {
            eprintln!(
                "mars: the dashboard's browser code is not in {} (build it with `cargo leptos build`); pages render and forms work without it",
                a.site.display()
            );
        }
        let app = crate::http::site::site(state, &a.site);
        let listener = tokio::net::TcpListener::bind(&c.listen)
            .await
            .with_context(|| format!("listening on {}", c.listen))?;
        let addr = listener.local_addr().context("local address")?;
        eprintln!("mars: data in {}", redact(&c.database));
        eprintln!("mars: listening on http://{addr}");
        axum::serve(listener, app)
            .with_graceful_shutdown(shutdown())
            .await
            .context("serving")?;
        Ok(ExitCode::SUCCESS)
    })
}

/// Creates the administrator on first run.
pub fn create_admin(a: &CreateAdminArgs) -> anyhow::Result<ExitCode> {
    let password = match std::env::var("MARS_ADMIN_PASSWORD") {
        Ok(p) => p,
        Err(_) => {
            eprintln!(
                "mars: password for {} (one line, at least 10 characters):",
                a.username
            );
            let mut line = String::new();
            std::io::stdin()
                .read_line(&mut line)
                .context("reading the password from standard input")?;
            line.trim_end_matches(['\r', '\n']).to_owned()
        }
    };
    prepare(&a.db.database)?;
    runtime()?.block_on(async {
        let store = Store::connect(&a.db.database)
            .await
            .with_context(|| format!("opening {}", redact(&a.db.database)))?;
        let roles: &[Role] = if a.admin_only {
            &[Role::Admin]
        } else {
            &[Role::Admin, Role::Caregiver]
        };
        let user = store
            .create_user(&a.username, &password, roles, "system")
            .await
            .context("creating the administrator")?;
        println!("created {} with roles {:?}", user.username, user.roles);
        Ok(ExitCode::SUCCESS)
    })
}

async fn shutdown() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! { () = ctrl_c => {}, () = term => {} }
    tracing::info!("shutting down");
}

/// Registers a robot and prints its token, once.
pub fn add_robot(a: &AddRobotArgs) -> anyhow::Result<ExitCode> {
    prepare(&a.db.database)?;
    runtime()?.block_on(async {
        let store = Store::connect(&a.db.database)
            .await
            .with_context(|| format!("opening {}", redact(&a.db.database)))?;
        let (id, token) = store
            .register_robot(&a.name)
            .await
            .context("registering the robot")?;
        println!("robot {} ({}) token: {}", id.0, a.name, token.expose());
        eprintln!("mars: the token is shown once and stored hashed; keep it on the robot");
        Ok(ExitCode::SUCCESS)
    })
}

/// A database URL without its password, for messages.
fn redact(url: &str) -> String {
    match (url.find("://"), url.rfind('@')) {
        (Some(s), Some(at)) if at > s => {
            let creds = &url[s + 3..at];
            let user = creds.split(':').next().unwrap_or("");
            format!("{}{user}:***{}", &url[..s + 3], &url[at..])
        }
        _ => url.to_string(),
    }
}
