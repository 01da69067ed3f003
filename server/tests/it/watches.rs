//! Watches on SQLite and PostgreSQL, with the perception models: a camera
//! watch on a real HTTP snapshot server on loopback (basic authentication,
//! its secret sealed), frames that do not change skipping the models, a
//! person on the floor followed across frames until seen up again, looks
//! that fail in a row raising a warning; a robot watch through the
//! simulated robot (`mars-sim`, in-process) with its `observe` commands and its
//! question to the person; and a done plan whose alert resolves only when a
//! new frame shows the hazard gone.

use crate::caregiver_api::{Client, PASSWORD, shared_perception};
use crate::common;
use axum::http::StatusCode;
use mars_server::alerting::sealed::SecretKey;
use mars_server::http::router;
use mars_server::state::{AppState, Settings};
use mars_server::watching::Watcher;
use mars_server::watching::worker::Worker;
use mars_storage::Store;
use mars_storage::users::Role;
use mars_wire::Actor;
use serde_json::{Value, json};
use std::collections::HashMap;
use std::sync::{Arc, Mutex};

const CAMERA_USER: &str = "viewer";
const CAMERA_PASSWORD: &str = "a camera password for tests";

/// A snapshot server on loopback: each path serves the bytes set for it,
/// to requests with the camera's basic authentication only; 503 while
/// `down`.
struct Camera {
    base: String,
    frames: Arc<Mutex<HashMap<String, Vec<u8>>>>,
    down: Arc<std::sync::atomic::AtomicBool>,
    task: tokio::task::JoinHandle<()>,
}

impl Camera {
    async fn start() -> Camera {
        use base64::Engine;
        let frames: Arc<Mutex<HashMap<String, Vec<u8>>>> = Arc::default();
        let down: Arc<std::sync::atomic::AtomicBool> = Arc::default();
        let (f, d) = (frames.clone(), down.clone());
        let expected = format!(
            "Basic {}",
            base64::engine::general_purpose::STANDARD
                .encode(format!("{CAMERA_USER}:{CAMERA_PASSWORD}"))
        );
        let app = axum::Router::new().fallback(
            move |uri: axum::http::Uri, headers: axum::http::HeaderMap| {
                let (f, d, expected) = (f.clone(), d.clone(), expected.clone());
                async move {
                    use axum::response::IntoResponse;
                    if d.load(std::sync::atomic::Ordering::SeqCst) {
                        return StatusCode::SERVICE_UNAVAILABLE.into_response();
                    }
                    let auth = headers
                        .get(axum::http::header::AUTHORIZATION)
                        .and_then(|v| v.to_str().ok());
                    if auth != Some(expected.as_str()) {
                        return StatusCode::UNAUTHORIZED.into_response();
                    }
                    match f.lock().expect("lock").get(uri.path()) {
                        Some(b) => ([("content-type", "image/jpeg")], b.clone()).into_response(),
                        None => StatusCode::NOT_FOUND.into_response(),
                    }
                }
            },
        );
        let l = tokio::net::TcpListener::bind("127.0.0.1:0")
            .await
            .expect("bind");
        let base = format!("http://{}", l.local_addr().expect("addr"));
        let task = tokio::spawn(async move {
            let _ = axum::serve(l, app).await;
        });
        Camera {
            base,
            frames,
            down,
            task,
        }
    }

    fn show(&self, path: &str, jpeg: &[u8]) {
        self.frames
            .lock()
            .expect("lock")
            .insert(path.to_owned(), jpeg.to_vec());
    }
}

impl Drop for Camera {
    fn drop(&mut self) {
        self.task.abort();
    }
}

fn darknet(name: &str) -> image::RgbImage {
    let path = format!("/usr/share/darknet/data/{name}");
    image::open(&path)
        .unwrap_or_else(|e| panic!("{path} (Debian's darknet, installed by scripts/test.sh): {e}"))
        .to_rgb8()
}

