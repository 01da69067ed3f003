//! Load benchmark of the robot queue through the real HTTP server:
//! `cargo bench -p mars-server --bench queue_load`.
//!
//! For each backend (SQLite; PostgreSQL at `MARS_TEST_POSTGRES`, default
//! postgres://mars:mars@localhost/mars_test, when reachable) and each N in
//! `MARS_BENCH_ROBOTS` (default 10,200): a server on a local socket and N
//! robots long-polling over reqwest and acking at once, in two modes.
//! `drain`: the plans (the doorway fixture's) were approved before the clock
//! starts, so the queue alone sets the pace: leases+acks per second, and the
//! median and p99 latency of leasing a ready command and of acks. `live`: a
//! caregiver approves the drafts over the caregiver API as fast as one
//! client can while the robots run; the pace is then the approvals', and the
//! row gives their latency and that of delivery (approval sent to the robot
//! holding the plan's first command; with many plans per robot this includes
//! waiting behind the robot's earlier plans). `backup` (SQLite): a live
//! round while `mars backup`'s copy is taken every 100 ms; each copy is
//! then restored and run to the end (`mars_storage::testing::run_restored_queue`:
//! no approved command lost, none done twice), and the row gives the
//! copies' time. Under `cargo test` it runs one small round of each as a
//! smoke test, the checks of the copies included. `MARS_BENCH_BACKENDS` (default
//! sqlite,postgres) chooses the backends.

mod common;

use common::{PASSWORD, fresh, percentile, sign_in};
use mars_server::http::router;
use mars_server::state::{AppState, Settings};
use mars_storage::Store;
use mars_storage::users::Role;
use mars_wire::Actor;
use serde_json::{Value, json};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};
use tokio::sync::Mutex;

const DOORWAY: &str = include_str!("../../tests/fixtures/doorway-blocked-by-chair.json");

struct Figures {
    ops_per_s: f64,
    lease_p50: f64,
    lease_p99: f64,
    ack_p50: f64,
    ack_p99: f64,
    approve_p50: f64,
    approve_p99: f64,
    delivery_p50: f64,
    delivery_p99: f64,
    commands: u64,
    seconds: f64,
    /// SQLite: the queue requests per transaction of its writer.
    per_batch: Option<f64>,
    /// Backup rounds: the copies taken while the robots ran.
    backups: Option<Backups>,
}

/// The copies of a backup round.
struct Backups {
    copies: usize,
    /// Copies that caught the queue part done.
    mid_way: usize,
    p50_ms: f64,
    p99_ms: f64,
}

/// How a round feeds the queue.
#[derive(Clone, Copy, PartialEq)]
enum Mode {
    /// Every plan approved before the clock starts.
    Drain,
    /// Plans approved one after another while the robots run.
    Live,
    /// As `Live`, with backups taken all along (SQLite).
    Backup,
}

