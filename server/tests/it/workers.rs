//! Analysis workers sharing one PostgreSQL database: two `mars worker`
//! processes analyse 60 queued frames, each exactly once, and killing one
//! in the middle of its work loses none (its job goes to the other when its
//! lease runs out). SQLite has one process, so only PostgreSQL is tried;
//! the in-process worker is tried on both in `watches.rs`.

use crate::caregiver_api::shared_perception;
use crate::common;
use mars_storage::jobs::NewJob;
use mars_storage::watches::NewWatchRow;
use mars_wire::Actor;
use mars_wire::WatchKind;
use std::process::{Child, Command};
use std::time::{Duration, Instant};

const FRAMES: usize = 60;

/// Where a worker's log goes: quoted when the test fails.
fn log_of(name: &str) -> std::path::PathBuf {
    std::env::temp_dir().join(format!("mars-worker-{name}-{}.log", std::process::id()))
}

/// The last lines of both workers' logs.
fn logs() -> String {
    ["a", "b"]
        .iter()
        .map(|n| {
            let text = std::fs::read_to_string(log_of(n)).unwrap_or_default();
            let lines: Vec<&str> = text.lines().collect();
            let tail = lines[lines.len().saturating_sub(20)..].join("\n");
            format!("--- worker {n} ---\n{tail}")
        })
        .collect::<Vec<_>>()
        .join("\n")
}

fn worker(url: &str, name: &str) -> Child {
    let log = std::fs::File::create(log_of(name)).expect("worker log");
    Command::new(env!("CARGO_BIN_EXE_mars"))
        .args([
            "worker",
            "--database",
            url,
            "--name",
            name,
            "--lease-s",
            "2",
        ])
        .env("MARS_MODELS_DIR", common::models_dir())
        .env("RUST_LOG", "info")
        .stdout(std::process::Stdio::null())
        .stderr(log)
        .spawn()
        .expect("mars worker starts")
}

async fn until(store: &mars_storage::Store, done: i64, within: Duration) {
    let start = Instant::now();
    loop {
        let c = store.jobs().job_counts().await.expect("counts");
        if c.done >= done {
            return;
        }
        assert!(
            start.elapsed() < within,
            "{c:?} after {within:?}\n{}",
            logs()
        );
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
}

#[tokio::test]
async fn two_worker_processes_analyse_every_queued_frame_once_and_one_killed_loses_none() {
    if shared_perception().is_none() {
        return;
    }
    for (name, url, store) in mars_storage::testing::stores_with_urls().await {
        if name != "postgres" {
            continue;
        }
        let person = image::open("/usr/share/darknet/data/person.jpg")
            .expect("darknet's person.jpg (scripts/test.sh installs it)")
            .resize_exact(320, 240, image::imageops::FilterType::Triangle)
            .to_rgb8();
        let mut jpeg = Vec::new();
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, 85)
            .encode_image(&person)
            .expect("jpeg");
        let photo = store
            .photos()
            .put_photo(&jpeg, "image/jpeg", 320, 240)
            .await
            .expect("photo");
        let room = store
            .rooms()
            .create_room("hall", &Actor::from("test"))
            .await
            .expect("room");
        let now = mars_storage::now_ms();
        let signature = vec![0u8; mars_core::watch::Signature::LEN];
        for i in 0..FRAMES {
            let w = store
                .watches()
                .add_watch(
                    &NewWatchRow {
                        room_id: room.id,
                        kind: WatchKind::Camera,
                        url: Some(format!("http://camera-{i}.invalid/snapshot.jpg")),
                        username: None,
                        sealed_secret: None,
                        robot_id: None,
                        viewpoint: None,
                        every_s: 3600,
                        night_every_s: None,
                        night_hours: None,
                    },
                    &Actor::from("test"),
                )
                .await
                .expect("watch");
            store
                .jobs()
                .enqueue_job(
                    &NewJob {
                        watch_id: w.id,
                        photo_hash: &photo.hash,
                        frame: r#"{"depth":null,"view":null,"robot_profile":null}"#,
                        max_attempts: 3,
                        signature: &signature,
                        frame_hash: &photo.hash,
                    },
                    now,
                    now + 3_600_000,
                    "queued",
                )
                .await
                .expect("job");
        }
        let mut a = worker(&url, "a");
        let mut b = worker(&url, "b");
        until(&store, 20, Duration::from_secs(180)).await;
        // Killed at once (SIGKILL) while it holds a job.
        let start = Instant::now();
        loop {
            let (held,): (i64,) = sqlx::query_as(
                "SELECT COUNT(*) FROM analysis_jobs WHERE status = 'leased' AND worker LIKE 'a-%'",
            )
            .fetch_one(store.pool())
            .await
            .expect("count");
            if held > 0 {
                break;
            }
            assert!(
                start.elapsed() < Duration::from_secs(60),
                "{name}: worker a holds no job"
            );
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        a.kill().expect("kill a");
        a.wait().expect("a ended");
        until(&store, FRAMES as i64, Duration::from_secs(600)).await;
        b.kill().expect("kill b");
        b.wait().expect("b ended");

        let c = store.jobs().job_counts().await.expect("counts");
        assert_eq!(
            (c.done, c.queued, c.leased, c.failed),
            (FRAMES as i64, 0, 0, 0),
            "{name}: {c:?}"
        );
        let done = store.jobs().done_jobs().await.expect("jobs");
        let analyses: std::collections::BTreeSet<i64> = done.iter().map(|j| j.1).collect();
        assert_eq!(analyses.len(), FRAMES, "{name}: one analysis per job");
        let (stored,): (i64,) =
            sqlx::query_as("SELECT COUNT(*) FROM analyses WHERE created_by LIKE 'watch:%'")
                .fetch_one(store.pool())
                .await
                .expect("count");
        assert_eq!(stored, FRAMES as i64, "{name}: no analysis stored twice");
        let workers: std::collections::BTreeSet<&str> = done
            .iter()
            .map(|j| j.2.split('-').next().unwrap_or(""))
            .collect();
        assert!(
            workers.contains("a") && workers.contains("b"),
            "{name}: both worked: {workers:?}"
        );
        let (retried,): (i64,) =
            sqlx::query_as("SELECT COUNT(*) FROM analysis_jobs WHERE attempts > 1")
                .fetch_one(store.pool())
                .await
                .expect("count");
        assert!(
            retried >= 1,
            "{name}: the job the killed worker held was taken again"
        );
    }
}
