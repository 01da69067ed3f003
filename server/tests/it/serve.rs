//! `mars serve` as a real process on a real socket: a robot registered with
//! `mars add-robot` leases over HTTP; a server killed with SIGKILL while a
//! command is leased loses nothing (the next server redelivers it once the
//! lease expires); SIGTERM shuts down cleanly; the same photo gives the
//! same scene, risks and plan through `mars analyze` and through the API of
//! a `mars serve` started with the same perception flags.

use mars_storage::Store;
use mars_storage::queue::CommandStatus;
use mars_wire::Actor;
use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::process::{Child, Command as Process, Stdio};
use std::time::Duration;

pub(crate) fn mars() -> Process {
    Process::new(env!("CARGO_BIN_EXE_mars"))
}

/// Starts `mars serve` on a free port; returns the child and its address.
fn start(db: &str) -> (Child, String) {
    start_with(db, &[])
}

/// A fresh folder for one test and the URL of a SQLite database in it.
/// A `mars serve` child, killed when the test ends, passed or failed (a
/// server left with a flood of work would burn the machine's cores long
/// after).
pub(crate) struct Server(pub(crate) Child);

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

pub(crate) fn temp_db(tag: &str) -> (std::path::PathBuf, String) {
    let dir = std::env::temp_dir().join(format!("mars-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let db = format!("sqlite://{}", dir.join("mars.db").display());
    (dir, db)
}

/// Like [`start`], with more flags for `mars serve`.
pub(crate) fn start_with(db: &str, extra: &[&str]) -> (Child, String) {
    start_env(db, extra, &[])
}

/// Like [`start_with`], with environment variables for the server.
pub(crate) fn start_env(db: &str, extra: &[&str], env: &[(&str, &str)]) -> (Child, String) {
    start_from(mars(), db, extra, env)
}

/// Like [`start_env`], through `command` (the `mars` binary, or a shell
/// that sets limits and runs it with the arguments it is given).
pub(crate) fn start_from(
    mut command: Process,
    db: &str,
    extra: &[&str],
    env: &[(&str, &str)],
) -> (Child, String) {
    // The key that seals channel secrets: given, so that no key file is
    // made beside a database on PostgreSQL (in `data/` of the test's folder).
    let mut child = command
        .env("MARS_SECRET_KEY", "5e".repeat(32))
        .envs(env.iter().copied())
        .args([
            "serve",
            "--database",
            db,
            "--listen",
            "127.0.0.1:0",
            "--lease-s",
            "1",
        ])
        .args(extra)
        .stderr(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .expect("spawn mars serve");
    let mut lines = BufReader::new(child.stderr.take().expect("stderr")).lines();
    let addr = loop {
        let line = lines.next().expect("server output").expect("line");
        if let Some(a) = line.strip_prefix("mars: listening on http://") {
            break a.to_owned();
        }
    };
    // Keep draining stderr so the server never blocks on it.
    std::thread::spawn(move || for _ in lines {});
    (child, addr)
}

/// Registers robot `name` with `mars add-robot`; its id and the token printed once.
pub(crate) fn add_robot(db: &str, name: &str) -> (i64, String) {
    let out = mars()
        .args(["add-robot", name, "--database", db])
        .output()
        .expect("add-robot");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // "robot ID (NAME) token: TOKEN"
    let stdout = String::from_utf8_lossy(&out.stdout);
    let id = stdout
        .split_whitespace()
        .nth(1)
        .and_then(|id| id.parse().ok())
        .expect("robot id printed");
    let token = stdout
        .split("token: ")
        .nth(1)
        .expect("token printed")
        .trim()
        .to_owned();
    (id, token)
}

/// A raw HTTP/1.1 POST; returns the status and the body.
fn post(addr: &str, path: &str, token: &str) -> (u16, String) {
    post_json(addr, path, token, "")
}

/// A raw HTTP/1.1 POST of a JSON body (none when empty).
fn post_json(addr: &str, path: &str, token: &str, body: &str) -> (u16, String) {
    let mut s = TcpStream::connect(addr).expect("connect");
    s.set_read_timeout(Some(Duration::from_secs(10)))
        .expect("timeout");
    let kind = if body.is_empty() {
        ""
    } else {
        "Content-Type: application/json\r\n"
    };
    write!(
        s,
        "POST {path} HTTP/1.1\r\nHost: {addr}\r\nAuthorization: Bearer {token}\r\n{kind}Content-Length: {}\r\nConnection: close\r\n\r\n{body}",
        body.len()
    )
    .expect("write");
    let mut text = String::new();
    s.read_to_string(&mut text).expect("read");
    let status = text
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .expect("status");
    let body = text.split("\r\n\r\n").nth(1).unwrap_or("").to_owned();
    (status, body)
}

#[test]
fn a_leased_command_survives_a_killed_server() {
    let (_, db) = temp_db("serve");
    let (_, token) = add_robot(&db, "r1");
    let rt = tokio::runtime::Runtime::new().expect("runtime");
    rt.block_on(async {
        let store = Store::connect(&db).await.expect("store");
        let robot = store
            .robots()
            .authenticate_robot(&mars_storage::robots::Token::from_presented(&token))
            .await
            .expect("auth")
            .expect("the printed token works");
        store
            .queue()
            .enqueue(
                "plan-1",
                robot,
                &mars_storage::testing::commands(2),
                3,
                &Actor::from("caregiver:1"),
            )
            .await
            .expect("enqueue");
    });

    let (mut server, addr) = start(&db);
    assert_eq!(post(&addr, "/api/v1/robot/lease", "wrong").0, 401);
    let (status, body) = post(&addr, "/api/v1/robot/lease", &token);
    assert_eq!(status, 200, "{body}");
    let first: serde_json::Value = serde_json::from_str(&body).expect("json");
    assert_eq!(first["attempt"], 1);
    // SIGKILL while the command is leased.
    server.kill().expect("kill");
    server.wait().expect("reap");

    std::thread::sleep(Duration::from_millis(1300));
    let (mut server, addr) = start(&db);
    let (status, body) = post(&addr, "/api/v1/robot/lease", &token);
    assert_eq!(status, 200, "{body}");
    let again: serde_json::Value = serde_json::from_str(&body).expect("json");
    assert_eq!(
        (&again["id"], &again["attempt"]),
        (&first["id"], &serde_json::json!(2))
    );

    // SIGTERM: a clean exit.
    let pid = server.id().to_string();
    assert!(
        Process::new("kill")
            .args(["-TERM", &pid])
            .status()
            .expect("kill")
            .success()
    );
    let code = server.wait().expect("wait");
    assert!(code.success(), "{code:?}");
}

#[test]
fn mars_serve_fails_the_command_of_a_robot_that_never_comes_back() {
    let (dir, db) = temp_db("sweep");
    let rt = tokio::runtime::Runtime::new().expect("runtime");
    let store = rt.block_on(Store::connect(&db)).expect("store");
    let (robot, token) = rt
        .block_on(store.robots().register_robot("gone"))
        .expect("robot");
    rt.block_on(store.queue().enqueue(
        "plan-1",
        robot,
        &mars_storage::testing::commands(2),
        1,
        &Actor::from("caregiver:1"),
    ))
    .expect("enqueue");
    let (mut server, addr) = start(&db);
    let (status, body) = post(&addr, "/api/v1/robot/lease", token.expose());
    assert_eq!(status, 200, "{body}");
    let leased: serde_json::Value = serde_json::from_str(&body).expect("json");
    // The robot never polls again; within a few lease lengths the server
    // fails the command and alerts the caregiver itself; the rest waits for
    // the caregiver's choice (retry, skip or cancel the rest).
    let subject = format!("command:{}", leased["id"]);
    let mut alerted = false;
    for _ in 0..50 {
        std::thread::sleep(Duration::from_millis(100));
        let alerts = rt
            .block_on(store.alerts().alert_list(&Default::default()))
            .expect("alerts");
        if alerts.iter().any(|a| a.subject.to_string() == subject) {
            alerted = true;
            break;
        }
    }
    server.kill().expect("kill");
    server.wait().expect("reap");
    assert!(alerted, "no alert for {subject} within 5 s");
    let states = rt
        .block_on(store.queue().plan_status("plan-1"))
        .expect("status");
    assert_eq!(
        states.iter().map(|s| s.1).collect::<Vec<_>>(),
        vec![
            mars_storage::queue::CommandStatus::Failed,
            mars_storage::queue::CommandStatus::Queued
        ]
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// A robot that reports its state and then vanishes shows "connection
/// lost" within the heartbeat limit (2 s here) and a sweep or two, and the
/// caregiver is alerted by the server itself.
#[test]
fn mars_serve_shows_a_robot_that_stops_reporting_as_connection_lost() {
    use mars_storage::robots::Connection;
    let (dir, db) = temp_db("lost");
    let rt = tokio::runtime::Runtime::new().expect("runtime");
    let store = rt.block_on(Store::connect(&db)).expect("store");
    let (robot, token) = rt
        .block_on(store.robots().register_robot("quiet"))
        .expect("robot");
    let (mut server, addr) = start_with(&db, &["--heartbeat-limit-s", "2"]);
    let (status, body) = post_json(
        &addr,
        "/api/v1/robot/state",
        token.expose(),
        r#"{"mode": "idle", "battery_pct": 64}"#,
    );
    assert_eq!(status, 200, "{body}");
    let answer: serde_json::Value = serde_json::from_str(&body).expect("json");
    assert_eq!(answer["report_within_s"], 2, "{body}");
    assert_eq!(answer["out_of_service"], false, "{body}");
    // Bad reports are refused and change nothing.
    let (status, body) = post_json(
        &addr,
        "/api/v1/robot/state",
        token.expose(),
        r#"{"mode": "idle", "battery_pct": 140}"#,
    );
    assert_eq!(status, 422, "{body}");
    let (status, _) = post_json(
        &addr,
        "/api/v1/robot/state",
        "mars_wrong",
        r#"{"mode": "idle"}"#,
    );
    assert_eq!(status, 401);
    let seen = rt.block_on(store.robots().list(2_000)).expect("robots");
    assert_eq!(seen[0].connection, Connection::Online);
    assert_eq!(seen[0].battery_pct, Some(64));
    // Silent from now: lost after 2 s, alerted by the sweeper (every 1 s).
    let started = std::time::Instant::now();
    let subject = format!("robot:{}", robot.0);
    let mut alerted = None;
    while started.elapsed() < Duration::from_secs(6) {
        std::thread::sleep(Duration::from_millis(100));
        let alerts = rt
            .block_on(store.alerts().alert_list(&Default::default()))
            .expect("alerts");
        if let Some(a) = alerts.iter().find(|a| a.subject.to_string() == subject) {
            alerted = Some((started.elapsed(), a.message.clone()));
            break;
        }
    }
    server.kill().expect("kill");
    server.wait().expect("reap");
    let (after, message) = alerted.expect("no connection-lost alert within 6 s");
    assert!(
        after >= Duration::from_millis(1_900),
        "{after:?}: not before the limit"
    );
    assert!(
        message.contains("connection lost, no report for"),
        "{message}"
    );
    let seen = rt.block_on(store.robots().list(2_000)).expect("robots");
    assert_eq!(seen[0].connection, Connection::ConnectionLost);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A stale plan does not run: `mars serve --max-plan-age-s 1`
/// holds a plan approved on a view of the home older than a second when a
/// robot asks for it; the robot gets nothing, the caregiver an alert.
#[test]
fn mars_serve_holds_a_plan_too_old_to_deliver() {
    let (dir, db) = temp_db("stale");
    let rt = tokio::runtime::Runtime::new().expect("runtime");
    let store = rt.block_on(Store::connect(&db)).expect("store");
    let (robot, token) = rt
        .block_on(store.robots().register_robot("r1"))
        .expect("robot");
    let fixture = std::fs::read_to_string(
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../tests/fixtures/doorway-blocked-by-chair.json"),
    )
    .expect("fixture");
    let scene: mars_core::SceneDescription = mars_core::parse_json(&fixture).expect("scene");
    let report = mars_core::analyze(
        &scene,
        &mars_core::UserProfile::default(),
        &mars_core::RobotProfile::default(),
        mars_core::Ablation::default(),
    );
    let plan = rt.block_on(async {
        let plan = mars_storage::testing::draft_plan(&store, &report, None).await;
        mars_server::service::plans::approve_for(
            &store,
            &plan,
            robot,
            None,
            &Actor::from("caregiver:1"),
            3,
            None,
        )
        .await
        .expect("approve");
        plan
    });
    let (mut server, addr) = start_with(&db, &["--max-plan-age-s", "1"]);
    std::thread::sleep(Duration::from_millis(1_100));
    let (status, body) = post(&addr, "/api/v1/robot/lease", token.expose());
    server.kill().expect("kill");
    server.wait().expect("reap");
    assert_eq!(status, 204, "nothing delivered: {body}");
    let p = rt.block_on(store.plans().plan(&plan)).expect("plan");
    assert_eq!(p.status, mars_storage::plans::PlanStatus::Held);
    let alerts = rt
        .block_on(store.alerts().alert_list(&Default::default()))
        .expect("alerts");
    assert!(
        alerts
            .iter()
            .any(|a| a.subject.to_string() == format!("plan:{plan}")
                && a.message.contains("max_plan_age")),
        "{alerts:?}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The simulated robot carries out a real plan end to end; a robot that vanishes
/// mid-command has it redelivered to the next one.
#[test]
fn the_simulated_robot_runs_a_real_plan_and_a_vanished_robot_loses_nothing() {
    let (_, db) = temp_db("sim");
    let (_, token) = add_robot(&db, "r1");
    // The doorway fixture's accepted plan, as commands.
    let fixture = std::fs::read_to_string(
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../tests/fixtures/doorway-blocked-by-chair.json"),
    )
    .expect("fixture");
    let scene: mars_core::SceneDescription = mars_core::parse_json(&fixture).expect("scene");
    let report = mars_core::analyze(
        &scene,
        &mars_core::UserProfile::preset("wheelchair").expect("profile"),
        &mars_core::RobotProfile::default(),
        mars_core::Ablation::default(),
    );
    let plan = &report.proposed().expect("plan").plan;
    let robot_at = scene.robot.expect("robot").position_m;
    let cmds = mars_core::command::commands_from_plan(plan, &scene, robot_at, 0.0);
    let n = cmds.len();
    let rt = tokio::runtime::Runtime::new().expect("runtime");
    let store = rt.block_on(async {
        let store = Store::connect(&db).await.expect("store");
        let robot = store
            .robots()
            .authenticate_robot(&mars_storage::robots::Token::from_presented(&token))
            .await
            .expect("auth")
            .expect("robot");
        store
            .queue()
            .enqueue("doorway", robot, &cmds, 3, &Actor::from("caregiver:1"))
            .await
            .expect("enqueue");
        store
    });
    let (mut server, addr) = start(&db);
    let url = format!("http://{addr}");
    // The first robot vanishes with the first command.
    let log = crate::common::sim(&[
        "--server",
        &url,
        "--token",
        &token,
        "--vanish-after",
        "1",
        "--wait-s",
        "1",
    ])
    .expect("the first robot runs");
    assert!(log.contains("vanishing"), "{log}");
    std::thread::sleep(Duration::from_millis(1300));
    // The next one gets it back (attempt 2) and finishes the plan.
    let log = crate::common::sim(&[
        "--server",
        &url,
        "--token",
        &token,
        "--idle-polls",
        "2",
        "--wait-s",
        "1",
    ])
    .expect("the second robot runs");
    assert!(log.contains("seq 0 of doorway attempt 2"), "{log}");
    assert_eq!(log.matches("-> ack 200").count(), n, "{log}");
    assert!(log.contains("push chair-1"), "{log}");
    let status = rt
        .block_on(store.queue().plan_status("doorway"))
        .expect("status");
    assert!(
        status.iter().all(|(_, s, _)| *s == CommandStatus::Done),
        "{status:?}"
    );
    server.kill().expect("kill");
    let _ = server.wait();
}

/// The models folder, or `None` (said on stderr) when this machine lacks
/// them or the photo; `MARS_REQUIRE_MODELS=1` makes that a failure.
pub(crate) fn models_and(photo: &std::path::Path, fall: bool) -> Option<std::path::PathBuf> {
    let models = crate::common::models_dir();
    let mut needed = vec![models.join("yolov3-tiny.onnx"), photo.to_path_buf()];
    if fall {
        needed.push(models.join(mars_perception::fall::MODEL));
    }
    match needed.iter().find(|p| !p.is_file()) {
        None => Some(models),
        Some(missing) => {
            crate::skip::skip_unless_required(
                "MARS_REQUIRE_MODELS",
                &format!("{} missing", missing.display()),
            );
            None
        }
    }
}

/// A flat floor seen from 1.0 m, pitched 30 degrees down, as a 16-bit PNG in
/// millimetres at the photo's size, and its camera matrix row by row.
fn flat_floor_depth(w: u32, h: u32) -> (Vec<u8>, [f64; 9]) {
    let (f, cx, cy) = (f64::from(w) * 0.9, f64::from(w) / 2.0, f64::from(h) / 2.0);
    let mut png = Vec::new();
    crate::common::flat_floor_depth(w, h, f)
        .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .expect("png");
    (png, [f, 0.0, cx, 0.0, f, cy, 0.0, 0.0, 1.0])
}

/// A caregiver signed in to a running server over real HTTP.
pub(crate) struct Caregiver {
    http: reqwest::blocking::Client,
    pub(crate) base: String,
    pub(crate) cookie: String,
    pub(crate) csrf: String,
}

impl Caregiver {
    fn login(addr: &str, db: &str) -> Self {
        Self::login_from(addr, db, None)
    }

    /// Signs `name` in through `http`: the session cookie and the CSRF token.
    pub(crate) fn sign_in(
        http: &reqwest::blocking::Client,
        addr: &str,
        name: &str,
        password: &str,
    ) -> (String, String) {
        let r = http
            .post(format!("http://{addr}/api/v1/auth/login"))
            .json(&serde_json::json!({"username": name, "password": password}))
            .send()
            .expect("sign-in answered");
        assert_eq!(r.status(), 200);
        let cookie = r
            .headers()
            .get("set-cookie")
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.split(';').next())
            .expect("cookie")
            .to_owned();
        let csrf = r.json::<serde_json::Value>().expect("json")["csrf_token"]
            .as_str()
            .expect("csrf")
            .to_owned();
        (cookie, csrf)
    }

    /// Signs in with a client whose connections come from `local` (an
    /// address of this machine), or from the default address.
    pub(crate) fn login_from(addr: &str, db: &str, local: Option<std::net::IpAddr>) -> Self {
        let out = mars()
            .args(["create-admin", "--database", db, "carol"])
            .env("MARS_ADMIN_PASSWORD", "correct horse battery")
            .output()
            .expect("create-admin");
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let http = reqwest::blocking::Client::builder()
            .timeout(Duration::from_secs(60))
            .local_address(local)
            .build()
            .expect("client");
        let base = format!("http://{addr}/api/v1");
        let (cookie, csrf) = Self::sign_in(&http, addr, "carol", "correct horse battery");
        Caregiver {
            http,
            base,
            cookie,
            csrf,
        }
    }

    pub(crate) fn post(
        &self,
        path: &str,
        body: reqwest::blocking::Body,
        kind: &str,
    ) -> serde_json::Value {
        let r = self
            .http
            .post(format!("{}{path}", self.base))
            .header("cookie", &self.cookie)
            .header("x-csrf-token", &self.csrf)
            .header("content-type", kind)
            .body(body)
            .send()
            .expect("request");
        let status = r.status();
        let json: serde_json::Value = r.json().expect("json");
        assert!(status.is_success(), "{path}: {status} {json}");
        json
    }

    /// Uploads the photo (and depth map) and returns the stored analysis's report.
    fn analyse(&self, photo: &[u8], depth: Option<&(Vec<u8>, [f64; 9])>) -> serde_json::Value {
        let hash = self.post("/photos", photo.to_vec().into(), "image/jpeg")["hash"].clone();
        let mut req = serde_json::json!({ "photo": hash });
        if let Some((png, k)) = depth {
            let d = self.post("/photos", png.clone().into(), "image/png")["hash"].clone();
            req["depth"] = serde_json::json!({ "photo": d, "intrinsics": k });
        }
        self.post("/analyses", req.to_string().into(), "application/json")["report"].clone()
    }
}

#[test]
fn a_photo_gives_the_same_analysis_through_mars_analyze_and_through_the_api() {
    let photo = std::path::Path::new("/usr/share/darknet/data/person.jpg");
    let Some(models) = models_and(photo, true) else {
        return;
    };
    let bytes = std::fs::read(photo).expect("photo");
    let (w, h) = image::image_dimensions(photo).expect("size");
    let depth = flat_floor_depth(w, h);
    let dir = std::env::temp_dir().join(format!("mars-same-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    std::fs::write(dir.join("depth.png"), &depth.0).expect("depth");
    let k = depth.1;
    std::fs::write(
        dir.join("K.txt"),
        format!("{} 0 {}\n0 {} {}\n0 0 1\n", k[0], k[2], k[4], k[5]),
    )
    .expect("K");
    let models = models.display().to_string();
    // A camera unlike the assumed one, so a default slipping in shows.
    let camera = ["--camera-height", "0.9", "--camera-pitch", "25"];
    for fall in [false, true] {
        let mut flags: Vec<&str> = vec!["--models", &models];
        flags.extend(camera);
        if fall {
            flags.push("--fall-detector");
        }
        let db = format!("sqlite://{}", dir.join(format!("fall-{fall}.db")).display());
        let (mut server, addr) = start_with(&db, &flags);
        let carol = Caregiver::login(&addr, &db);
        for with_depth in [false, true] {
            let case = format!("fall detector {fall}, depth {with_depth}");
            let mut cli = mars();
            cli.arg("analyze").arg(photo).args(&flags);
            if with_depth {
                cli.arg("--depth")
                    .arg(dir.join("depth.png"))
                    .arg("--intrinsics")
                    .arg(dir.join("K.txt"));
            }
            let out = cli.output().expect("mars analyze");
            assert!(
                out.status.success(),
                "{case}: {}",
                String::from_utf8_lossy(&out.stderr)
            );
            let local: serde_json::Value = serde_json::from_slice(&out.stdout).expect("report");
            let served = carol.analyse(&bytes, with_depth.then_some(&depth));
            for part in ["scene", "risks", "iterations", "outcome", "alerts"] {
                assert_eq!(local[part], served[part], "{case}: {part} differs");
            }
            let labels: Vec<&str> = local["scene"]["objects"]
                .as_array()
                .expect("objects")
                .iter()
                .filter_map(|o| o["label"].as_str())
                .collect();
            assert!(labels.contains(&"person"), "{case}: {labels:?}");
            let notes = local["scene"]["notes"].to_string();
            assert_eq!(notes.contains("fall detector on"), fall, "{case}: {notes}");
            let used = &local["scene"]["camera"];
            if with_depth {
                assert_eq!(used["model"], "depth", "{case}: {used}");
                let d = used["floor"]["d"].as_f64().expect("height");
                assert!(
                    (d - 1.0).abs() < 0.05,
                    "{case}: the floor 1.0 m below: {used}"
                );
            } else {
                assert_eq!(used["model"], "flat_floor", "{case}: {used}");
                assert_eq!(used["camera"]["height_m"], 0.9, "{case}: {used}");
                assert_eq!(used["height_from"], "given", "{case}: {used}");
                // darknet's person.jpg says 75 mm (35 mm equivalent) in its EXIF.
                assert_eq!(
                    used["hfov_from"]["exif"]["focal_35mm"], 75.0,
                    "{case}: {used}"
                );
            }
        }
        server.kill().expect("kill");
        let _ = server.wait();
    }
}

/// `mars attach-site` writes a copy of the binary that serves the
/// dashboard's files from itself, run from an empty folder (no site beside
/// it), and says so in `mars doctor`; the binary it came from carries none.
#[test]
fn a_binary_with_the_site_attached_serves_it_alone() {
    let (dir, db) = temp_db("attached");
    let site = dir.join("site");
    std::fs::create_dir_all(site.join("pkg")).expect("site");
    let wasm = b"\0asm\x01\0\0\0 the browser half".to_vec();
    std::fs::write(site.join("pkg/mars.wasm"), &wasm).expect("wasm");
    std::fs::write(site.join("pkg/mars.js"), "export default function () {}").expect("js");
    std::fs::write(site.join("pkg/mars.css"), "body { margin: 0 }").expect("css");
    let lone = dir.join("lone");
    std::fs::create_dir_all(&lone).expect("folder");
    let out = lone.join("mars");
    let made = mars()
        .arg("attach-site")
        .arg(&site)
        .arg("--out")
        .arg(&out)
        .output()
        .expect("attach-site");
    assert!(
        made.status.success(),
        "{}",
        String::from_utf8_lossy(&made.stderr)
    );
    let mut alone = Process::new(&out);
    alone.current_dir(&lone);
    let (mut server, addr) = start_from(alone, &db, &[], &[]);
    let got = reqwest::blocking::get(format!("http://{addr}/pkg/mars.wasm")).expect("wasm");
    assert_eq!(got.status(), 200);
    assert_eq!(got.headers()["content-type"], "application/wasm");
    assert_eq!(got.bytes().expect("bytes").to_vec(), wasm);
    let page = reqwest::blocking::get(format!("http://{addr}/sign-in")).expect("page");
    assert_eq!(page.status(), 200);
    server.kill().expect("kill");
    let _ = server.wait();
    let doctor = |bin: &std::path::Path| {
        let out = Process::new(bin)
            .current_dir(&lone)
            .args(["doctor", "--database", &db])
            .output()
            .expect("doctor");
        String::from_utf8_lossy(&out.stdout).into_owned()
    };
    let said = doctor(&out);
    assert!(said.contains("this binary (3 embedded files)"), "{said}");
    let plain = doctor(std::path::Path::new(env!("CARGO_BIN_EXE_mars")));
    assert!(!plain.contains("embedded files"), "{plain}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// `mars serve` on PostgreSQL as a process, with another instance (this
/// test's store) beside it: a robot's long poll over HTTP, held by the
/// server, is woken by an approval made in the other instance (PostgreSQL's
/// NOTIFY through the server's listener) and gets the plan's first
/// command. Without the listener the poll would end with 204 at its 30 s.
#[test]
fn mars_serve_on_postgresql_wakes_a_long_poll_for_an_approval_made_elsewhere() {
    let rt = tokio::runtime::Runtime::new().expect("runtime");
    let Some((url, store)) = rt.block_on(async {
        mars_storage::testing::stores_with_urls()
            .await
            .into_iter()
            .find(|(name, _, _)| name == "postgres")
            .map(|(_, url, store)| (url, store))
    }) else {
        crate::skip::skip_unless_required("MARS_REQUIRE_POSTGRES", "PostgreSQL not reachable");
        return;
    };
    let (robot_id, token) = add_robot(&url, "pg-rover");
    let (server, addr) = start(&url);
    let _server = Server(server);
    let (sent, asked) = std::sync::mpsc::channel();
    let poll = {
        let (addr, token) = (addr.clone(), token.clone());
        std::thread::spawn(move || {
            let mut s = TcpStream::connect(&addr).expect("connect");
            s.set_read_timeout(Some(Duration::from_secs(40)))
                .expect("timeout");
            write!(
                s,
                "POST /api/v1/robot/lease?wait_s=30 HTTP/1.1\r\nHost: {addr}\r\nAuthorization: Bearer {token}\r\nContent-Length: 0\r\nConnection: close\r\n\r\n"
            )
            .expect("write");
            sent.send(()).expect("sent");
            let mut text = String::new();
            s.read_to_string(&mut text).expect("read");
            text
        })
    };
    // The approval, elsewhere, once the poll has had time to look and wait
    // (an approval before it looked would be leased at once and prove
    // nothing of the wake-up; without the listener the poll looks again
    // only at its end, 30 s on).
    asked.recv().expect("the poll was sent");
    std::thread::sleep(Duration::from_millis(500));
    let robot = mars_storage::robots::RobotId(robot_id);
    rt.block_on(async {
        let report = mars_storage::testing::doorway_report();
        let plan = mars_storage::testing::draft_plan(&store, &report, None).await;
        mars_server::service::plans::approve_for(
            &store,
            &plan,
            robot,
            None,
            &Actor::user("elsewhere"),
            3,
            None,
        )
        .await
        .expect("approve");
    });
    let approved = std::time::Instant::now();
    let answer = poll.join().expect("poll");
    // Woken, not answered at the end of its wait: well inside the 30 s (a
    // wake-up takes milliseconds; half the wait is the line between them).
    assert!(
        approved.elapsed() < Duration::from_secs(15),
        "the poll was answered only at the end of its wait: {answer}"
    );
    let status = answer.split_whitespace().nth(1).unwrap_or("");
    assert_eq!(status, "200", "{answer}");
    let body: serde_json::Value =
        serde_json::from_str(answer.split("\r\n\r\n").nth(1).unwrap_or("")).expect("json");
    assert_eq!(body["attempt"], 1, "{body}");
    assert!(
        body["plan_id"].as_str().is_some_and(|p| !p.is_empty()),
        "{body}"
    );
}

/// SIGTERM ends `mars serve` while a dashboard holds its change stream
/// open (a stream never ends by itself, so a graceful shutdown that waited
/// for it would never come): the stream ends, the server exits cleanly.
#[test]
fn mars_serve_stops_on_sigterm_while_a_page_holds_its_change_stream() {
    let (_, db) = temp_db("sigterm-stream");
    let made = mars()
        .env("MARS_ADMIN_PASSWORD", "correct horse battery")
        .args(["create-admin", "--database", &db, "carol"])
        .output()
        .expect("create-admin");
    assert!(
        made.status.success(),
        "{}",
        String::from_utf8_lossy(&made.stderr)
    );
    let (server, addr) = start(&db);
    let mut server = Server(server);
    let body = r#"{"username":"carol","password":"correct horse battery"}"#;
    let mut s = TcpStream::connect(&addr).expect("connect");
    write!(
        s,
        "POST /api/v1/auth/login HTTP/1.1\r\nHost: {addr}\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
        body.len()
    )
    .expect("write");
    let mut answer = String::new();
    s.read_to_string(&mut answer).expect("read");
    let cookie = answer
        .lines()
        .find_map(|l| l.strip_prefix("set-cookie: "))
        .and_then(|c| c.split(';').next())
        .unwrap_or_else(|| panic!("a session cookie: {answer}"))
        .to_owned();
    let mut stream = TcpStream::connect(&addr).expect("connect");
    write!(
        stream,
        "GET /api/v1/events HTTP/1.1\r\nHost: {addr}\r\nCookie: {cookie}\r\n\r\n"
    )
    .expect("write");
    stream
        .set_read_timeout(Some(Duration::from_secs(10)))
        .expect("timeout");
    let mut head = [0u8; 12];
    stream.read_exact(&mut head).expect("the stream's answer");
    assert_eq!(&head, b"HTTP/1.1 200", "the stream is open");
    let pid = server.0.id().to_string();
    assert!(
        Process::new("kill")
            .args(["-TERM", &pid])
            .status()
            .expect("kill")
            .success()
    );
    let mut waited = 0;
    let code = loop {
        if let Some(code) = server.0.try_wait().expect("wait") {
            break code;
        }
        assert!(waited < 150, "mars serve still runs 15 s after SIGTERM");
        std::thread::sleep(Duration::from_millis(100));
        waited += 1;
    };
    assert!(code.success(), "{code:?}");
    let mut rest = Vec::new();
    let _ = stream.read_to_end(&mut rest);
    drop(stream);
}
