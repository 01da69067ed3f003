//! Fresh databases for tests of this crate and of the crates above it
//! (feature `testing`): a SQLite file always, and a new PostgreSQL database
//! when one is reachable (`MARS_TEST_POSTGRES`, default
//! postgres://mars:mars@localhost/mars_test; `./scripts/test.sh` starts it
//! and sets `MARS_REQUIRE_POSTGRES=1`, which turns "unreachable" into a
//! failure, so CI cannot skip PostgreSQL silently).

#![allow(clippy::expect_used, clippy::panic)]

use crate::Store;
use mars_wire::Actor;

#[path = "../../tests/support/skip.rs"]
mod skip;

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
        Err(e) => skip::skip_unless_required(
            "MARS_REQUIRE_POSTGRES",
            &format!("PostgreSQL unreachable at {admin} ({e}); SQLite alone"),
        ),
    }
    out
}

/// Fresh empty databases (nothing migrated), as (backend, URL): a SQLite
/// file always, a new PostgreSQL database when reachable (a skip when not,
/// a failure under `MARS_REQUIRE_POSTGRES=1`).
pub async fn empty_databases() -> Vec<(String, String)> {
    let n = rand_suffix();
    let file = std::env::temp_dir().join(format!("mars-empty-{n}.db"));
    let mut out = vec![(
        "sqlite".to_owned(),
        format!("sqlite://{}?mode=rwc", file.display()),
    )];
    let admin = std::env::var("MARS_TEST_POSTGRES")
        .unwrap_or_else(|_| "postgres://mars:mars@localhost/mars_test".into());
    match Store::connect(&admin).await {
        Ok(a) => {
            let db = format!("marsq_empty_{n}");
            sqlx::query(&format!("CREATE DATABASE {db}"))
                .execute(a.pool())
                .await
                .expect("create test database");
            let Some(i) = admin.rfind('/') else {
                panic!("bad postgres url {admin}")
            };
            out.push(("postgres".to_owned(), format!("{}/{db}", &admin[..i])));
        }
        Err(e) => skip::skip_unless_required(
            "MARS_REQUIRE_POSTGRES",
            &format!("PostgreSQL unreachable at {admin} ({e}); SQLite alone"),
        ),
    }
    out
}

/// Applies the first `version` migrations to the database at `url` as an
/// older MARS did (recorded in `mars_migrations`), and returns a plain
/// connection pool to it, for a test to fill as that version would.
pub async fn migrated_to(url: &str, version: usize) -> sqlx::AnyPool {
    sqlx::any::install_default_drivers();
    let pool = sqlx::any::AnyPoolOptions::new()
        .max_connections(1)
        .connect(url)
        .await
        .expect("connect");
    let backend = if url.starts_with("sqlite") {
        crate::Backend::Sqlite
    } else {
        crate::Backend::Postgres
    };
    sqlx::query(
        "CREATE TABLE mars_migrations (version INTEGER PRIMARY KEY, applied_ms BIGINT NOT NULL)",
    )
    .execute(&pool)
    .await
    .expect("migrations table");
    for (i, statements) in crate::sql::migrations(backend)
        .iter()
        .take(version)
        .enumerate()
    {
        for stmt in statements {
            sqlx::query(stmt).execute(&pool).await.expect(stmt);
        }
        sqlx::query("INSERT INTO mars_migrations (version, applied_ms) VALUES ($1, 0)")
            .bind(i as i64 + 1)
            .execute(&pool)
            .await
            .expect("recorded");
    }
    pool
}

/// The number of migrations this version of MARS knows.
pub fn migration_count() -> usize {
    crate::sql::migrations(crate::Backend::Sqlite).len()
}

/// The built-in agents' report on the doorway fixture
/// (`tests/fixtures/doorway-blocked-by-chair.json`): a plan of several commands.
pub fn doorway_report() -> mars_core::Report {
    let scene: mars_core::SceneDescription = mars_core::parse_json(
        &std::fs::read_to_string(format!(
            "{}/../tests/fixtures/doorway-blocked-by-chair.json",
            env!("CARGO_MANIFEST_DIR")
        ))
        .expect("fixture"),
    )
    .expect("scene");
    mars_core::analyze(
        &scene,
        &mars_core::UserProfile::default(),
        &mars_core::RobotProfile::default(),
        mars_core::Ablation::default(),
    )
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
    stored_analysis(s, report, None, room_id)
        .await
        .plan
        .expect("a plan")
        .id
}