async fn round(
    store: Store,
    robots: usize,
    plans_per_robot: usize,
    mode: Mode,
) -> anyhow::Result<Figures> {
    store
        .users()
        .create_user(
            "bench",
            PASSWORD,
            &[Role::Admin, Role::Caregiver],
            &Actor::from("bench"),
        )
        .await?;
    let mut tokens = Vec::new();
    let mut ids = Vec::new();
    for i in 0..robots {
        let (id, t) = store.robots().register_robot(&format!("r{i}")).await?;
        ids.push(id.0);
        tokens.push(t.expose().to_owned());
    }
    let settings = Settings {
        // Short leases, so a restored copy's leases in flight run out soon.
        lease_ms: if mode == Mode::Backup { 1_000 } else { 30_000 },
        ..Settings::default()
    };
    let app = router(AppState::new(store.clone(), settings));
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
    let base = format!("http://{}", listener.local_addr()?);
    let server = tokio::spawn(async move { axum::serve(listener, app).await });
    let http = reqwest::Client::builder()
        .pool_max_idle_per_host(robots + 8)
        .timeout(Duration::from_secs(60))
        .build()?;

    // Sign in and prepare the drafts before the clock starts.
    let (cookie, csrf) = sign_in(&http, &base).await?;
    let scene: Value = serde_json::from_str(DOORWAY)?;
    let mut plans = Vec::new();
    for _ in 0..robots * plans_per_robot {
        let a: Value = http
            .post(format!("{base}/api/v1/analyses"))
            .header("cookie", &cookie)
            .header("x-csrf-token", &csrf)
            .json(&json!({ "scene": scene }))
            .send()
            .await?
            .json()
            .await?;
        plans.push(a["plan"]["id"].as_str().unwrap_or_default().to_owned());
    }
    let mut total = 0u64;
    let mut approve_lat = Vec::new();
    let mut approved_at = std::collections::HashMap::new();
    let approve = async |plan: &str, robot: i64| -> anyhow::Result<(f64, Instant, u64)> {
        let t = Instant::now();
        let r = http
            .post(format!("{base}/api/v1/plans/{plan}/approve"))
            .header("cookie", &cookie)
            .header("x-csrf-token", &csrf)
            .json(&json!({ "robot_id": robot }))
            .send()
            .await?;
        anyhow::ensure!(r.status().is_success(), "approve: {}", r.text().await?);
        let lat = t.elapsed().as_secs_f64() * 1e3;
        let view: Value = r.json().await?;
        let commands = view["commands"].as_array().map_or(0, |c| c.len() as u64);
        Ok((lat, t, commands))
    };
    if mode == Mode::Drain {
        for (i, plan) in plans.iter().enumerate() {
            total += approve(plan, ids[i % ids.len()]).await?.2;
        }
    }

    let done = Arc::new(AtomicU64::new(0));
    let stop = Arc::new(AtomicBool::new(false));
    let lease_lat = Arc::new(Mutex::new(Vec::new()));
    let first_leased = Arc::new(Mutex::new(
        std::collections::HashMap::<String, Instant>::new(),
    ));
    let ack_lat = Arc::new(Mutex::new(Vec::new()));
    let batching = store.queue_batching();
    let start = Instant::now();
    let mut tasks = Vec::new();
    for token in tokens {
        let (http, base, done, stop) = (http.clone(), base.clone(), done.clone(), stop.clone());
        let (lease_lat, ack_lat, first_leased) =
            (lease_lat.clone(), ack_lat.clone(), first_leased.clone());
        tasks.push(tokio::spawn(async move {
            while !stop.load(Ordering::Relaxed) {
                let t = Instant::now();
                let Ok(res) = http
                    .post(format!("{base}/api/v1/robot/lease?wait_s=2"))
                    .bearer_auth(&token)
                    .send()
                    .await
                else {
                    continue;
                };
                if res.status().as_u16() != 200 {
                    continue;
                }
                let l: Value = match res.json().await {
                    Ok(v) => v,
                    Err(_) => continue,
                };
                if l["command"]["seq"] == 0 {
                    // Delivery of a new plan: measured from its approval below.
                    let plan = l["plan_id"].as_str().unwrap_or_default().to_owned();
                    first_leased.lock().await.insert(plan, Instant::now());
                } else {
                    // The next command of a running plan: ready when asked for.
                    lease_lat.lock().await.push(t.elapsed().as_secs_f64() * 1e3);
                }
                let t = Instant::now();
                let ack = http
                    .post(format!("{base}/api/v1/robot/commands/{}/ack", l["id"]))
                    .bearer_auth(&token)
                    .json(&json!({ "lease_token": l["lease_token"], "outcome": "succeeded" }))
                    .send()
                    .await;
                if ack.is_ok_and(|r| r.status().is_success()) {
                    ack_lat.lock().await.push(t.elapsed().as_secs_f64() * 1e3);
                    done.fetch_add(1, Ordering::Relaxed);
                }
            }
        }));
    }
    let copying = Arc::new(AtomicBool::new(mode == Mode::Backup));
    let backups = {
        let (store, copying) = (store.clone(), copying.clone());
        tokio::spawn(async move {
            let dir =
                std::env::temp_dir().join(format!("mars-bench-backups-{}", std::process::id()));
            let _ = std::fs::remove_dir_all(&dir);
            std::fs::create_dir_all(&dir)?;
            let mut copies = Vec::new();
            while copying.load(Ordering::Relaxed) {
                let file = dir.join(format!("copy-{}.db", copies.len()));
                let t = Instant::now();
                store.backup_to(&file, &Actor::from("bench")).await?;
                copies.push((file, t.elapsed().as_secs_f64() * 1e3));
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
            anyhow::Ok(copies)
        })
    };
    if mode != Mode::Drain {
        for (i, plan) in plans.iter().enumerate() {
            let (lat, t, commands) = approve(plan, ids[i % ids.len()]).await?;
            approve_lat.push(lat);
            approved_at.insert(plan.clone(), t);
            total += commands;
        }
    }
    while done.load(Ordering::Relaxed) < total {
        anyhow::ensure!(
            start.elapsed() < Duration::from_secs(600),
            "stalled at {} of {total}",
            done.load(Ordering::Relaxed)
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let seconds = start.elapsed().as_secs_f64();
    let per_batch = batching
        .zip(store.queue_batching())
        .map(|((b0, r0), (b1, r1))| (r1 - r0) as f64 / (b1 - b0).max(1) as f64);
    copying.store(false, Ordering::Relaxed);
    let copies = backups.await??;
    stop.store(true, Ordering::Relaxed);
    for t in tasks {
        let _ = t.await;
    }
    server.abort();
    let backups = if mode == Mode::Backup {
        Some(check_copies(copies, total as usize).await?)
    } else {
        None
    };
    let mut lease = lease_lat.lock().await.clone();
    let mut ack = ack_lat.lock().await.clone();
    let mut delivery: Vec<f64> = first_leased
        .lock()
        .await
        .iter()
        .filter_map(|(p, at)| {
            approved_at
                .get(p)
                .map(|t0| at.saturating_duration_since(*t0).as_secs_f64() * 1e3)
        })
        .collect();
    Ok(Figures {
        ops_per_s: (2 * total) as f64 / seconds,
        lease_p50: percentile(&mut lease, 0.5),
        lease_p99: percentile(&mut lease, 0.99),
        ack_p50: percentile(&mut ack, 0.5),
        ack_p99: percentile(&mut ack, 0.99),
        approve_p50: percentile(&mut approve_lat, 0.5),
        approve_p99: percentile(&mut approve_lat, 0.99),
        delivery_p50: percentile(&mut delivery, 0.5),
        delivery_p99: percentile(&mut delivery, 0.99),
        commands: total,
        per_batch,
        seconds,
        backups,
    })
}

/// Restores each copy and runs its queue to the end: every approved command
/// of the copy delivered and done once, none done twice.
async fn check_copies(
    copies: Vec<(std::path::PathBuf, f64)>,
    total: usize,
) -> anyhow::Result<Backups> {
    anyhow::ensure!(!copies.is_empty(), "no copy was taken while the robots ran");
    let mut mid_way = 0;
    let mut times = Vec::new();
    for (file, ms) in &copies {
        let to = file.with_extension("restored.db");
        let url = format!("sqlite://{}", to.display());
        mars_storage::backup::restore(file, &url, false, &Actor::from("bench")).await?;
        let r = Store::connect(&url).await?;
        let q = mars_storage::testing::run_restored_queue(&r, Duration::from_secs(30))
            .await
            .map_err(|e| anyhow::anyhow!("{}: {e}", file.display()))?;
        if q.done_then > 0 && q.done_then < total {
            mid_way += 1;
        }
        times.push(*ms);
        drop(r);
        let _ = std::fs::remove_file(&to);
        let _ = std::fs::remove_file(file);
    }
    Ok(Backups {
        copies: copies.len(),
        mid_way,
        p50_ms: percentile(&mut times, 0.5),
        p99_ms: percentile(&mut times, 0.99),
    })
}

/// Emergency-stop latency while `polls` robots hold long polls: `stops`
/// stop-and-resume cycles of one robot over HTTP; (p50, p99) in ms.
async fn stop_round(store: Store, polls: usize, stops: usize) -> anyhow::Result<(f64, f64)> {
    store
        .users()
        .create_user(
            "bench",
            PASSWORD,
            &[Role::Admin, Role::Caregiver],
            &Actor::from("bench"),
        )
        .await?;
    let mut tokens = Vec::new();
    for i in 0..polls {
        let (_, t) = store.robots().register_robot(&format!("p{i}")).await?;
        tokens.push(t.expose().to_owned());
    }
    let (target, _) = store.robots().register_robot("target").await?;
    let app = router(AppState::new(store.clone(), Settings::default()));
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
    let base = format!("http://{}", listener.local_addr()?);
    let server = tokio::spawn(async move { axum::serve(listener, app).await });
    let http = reqwest::Client::builder()
        .pool_max_idle_per_host(polls + 8)
        .timeout(Duration::from_secs(60))
        .build()?;
    let stop = Arc::new(AtomicBool::new(false));
    let mut pollers = Vec::new();
    for t in tokens {
        let (http, base, stop) = (http.clone(), base.clone(), stop.clone());
        pollers.push(tokio::spawn(async move {
            while !stop.load(Ordering::Relaxed) {
                let _ = http
                    .post(format!("{base}/api/v1/robot/lease?wait_s=30"))
                    .bearer_auth(&t)
                    .send()
                    .await;
            }
        }));
    }
    tokio::time::sleep(Duration::from_millis(500)).await;
    let (cookie, csrf) = sign_in(&http, &base).await?;
    let mut lat = Vec::new();
    for _ in 0..stops {
        let t = Instant::now();
        let r = http
            .post(format!("{base}/api/v1/robots/{}/stop", target.0))
            .header("cookie", &cookie)
            .header("x-csrf-token", &csrf)
            .send()
            .await?;
        anyhow::ensure!(r.status().is_success(), "stop answered {}", r.status());
        lat.push(t.elapsed().as_secs_f64() * 1000.0);
        http.post(format!("{base}/api/v1/robots/{}/resume", target.0))
            .header("cookie", &cookie)
            .header("x-csrf-token", &csrf)
            .send()
            .await?;
    }
    stop.store(true, Ordering::Relaxed);
    for p in pollers {
        p.abort();
    }
    server.abort();
    Ok((percentile(&mut lat, 0.5), percentile(&mut lat, 0.99)))
}

fn main() -> anyhow::Result<()> {
    let bench = std::env::args().any(|a| a == "--bench");
    let sizes: Vec<usize> = if bench {
        std::env::var("MARS_BENCH_ROBOTS")
            .unwrap_or_else(|_| "10,200".into())
            .split(',')
            .filter_map(|s| s.trim().parse().ok())
            .collect()
    } else {
        vec![2]
    };
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    println!(
        "all latencies in ms as p50 / p99; delivery = approval request sent -> first command leased;"
    );
    println!("lease = a running plan's next command, ready when asked for");
    println!(
        "backend   mode   robots  commands  seconds  leases+acks/s  lease           ack             approve         delivery        per tx"
    );
    let backends =
        std::env::var("MARS_BENCH_BACKENDS").unwrap_or_else(|_| "sqlite,postgres".into());
    let backends: Vec<&str> = backends.split(',').map(str::trim).collect();
    for &backend in &backends {
        // PostgreSQL is backed up with its own tools (pg_dump, point-in-time recovery).
        let modes: &[Mode] = if backend == "sqlite" {
            &[Mode::Drain, Mode::Live, Mode::Backup]
        } else {
            &[Mode::Drain, Mode::Live]
        };
        for (&n, &mode) in sizes.iter().flat_map(|n| modes.iter().map(move |m| (n, m))) {
            // Enough work for a few seconds of steady state (live rounds
            // take as long as their approvals).
            let plans_per_robot = match (bench, mode) {
                (false, _) => 1,
                (true, Mode::Drain) => (2000 / n).max(1),
                (true, Mode::Live | Mode::Backup) if n >= 100 => 2,
                (true, Mode::Live | Mode::Backup) => 20,
            };
            let tag = format!("{n}_{}", mode as u8);
            let Some(store) = rt.block_on(fresh(backend, &tag)) else {
                println!("{backend:<9} skipped: not reachable (said above)");
                break;
            };
            let f = rt.block_on(round(store, n, plans_per_robot, mode))?;
            let mode = match mode {
                Mode::Drain => "drain",
                Mode::Live => "live",
                Mode::Backup => "backup",
            };
            println!(
                "{backend:<9} {mode:<6} {n:>6}  {:>8}  {:>7.1}  {:>13.0}  {:>5.1} / {:<7.1} {:>5.1} / {:<7.1} {:>5.1} / {:<7.1} {:>5.1} / {:<7.1} {}",
                f.commands,
                f.seconds,
                f.ops_per_s,
                f.lease_p50,
                f.lease_p99,
                f.ack_p50,
                f.ack_p99,
                f.approve_p50,
                f.approve_p99,
                f.delivery_p50,
                f.delivery_p99,
                f.per_batch.map_or("-".to_owned(), |b| format!("{b:.1}"))
            );
            if let Some(b) = &f.backups {
                println!(
                    "          backups: {} copies ({} mid-way), each {:.1} / {:.1} ms; every copy restored and run to the end, nothing lost or done twice",
                    b.copies, b.mid_way, b.p50_ms, b.p99_ms
                );
            }
        }
    }
    let (polls, stops) = if bench { (200, 100) } else { (5, 3) };
    println!("emergency stop (ms, p50 / p99) while {polls} robots hold long polls:");
    for &backend in &backends {
        let Some(store) = rt.block_on(fresh(backend, "stop")) else {
            println!("{backend:<9} skipped: not reachable (said above)");
            continue;
        };
        let (p50, p99) = rt.block_on(stop_round(store, polls, stops))?;
        println!("{backend:<9} {p50:>5.1} / {p99:.1}");
    }
    Ok(())
}
