//! `mars doctor`: a missing model, a model with another checksum, a
//! database that cannot be reached or has nobody to sign in as, and a
//! healthy setup, each found and told with its fix.

use crate::common;
use mars_perception::models::MODEL_FILES;
use mars_server::cli::{Cli, Command};
use mars_server::cmd::doctor::{Check, Finding, examine};
use mars_storage::users::Role;
use mars_wire::Actor;
use std::path::{Path, PathBuf};

/// `mars doctor ARGS` as the command line parses it.
fn doctor_args(args: &[&str]) -> mars_server::cli::ServeArgs {
    let mut all = vec!["mars", "doctor"];
    all.extend_from_slice(args);
    match <Cli as clap::Parser>::try_parse_from(all)
        .expect("arguments")
        .command
    {
        Command::Doctor(a) => a,
        other => panic!("not doctor: {other:?}"),
    }
}

/// The prepared models folder, or `None` (said why) when this machine has
/// none and `MARS_REQUIRE_MODELS=1` is not set.
fn prepared_models() -> Option<PathBuf> {
    let dir = common::models_dir();
    let all_there = MODEL_FILES
        .iter()
        .filter(|f| !f.fall_detector)
        .all(|f| dir.join(f.path).is_file());
    if !all_there {
        crate::skip::skip_unless_required(
            "MARS_REQUIRE_MODELS",
            &format!("no prepared models in {}", dir.display()),
        );
        return None;
    }
    Some(dir)
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("mars-doctor-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("scratch folder");
    d
}

/// A models folder of links to the prepared files, but for `skip`.
fn linked_models(from: &Path, to: &Path, skip: &str) {
    for f in MODEL_FILES.iter().filter(|f| !f.fall_detector) {
        if f.path == skip {
            continue;
        }
        let dst = to.join(f.path);
        std::fs::create_dir_all(dst.parent().expect("parent")).expect("folder");
        std::os::unix::fs::symlink(
            std::fs::canonicalize(from.join(f.path)).expect("model"),
            &dst,
        )
        .expect("link");
    }
}

/// A built site's three files (their content is not the doctor's concern).
fn site(dir: &Path) -> PathBuf {
    let pkg = dir.join("site").join("pkg");
    std::fs::create_dir_all(&pkg).expect("pkg");
    for f in ["mars.wasm", "mars.js", "mars.css"] {
        std::fs::write(pkg.join(f), b"built").expect("site file");
    }
    dir.join("site")
}

async fn sqlite_with_admin(dir: &Path) -> String {
    let url = format!("sqlite://{}", dir.join("mars.db").display());
    let store = mars_storage::Store::connect(&url).await.expect("store");
    store
        .users()
        .create_user(
            "ana",
            "correct-horse-battery",
            &[Role::Admin, Role::Caregiver],
            &Actor::from("test"),
        )
        .await
        .expect("admin");
    url
}

/// The doctor's checks of a setup: these models, database and site, on a
/// free port of this machine.
async fn checks_of(models: &Path, url: &str, site: &Path) -> Vec<Check> {
    examine(&doctor_args(&[
        "--models",
        models.to_str().expect("path"),
        "--database",
        url,
        "--site",
        site.to_str().expect("path"),
        "--listen",
        "127.0.0.1:0",
    ]))
    .await
}

fn problems(checks: &[Check]) -> Vec<(&'static str, String, String)> {
    checks
        .iter()
        .filter_map(|c| match &c.finding {
            Finding::Problem { what, fix } => Some((c.subject, what.clone(), fix.clone())),
            Finding::Fine(_) => None,
        })
        .collect()
}

#[tokio::test]
async fn a_healthy_setup_is_all_well() {
    let Some(models) = prepared_models() else {
        return;
    };
    let dir = scratch("healthy");
    let url = sqlite_with_admin(&dir).await;
    let site = site(&dir);
    let checks = checks_of(&models, &url, &site).await;
    assert_eq!(problems(&checks), vec![], "{checks:#?}");
    let subjects: Vec<&str> = checks.iter().map(|c| c.subject).collect();
    assert_eq!(
        subjects,
        ["config", "models", "database", "site", "listen", "alerts"]
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[tokio::test]
async fn a_missing_model_is_named_with_the_setup_that_makes_it() {
    let Some(models) = prepared_models() else {
        return;
    };
    let dir = scratch("missing");
    let linked = dir.join("models");
    linked_models(&models, &linked, "pose/pose_landmark_full.onnx");
    let url = sqlite_with_admin(&dir).await;
    let site = site(&dir);
    let checks = checks_of(&linked, &url, &site).await;
    let found = problems(&checks);
    assert_eq!(found.len(), 1, "{found:#?}");
    let (subject, what, fix) = &found[0];
    assert_eq!(*subject, "models");
    assert!(
        what.contains("pose/pose_landmark_full.onnx") && what.contains("is missing"),
        "{what}"
    );
    assert!(fix.contains("./scripts/setup-models.sh"), "{fix}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[tokio::test]
async fn a_model_with_another_checksum_is_found_and_the_fix_is_to_prepare_it_again() {
    let Some(models) = prepared_models() else {
        return;
    };
    let dir = scratch("checksum");
    let linked = dir.join("models");
    linked_models(&models, &linked, "yolov3-tiny.onnx");
    std::fs::write(
        linked.join("yolov3-tiny.onnx"),
        b"not the model the setup makes",
    )
    .expect("damaged model");
    let url = sqlite_with_admin(&dir).await;
    let site = site(&dir);
    let checks = checks_of(&linked, &url, &site).await;
    let found = problems(&checks);
    assert_eq!(found.len(), 1, "{found:#?}");
    let (subject, what, fix) = &found[0];
    assert_eq!(*subject, "models");
    let expected = MODEL_FILES
        .iter()
        .find(|f| f.path == "yolov3-tiny.onnx")
        .expect("listed")
        .sha256;
    assert!(
        what.contains("yolov3-tiny.onnx") && what.contains(&format!("not {expected}")),
        "{what}"
    );
    assert!(fix.starts_with("delete it and run"), "{fix}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[tokio::test]
async fn an_unreachable_database_is_told_and_so_is_one_nobody_can_sign_in_to() {
    let dir = scratch("database");
    let site = site(&dir);
    let none = Path::new("/nonexistent-models");
    let run = |url: String| {
        let site = site.clone();
        async move { checks_of(none, &url, &site).await }
    };
    let database = |checks: &[Check]| {
        checks
            .iter()
            .find(|c| c.subject == "database")
            .expect("database check")
            .finding
            .clone()
    };
    // Nothing listens on port 1 of this machine.
    let checks = run("postgres://mars:secret@127.0.0.1:1/mars".into()).await;
    match database(&checks) {
        Finding::Problem { what, fix } => {
            assert!(what.contains("cannot be reached"), "{what}");
            assert!(!what.contains("secret"), "the password is shown: {what}");
            assert!(fix.contains("--database"), "{fix}");
        }
        fine => panic!("an unreachable database passed: {fine:?}"),
    }
    // A file that is not there yet, and databases without an administrator.
    let checks = run(format!("sqlite://{}", dir.join("none.db").display())).await;
    assert!(
        matches!(database(&checks), Finding::Problem { ref fix, .. } if fix.contains("mars create-admin")),
        "{checks:#?}"
    );
    assert!(
        !dir.join("none.db").exists(),
        "the doctor created the database"
    );
    for (name, url, store) in mars_storage::testing::stores_with_urls().await {
        match database(&run(url.clone()).await) {
            Finding::Problem { what, fix } => {
                assert!(what.contains("no enabled administrator"), "{name}: {what}");
                assert!(fix.contains("mars create-admin"), "{name}: {fix}");
            }
            fine => panic!("{name}: no administrator passed: {fine:?}"),
        }
        store
            .users()
            .create_user(
                "ana",
                "correct-horse-battery",
                &[Role::Admin],
                &Actor::from("test"),
            )
            .await
            .expect("admin");
        match database(&run(url).await) {
            Finding::Fine(seen) => assert!(
                seen.contains("1 enabled administrator") && seen.contains("reachable"),
                "{name}: {seen}"
            ),
            problem => panic!("{name}: a healthy database failed: {problem:?}"),
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_command_exits_non_zero_on_a_problem_and_names_it() {
    let dir = scratch("exit");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_mars"))
        .args(["doctor", "--models"])
        .arg(dir.join("no-models"))
        .arg("--database")
        .arg(format!("sqlite://{}", dir.join("mars.db").display()))
        .args(["--listen", "127.0.0.1:0"])
        .env_remove("MARS_CONFIG")
        .output()
        .expect("mars doctor");
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(1), "{text}");
    assert!(text.contains("PROBLEM  models"), "{text}");
    assert!(
        text.contains("fix: run ./scripts/setup-models.sh"),
        "{text}"
    );
    assert!(text.contains("problem(s)"), "{text}");
    let _ = std::fs::remove_dir_all(&dir);
}
