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
//! - `changed`: a frame that differs, analysed with every default model
//!   and stored (what an unchanged frame saves).
//!
//! Medians and p99 of `MARS_BENCH_ROUNDS` (default 200; 10 for `changed`)
//! frames, ms. Under `cargo test` it runs a few as a smoke test; without
//! models it says so and measures nothing.

mod common;

use common::{fresh, percentile};
use mars_server::analyzer::{Analyzer, PerceptionSettings};
use mars_server::http::{AppState, Settings};
use mars_server::watching::{Frame, frame};
use mars_storage::watches::NewWatchRow;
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

async fn run(
    backend: &str,
    analyzer: std::sync::Arc<Analyzer>,
    rounds: usize,
) -> anyhow::Result<()> {
    let Some(store) = fresh(backend, "watch").await else {
        println!("{backend}: not reachable, not measured");
        return Ok(());
    };
    let state = AppState::with_analyzer(store.clone(), Settings::default(), analyzer);
    let room = store.create_room("hall", "bench").await?;
    let w = store
        .add_watch(
            &NewWatchRow {
                room_id: room.id,
                kind: WatchKind::Camera,
                url: Some("http://camera.invalid/snapshot.jpg".into()),
                username: None,
                sealed_secret: None,
                robot_id: None,
                viewpoint: None,
                every_s: 60,
                night_every_s: None,
                night_hours: None,
            },
            "bench",
        )
        .await?;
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
    frame(&state, &w, at(&a))
        .await
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let mut unchanged = Vec::with_capacity(rounds);
    for i in 0..rounds {
        let bytes = if i % 2 == 0 { &b } else { &a };
        let t = Instant::now();
        let f = frame(&state, &w, at(bytes))
            .await
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        unchanged.push(t.elapsed().as_secs_f64() * 1000.0);
        anyhow::ensure!(f.unchanged, "the same view was analysed again");
    }
    let mut same = Vec::with_capacity(rounds);
    for _ in 0..rounds {
        let t = Instant::now();
        frame(&state, &w, at(&a))
            .await
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        same.push(t.elapsed().as_secs_f64() * 1000.0);
    }
    let mut changed = Vec::new();
    for i in 0..(rounds / 20).max(2) {
        let bytes = if i % 2 == 0 { &other } else { &a };
        let t = Instant::now();
        let f = frame(&state, &w, at(bytes))
            .await
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        changed.push(t.elapsed().as_secs_f64() * 1000.0);
        anyhow::ensure!(!f.unchanged, "a changed view was not analysed");
    }
    println!("{backend}: unchanged: {}", ms(&mut unchanged));
    println!("{backend}: same bytes: {}", ms(&mut same));
    println!("{backend}: changed (analysed): {}", ms(&mut changed));
    Ok(())
}

fn main() -> anyhow::Result<()> {
    let bench = std::env::args().any(|a| a == "--bench");
    let rounds = if bench {
        std::env::var("MARS_BENCH_ROUNDS")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(200)
    } else {
        4
    };
    let settings = PerceptionSettings::default();
    let perception = match settings.load() {
        Ok(p) => p,
        Err(e) => {
            println!(
                "no models in {} ({e}): not measured",
                settings.models.display()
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
        rt.block_on(run(backend, analyzer.clone(), rounds))?;
    }
    Ok(())
}
