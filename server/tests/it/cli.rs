//! `mars analyze` as a user runs it: real binary, real files, exit codes and
//! messages that say what is wrong and where.

use mars_wire::Actor;
use std::path::PathBuf;
use std::process::{Command, Output};

fn mars(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mars"))
        .args(args)
        .output()
        .expect("run mars")
}

fn fixture(name: &str) -> String {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../tests/fixtures")
        .join(name)
        .to_string_lossy()
        .into_owned()
}

fn temp_file(name: &str, content: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("mars-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let p = dir.join(name);
    std::fs::write(&p, content).expect("write temp file");
    p
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn analyze_prints_the_full_report_as_json() {
    let o = mars(&[
        "analyze",
        &fixture("doorway-blocked-by-chair.json"),
        "--profile",
        "wheelchair",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("JSON on stdout");
    assert_eq!(v["schema"], "mars.report/1");
    assert_eq!(v["risks"]["risks"][0]["id"], "obstruction:door-1");
    assert_eq!(v["risks"]["risks"][0]["level"], "high");
    assert!(v["iterations"].as_array().is_some_and(|a| !a.is_empty()));
    assert_eq!(v["outcome"]["status"], "accepted");
    assert!(v["alerts"].as_array().is_some_and(|a| !a.is_empty()));
}

#[test]
fn summary_is_short_and_human() {
    let o = mars(&[
        "analyze",
        &fixture("person-lying-on-floor.json"),
        "--summary",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("[High"), "{text}");
    assert!(text.contains("lying on the floor"), "{text}");
    assert!(text.contains("awaiting caregiver approval"), "{text}");
    assert!(text.lines().count() < 40);
}

#[test]
fn ablation_flags_say_what_was_skipped() {
    let o = mars(&[
        "analyze",
        &fixture("clear-room.json"),
        "--no-evaluation",
        "--summary",
    ]);
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stdout).contains("skipped evaluation"));
}

#[test]
fn profile_and_robot_files_are_read() {
    let profile = temp_file(
        "tight.json",
        r#"{"name": "tight", "thresholds": {"passage_width_m": 1.5}}"#,
    );
    let o = mars(&[
        "analyze",
        &fixture("clear-room.json"),
        "--profile",
        profile.to_str().expect("path"),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    assert_eq!(v["profile"]["name"], "tight");
    // The 1.2 m walkway is now narrower than tau_w 1.5 m.
    assert_eq!(v["risks"]["risks"][0]["id"], "obstruction:walkway-1");
}

#[test]
fn malformed_json_names_line_and_column() {
    let p = temp_file("broken.json", "{\"objects\": [\n  {\"id\": \"a\",,}\n]}");
    let o = mars(&["analyze", p.to_str().expect("path")]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(e.contains("line 2"), "{e}");
    assert!(e.contains("broken.json"), "{e}");
}

#[test]
fn negative_width_names_the_field() {
    let text = std::fs::read_to_string(fixture("doorway-blocked-by-chair.json"))
        .expect("fixture")
        .replace("\"width_m\": 0.3,", "\"width_m\": -0.3,");
    let p = temp_file("negative.json", &text);
    let o = mars(&["analyze", p.to_str().expect("path")]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(e.contains("passages[0].width_m"), "{e}");
    assert!(e.contains("-0.3"), "{e}");
}

#[test]
fn unknown_profile_lists_the_presets() {
    let o = mars(&[
        "analyze",
        &fixture("clear-room.json"),
        "--profile",
        "astronaut",
    ]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(e.contains("astronaut") && e.contains("wheelchair"), "{e}");
}

#[test]
fn bad_weights_in_a_profile_file_are_refused() {
    let p = temp_file(
        "weights.json",
        r#"{"risk_weights": {"severity": 0.5, "urgency": 0.4}}"#,
    );
    let o = mars(&[
        "analyze",
        &fixture("clear-room.json"),
        "--profile",
        p.to_str().expect("path"),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(e.contains("risk_weights") && e.contains("sum to 1"), "{e}");
}

#[test]
fn missing_scene_file_is_a_clear_error() {
    let o = mars(&["analyze", "/nonexistent/scene.json"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("/nonexistent/scene.json"));
}

#[test]
fn dangling_reference_is_refused() {
    let text = std::fs::read_to_string(fixture("doorway-blocked-by-chair.json"))
        .expect("fixture")
        .replace(
            "\"obstacles\": [\"chair-1\"]",
            "\"obstacles\": [\"sofa-9\"]",
        );
    let p = temp_file("dangling.json", &text);
    let o = mars(&["analyze", p.to_str().expect("path")]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("sofa-9"), "{}", stderr(&o));
}

#[test]
fn a_reader_that_stops_early_is_not_an_error() {
    use std::io::Read;
    // A report far larger than a pipe's buffer, so the writer meets the closed pipe.
    let objects: Vec<String> = (0..300)
        .map(|i| {
            format!(
                r#"{{"id": "o{i}", "category": "clutter", "label": "sock", "confidence": 0.9, "elevation_m": 0,
                     "footprint": {{"centre_m": [{}, {}], "width_m": 0.1, "depth_m": 0.1}}}}"#,
                (i % 20) as f64 * 0.4 - 4.0,
                (i / 20) as f64 * 0.5 + 0.5
            )
        })
        .collect();
    let scene = temp_file(
        "big.json",
        &format!(
            r#"{{"objects": [{}], "user": {{"position_m": [0, 0.2]}}}}"#,
            objects.join(",")
        ),
    );
    let mut child = Command::new(env!("CARGO_BIN_EXE_mars"))
        .args(["analyze", scene.to_str().expect("path")])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("spawn");
    let mut first = [0u8; 16];
    child
        .stdout
        .take()
        .expect("stdout")
        .read_exact(&mut first)
        .expect("read");
    // The pipe is closed here, with most of the report unread.
    let out = child.wait_with_output().expect("wait");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(!String::from_utf8_lossy(&out.stderr).contains("panicked"));
}

#[test]
fn commands_preview_lists_the_plan_in_order_and_says_nothing_was_sent() {
    let o = mars(&[
        "analyze",
        &fixture("doorway-blocked-by-chair.json"),
        "--profile",
        "wheelchair",
        "--commands",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    assert!(
        v["preview"]
            .as_str()
            .is_some_and(|p| p.contains("not sent"))
    );
    let cmds = v["commands"].as_array().expect("commands");
    assert!(!cmds.is_empty());
    for (i, c) in cmds.iter().enumerate() {
        assert_eq!(c["seq"], i as u64);
        assert_eq!(c["protocol"], 1);
    }
    assert!(
        cmds.iter()
            .any(|c| c["kind"]["type"] == "manipulate" && c["kind"]["action"] == "push")
    );
    assert!(cmds.iter().any(|c| c["kind"]["type"] == "guide"));
}

/// A refused name or password leaves no database behind: a first run
/// (`scripts/start.sh`) that failed must not look set up the next time.
#[test]
fn create_admin_makes_an_argon2_account_and_refuses_a_short_password() {
    let db = std::env::temp_dir().join(format!("mars-cli-admin-{}.db", std::process::id()));
    let _ = std::fs::remove_file(&db);
    let url = format!("sqlite://{}", db.display());
    let run = |name: &str, password: &str| {
        Command::new(env!("CARGO_BIN_EXE_mars"))
            .args(["create-admin", "--database", &url, name])
            .env("MARS_ADMIN_PASSWORD", password)
            .output()
            .expect("run mars")
    };
    let short = run("ana", "short");
    assert_eq!(short.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&short.stderr).contains("at least 10 characters"));
    let bad_name = run("ana smith", "correct horse battery");
    assert_eq!(bad_name.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad_name.stderr).contains("a user name is"));
    assert!(
        !db.exists(),
        "a refused administrator made {}",
        db.display()
    );
    let ok = run("ana", "correct horse battery");
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    assert!(String::from_utf8_lossy(&ok.stdout).contains("Admin"));
    let again = run("ana", "correct horse battery");
    assert_eq!(again.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&again.stderr).contains("exists already"));
    let rt = tokio::runtime::Runtime::new().expect("runtime");
    let hash: (String, String) = rt.block_on(async {
        let s = mars_storage::Store::connect(&url).await.expect("store");
        sqlx::query_as("SELECT password_hash, roles FROM users WHERE username = 'ana'")
            .fetch_one(s.pool())
            .await
            .expect("row")
    });
    assert!(hash.0.starts_with("$argon2id$"), "{}", hash.0);
    assert_eq!(hash.1, "admin,caregiver");
}

/// `--if-no-accounts` creates the administrator on a database with no
/// account (one `mars serve` made, say) and, once there is one, creates
/// nothing, keeps the password and succeeds: a first-run script can run it
/// every time.
#[test]
fn create_admin_if_no_accounts_creates_only_the_first() {
    let dir = std::env::temp_dir().join(format!("mars-cli-first-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("a folder");
    let url = format!("sqlite://{}/mars.db", dir.display());
    let rt = tokio::runtime::Runtime::new().expect("runtime");
    rt.block_on(async {
        mars_storage::Store::connect(&url)
            .await
            .expect("an empty database");
    });
    let run = |name: &str, password: &str| {
        Command::new(env!("CARGO_BIN_EXE_mars"))
            .args(["create-admin", "--if-no-accounts", "--database", &url, name])
            .env("MARS_ADMIN_PASSWORD", password)
            .output()
            .expect("run mars")
    };
    let first = run("ana", "correct horse battery");
    assert!(first.status.success(), "{}", stderr(&first));
    assert!(String::from_utf8_lossy(&first.stdout).contains("created ana"));
    let second = run("bob", "another long password");
    assert!(second.status.success(), "{}", stderr(&second));
    assert!(
        stderr(&second).contains("1 account(s) already: no administrator created"),
        "{}",
        stderr(&second)
    );
    let users: Vec<(String,)> = rt.block_on(async {
        let s = mars_storage::Store::connect(&url).await.expect("store");
        assert!(
            mars_server::service::accounts::login(
                &s,
                "ana",
                "correct horse battery",
                None,
                None,
                "test"
            )
            .await
            .is_ok(),
            "the first password no longer signs in"
        );
        sqlx::query_as("SELECT username FROM users ORDER BY id")
            .fetch_all(s.pool())
            .await
            .expect("rows")
    });
    assert_eq!(users, vec![("ana".to_owned(),)]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn serve_refuses_a_config_file_with_an_unknown_key() {
    let cfg = temp_file(
        "mars.toml",
        "database = \"sqlite://x.db\"\nlease_seconds = 5\n",
    );
    let out = mars(&["serve", "--config", &cfg.to_string_lossy()]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("lease_seconds") && err.contains("mars.toml"),
        "{err}"
    );
}

#[test]
fn mars_analyze_takes_a_photo() {
    let dir = crate::common::models_dir();
    let person = "/usr/share/darknet/data/person.jpg";
    if !dir.join("yolov3-tiny.onnx").is_file() || !std::path::Path::new(person).is_file() {
        crate::skip::skip_unless_required(
            "MARS_REQUIRE_MODELS",
            &format!("models in {} or {person} missing", dir.display()),
        );
        return;
    }
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_mars"))
        .args(["analyze", person, "--models"])
        .arg(&dir)
        .output()
        .expect("run mars");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    let objects = v["scene"]["objects"].as_array().expect("objects");
    assert!(objects.iter().any(|o| o["label"] == "person"));
    assert_eq!(
        v["scene"]["room"],
        serde_json::Value::Null,
        "room type is inferred, not given"
    );
    // A text file is refused with the reason.
    let txt = std::env::temp_dir().join(format!("mars-not-photo-{}.jpg", std::process::id()));
    std::fs::write(&txt, "plain text").expect("write");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_mars"))
        .args(["analyze", txt.to_str().expect("path"), "--models"])
        .arg(&dir)
        .output()
        .expect("run mars");
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("not a JPEG, PNG or WebP"));
}

#[test]
fn camera_and_depth_numbers_out_of_range_are_refused_by_name() {
    // 1e308 as a depth scale once made perception sample forever.
    for (flag, value, field) in [
        ("--depth-scale", "1e308", "depth scale"),
        ("--depth-scale", "-1e308", "depth scale"),
        ("--depth-scale", "nan", "depth scale"),
        ("--camera-height", "-2", "camera height"),
        ("--camera-pitch", "95", "camera pitch"),
        ("--camera-hfov", "inf", "field of view"),
        ("--camera-hfov", "wide", "field of view"),
    ] {
        let arg = format!("{flag}={value}");
        let o = mars(&["analyze", &fixture("clear-room.json"), &arg]);
        assert_eq!(o.status.code(), Some(2), "{flag} {value}");
        let e = stderr(&o);
        assert!(e.contains(field), "{flag} {value}: {e}");
    }
    // The same numbers in a config file are refused when it is read.
    let p = temp_file("camera.toml", "[perception]\ncamera_pitch_deg = 400.0\n");
    let o = mars(&[
        "serve",
        "--config",
        p.to_str().expect("path"),
        "--listen",
        "127.0.0.1:1",
    ]);
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(e.contains("camera pitch") && e.contains("400"), "{e}");
}

#[test]
fn a_threshold_beyond_a_home_is_refused_by_name() {
    let p = temp_file("huge.json", r#"{"thresholds": {"passage_width_m": 1e308}}"#);
    let o = mars(&[
        "analyze",
        &fixture("clear-room.json"),
        "--profile",
        p.to_str().expect("path"),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(
        e.contains("thresholds.passage_width_m") && e.contains("1e308"),
        "{e}"
    );
}

#[test]
fn the_summary_of_a_photo_says_what_could_not_be_checked() {
    // A photo's scene where the detector saw nothing: no risks, and the
    // summary does not call the room safe.
    let scene = temp_file(
        "empty-photo.json",
        r#"{"image": {"width_px": 640, "height_px": 480},
            "sensing": {"signals": [{"kind": "object_detector", "name": "yolov3-tiny"}]}}"#,
    );
    let o = mars(&["analyze", scene.to_str().expect("path"), "--summary"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("risks: none found in what MARS could check"),
        "{text}"
    );
    assert!(
        text.contains("could not check (13): people and falls, fire and smoke, stairs and steps"),
        "{text}"
    );
    assert!(
        text.contains("unresolved (7): the plan is not accepted until a person answers"),
        "{text}"
    );
    assert!(
        text.contains("MARS could not check stairs and steps"),
        "{text}"
    );
    assert!(!text.contains("(accepted, mean"), "{text}");
}

#[cfg(unix)]
#[test]
fn the_data_folder_the_cli_makes_is_its_users_alone() {
    use std::os::unix::fs::PermissionsExt;
    let root = std::env::temp_dir().join(format!("mars-cli-folder-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let dir = root.join("data");
    let url = format!("sqlite://{}/mars.db", dir.display());
    let o = Command::new(env!("CARGO_BIN_EXE_mars"))
        .args(["create-admin", "--database", &url, "ana"])
        .env("MARS_ADMIN_PASSWORD", "correct horse battery")
        .output()
        .expect("run mars");
    assert!(o.status.success(), "{}", stderr(&o));
    for (path, want) in [(&dir, 0o700), (&dir.join("mars.db"), 0o600)] {
        let mode = std::fs::metadata(path).expect("there").permissions().mode() & 0o777;
        assert_eq!(mode, want, "{}: {mode:o}", path.display());
    }
    let _ = std::fs::remove_dir_all(&root);
}

/// `mars unlock NAME` lets an administrator kept out by someone's wrong
/// passwords sign in at once, on each backend, and is audited; `--everyone`
/// clears every name and address.
#[tokio::test]
async fn unlock_lifts_a_names_sign_in_delay() {
    use mars_server::service::accounts::{MAX_FAILURES, login};
    use mars_storage::users::{AccountError, Role};
    for (name, url, store) in mars_storage::testing::stores_with_urls().await {
        store
            .users()
            .create_user(
                "ana",
                "correct horse battery",
                &[Role::Admin],
                &Actor::from("test"),
            )
            .await
            .expect("user");
        let from: std::net::IpAddr = "10.0.0.9".parse().expect("ip");
        for _ in 0..MAX_FAILURES {
            let _ = login(&store, "ana", "a wrong guess", Some(from), None, "test").await;
        }
        let kept_out = login(&store, "ana", "correct horse battery", None, None, "test").await;
        assert!(
            matches!(kept_out, Err(AccountError::Throttled { .. })),
            "{name}: {kept_out:?}"
        );
        let out = mars(&["unlock", "ana", "--database", &url]);
        assert!(out.status.success(), "{name}: {}", stderr(&out));
        let said = String::from_utf8_lossy(&out.stdout);
        assert!(
            said.contains(&format!("ana: {MAX_FAILURES} wrong password(s) forgotten")),
            "{name}: {said}"
        );
        // From the guessing address too: the name's count there is gone.
        login(
            &store,
            "ana",
            "correct horse battery",
            Some(from),
            None,
            "test",
        )
        .await
        .unwrap_or_else(|e| panic!("{name}: {e}"));
        // The address's count is another's: --everyone clears it too.
        let out = mars(&["unlock", "--everyone", "--database", &url]);
        assert!(out.status.success(), "{name}: {}", stderr(&out));
        let log = store.audit_log().await.expect("audit");
        let unlocks: Vec<_> = log
            .iter()
            .filter(|e| e.action == "unlock")
            .map(|e| e.subject.to_string())
            .collect();
        assert_eq!(unlocks, ["user:ana", "everyone"], "{name}");
        // Neither a name nor --everyone: refused with the usage.
        let out = mars(&["unlock", "--database", &url]);
        assert!(!out.status.success(), "{name}");
    }
}

#[test]
fn backup_and_restore_round_trip_and_refuse_what_they_cannot_do() {
    let dir = std::env::temp_dir().join(format!("mars-cli-backup-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("a folder");
    let db = |name: &str| format!("sqlite://{}/{name}", dir.display());
    let run = |args: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_mars"))
            .args(args)
            .env("MARS_ADMIN_PASSWORD", "correct horse battery")
            .env_remove("DATABASE_URL")
            .output()
            .expect("run mars")
    };
    let made = run(&["create-admin", "--database", &db("live.db"), "ana"]);
    assert!(made.status.success(), "{}", stderr(&made));
    let copy = dir.join("backups").join("copy.db");
    let copy_s = copy.to_string_lossy().into_owned();
    let o = run(&["backup", &copy_s, "--database", &db("live.db")]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("written"));
    // Never over a file, never of a database that is not there.
    let again = run(&["backup", &copy_s, "--database", &db("live.db")]);
    assert!(!again.status.success());
    assert!(
        stderr(&again).contains("exists already"),
        "{}",
        stderr(&again)
    );
    let none = dir.join("none.copy");
    let o = run(&[
        "backup",
        &none.to_string_lossy(),
        "--database",
        &db("missing.db"),
    ]);
    assert!(
        stderr(&o).contains("there is no database"),
        "{}",
        stderr(&o)
    );
    assert!(
        !none.exists() && !dir.join("missing.db").exists(),
        "nothing made"
    );
    // The home's data as an archive, never over a file either.
    let archive = dir.join("home.tar").to_string_lossy().into_owned();
    let o = run(&["export", &archive, "--database", &db("live.db")]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("0 analyses, 0 alerts, 0 photos"),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    let again = run(&["export", &archive, "--database", &db("live.db")]);
    assert!(
        stderr(&again).contains("exists already"),
        "{}",
        stderr(&again)
    );
    // Restored, ana signs in on the copy.
    let o = run(&["restore", &copy_s, "--database", &db("restored.db")]);
    assert!(o.status.success(), "{}", stderr(&o));
    let seen = tokio::runtime::Runtime::new()
        .expect("runtime")
        .block_on(mars_storage::inspect::inspect(&db("restored.db")))
        .expect("inspect");
    assert_eq!(seen.admins, 1);
    // A file that is no database replaces nothing.
    let junk = dir.join("junk.db");
    std::fs::write(&junk, b"holiday photos, not a database").expect("junk");
    let o = run(&[
        "restore",
        &junk.to_string_lossy(),
        "--database",
        &db("restored.db"),
        "--replace",
    ]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("is not a whole SQLite database"),
        "{}",
        stderr(&o)
    );
    let seen = tokio::runtime::Runtime::new()
        .expect("runtime")
        .block_on(mars_storage::inspect::inspect(&db("restored.db")))
        .expect("inspect");
    assert_eq!(seen.admins, 1, "the restored database is still there");
    let _ = std::fs::remove_dir_all(&dir);
}
