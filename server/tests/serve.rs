//! `mars serve` as a real process on a real socket: a robot registered with
//! `mars add-robot` leases over HTTP; a server killed with SIGKILL while a
//! command is leased loses nothing (the next server redelivers it once the
//! lease expires); SIGTERM shuts down cleanly.

use mars_core::command::{Command, CommandKind, PROTOCOL_VERSION};
use mars_server::storage::Store;
use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::process::{Child, Command as Process, Stdio};
use std::time::Duration;

fn mars() -> Process {
    Process::new(env!("CARGO_BIN_EXE_mars"))
}

/// Starts `mars serve` on a free port; returns the child and its address.
fn start(db: &str) -> (Child, String) {
    let mut child = mars()
        .args([
            "serve",
            "--database",
            db,
            "--listen",
            "127.0.0.1:0",
            "--lease-s",
            "1",
        ])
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

/// A raw HTTP/1.1 POST; returns the status and the body.
fn post(addr: &str, path: &str, token: &str) -> (u16, String) {
    let mut s = TcpStream::connect(addr).expect("connect");
    s.set_read_timeout(Some(Duration::from_secs(10)))
        .expect("timeout");
    write!(
        s,
        "POST {path} HTTP/1.1\r\nHost: {addr}\r\nAuthorization: Bearer {token}\r\nContent-Length: 0\r\nConnection: close\r\n\r\n"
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

fn commands() -> Vec<Command> {
    (0..2)
        .map(|seq| Command {
            protocol: PROTOCOL_VERSION,
            seq,
            action_id: format!("a{seq}"),
            kind: CommandKind::Wait { seconds: 1.0 },
            zones: Vec::new(),
            max_speed_mps: None,
            force_limit_n: None,
            requires_consent: false,
            reason: "test".into(),
            answers: vec!["safety:x".into()],
        })
        .collect()
}

#[test]
fn a_leased_command_survives_a_killed_server() {
    let dir = std::env::temp_dir().join(format!("mars-serve-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let db = format!("sqlite://{}", dir.join("mars.db").display());
    let out = mars()
        .args(["add-robot", "r1", "--database", &db])
        .output()
        .expect("add-robot");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    let token = stdout
        .split("token: ")
        .nth(1)
        .expect("token printed")
        .trim()
        .to_owned();
    let rt = tokio::runtime::Runtime::new().expect("runtime");
    rt.block_on(async {
        let store = Store::connect(&db).await.expect("store");
        let robot = store
            .authenticate_robot(&mars_server::storage::robots::Token::from_presented(&token))
            .await
            .expect("auth")
            .expect("the printed token works");
        store
            .enqueue("plan-1", robot, &commands(), 3, "caregiver:1")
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

/// `mars robot` carries out a real plan end to end; a robot that vanishes
/// mid-command has it redelivered to the next one.
#[test]
fn the_simulated_robot_runs_a_real_plan_and_a_vanished_robot_loses_nothing() {
    let dir = std::env::temp_dir().join(format!("mars-sim-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let db = format!("sqlite://{}", dir.join("mars.db").display());
    let out = mars()
        .args(["add-robot", "r1", "--database", &db])
        .output()
        .expect("add-robot");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let token = stdout
        .split("token: ")
        .nth(1)
        .expect("token")
        .trim()
        .to_owned();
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
            .authenticate_robot(&mars_server::storage::robots::Token::from_presented(&token))
            .await
            .expect("auth")
            .expect("robot");
        store
            .enqueue("doorway", robot, &cmds, 3, "caregiver:1")
            .await
            .expect("enqueue");
        store
    });
    let (mut server, addr) = start(&db);
    let url = format!("http://{addr}");
    // The first robot vanishes with the first command.
    let out = mars()
        .args([
            "robot",
            "--server",
            &url,
            "--token",
            &token,
            "--vanish-after",
            "1",
            "--wait-s",
            "1",
        ])
        .output()
        .expect("robot");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("vanishing"));
    std::thread::sleep(Duration::from_millis(1300));
    // The next one gets it back (attempt 2) and finishes the plan.
    let out = mars()
        .args([
            "robot",
            "--server",
            &url,
            "--token",
            &token,
            "--idle-polls",
            "2",
            "--wait-s",
            "1",
        ])
        .output()
        .expect("robot");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let log = String::from_utf8_lossy(&out.stdout);
    assert!(log.contains("seq 0 of doorway attempt 2"), "{log}");
    assert_eq!(log.matches("-> ack 200").count(), n, "{log}");
    assert!(log.contains("push chair-1"), "{log}");
    let status = rt.block_on(store.plan_status("doorway")).expect("status");
    assert!(status.iter().all(|(_, s, _)| s == "done"), "{status:?}");
    server.kill().expect("kill");
    let _ = server.wait();
}