/// A labelled shared photo (`set/name`); `None` after saying the shared
/// part is skipped, when the labelled photos are not here.
fn shared(set: &str, name: &str) -> Option<image::RgbImage> {
    let bytes = crate::skip::shared_file(set, name)?;
    Some(
        image::load_from_memory(&bytes)
            .unwrap_or_else(|e| panic!("{set}/{name}: {e}"))
            .to_rgb8(),
    )
}

fn jpeg(img: &image::RgbImage, quality: u8) -> Vec<u8> {
    let mut out = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, quality)
        .encode_image(img)
        .expect("encodes");
    out
}

/// A room with no one, a person lying on the floor, the same person up.
struct Frames {
    what: &'static str,
    empty: image::RgbImage,
    fallen: image::RgbImage,
    up: image::RgbImage,
}

/// The frame sets: darknet's photos (always here: a person turned a
/// quarter lies on the floor for the models), and the labelled shared
/// photos when the development data is present.
fn frame_sets() -> Vec<Frames> {
    let person = darknet("person.jpg");
    let mut sets = vec![Frames {
        what: "darknet",
        empty: darknet("horses.jpg"),
        fallen: image::imageops::rotate90(&person),
        up: person,
    }];
    // Without the labelled photos the shared half is skipped (said once,
    // a failure under CI) and darknet's photos run alone.
    if let Some(empty) = shared("hazards-robots", "normal1.jpg") {
        sets.push(Frames {
            what: "shared (an empty corridor; a woman fallen at the top of the stairs; a toddler standing)",
            empty,
            fallen: shared("household", "298.jpg").expect("the set is there"),
            up: shared("household", "118.jpg").expect("the set is there"),
        });
    }
    sets
}

/// Per backend: a store with carol, the state with perception and a
/// sealing key, its router, carol signed in.
async fn worlds() -> Vec<(String, Store, AppState, axum::Router, Client)> {
    let Some(shared) = shared_perception() else {
        return Vec::new();
    };
    let mut out = Vec::new();
    for (name, store) in common::stores().await {
        store
            .users()
            .create_user("carol", PASSWORD, &[Role::Caregiver], &Actor::from("test"))
            .await
            .expect("carol");
        let state = AppState::with_analyzer(store.clone(), Settings::default(), shared.clone())
            .with_secrets(SecretKey::from_bytes([7; 32]));
        let app = router(state.clone());
        let carol = Client::login(&app, "carol", PASSWORD).await;
        out.push((name, store, state, app, carol));
    }
    out
}

async fn room(c: &Client, name: &str) -> i64 {
    let r = c.post("/api/v1/rooms", json!({ "name": name })).await;
    assert_eq!(r.status, StatusCode::CREATED, "{}", r.json);
    r.json["id"].as_i64().expect("id")
}

async fn watch(c: &Client, id: i64) -> Value {
    let all = c.get("/api/v1/watches").await;
    assert_eq!(all.status, StatusCode::OK, "{}", all.json);
    all.json
        .as_array()
        .expect("list")
        .iter()
        .find(|w| w["id"] == id)
        .cloned()
        .unwrap_or_else(|| panic!("watch {id} in {}", all.json))
}

/// Asks the watch to look now, lets the watcher take the look and the
/// worker analyse what it queued.
async fn look(c: &Client, w: &Watcher, worker: &Worker, id: i64) -> Value {
    let r = c
        .post(&format!("/api/v1/watches/{id}/look"), json!({}))
        .await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.json);
    assert_eq!(w.tick().await.expect("tick"), 1, "one look taken");
    worker.drain().await.expect("jobs");
    watch(c, id).await
}

/// The seconds of `on the floor for 12 s (2 frames)`.
fn seconds_of(watched: &str) -> u64 {
    watched
        .split_whitespace()
        .nth(4)
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("seconds in {watched:?}"))
}

async fn alerts_of(c: &Client, key: &str) -> Vec<Value> {
    let r = c.get("/api/v1/alerts").await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.json);
    r.json
        .as_array()
        .expect("alerts")
        .iter()
        .filter(|a| a["key"] == key)
        .cloned()
        .collect()
}

