//! Backups of a SQLite database taken while robots lease and ack, and put
//! back with `restore`: every copy holds each lease and ack whole, loses
//! and doubles no command, and runs on to the end with no command done
//! twice. A restore checks what it is given before it replaces anything.

use mars_storage::backup::{self, BackupError};
use mars_storage::queue::Outcome;
use mars_storage::robots::RobotId;
use mars_storage::testing::{commands, run_restored_queue};
use mars_storage::{Actor, Store};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::time::Duration;

const ROBOTS: usize = 8;
const PLANS: usize = 2;
const COMMANDS: u32 = 4;
/// A robot's lease, ms: short, so a copy's leases in flight run out soon.
const LEASE_MS: i64 = 300;

/// A fresh path in a folder of this test run.
fn temp(name: &str) -> PathBuf {
    static N: AtomicU64 = AtomicU64::new(0);
    let dir = std::env::temp_dir().join(format!("mars-backup-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir.join(format!("{}-{name}", N.fetch_add(1, Ordering::Relaxed)))
}

fn url(p: &std::path::Path) -> String {
    format!("sqlite://{}", p.display())
}

/// Each robot's plans, `r<i>-p<j>`, of [`COMMANDS`] commands each.
async fn fleet(s: &Store) -> Vec<RobotId> {
    let mut robots = Vec::new();
    for i in 0..ROBOTS {
        let (r, _) = s
            .robots()
            .register_robot(&format!("r{i}"))
            .await
            .expect("robot");
        for j in 0..PLANS {
            s.queue()
                .enqueue(
                    &format!("r{i}-p{j}"),
                    r,
                    &commands(COMMANDS),
                    3,
                    &Actor::from("test"),
                )
                .await
                .expect("enqueue");
        }
        robots.push(r);
    }
    robots
}

#[tokio::test]
async fn a_backup_taken_while_robots_run_restores_to_a_queue_that_lost_and_doubled_nothing() {
    let live = temp("live.db");
    let s = Store::connect(&url(&live)).await.expect("sqlite");
    let robots = fleet(&s).await;
    let total = ROBOTS * PLANS * COMMANDS as usize;
    let running = Arc::new(AtomicBool::new(true));
    // Robots and copies go in step, whatever the machine's speed: a robot
    // takes its next command only once as many copies exist as it has
    // done commands, and the next copy waits for an ack since the last.
    // So every copy but the first is taken after some ack and before the
    // last, while robots lease and ack beside it.
    let (made, copies_made) = tokio::sync::watch::channel(0usize);
    let acks = Arc::new(AtomicUsize::new(0));
    let tasks: Vec<_> = robots
        .iter()
        .map(|&r| {
            let s = s.clone();
            let mut copies_made = copies_made.clone();
            let acks = acks.clone();
            tokio::spawn(async move {
                let mut done = 0;
                loop {
                    copies_made.wait_for(|&c| c >= done).await.expect("copies");
                    let Some(l) = s.queue().lease(r, LEASE_MS).await.expect("lease") else {
                        break;
                    };
                    s.queue()
                        .ack(r, l.id, &l.lease_token, &Outcome::Succeeded)
                        .await
                        .expect("ack");
                    done += 1;
                    acks.fetch_add(1, Ordering::SeqCst);
                }
            })
        })
        .collect();
    let watcher = {
        let running = running.clone();
        let tasks = tasks;
        tokio::spawn(async move {
            for t in tasks {
                t.await.expect("robot");
            }
            running.store(false, Ordering::SeqCst);
        })
    };
    let mut copies = Vec::new();
    while running.load(Ordering::SeqCst) {
        let acked = acks.load(Ordering::SeqCst);
        let file = temp("copy.db");
        let copied = s
            .backup_to(&file, &Actor::from("test"))
            .await
            .expect("backup");
        assert_eq!(copied.path, file);
        copies.push(file);
        made.send_replace(copies.len());
        while running.load(Ordering::SeqCst) && acks.load(Ordering::SeqCst) == acked {
            tokio::time::sleep(Duration::from_millis(1)).await;
        }
    }
    watcher.await.expect("robots");
    let mut mid_way = 0;
    for file in &copies {
        let to = temp("restored.db");
        backup::restore(file, &url(&to), false, &Actor::from("test"))
            .await
            .expect("restore");
        let r = Store::connect(&url(&to)).await.expect("restored");
        // None lost, none doubled.
        for i in 0..ROBOTS {
            for j in 0..PLANS {
                let (n, seqs): (i64, i64) = sqlx::query_as(
                    "SELECT COUNT(*), COUNT(DISTINCT seq) FROM commands WHERE plan_id = $1",
                )
                .bind(format!("r{i}-p{j}"))
                .fetch_one(r.pool())
                .await
                .expect("count");
                assert_eq!((n, seqs), (i64::from(COMMANDS), i64::from(COMMANDS)));
            }
        }
        // Each lease and ack whole, and it runs on to the end with nothing
        // delivered twice.
        let q = run_restored_queue(&r, Duration::from_secs(10))
            .await
            .unwrap_or_else(|e| panic!("{}: {e}", file.display()));
        assert_eq!(q.commands, total);
        if q.done_then > 0 && q.done_then < total {
            mid_way += 1;
        }
        let restores: i64 =
            sqlx::query_scalar("SELECT COUNT(*) FROM audit WHERE action = 'restore'")
                .fetch_one(r.pool())
                .await
                .expect("audit");
        assert_eq!(
            restores, 1,
            "the restore is audited in the restored database"
        );
    }
    assert!(
        mid_way > 0,
        "no copy of {} caught the robots mid-way",
        copies.len()
    );
    let backups: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM audit WHERE action = 'backup'")
        .fetch_one(s.pool())
        .await
        .expect("audit");
    assert_eq!(backups as usize, copies.len(), "each backup is audited");
}

#[tokio::test]
async fn a_restore_checks_the_copy_and_replaces_only_when_asked() {
    let live = temp("live.db");
    let s = Store::connect(&url(&live)).await.expect("sqlite");
    fleet(&s).await;
    let copy = temp("copy.db");
    s.backup_to(&copy, &Actor::from("test"))
        .await
        .expect("backup");
    // A backup never writes over a file.
    assert!(matches!(
        s.backup_to(&copy, &Actor::from("test")).await,
        Err(BackupError::Exists(p)) if p == copy
    ));
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::metadata(&copy).expect("meta").permissions().mode();
        assert_eq!(mode & 0o777, 0o600, "a copy of a home is its owner's only");
    }
    // Not a database, a damaged one, one MARS did not make: refused, and
    // the database in place is untouched.
    let target = temp("target.db");
    let t = Store::connect(&url(&target)).await.expect("target");
    t.robots().register_robot("kept").await.expect("robot");
    drop(t);
    let garbage = temp("garbage.db");
    std::fs::write(&garbage, b"not a database at all, just words").expect("write");
    let damaged = temp("damaged.db");
    let mut bytes = std::fs::read(&copy).expect("read");
    for b in bytes.iter_mut().skip(4096).step_by(7).take(4000) {
        *b = !*b;
    }
    std::fs::write(&damaged, &bytes).expect("write");
    let other = temp("other.db");
    {
        use sqlx::Connection;
        let mut c = sqlx::AnyConnection::connect(&format!("{}?mode=rwc", url(&other)))
            .await
            .expect("other");
        sqlx::query("CREATE TABLE notes (words TEXT)")
            .execute(&mut c)
            .await
            .expect("table");
    }
    for (file, what) in [(&garbage, "garbage"), (&damaged, "damaged")] {
        let e = backup::restore(file, &url(&target), true, &Actor::from("test"))
            .await
            .expect_err(what);
        assert!(matches!(e, BackupError::Damaged { .. }), "{what}: {e}");
    }
    let e = backup::restore(&other, &url(&target), true, &Actor::from("test"))
        .await
        .expect_err("other");
    assert!(matches!(e, BackupError::NotMars(_)), "{e}");
    // Without --replace a database there stays.
    let e = backup::restore(&copy, &url(&target), false, &Actor::from("test"))
        .await
        .expect_err("exists");
    assert!(matches!(e, BackupError::Exists(_)), "{e}");
    let t = Store::connect(&url(&target)).await.expect("target");
    let names: Vec<String> = t
        .robots()
        .list(i64::MAX)
        .await
        .expect("robots")
        .into_iter()
        .map(|r| r.name)
        .collect();
    assert_eq!(names, ["kept"], "nothing was replaced");
    drop(t);
    // With it, the copy takes its place.
    backup::restore(&copy, &url(&target), true, &Actor::from("test"))
        .await
        .expect("replace");
    let t = Store::connect(&url(&target)).await.expect("target");
    let n = t.robots().list(i64::MAX).await.expect("robots").len();
    assert_eq!(n, ROBOTS);
}

#[tokio::test]
async fn postgresql_is_backed_up_with_its_own_tools() {
    for (name, s) in mars_storage::testing::stores().await {
        if s.backend() != mars_storage::Backend::Postgres {
            continue;
        }
        let e = s
            .backup_to(&temp("pg.db"), &Actor::from("test"))
            .await
            .expect_err(&name);
        assert!(matches!(e, BackupError::NotSqlite), "{e}");
        assert!(e.to_string().contains("pg_dump"), "{e}");
    }
    let e = backup::restore(
        &temp("none.db"),
        "postgres://mars:mars@localhost/mars_test",
        true,
        &Actor::from("test"),
    )
    .await
    .expect_err("postgres");
    assert!(matches!(e, BackupError::NotSqlite), "{e}");
}
