//! `mars serve` and `mars add-robot`: the server process and its admin
//! commands. The pool is built once and shared; shutdown is graceful on
//! Ctrl+C and SIGTERM.

use crate::analyzer::Analyzer;
use crate::cli::{AddRobotArgs, CreateAdminArgs, ServeArgs, UnlockArgs, WorkerArgs};
use crate::config::{FileConfig, ServeConfig};
use crate::state::{AppState, Settings};
use anyhow::Context;
use mars_llm::LlmSettings;
use mars_storage::Store;
use mars_storage::users::Role;
use mars_wire::Actor;
use std::process::ExitCode;
use std::time::Duration;

pub(crate) fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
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
        crate::files::private_dir(dir).with_context(|| format!("creating {}", dir.display()))?;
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
        heartbeat_limit_s: a.heartbeat_limit_s,
        max_plan_age_s: a.max_plan_age_s,
        observations_per_min: a.observations_per_min,
        max_attempts: a.max_attempts,
        secure_cookies: a.insecure_cookies.then_some(false),
        allowed_hosts: (!a.allowed_hosts.is_empty()).then(|| a.allowed_hosts.clone()),
        header_timeout_s: a.header_timeout_s,
        max_connections_per_address: a.max_connections_per_address,
        analysis_workers: a.analysis_workers,
        analysis_queue: a.analysis_queue,
        models: a.perception.models.clone(),
        perception: None,
        llm: None,
        alerts: None,
        viewers: None,
        retention: None,
    };
    let mut c = crate::config::resolve(&cli, &file);
    c.perception = a.perception.over(c.perception);
    Ok(c)
}

/// The analysis service with the configured perception and model agents;
/// its models load now, and photo analyses are refused (503) if they cannot.
fn analyzer(c: &ServeConfig) -> Analyzer {
    let llm = c.llm.as_ref().map(|l| LlmSettings {
        endpoint: l.endpoint(),
        backends: l.agents,
    });
    if c.perception.fall_detector {
        eprintln!(
            "mars: fall detector enabled: {}",
            mars_perception::fall::LICENCE
        );
    }
    let analyzer = Analyzer::new(c.perception.clone(), llm);
    match analyzer.load() {
        Ok(()) => eprintln!("mars: perception: {}", analyzer.perception_note()),
        Err(e) => eprintln!("mars: perception is off: {e}"),
    }
    if let Some(l) = analyzer.llm() {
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
    analyzer
}

/// Fails expired last-attempt leases and alerts of robots that stopped
/// reporting (silent for `heartbeat_limit_ms`) every `every`, on every instance.
async fn sweep_forever(
    store: Store,
    changes: crate::changes::Changes,
    every: Duration,
    heartbeat_limit_ms: i64,
) {
    let mut tick = tokio::time::interval(every);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        tick.tick().await;
        match store.queue().sweep_expired().await {
            Ok(0) => {}
            Ok(_) => changes.publish(mars_wire::Change::Alert { alert: None }),
            Err(e) => tracing::warn!(error = %e, "sweeping expired leases failed; trying again"),
        }
        match store.robots().sweep_lost_robots(heartbeat_limit_ms).await {
            Ok(lost) => {
                for id in &lost {
                    changes.publish(mars_wire::Change::Robot { id: *id });
                }
                if !lost.is_empty() {
                    changes.publish(mars_wire::Change::Alert { alert: None });
                }
            }
            Err(e) => tracing::warn!(error = %e, "looking for silent robots failed; trying again"),
        }
    }
}