#[tokio::test]
async fn a_camera_watch_skips_unchanged_frames_and_follows_a_fall_until_the_person_is_up() {
    for (name, store, state, _app, carol) in worlds().await {
        let camera = Camera::start().await;
        let watcher = Watcher::new(state.clone());
        let worker = Worker::new(state.clone(), "test");
        for frames in frame_sets() {
            let what = format!("{name}, {}", frames.what);
            let hall = room(&carol, &format!("hall {}", frames.what)).await;
            let path = format!("/hall-{hall}.jpg");
            camera.show(&path, &jpeg(&frames.empty, 90));
            let made = carol
                .post(
                    &format!("/api/v1/rooms/{hall}/watches"),
                    json!({
                        "kind": "camera", "url": format!("{}{path}", camera.base),
                        "username": CAMERA_USER, "secret": CAMERA_PASSWORD, "every_s": 60
                    }),
                )
                .await;
            assert_eq!(made.status, StatusCode::CREATED, "{what}: {}", made.json);
            assert_eq!(made.json["has_secret"], true);
            assert!(
                !made.json.to_string().contains(CAMERA_PASSWORD),
                "{what}: the secret is never shown: {}",
                made.json
            );
            let id = made.json["id"].as_i64().expect("id");
            // Kept sealed: the database holds no trace of it.
            let sealed = store
                .watches()
                .watch_memory(id)
                .await
                .expect("memory")
                .sealed_secret;
            let sealed = sealed.expect("a sealed secret");
            assert!(
                !String::from_utf8_lossy(&sealed).contains(CAMERA_PASSWORD),
                "{what}"
            );

            // Due at once: the empty room is queued and analysed.
            assert_eq!(watcher.tick().await.expect("tick"), 1, "{what}");
            assert_eq!(worker.drain().await.expect("jobs"), 1, "{what}");
            let w = watch(&carol, id).await;
            assert_eq!(
                (w["frames"].as_u64(), w["analysed"].as_u64()),
                (Some(1), Some(1)),
                "{what}: {w}"
            );
            assert_eq!(w["failures"], 0, "{what}: {w}");
            let first = w["last_analysis_id"].as_i64().expect("analysis");
            // Its next look is on the schedule.
            assert_eq!(
                w["next_run_ms"].as_i64().expect("next") - w["last_run_ms"].as_i64().expect("last"),
                60_000,
                "{what}: {w}"
            );
            assert_eq!(
                watcher.tick().await.expect("tick"),
                0,
                "{what}: not due again yet"
            );

            // The same room, encoded anew (other bytes): unchanged, no model ran.
            camera.show(&path, &jpeg(&frames.empty, 70));
            let w = look(&carol, &watcher, &worker, id).await;
            assert_eq!(
                (w["frames"].as_u64(), w["unchanged"].as_u64()),
                (Some(2), Some(1)),
                "{what}: {w}"
            );
            assert_eq!(w["last_analysis_id"], first, "{what}: no new analysis");
            assert!(
                w["last_result"]
                    .as_str()
                    .expect("result")
                    .contains("no model ran"),
                "{what}: {w}"
            );

            // A person on the floor: one critical alert at once.
            camera.show(&path, &jpeg(&frames.fallen, 90));
            let w = look(&carol, &watcher, &worker, id).await;
            assert_eq!(w["analysed"], 2, "{what}: {w}");
            let key = format!("room:{hall}/people");
            let open = alerts_of(&carol, &key).await;
            assert_eq!(open.len(), 1, "{what}: {open:?}");
            assert_eq!(open[0]["level"], "critical", "{what}: {}", open[0]);
            assert_eq!(open[0]["state"], "open");
            let watched = open[0]["watched"].as_str().expect("watched").to_owned();
            assert!(
                watched.starts_with("on the floor for 0 s (1 frame)"),
                "{what}: {watched}"
            );

            // The same fall a second later, encoded anew: unchanged, the
            // duration grows on the one alert.
            tokio::time::sleep(std::time::Duration::from_millis(1100)).await;
            camera.show(&path, &jpeg(&frames.fallen, 75));
            let w = look(&carol, &watcher, &worker, id).await;
            assert_eq!(w["unchanged"], 2, "{what}: {w}");
            let open = alerts_of(&carol, &key).await;
            assert_eq!(open.len(), 1, "{what}: one alert: {open:?}");
            let watched = open[0]["watched"].as_str().expect("watched");
            assert!(watched.ends_with("s (2 frames)"), "{what}: {watched}");
            assert!(
                seconds_of(watched) >= 1,
                "{what}: the duration grows: {watched}"
            );
            assert!(
                open[0]["last_seen_ms"].as_i64() > open[0]["at_ms"].as_i64(),
                "{what}: {}",
                open[0]
            );
            let detail = carol
                .get(&format!("/api/v1/alerts/{}", open[0]["id"]))
                .await;
            assert!(detail.json.to_string().contains(watched), "{what}");

            // Seen up again: resolved, with that frame.
            camera.show(&path, &jpeg(&frames.up, 90));
            let w = look(&carol, &watcher, &worker, id).await;
            let up = w["last_analysis_id"].as_i64().expect("analysis");
            let done = alerts_of(&carol, &key).await;
            assert_eq!(done.len(), 1, "{what}: {done:?}");
            assert_eq!(done[0]["state"], "resolved", "{what}: {}", done[0]);
            let r = &done[0]["resolved"];
            assert_eq!(r["by"], format!("watch:{id}"), "{what}: {r}");
            assert_eq!(r["analysis_id"], up, "{what}: {r}");
            assert!(
                r["reason"]
                    .as_str()
                    .expect("reason")
                    .starts_with("seen up again (standing)"),
                "{what}: {r}"
            );
            assert_eq!(w["analysed"], 3, "{what}: {w}");
            assert!(
                w.get("person").is_none() || w["person"].is_null(),
                "{what}: {w}"
            );

            // The camera goes down: each look says so; the third in a row warns.
            camera.down.store(true, std::sync::atomic::Ordering::SeqCst);
            for n in 1..=3 {
                let w = look(&carol, &watcher, &worker, id).await;
                assert_eq!(w["failures"], n, "{what}: {w}");
                assert!(
                    w["last_result"].as_str().expect("result").contains("503"),
                    "{what}: {w}"
                );
            }
            let failing = alerts_of(&carol, &format!("watch:{id}/failing")).await;
            assert_eq!(failing.len(), 1, "{what}: {failing:?}");
            assert_eq!(failing[0]["level"], "warning");
            // Back up: the look works and the warning resolves.
            camera
                .down
                .store(false, std::sync::atomic::Ordering::SeqCst);
            let w = look(&carol, &watcher, &worker, id).await;
            assert_eq!(w["failures"], 0, "{what}: {w}");
            let failing = alerts_of(&carol, &format!("watch:{id}/failing")).await;
            assert_eq!(failing[0]["state"], "resolved", "{what}: {failing:?}");

            // A snapshot that is not an image: the look fails and says why.
            camera.show(&path, b"<html>camera offline</html>");
            let w = look(&carol, &watcher, &worker, id).await;
            assert_eq!(w["failures"], 1, "{what}: {w}");
            assert!(
                w["last_result"]
                    .as_str()
                    .expect("result")
                    .contains("not a JPEG, PNG or WebP image"),
                "{what}: {w}"
            );

            // Ended: no more looks.
            let r = carol
                .post(&format!("/api/v1/watches/{id}/remove"), json!({}))
                .await;
            assert_eq!(r.status, StatusCode::NO_CONTENT, "{what}");
            let r = carol
                .post(&format!("/api/v1/watches/{id}/look"), json!({}))
                .await;
            assert_eq!(r.status, StatusCode::NOT_FOUND, "{what}");
        }
    }
}

