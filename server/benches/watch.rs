//! What a watched viewpoint's frame costs, through the watching service on
//! a real store: `cargo bench -p mars-server --bench watch` after
//! `./scripts/setup-models.sh`.
//!
//! For each backend (SQLite; PostgreSQL at `MARS_TEST_POSTGRES` when
//! reachable), a camera watch of one room and Debian darknet's person.jpg
//! resized to 640 x 480:
//! - `signature`: decoding the JPEG and averaging it into the 32x24 cells
//!   it is compared by (no store);
//! - `unchanged`: a frame of the same view encoded anew (other bytes), from
//!   its arrival to the look recorded: the store read, the signature, the
//!   comparison, the person's step and the look written; no model runs;
//! - `same bytes`: a frame byte for byte the last one (the hash decides);
//! - `changed`: a frame that differs: stored and queued, then analysed by
//!   a worker with every default model (what an unchanged frame saves);
//! - `workers`: 40 changed frames of 40 watches queued at once, drained by
//!   1 and by 2 workers in this process: analyses per second;
//! - `fleet`: 200 robot watches each filing a changed frame every 30 s
//!   (6.7 frames a second) for `MARS_BENCH_FLEET_S` (default 60) seconds,
//!   2 workers: the lag from a frame's arrival to its analysis (p50, p99),
//!   and how many frames a newer one of their viewpoint superseded.
//!
//! Medians and p99 of `MARS_BENCH_ROUNDS` (default 200; 10 for `changed`)
//! frames, ms. Under `cargo test` it runs a few as a smoke test; without
//! models it says so and measures nothing.

mod common;

use common::{fresh, percentile};
use mars_server::analyzer::{Analyzer, PerceptionSettings};
use mars_server::state::{AppState, Settings};
use mars_server::watching::worker::Worker;
use mars_server::watching::{Frame, Framed, frame};
use mars_storage::watches::NewWatchRow;
use mars_wire::Actor;
use mars_wire::WatchKind;
use std::time::Instant;

fn photo(name: &str, quality: u8) -> Option<Vec<u8>> {
    let src = image::open(format!("/usr/share/darknet/data/{name}")).ok()?;
    let img = src
        .resize_exact(640, 480, image::imageops::FilterType::Triangle)
        .to_rgb8();
    let mut out = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, quality)
        .encode_image(&img)
        .ok()?;
    Some(out)
}

fn ms(v: &mut [f64]) -> String {
    format!(
        "median {:.2} ms, p99 {:.2} ms ({} frames)",
        percentile(v, 0.5),
        percentile(v, 0.99),
        v.len()
    )
}

fn at(bytes: &[u8]) -> Frame {
    Frame {
        bytes: bytes.to_vec(),
        depth: None,
        depth_file: None,
        view: None,
        robot_profile: None,
    }
}

fn camera(room_id: i64, i: usize) -> NewWatchRow {
    NewWatchRow {
        room_id,
        kind: WatchKind::Camera,
        url: Some(format!("http://camera-{i}.invalid/snapshot.jpg")),
        username: None,
        sealed_secret: None,
        robot_id: None,
        viewpoint: None,
        every_s: 30,
        night_every_s: None,
        night_hours: None,
    }
}

fn err(e: mars_server::error::AppError) -> anyhow::Error {
    anyhow::anyhow!("{e}")
}

