//! `mars serve` and `mars add-robot`: the server process and its admin
//! commands. The pool is built once and shared; shutdown is graceful on
//! Ctrl+C and SIGTERM.

use crate::cli::{AddRobotArgs, ServeArgs};
use crate::http::{AppState, router};
use crate::storage::Store;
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

/// Runs the server until Ctrl+C or SIGTERM.
pub fn serve(a: &ServeArgs) -> anyhow::Result<ExitCode> {
    prepare(&a.db.database)?;
    runtime()?.block_on(async {
        let store = Store::connect(&a.db.database)
            .await
            .with_context(|| format!("opening {}", redact(&a.db.database)))?;
        let app = router(AppState {
            store,
            lease_ms: (a.lease_s.max(1) * 1000) as i64,
        });
        let listener = tokio::net::TcpListener::bind(&a.listen)
            .await
            .with_context(|| format!("listening on {}", a.listen))?;
        let addr = listener.local_addr().context("local address")?;
        eprintln!("mars: listening on http://{addr}");
        axum::serve(listener, app)
            .with_graceful_shutdown(shutdown())
            .await
            .context("serving")?;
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