#[tokio::test]
async fn a_camera_watch_refuses_what_it_cannot_use() {
    for (name, _store, _state, _app, carol) in worlds().await {
        let hall = room(&carol, "hall").await;
        let at = format!("/api/v1/rooms/{hall}/watches");
        for (body, says) in [
            (
                json!({"kind": "camera", "url": "ftp://cam/x.jpg", "every_s": 60}),
                "http or https",
            ),
            (
                json!({"kind": "camera", "url": "http://u:p@cam/x.jpg", "every_s": 60}),
                "own fields",
            ),
            (
                json!({"kind": "camera", "url": "http://cam/x.jpg", "every_s": 5}),
                "10 s to 86400 s",
            ),
            (
                json!({"kind": "camera", "url": "http://cam/x.jpg", "every_s": 60, "night_every_s": 600}),
                "go together",
            ),
            (
                json!({"kind": "camera", "url": "http://cam/x.jpg", "every_s": 60, "night_every_s": 600, "night_hours": "late"}),
                "HH:MM",
            ),
            (
                json!({"kind": "camera", "every_s": 60}),
                "needs the snapshot's url",
            ),
            (
                json!({"kind": "robot", "robot_id": 999, "viewpoint": {"x_m": 0, "y_m": 0, "z_m": 1, "yaw_rad": 0, "pitch_rad": 0.3}, "every_s": 60}),
                "robot 999 not found",
            ),
        ] {
            let r = carol.post(&at, body.clone()).await;
            assert!(
                r.status == StatusCode::UNPROCESSABLE_ENTITY || r.status == StatusCode::NOT_FOUND,
                "{name}: {body}: {} {}",
                r.status,
                r.json
            );
            assert!(
                r.json["error"].as_str().expect("error").contains(says),
                "{name}: {body}: {}",
                r.json
            );
        }
        let r = carol
            .post(
                "/api/v1/rooms/999/watches",
                json!({"kind": "camera", "url": "http://cam/x.jpg", "every_s": 60}),
            )
            .await;
        assert_eq!(r.status, StatusCode::NOT_FOUND, "{name}: {}", r.json);
    }
}

