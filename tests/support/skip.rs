//! Skipping a test that cannot run on this machine, included by every test
//! crate (`#[path = ".../tests/support/skip.rs"] mod skip;`).
//!
//! A skip is one line, `SKIPPED <crate>::<test>: <reason>`, on stderr and
//! appended to the file `MARS_SKIP_LOG` names: the test harness hides what
//! passing tests print, so `./scripts/test.sh` prints that file at the end.
//! Under CI (`CI` set, as CI services set it) a skip fails the test instead,
//! and so does one whose `MARS_REQUIRE_*` flag is set.

#![allow(dead_code, clippy::panic)]

use std::io::Write;
use std::path::{Path, PathBuf};

/// Whether this run is under CI: `CI` set to anything but "", "0" or "false".
pub fn under_ci() -> bool {
    std::env::var("CI").is_ok_and(|v| !matches!(v.trim(), "" | "0" | "false"))
}

/// Whether `flag` (a `MARS_REQUIRE_*` variable) is set to "1".
pub fn required(flag: &str) -> bool {
    std::env::var(flag).as_deref() == Ok("1")
}

/// The running test's name, from the harness's thread name (a bench runs
/// on the main thread: its crate's name alone).
fn test_name() -> String {
    let crate_name = env!("CARGO_CRATE_NAME");
    match std::thread::current().name() {
        Some(name) if name != "main" => format!("{crate_name}::{name}"),
        _ => crate_name.to_owned(),
    }
}

/// Skips the running test, saying why; fails it under CI.
#[track_caller]
pub fn skip(reason: &str) {
    let line = format!("SKIPPED {}: {reason}", test_name());
    assert!(!under_ci(), "{line}: under CI a skip is a failure");
    eprintln!("{line}");
    if let Some(log) = std::env::var_os("MARS_SKIP_LOG").filter(|v| !v.is_empty()) {
        let written = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&log)
            .and_then(|mut f| writeln!(f, "{line}"));
        if let Err(e) = written {
            panic!("{line}; writing it to {}: {e}", Path::new(&log).display());
        }
    }
}

/// Skips, or fails when `flag` (`MARS_REQUIRE_MODELS`, ...) says what is
/// missing is required here.
#[track_caller]
pub fn skip_unless_required(flag: &str, reason: &str) {
    assert!(!required(flag), "{flag}=1, but {reason}");
    skip(reason);
}

/// The labelled development photos' folder, `../shared/data` beside the
/// workspace (not in the repository).
pub fn shared_data() -> PathBuf {
    let crate_dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    let beside = crate_dir
        .parent()
        .and_then(Path::parent)
        .unwrap_or(crate_dir);
    beside.join("shared/data")
}

/// `../shared/data/<set>`, or `None` after skipping. When `../shared/data`
/// is there its sets are required like the models: a set missing from it
/// fails the test.
#[track_caller]
pub fn shared_set(set: &str) -> Option<PathBuf> {
    let data = shared_data();
    let dir = data.join(set);
    if dir.is_dir() {
        return Some(dir);
    }
    assert!(
        !data.is_dir(),
        "{} is there but has no {set}/: the labelled photos are incomplete",
        data.display()
    );
    skip(&format!(
        "the labelled photos are not here ({} is outside the repository)",
        dir.display()
    ));
    None
}

/// A file of `../shared/data/<set>`, read; `None` after skipping when the
/// labelled photos are not here. A file missing from a set that is there
/// fails the test.
#[track_caller]
pub fn shared_file(set: &str, name: &str) -> Option<Vec<u8>> {
    let dir = shared_set(set)?;
    let file = dir.join(name);
    match std::fs::read(&file) {
        Ok(b) => Some(b),
        Err(e) => panic!("{}: {e}", file.display()),
    }
}
