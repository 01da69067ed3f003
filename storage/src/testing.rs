//! Fresh databases for tests of this crate and of the crates above it
//! (feature `testing`): a SQLite file always, and a new PostgreSQL database
//! when one is reachable (`MARS_TEST_POSTGRES`, default
//! postgres://mars:mars@localhost/mars_test; `./scripts/test.sh` starts it
//! and sets `MARS_REQUIRE_POSTGRES=1`, which turns "unreachable" into a
//! failure, so CI cannot skip PostgreSQL silently).

#![allow(clippy::expect_used, clippy::panic)]

use crate::Store;

/// Fresh stores: a SQLite file, and a new PostgreSQL database when reachable.
pub async fn stores() -> Vec<(String, Store)> {
    stores_with_urls()
        .await
        .into_iter()
        .map(|(n, _, s)| (n, s))
        .collect()
}

/// Like [`stores`], with each store's URL so a second instance can connect.
pub async fn stores_with_urls() -> Vec<(String, String, Store)> {
    let n = rand_suffix();
    let file = std::env::temp_dir().join(format!("mars-queue-{n}.db"));
    let sqlite = format!("sqlite://{}", file.display());
    let mut out = vec![(
        "sqlite".to_string(),
        sqlite.clone(),
        Store::connect(&sqlite).await.expect("sqlite"),
    )];
    let admin = std::env::var("MARS_TEST_POSTGRES")
        .unwrap_or_else(|_| "postgres://mars:mars@localhost/mars_test".into());
    match Store::connect(&admin).await {
        Ok(a) => {
            let db = format!("marsq{n}");
            sqlx::query(&format!("CREATE DATABASE {db}"))
                .execute(a.pool())
                .await
                .expect("create test database");
            let url = match admin.rfind('/') {
                Some(i) => format!("{}/{db}", &admin[..i]),
                None => panic!("bad postgres url"),
            };
            out.push((
                "postgres".to_string(),
                url.clone(),
                Store::connect(&url).await.expect("postgres"),
            ));
        }
        Err(e) => {
            assert!(
                std::env::var("MARS_REQUIRE_POSTGRES").as_deref() != Ok("1"),
                "PostgreSQL unreachable at {admin}: {e}"
            );
            eprintln!("SKIPPED PostgreSQL: unreachable at {admin} ({e})");
        }
    }
    out
}

/// A suffix no other test of this run uses: process, counter and clock.
pub fn rand_suffix() -> String {
    use std::sync::atomic::{AtomicU32, Ordering};
    static N: AtomicU32 = AtomicU32::new(0);
    format!(
        "{}_{}_{}",
        std::process::id(),
        N.fetch_add(1, Ordering::SeqCst),
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.subsec_nanos())
    )
}

/// Stores `report` as an analysis (of a photo of room `room_id`, if any)
/// with the preset profiles, "default" and "assistant"; its draft plan's id.
pub async fn draft_plan(s: &Store, report: &mars_core::Report, room_id: Option<i64>) -> String {
    use crate::profiles::ProfileKind;
    let mut versions = Vec::new();
    for (kind, preset) in [
        (ProfileKind::Person, "default"),
        (ProfileKind::Robot, "assistant"),
    ] {
        let id = s.profile_by_name(kind, preset).await.expect("preset");
        versions.push(s.latest_profile(id).await.expect("version").version_id);
    }
    let a = s
        .create_analysis(&crate::plans::NewAnalysis {
            created_by: "user:test",
            parent_id: None,
            photo_hash: None,
            depth_hash: None,
            profile_version_id: versions[0],
            robot_version_id: versions[1],
            report,
            room_id,
        })
        .await
        .expect("analysis");
    a.plan.expect("a plan").id
}

/// `n` one-second waits, in order: a plan's commands for queue tests.
pub fn commands(n: u32) -> Vec<mars_core::command::Command> {
    use mars_core::command::{Command, CommandKind, PROTOCOL_VERSION};
    (0..n)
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