/// Serves `app` on loopback; its base URL.
async fn serve(app: axum::Router) -> (String, tokio::task::JoinHandle<()>) {
    let l = tokio::net::TcpListener::bind("127.0.0.1:0")
        .await
        .expect("bind");
    let base = format!("http://{}", l.local_addr().expect("addr"));
    let task = tokio::spawn(async move {
        let _ = axum::serve(
            l,
            app.into_make_service_with_connect_info::<std::net::SocketAddr>(),
        )
        .await;
    });
    (base, task)
}

/// Runs the simulated robot until it has polled twice with nothing to do.
async fn run_robot(
    base: &str,
    token: &str,
    frames: &std::path::Path,
    answer: Option<&str>,
) -> String {
    let mut args: Vec<String> = [
        "--server",
        base,
        "--token",
        token,
        "--idle-polls",
        "2",
        "--wait-s",
        "1",
        "--frames",
    ]
    .map(str::to_owned)
    .into();
    args.push(frames.display().to_string());
    if let Some(a) = answer {
        args.extend(["--answer".to_owned(), a.to_owned()]);
    }
    tokio::task::spawn_blocking(move || {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        crate::common::sim(&args)
    })
    .await
    .expect("join")
    .unwrap_or_else(|e| panic!("the simulated robot failed: {e}"))
}

fn ntfy_to(names: &[&str]) -> mars_server::alerting::channels::AlertsConfig {
    use mars_server::alerting::channels::{AlertsConfig, ChannelConfig, ContactConfig};
    AlertsConfig {
        escalate_after_s: Some(3600),
        channels: vec![ChannelConfig {
            name: "phones".into(),
            kind: mars_wire::ChannelKind::Ntfy,
            url: "http://127.0.0.1:9/mars".into(),
            ..crate::alerts::channel_base()
        }],
        contacts: names
            .iter()
            .map(|n| ContactConfig {
                name: (*n).into(),
                channels: vec!["phones".into()],
                min_level: None,
                quiet_hours: None,
                from_page: false,
            })
            .collect(),
        ..AlertsConfig::default()
    }
}