/// Runs the server until Ctrl+C or SIGTERM.
pub fn serve(a: &ServeArgs) -> anyhow::Result<ExitCode> {
    let c = config(a)?;
    prepare(&c.database)?;
    let analyzer = std::sync::Arc::new(analyzer(&c));
    runtime()?.block_on(async {
        let store = Store::connect(&c.database)
            .await
            .with_context(|| format!("opening {}", redact(&c.database)))?;
        if store.users().user_count().await? == 0 {
            eprintln!(
                "mars: no accounts yet: create the administrator with `mars create-admin NAME`"
            );
        }
        let state = AppState::with_analyzer(
            store,
            Settings {
                lease_ms: (c.lease_s * 1000) as i64,
                heartbeat_limit_ms: (c.heartbeat_limit_s * 1000) as i64,
                max_plan_age_ms: (c.max_plan_age_s * 1000) as i64,
                observations_per_min: c.observations_per_min,
                max_attempts: c.max_attempts,
                secure_cookies: c.secure_cookies,
                allowed_hosts: c.allowed_hosts.clone(),
                analysis_workers: c.analysis_workers,
                analysis_queue: c.analysis_queue,
                viewers: c.viewers,
            },
            analyzer,
        );
        // Commands whose robot never came back fail on time, alerting the
        // caregiver, not when (if ever) the robot polls again.
        // A silent robot is shown lost within a second or two of the limit.
        let every = Duration::from_millis(
            (c.lease_s.min(c.heartbeat_limit_s) * 500).clamp(1_000, 10_000),
        );
        let retention = tokio::spawn(crate::service::retention::run(
            state.store.clone(),
            c.retention,
        ));
        let sweeper = tokio::spawn(sweep_forever(
            state.store.clone(),
            state.changes.clone(),
            every,
            (c.heartbeat_limit_s * 1000) as i64,
        ));
        let alerting = crate::alerting::channels::check(&c.alerts, |v| std::env::var(v).ok());
        let on_stop: crate::alerting::mqtt::OnStop = {
            let (wakers, changes) = (state.wakers.clone(), state.changes.clone());
            std::sync::Arc::new(move |robot| {
                wakers.wake(robot);
                changes.publish(mars_wire::Change::Robot { id: robot });
                changes.publish(mars_wire::Change::Alert { alert: None });
            })
        };
        let key_file = crate::alerting::sealed::key_file(&c.database);
        let key = crate::alerting::sealed::SecretKey::load(
            std::env::var("MARS_SECRET_KEY").ok().as_deref(),
            &key_file,
        )
        .context("the key that seals the secrets set on the dashboard (alert channels, cameras)")?;
        let d = crate::alerting::Dispatcher::led(
            state.store.clone(),
            alerting,
            (c.heartbeat_limit_s * 1000) as i64,
            on_stop,
        )
        .with_key(key.clone());
        let state = state.with_alerting(d.clone()).with_secrets(key);
        let dispatcher = tokio::spawn(crate::alerting::run(d, state.changes.clone()));
        let watcher = tokio::spawn(crate::watching::run(crate::watching::Watcher::new(
            state.clone(),
        )));
        let workers: Vec<_> = (0..crate::watching::worker::WORKERS)
            .map(|i| {
                let name = format!("serve-{}-{i}", std::process::id());
                tokio::spawn(crate::watching::worker::run(
                    crate::watching::worker::Worker::new(state.clone(), name),
                ))
            })
            .collect();
        let wakers = state.wakers.clone();
        let listener_task = Store::listen_robots(&c.database, move |robot| wakers.wake(robot))
            .await
            .context("listening for robot wake-ups on PostgreSQL")?;
        if listener_task.is_some() {
            tracing::info!("robot long polls wake on approvals from every instance");
        }
        let changes = state.changes.clone();
        let changes_task = Store::listen_changes(&c.database, move |n| changes.heard(n))
            .await
            .context("listening for changes on PostgreSQL")?;
        let files = crate::http::site::SiteFiles::choose(a.site.as_deref());
        if files.has_browser_code() {
            eprintln!("mars: the dashboard's files from {}", files.describe());
        } else {
            eprintln!(
                "mars: the dashboard's browser code is not in {} (build it with `cargo xtask site`); pages render and forms work without it",
                files.describe()
            );
        }
        let streams = state.changes.clone();
        let app = crate::http::site::site_from(state, &files);
        let listener = tokio::net::TcpListener::bind(&c.listen)
            .await
            .with_context(|| format!("listening on {}", c.listen))?;
        let addr = listener.local_addr().context("local address")?;
        eprintln!("mars: data in {}", redact(&c.database));
        eprintln!("mars: listening on http://{addr}");
        eprintln!(
            "mars: answers to the host names {} (others: --allowed-hosts)",
            c.allowed_hosts.join(", ")
        );
        let limits = crate::http::listen::Limits::for_descriptors(
            std::time::Duration::from_secs(c.header_timeout_s),
            c.max_connections_per_address as usize,
            crate::http::listen::raise_descriptor_limit(),
        );
        eprintln!(
            "mars: at most {} connections at once, {} from one address; headers within {} s",
            limits.total, limits.per_address, c.header_timeout_s
        );
        let closing = async move {
            shutdown().await;
            // Open dashboards' event streams never end by themselves.
            streams.close();
        };
        crate::http::listen::serve(listener, app, limits, closing).await;
        sweeper.abort();
        retention.abort();
        dispatcher.abort();
        watcher.abort();
        for w in workers {
            w.abort();
        }
        if let Some(t) = changes_task {
            t.abort();
        }
        Ok(ExitCode::SUCCESS)
    })
}