async fn run(
    backend: &str,
    analyzer: std::sync::Arc<Analyzer>,
    rounds: usize,
    fleet_s: u64,
) -> anyhow::Result<()> {
    let Some(store) = fresh(backend, "watch").await else {
        println!("{backend}: not reachable, not measured (said above)");
        return Ok(());
    };
    let state = AppState::with_analyzer(store.clone(), Settings::default(), analyzer);
    let room = store
        .rooms()
        .create_room("hall", &Actor::from("bench"))
        .await?;
    let w = store
        .watches()
        .add_watch(&camera(room.id, 0), &Actor::from("bench"))
        .await?;
    let worker = Worker::new(state.clone(), "bench");
    let (Some(a), Some(b), Some(other)) = (
        photo("person.jpg", 90),
        photo("person.jpg", 85),
        photo("horses.jpg", 90),
    ) else {
        println!(
            "darknet's photos are not installed (scripts/test.sh installs them): not measured"
        );
        return Ok(());
    };
    // The first frame is analysed; then the same view, encoded anew.
    frame(&state, &w, at(&a)).await.map_err(err)?;
    worker.drain().await.map_err(err)?;
    let mut unchanged = Vec::with_capacity(rounds);
    for i in 0..rounds {
        let bytes = if i.is_multiple_of(2) { &b } else { &a };
        let t = Instant::now();
        let f = frame(&state, &w, at(bytes)).await.map_err(err)?;
        unchanged.push(t.elapsed().as_secs_f64() * 1000.0);
        anyhow::ensure!(
            matches!(f, Framed::Unchanged { .. }),
            "the same view was analysed again"
        );
    }
    let mut same = Vec::with_capacity(rounds);
    for _ in 0..rounds {
        let t = Instant::now();
        frame(&state, &w, at(&a)).await.map_err(err)?;
        same.push(t.elapsed().as_secs_f64() * 1000.0);
    }
    let (mut queued, mut analysed) = (Vec::new(), Vec::new());
    for i in 0..(rounds / 20).max(2) {
        let bytes = if i.is_multiple_of(2) { &other } else { &a };
        let t = Instant::now();
        let f = frame(&state, &w, at(bytes)).await.map_err(err)?;
        queued.push(t.elapsed().as_secs_f64() * 1000.0);
        anyhow::ensure!(
            matches!(f, Framed::Queued { .. }),
            "a changed view was not queued"
        );
        let t = Instant::now();
        worker.drain().await.map_err(err)?;
        analysed.push(t.elapsed().as_secs_f64() * 1000.0);
    }
    println!("{backend}: unchanged: {}", ms(&mut unchanged));
    println!("{backend}: same bytes: {}", ms(&mut same));
    println!("{backend}: changed, stored and queued: {}", ms(&mut queued));
    println!(
        "{backend}: changed, analysed by a worker: {}",
        ms(&mut analysed)
    );

    // Throughput: frames of as many watches queued at once, drained by 1, then 2 workers.
    let n = (rounds / 5).clamp(4, 40);
    for workers in [1usize, 2] {
        let mut watches = Vec::new();
        for i in 0..n {
            watches.push(
                store
                    .watches()
                    .add_watch(&camera(room.id, 1000 * workers + i), &Actor::from("bench"))
                    .await?,
            );
        }
        for w in &watches {
            frame(&state, w, at(&a)).await.map_err(err)?;
        }
        let t = Instant::now();
        let tasks: Vec<_> = (0..workers)
            .map(|k| {
                let w = Worker::new(state.clone(), format!("bench-{k}"));
                tokio::spawn(async move { w.drain().await })
            })
            .collect();
        for task in tasks {
            task.await?.map_err(err)?;
        }
        let s = t.elapsed().as_secs_f64();
        println!(
            "{backend}: {workers} worker(s): {n} frames in {s:.1} s, {:.2} analyses/s",
            n as f64 / s
        );
    }

    // A fleet: 200 watches, each a changed frame every 30 s, 2 workers.
    let fleet = 200usize;
    let mut watches = Vec::new();
    for i in 0..fleet {
        watches.push(
            store
                .watches()
                .add_watch(&camera(room.id, 10_000 + i), &Actor::from("bench"))
                .await?,
        );
    }
    let before = store.jobs().job_counts().await?;
    let tasks: Vec<_> = (0..2)
        .map(|k| {
            tokio::spawn(mars_server::watching::worker::run(Worker::new(
                state.clone(),
                format!("fleet-{k}"),
            )))
        })
        .collect();
    let every = std::time::Duration::from_secs_f64(30.0 / fleet as f64);
    let end = Instant::now() + std::time::Duration::from_secs(fleet_s);
    let mut sent = 0usize;
    let mut tick = tokio::time::interval(every);
    while Instant::now() < end {
        tick.tick().await;
        let w = &watches[sent % fleet];
        // Each robot's frames alternate between two views: every one changed.
        let bytes = if (sent / fleet).is_multiple_of(2) {
            &other
        } else {
            &a
        };
        frame(&state, w, at(bytes)).await.map_err(err)?;
        sent += 1;
    }
    // The workers finish what waits, then stop.
    loop {
        let c = store.jobs().job_counts().await?;
        if c.queued == 0 && c.leased == 0 {
            break;
        }
        tokio::time::sleep(std::time::Duration::from_millis(100)).await;
    }
    for t in tasks {
        t.abort();
    }
    let after = store.jobs().job_counts().await?;
    let mut lag: Vec<f64> = store
        .jobs()
        .done_jobs()
        .await?
        .into_iter()
        .filter(|j| j.2.starts_with("fleet"))
        .map(|j| j.3 as f64)
        .collect();
    println!(
        "{backend}: fleet of {fleet} watches for {fleet_s} s, {sent} frames: {} analysed, {} superseded; frame to analysis p50 {:.0} ms, p99 {:.0} ms",
        after.done - before.done,
        after.superseded - before.superseded,
        percentile(&mut lag, 0.5),
        percentile(&mut lag, 0.99)
    );
    Ok(())
}

fn main() -> anyhow::Result<()> {
    let bench = std::env::args().any(|a| a == "--bench");
    let number = |var: &str, default: u64, smoke: u64| {
        if bench {
            std::env::var(var)
                .ok()
                .and_then(|s| s.parse().ok())
                .unwrap_or(default)
        } else {
            smoke
        }
    };
    let rounds = number("MARS_BENCH_ROUNDS", 200, 4) as usize;
    let fleet_s = number("MARS_BENCH_FLEET_S", 60, 2);
    // The models the setup prepared: MARS_MODELS_DIR, else the workspace's
    // (a bench runs in its package's folder).
    let settings = PerceptionSettings {
        models: std::env::var_os("MARS_MODELS_DIR")
            .filter(|v| !v.is_empty())
            .map(std::path::PathBuf::from)
            .unwrap_or_else(|| {
                std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../models")
            }),
        ..PerceptionSettings::default()
    };
    let perception = match settings.load() {
        Ok(p) => p,
        Err(e) => {
            common::skip::skip_unless_required(
                "MARS_REQUIRE_MODELS",
                &format!("no models in {} ({e})", settings.models.display()),
            );
            return Ok(());
        }
    };
    let analyzer = std::sync::Arc::new(Analyzer::with_perception(settings, perception, None));
    if let Some(a) = photo("person.jpg", 90) {
        let mut sig = Vec::with_capacity(rounds);
        for _ in 0..rounds {
            let t = Instant::now();
            mars_perception::signature::signature(&a)?;
            sig.push(t.elapsed().as_secs_f64() * 1000.0);
        }
        println!("signature of a 640x480 JPEG: {}", ms(&mut sig));
    }
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    for backend in ["sqlite", "postgres"] {
        rt.block_on(run(backend, analyzer.clone(), rounds, fleet_s))?;
    }
    Ok(())
}