#[tokio::test]
async fn a_robot_watch_sends_the_simulated_robot_to_look_and_asks_the_person_on_the_floor() {
    let frames = std::env::temp_dir().join(format!("mars-watch-frame-{}.jpg", std::process::id()));
    std::fs::write(
        &frames,
        jpeg(&image::imageops::rotate90(&darknet("person.jpg")), 90),
    )
    .expect("frame");
    for (name, store, state, _app, _carol) in worlds().await {
        let d = mars_server::alerting::Dispatcher::new(
            store.clone(),
            mars_server::alerting::channels::check(&ntfy_to(&["anna", "ben"]), |_| None),
        );
        let state = state.with_alerting(d);
        let app = router(state.clone());
        let (base, server) = serve(app.clone()).await;
        let carol = Client::login(&app, "carol", PASSWORD).await;
        let watcher = Watcher::new(state.clone());
        let worker = Worker::new(state.clone(), "test");
        let (robot, token) = store.robots().register_robot("rover").await.expect("robot");
        let token = token.expose().to_owned();
        let viewpoint =
            json!({"x_m": 1.0, "y_m": 0.5, "z_m": 1.0, "yaw_rad": 0.0, "pitch_rad": 0.35});
        let hall = room(&carol, "hall").await;
        let made = carol
            .post(
                &format!("/api/v1/rooms/{hall}/watches"),
                json!({"kind": "robot", "robot_id": robot.0, "viewpoint": viewpoint, "every_s": 30}),
            )
            .await;
        assert_eq!(made.status, StatusCode::CREATED, "{name}: {}", made.json);
        let id = made.json["id"].as_i64().expect("id");

        // On schedule: one observe command, the next look 30 s on.
        assert_eq!(watcher.tick().await.expect("tick"), 1);
        let w = watch(&carol, id).await;
        assert!(
            w["last_result"]
                .as_str()
                .expect("r")
                .starts_with("sent rover to look"),
            "{name}: {w}"
        );
        assert_eq!(
            w["next_run_ms"].as_i64().expect("n") - w["last_run_ms"].as_i64().expect("l"),
            30_000
        );
        assert_eq!(
            watcher.tick().await.expect("tick"),
            0,
            "{name}: not due yet"
        );
        // Asked again before the robot did it: no second command, and it says so.
        let w = look(&carol, &watcher, &worker, id).await;
        assert_eq!(w["failures"], 1, "{name}: {w}");
        assert!(
            w["last_result"]
                .as_str()
                .expect("r")
                .contains("has not done the last observe command"),
            "{name}: {w}"
        );
        let audit = store.audit_log().await.expect("audit");
        assert!(
            audit.iter().any(|e| e.action == "watch.add"
                && e.detail.contains("route to the viewpoint approved")
                && e.actor.to_string().starts_with("user:")),
            "{name}: the route's approval is audited"
        );

        // The robot looks: a person lying on the floor. It asks them; nobody answers.
        let said = run_robot(&base, &token, &frames, None).await;
        assert!(said.contains("looked at room"), "{name}: {said}");
        assert!(
            said.contains("queued for analysis as job"),
            "{name}: {said}"
        );
        // The frame is analysed (a critical fall): the robot is sent to ask.
        assert_eq!(worker.drain().await.expect("jobs"), 1, "{name}");
        let said = run_robot(&base, &token, &frames, None).await;
        assert!(said.contains("asked: Are you all right?"), "{name}: {said}");
        let key = format!("room:{hall}/people");
        let a = alerts_of(&carol, &key).await;
        assert_eq!(a.len(), 1, "{name}: {a:?}");
        assert_eq!(
            (a[0]["level"].as_str(), a[0]["state"].as_str()),
            (Some("critical"), Some("open")),
            "{name}: {}",
            a[0]
        );
        assert_eq!(
            a[0]["climbed"], 1,
            "{name}: no answer climbs the ladder: {}",
            a[0]
        );
        let detail = carol.get(&format!("/api/v1/alerts/{}", a[0]["id"])).await;
        let events = detail.json["events"].to_string();
        assert!(
            events.contains("no answer to rover's question"),
            "{name}: {events}"
        );
        let told: Vec<&str> = detail.json["deliveries"]
            .as_array()
            .expect("deliveries")
            .iter()
            .filter_map(|d| d["contact"].as_str())
            .collect();
        assert!(
            told.contains(&"ben"),
            "{name}: the next contact is told at once: {told:?}"
        );
        let w = watch(&carol, id).await;
        assert_eq!(
            (w["analysed"].as_u64(), w["failures"].as_u64()),
            (Some(1), Some(0)),
            "{name}: {w}"
        );

        // A stopped robot gets no watch commands.
        store
            .robots()
            .emergency_stop(
                mars_storage::robots::RobotId(robot.0),
                &Actor::user("carol"),
            )
            .await
            .expect("stop");
        let w = look(&carol, &watcher, &worker, id).await;
        assert!(
            w["last_result"]
                .as_str()
                .expect("r")
                .contains("emergency stop"),
            "{name}: {w}"
        );
        let queued: i64 = store
            .robots()
            .list(30_000)
            .await
            .expect("robots")
            .iter()
            .find(|r| r.id == robot.0)
            .map(|r| r.queued)
            .expect("rover");
        assert_eq!(queued, 0, "{name}: nothing queued while stopped");
        store
            .robots()
            .resume_robot(
                mars_storage::robots::RobotId(robot.0),
                &Actor::user("carol"),
            )
            .await
            .expect("resume");

        // Another room; this time the person answers: acknowledged in their name, audited.
        let bedroom = room(&carol, "bedroom").await;
        let made = carol
            .post(
                &format!("/api/v1/rooms/{bedroom}/watches"),
                json!({"kind": "robot", "robot_id": robot.0, "viewpoint": viewpoint, "every_s": 30}),
            )
            .await;
        let second = made.json["id"].as_i64().expect("id");
        let r = carol
            .post(&format!("/api/v1/watches/{id}/remove"), json!({}))
            .await;
        assert_eq!(r.status, StatusCode::NO_CONTENT);
        assert_eq!(watcher.tick().await.expect("tick"), 1);
        run_robot(&base, &token, &frames, Some("yes")).await;
        assert_eq!(worker.drain().await.expect("jobs"), 1, "{name}");
        let said = run_robot(&base, &token, &frames, Some("yes")).await;
        assert!(said.contains("asked: Are you all right?"), "{name}: {said}");
        let a = alerts_of(&carol, &format!("room:{bedroom}/people")).await;
        assert_eq!(a.len(), 1, "{name}: {a:?}");
        assert_eq!(a[0]["state"], "acknowledged", "{name}: {}", a[0]);
        assert_eq!(
            a[0]["acknowledged"]["by"], "person:rover",
            "{name}: {}",
            a[0]
        );
        assert!(
            a[0]["acknowledged"]["note"]
                .as_str()
                .expect("note")
                .contains("\"yes\""),
            "{name}: {}",
            a[0]
        );
        assert_eq!(a[0]["climbed"].as_u64().unwrap_or(0), 0, "{name}");
        let audit = store.audit_log().await.expect("audit");
        assert!(
            audit.iter().any(|e| e.actor.to_string() == "person:rover"
                && e.subject.to_string() == format!("alert:{}", a[0]["id"])),
            "{name}: the person's answer is audited"
        );
        assert!(watch(&carol, second).await["analysed"] == 1);
        server.abort();
    }
}