/// Runs analysis workers against the database until Ctrl+C or SIGTERM.
pub fn worker(a: &WorkerArgs) -> anyhow::Result<ExitCode> {
    let settings = a
        .perception
        .over(crate::analyzer::PerceptionSettings::default());
    let perception = settings
        .load()
        .context("a worker needs the perception models (./scripts/setup-models.sh)")?;
    let analyzer = std::sync::Arc::new(Analyzer::with_perception(settings, perception, None));
    let base = a
        .name
        .clone()
        .unwrap_or_else(|| format!("worker-{}", std::process::id()));
    runtime()?.block_on(async {
        let store = Store::connect(&a.db.database)
            .await
            .with_context(|| format!("opening {}", redact(&a.db.database)))?;
        let state = AppState::with_analyzer(store, Settings::default(), analyzer);
        let tasks: Vec<_> = (0..a.workers.max(1))
            .map(|i| {
                let w = crate::watching::worker::Worker::new(state.clone(), format!("{base}-{i}"))
                    .with_lease_ms((a.lease_s * 1000) as i64);
                tokio::spawn(crate::watching::worker::run(w))
            })
            .collect();
        eprintln!(
            "mars: {} analysis worker(s) on {}",
            tasks.len(),
            redact(&a.db.database)
        );
        shutdown().await;
        for t in tasks {
            t.abort();
        }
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
    // Refused before the database is touched: a failed first run leaves no
    // empty database behind to be taken for a set-up one.
    mars_storage::users::check_new_account(&a.username, &password)
        .context("creating the administrator")?;
    prepare(&a.db.database)?;
    runtime()?.block_on(async {
        let store = Store::connect(&a.db.database)
            .await
            .with_context(|| format!("opening {}", redact(&a.db.database)))?;
        if a.if_no_accounts {
            let accounts = store.users().user_count().await?;
            if accounts > 0 {
                eprintln!(
                    "mars: {} has {accounts} account(s) already: no administrator created",
                    redact(&a.db.database)
                );
                return Ok(ExitCode::SUCCESS);
            }
        }
        let roles: &[Role] = if a.admin_only {
            &[Role::Admin]
        } else {
            &[Role::Admin, Role::Caregiver]
        };
        let user = store
            .users()
            .create_user(&a.username, &password, roles, &Actor::from("system"))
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
            .robots()
            .register_robot(&a.name)
            .await
            .context("registering the robot")?;
        println!("robot {} ({}) token: {}", id.0, a.name, token.expose());
        eprintln!("mars: the token is shown once and stored hashed; keep it on the robot");
        Ok(ExitCode::SUCCESS)
    })
}

/// Forgets the wrong passwords that delay a name's sign-ins (or everyone's),
/// for an administrator kept out by someone guessing; audited.
pub fn unlock(a: &UnlockArgs) -> anyhow::Result<ExitCode> {
    runtime()?.block_on(async {
        let store = Store::connect(&a.db.database)
            .await
            .with_context(|| format!("opening {}", redact(&a.db.database)))?;
        let forgotten =
            crate::service::accounts::unlock(&store, a.name.as_deref(), &Actor::from("cli:unlock"))
                .await
                .context("forgetting the wrong passwords")?;
        match &a.name {
            Some(name) => println!(
                "{name}: {forgotten} wrong password(s) forgotten; signing in works at once"
            ),
            None => println!("{forgotten} wrong password(s) of every name and address forgotten"),
        }
        Ok(ExitCode::SUCCESS)
    })
}

/// A database URL without its password, for messages.
pub(crate) fn redact(url: &str) -> String {
    match (url.find("://"), url.rfind('@')) {
        (Some(s), Some(at)) if at > s => {
            let creds = &url[s + 3..at];
            let user = creds.split(':').next().unwrap_or("");
            format!("{}{user}:***{}", &url[..s + 3], &url[at..])
        }
        _ => url.to_string(),
    }
}
