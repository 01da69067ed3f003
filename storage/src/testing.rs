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

/// What a restored copy of a live queue held.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RestoredQueue {
    /// Commands in the copy.
    pub commands: usize,
    /// Of those, done when the copy was made.
    pub done_then: usize,
}

/// Checks the queue of a restored copy `r` and runs it to the end, as its
/// robots would after a restore: every plan's commands whole (one per
/// step, from 0), each lease and ack in the copy with its audit line; then
/// every command not done in the copy is delivered and done once (a lease
/// in flight when the copy was made runs out first, within `wait`), and no
/// command done in the copy is delivered again. `Err` names the broken
/// invariant.
pub async fn run_restored_queue(
    r: &Store,
    wait: std::time::Duration,
) -> Result<RestoredQueue, String> {
    use crate::queue::{CommandStatus, Outcome};
    use crate::robots::RobotId;
    fn e(what: &'static str) -> impl Fn(sqlx::Error) -> String {
        move |err| format!("{what}: {err}")
    }
    let plans: Vec<(String, i64, i64, i64)> = sqlx::query_as(
        "SELECT plan_id, COUNT(*), COUNT(DISTINCT seq), MAX(seq) FROM commands GROUP BY plan_id",
    )
    .fetch_all(r.pool())
    .await
    .map_err(e("plans"))?;
    for (plan, n, seqs, last) in &plans {
        if *n != *seqs || *last != *n - 1 {
            return Err(format!(
                "plan {plan}: {n} commands, {seqs} steps, the last {last}: a command lost or doubled"
            ));
        }
    }
    // An approved plan not finished holds its commands.
    let bare: Vec<(String,)> = sqlx::query_as(
        "SELECT id FROM plans p WHERE status IN ($1, $2)
         AND NOT EXISTS (SELECT 1 FROM commands c WHERE c.plan_id = p.id)",
    )
    .bind(crate::plans::PlanStatus::Queued.as_str())
    .bind(crate::plans::PlanStatus::InProgress.as_str())
    .fetch_all(r.pool())
    .await
    .map_err(e("approved plans"))?;
    if let Some((plan,)) = bare.first() {
        return Err(format!(
            "plan {plan} is approved with no command in the copy"
        ));
    }
    let done = CommandStatus::Done.as_str();
    let before: Vec<(i64, i64, String, i64)> =
        sqlx::query_as("SELECT id, robot_id, status, attempts FROM commands ORDER BY id")
            .fetch_all(r.pool())
            .await
            .map_err(e("commands"))?;
    let lines = |action: &'static str, id: i64| async move {
        sqlx::query_scalar::<_, i64>(
            "SELECT COUNT(*) FROM audit WHERE action = $1 AND subject = $2",
        )
        .bind(action)
        .bind(format!("command:{id}"))
        .fetch_one(r.pool())
        .await
        .map_err(e("audit"))
    };
    for (id, _, status, attempts) in &before {
        let leases = lines("lease", *id).await?;
        if leases != *attempts {
            return Err(format!(
                "command {id}: {attempts} attempts, {leases} lease lines"
            ));
        }
        let acks = lines("ack", *id).await?;
        if acks != i64::from(status == done) {
            return Err(format!("command {id} is {status} with {acks} ack lines"));
        }
    }
    let mut robots: Vec<i64> = before.iter().map(|c| c.1).collect();
    robots.sort_unstable();
    robots.dedup();
    let deadline = tokio::time::Instant::now() + wait;
    for robot in robots.into_iter().map(RobotId) {
        loop {
            match r
                .queue()
                .lease(robot, 30_000)
                .await
                .map_err(|e| e.to_string())?
            {
                Some(l) => {
                    match before.iter().find(|c| c.0 == l.id) {
                        None => return Err(format!("command {} was not in the copy", l.id)),
                        Some(c) if c.2 == done => {
                            return Err(format!("command {} was done and delivered again", l.id));
                        }
                        Some(_) => {}
                    }
                    r.queue()
                        .ack(robot, l.id, &l.lease_token, &Outcome::Succeeded)
                        .await
                        .map_err(|e| e.to_string())?;
                }
                None => {
                    let left: i64 = sqlx::query_scalar(
                        "SELECT COUNT(*) FROM commands WHERE robot_id = $1 AND status <> $2",
                    )
                    .bind(robot.0)
                    .bind(done)
                    .fetch_one(r.pool())
                    .await
                    .map_err(e("left"))?;
                    if left == 0 {
                        break;
                    }
                    if tokio::time::Instant::now() >= deadline {
                        return Err(format!("robot {robot:?}: {left} commands never delivered"));
                    }
                    tokio::time::sleep(std::time::Duration::from_millis(50)).await;
                }
            }
        }
    }
    for (id, ..) in &before {
        let acks = lines("ack", *id).await?;
        if acks != 1 {
            return Err(format!("command {id} done {acks} times"));
        }
    }
    let running: Vec<(String, String)> =
        sqlx::query_as("SELECT id, status FROM plans WHERE status IN ($1, $2)")
            .bind(crate::plans::PlanStatus::Queued.as_str())
            .bind(crate::plans::PlanStatus::InProgress.as_str())
            .fetch_all(r.pool())
            .await
            .map_err(e("plans after"))?;
    if let Some((plan, status)) = running.first() {
        return Err(format!(
            "plan {plan} is still {status} with every command done"
        ));
    }
    Ok(RestoredQueue {
        commands: before.len(),
        done_then: before.iter().filter(|c| c.2 == done).count(),
    })
}