/// The plan of `analysis` approved for `robot`, and every command of it
/// run and acked as done.
async fn run_plan(store: &Store, analysis: i64, robot: mars_storage::robots::RobotId) {
    let plan = format!("plan-{analysis}");
    mars_server::service::plans::approve_for(
        store,
        &plan,
        robot,
        None,
        &Actor::user("carol"),
        3,
        None,
    )
    .await
    .expect("approve");
    while let Some(l) = store.queue().lease(robot, 30_000).await.expect("lease") {
        store
            .queue()
            .ack(
                robot,
                l.id,
                &l.lease_token,
                &mars_storage::queue::Outcome::Succeeded,
            )
            .await
            .expect("ack");
    }
}

#[tokio::test]
async fn a_done_plan_resolves_its_alert_only_when_a_new_frame_shows_the_hazard_gone() {
    let cars = darknet("dog.jpg");
    for (name, store, state, _app, carol) in worlds().await {
        let camera = Camera::start().await;
        let watcher = Watcher::new(state.clone());
        let worker = Worker::new(state.clone(), "test");
        let (robot, _) = store.robots().register_robot("rover").await.expect("robot");
        for (room_name, after, gone) in [
            (
                "yard, still there",
                image::imageops::flip_horizontal(&cars),
                false,
            ),
            ("drive, gone", darknet("horses.jpg"), true),
        ] {
            let what = format!("{name}, {room_name}");
            let place = room(&carol, room_name).await;
            let path = format!("/cam-{place}.jpg");
            camera.show(&path, &jpeg(&cars, 90));
            let made = carol
                .post(
                    &format!("/api/v1/rooms/{place}/watches"),
                    json!({"kind": "camera", "url": format!("{}{path}", camera.base),
                           "username": CAMERA_USER, "secret": CAMERA_PASSWORD, "every_s": 600}),
                )
                .await;
            assert_eq!(made.status, StatusCode::CREATED, "{what}: {}", made.json);
            let id = made.json["id"].as_i64().expect("id");
            assert_eq!(watcher.tick().await.expect("tick"), 1);
            worker.drain().await.expect("jobs");
            let w = watch(&carol, id).await;
            let first = w["last_analysis_id"].as_i64().expect("analysis");
            let key = format!("room:{place}/other");
            let a = alerts_of(&carol, &key).await;
            assert_eq!(a.len(), 1, "{what}: the cars are a High risk: {a:?}");

            // The plan answering it is done: the watch looks again at once.
            run_plan(&store, first, robot).await;
            let settled = mars_server::alerting::settle_answered(&store)
                .await
                .expect("settle");
            assert_eq!(settled.verifying.len(), 1, "{what}: {settled:?}");
            assert!(
                settled.resolved.is_empty(),
                "{what}: not resolved by the plan alone"
            );
            assert_eq!(alerts_of(&carol, &key).await[0]["state"], "open", "{what}");
            camera.show(&path, &jpeg(&after, 90));
            assert_eq!(
                watcher.tick().await.expect("tick"),
                1,
                "{what}: looked at once"
            );
            worker.drain().await.expect("jobs");
            let w = watch(&carol, id).await;
            let later = w["last_analysis_id"].as_i64().expect("analysis");
            assert_ne!(later, first, "{what}: a new analysis");
            let a = alerts_of(&carol, &key).await;
            let detail = carol.get(&format!("/api/v1/alerts/{}", a[0]["id"])).await;
            let events = detail.json["events"].to_string();
            assert!(
                events.contains("is done: it resolves when a new frame"),
                "{what}: {events}"
            );
            if gone {
                assert_eq!(a[0]["state"], "resolved", "{what}: {}", a[0]);
                let r = &a[0]["resolved"];
                assert_eq!(r["analysis_id"], later, "{what}: {r}");
                assert_eq!(
                    a[0]["first_analysis_id"], first,
                    "{what}: both analyses linked"
                );
                assert!(
                    r["reason"].as_str().expect("reason").starts_with(&format!(
                        "gone after plan-{first} was done: not seen by camera"
                    )),
                    "{what}: {r}"
                );
            } else {
                assert_eq!(a[0]["state"], "open", "{what}: {}", a[0]);
                assert!(
                    events.contains(&format!(
                        "still there after plan-{first} was done: seen by camera"
                    )),
                    "{what}: {events}"
                );
                // Once said, not said again for the same plan.
                let again = mars_server::alerting::settle_answered(&store)
                    .await
                    .expect("settle");
                assert!(again.verifying.is_empty(), "{what}: {again:?}");
            }
        }
    }
}