/// Stores `report` as an analysis of the stored photo `photo_hash` (or of
/// no photo) in room `room_id`, if any, with the preset profiles "default"
/// and "assistant", as perception would store it.
pub async fn stored_analysis(
    s: &Store,
    report: &mars_core::Report,
    photo_hash: Option<&str>,
    room_id: Option<i64>,
) -> crate::plans::AnalysisRecord {
    use crate::profiles::ProfileKind;
    let mut versions = Vec::new();
    for (kind, preset) in [
        (ProfileKind::Person, "default"),
        (ProfileKind::Robot, "assistant"),
    ] {
        let id = s
            .profiles()
            .profile_by_name(kind, preset)
            .await
            .expect("preset");
        versions.push(
            s.profiles()
                .latest_profile(id)
                .await
                .expect("version")
                .version_id,
        );
    }
    s.plans()
        .create_analysis(
            &crate::plans::NewAnalysis {
                created_by: "user:test",
                parent_id: None,
                photo_hash,
                depth_hash: None,
                profile_version_id: versions[0],
                robot_version_id: versions[1],
                report,
                room_id,
            },
            &crate::plans::AnalysisAlerts::default(),
        )
        .await
        .expect("analysis")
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

/// Registers `n` robots `r<i>` on `s`, each with a one-command plan `p<i>`.
pub async fn fleet_on(s: &Store, n: usize) -> Vec<crate::robots::RobotId> {
    let mut robots = Vec::new();
    for i in 0..n {
        let (r, _) = s
            .robots()
            .register_robot(&format!("r{i}"))
            .await
            .expect("robot");
        s.queue()
            .enqueue(
                &format!("p{i}"),
                r,
                &commands(1),
                3,
                &Actor::Other("caregiver:1".into()),
            )
            .await
            .expect("enqueue");
        robots.push(r);
    }
    robots
}

/// Checks the leases of [`fleet_on`]'s robots, taken in one batch in which
/// the audit line of robot `refused` (an index) failed with "disk full": that
/// lease alone failed and its claim was rolled back, every other robot got
/// its own plan's command; then, with `drop_trigger` run, the refused robot
/// leases its command at its first attempt.
pub async fn one_refused_in_a_batch(
    s: &Store,
    robots: &[crate::robots::RobotId],
    leased: Vec<Result<Option<crate::queue::Leased>, crate::queue::QueueError>>,
    refused: usize,
    drop_trigger: &str,
) {
    use crate::queue::{CommandStatus, QueueError};
    for (i, l) in leased.into_iter().enumerate() {
        if i == refused {
            assert!(
                matches!(&l, Err(QueueError::Store(e)) if e.to_string().contains("disk full")),
                "{l:?}"
            );
        } else {
            assert_eq!(
                l.expect("lease").expect("a command").plan_id,
                format!("p{i}")
            );
        }
    }
    let status: String = sqlx::query_scalar("SELECT status FROM commands WHERE plan_id = $1")
        .bind(format!("p{refused}"))
        .fetch_one(s.pool())
        .await
        .expect("status");
    assert_eq!(
        status,
        CommandStatus::Queued.as_str(),
        "the refused claim was rolled back"
    );
    sqlx::raw_sql(drop_trigger)
        .execute(s.pool())
        .await
        .expect("drop trigger");
    let l = s
        .queue()
        .lease(robots[refused], 30_000)
        .await
        .expect("lease")
        .expect("a command");
    assert_eq!(
        (l.plan_id.as_str(), l.attempt),
        (format!("p{refused}").as_str(), 1)
    );
}

/// Approves plan `id` for `robot` as the server's plans service does (the
/// basis read, its commands made by `mars_core::command::approval`, one
/// transaction), for this crate's tests, which link no server.
pub async fn approve(
    s: &Store,
    id: &str,
    robot: crate::robots::RobotId,
    comment: Option<&str>,
    actor: &Actor,
    max_attempts: u32,
) -> Result<crate::plans::PlanRecord, crate::plans::PlanError> {
    let basis = s.plans().approval_basis(id).await?;
    let approval = mars_core::command::approval(&basis.plan, &basis.scene, None, basis.assessed_ms)
        .map_err(|e| crate::plans::PlanError::Invalid(e.to_string()))?;
    s.plans()
        .queue_approved(&basis.approved(id, robot, &approval, comment, actor, max_attempts))
        .await
}
