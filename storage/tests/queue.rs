//! The command queue against SQLite always and PostgreSQL when it is
//! reachable (`MARS_TEST_POSTGRES`, default postgres://mars:mars@localhost/mars_test;
//! `./scripts/test.sh` starts it and sets `MARS_REQUIRE_POSTGRES=1`, which
//! turns "unreachable" into a failure). Each test gets a fresh database.

use mars_storage::Actor;
use mars_storage::Store;
use mars_storage::queue::{Acked, CommandStatus, Outcome, QueueError};
use mars_storage::robots::Token;
use std::collections::HashSet;
use std::time::Duration;

/// Alerts nobody has taken on yet.
const OPEN: mars_storage::alerts::AlertQuery = mars_storage::alerts::AlertQuery {
    state: Some(mars_storage::alerts::AlertState::Open),
    active: false,
    room: None,
};

use mars_storage::testing::{commands, rand_suffix, stores, stores_with_urls};

use mars_storage::testing::doorway_report;

/// The statuses of a plan's commands, in order.
async fn statuses(s: &Store, plan: &str) -> Vec<CommandStatus> {
    s.queue()
        .plan_status(plan)
        .await
        .expect("status")
        .into_iter()
        .map(|(_, status, _)| status)
        .collect()
}

/// Stores `report` as an analysis with the preset profiles; its draft plan's id.
async fn draft_plan(s: &Store, report: &mars_core::Report) -> String {
    mars_storage::testing::draft_plan(s, report, None).await
}

#[tokio::test]
async fn commands_of_a_plan_are_delivered_in_order_one_at_a_time() {
    for (name, s) in stores().await {
        let (robot, _) = s.robots().register_robot("r1").await.expect("robot");
        s.queue()
            .enqueue(
                "plan-1",
                robot,
                &commands(3),
                3,
                &Actor::from("caregiver:1"),
            )
            .await
            .expect("enqueue");
        let mut ids = Vec::new();
        for seq in 0..3 {
            let l = s
                .queue()
                .lease(robot, 30_000)
                .await
                .expect("lease")
                .expect("a command");
            assert_eq!((l.seq, l.attempt), (seq, 1), "{name}");
            ids.push(l.id);
            // While this lease lives, nothing else is handed out.
            assert!(
                s.queue()
                    .lease(robot, 30_000)
                    .await
                    .expect("lease")
                    .is_none(),
                "{name}"
            );
            assert_eq!(
                s.queue()
                    .ack(robot, l.id, &l.lease_token, &Outcome::Succeeded)
                    .await
                    .expect("ack"),
                Acked::Recorded
            );
        }
        assert!(
            s.queue()
                .lease(robot, 30_000)
                .await
                .expect("lease")
                .is_none(),
            "{name}: all done"
        );
        let st = s.queue().plan_status("plan-1").await.expect("status");
        assert!(
            st.iter()
                .all(|(_, status, _)| *status == CommandStatus::Done),
            "{name}: {st:?}"
        );
        // Each lease and each ack has its line: who, which command, what.
        let log = s.audit_log().await.expect("audit");
        let lines = |action: &str| -> Vec<(String, String, String)> {
            log.iter()
                .filter(|r| r.action == action)
                .map(|r| (r.actor.to_string(), r.subject.to_string(), r.detail.clone()))
                .collect()
        };
        let line = |id: &i64, detail: &str| {
            (
                format!("robot:{}", robot.0),
                format!("command:{id}"),
                detail.to_owned(),
            )
        };
        assert_eq!(
            lines("lease"),
            ids.iter()
                .map(|id| line(id, "attempt 1"))
                .collect::<Vec<_>>(),
            "{name}"
        );
        assert_eq!(
            lines("ack"),
            ids.iter().map(|id| line(id, "done")).collect::<Vec<_>>(),
            "{name}"
        );
        // A plan is queued once; the second time changes nothing.
        let again = s
            .queue()
            .enqueue(
                "plan-1",
                robot,
                &commands(3),
                3,
                &Actor::from("caregiver:1"),
            )
            .await;
        assert!(
            matches!(again, Err(QueueError::AlreadyQueued(_))),
            "{name}: {again:?}"
        );
        assert_eq!(
            s.queue().plan_status("plan-1").await.expect("status").len(),
            3
        );
    }
}

#[tokio::test]
async fn an_expired_lease_is_redelivered_and_a_stale_ack_changes_nothing() {
    for (name, s) in stores().await {
        let (robot, _) = s.robots().register_robot("r1").await.expect("robot");
        s.queue()
            .enqueue("p", robot, &commands(2), 3, &Actor::from("caregiver:1"))
            .await
            .expect("enqueue");
        let first = s
            .queue()
            .lease(robot, 1)
            .await
            .expect("lease")
            .expect("cmd");
        tokio::time::sleep(Duration::from_millis(20)).await;
        // The robot vanished: its heartbeat comes too late, and the command comes back.
        assert!(
            matches!(
                s.queue()
                    .heartbeat(robot, first.id, &first.lease_token, 30_000)
                    .await,
                Err(QueueError::StaleLease(_))
            ),
            "{name}"
        );
        let second = s
            .queue()
            .lease(robot, 30_000)
            .await
            .expect("lease")
            .expect("redelivered");
        assert_eq!((second.id, second.attempt), (first.id, 2), "{name}");
        assert_ne!(second.lease_token, first.lease_token);
        let stale = s
            .queue()
            .ack(robot, first.id, &first.lease_token, &Outcome::Succeeded)
            .await;
        assert!(
            matches!(stale, Err(QueueError::StaleLease(_))),
            "{name}: {stale:?}"
        );
        assert_eq!(
            s.queue().plan_status("p").await.expect("st")[0].1,
            CommandStatus::Leased
        );
        // Heartbeats keep a live lease alive.
        let until = s
            .queue()
            .heartbeat(robot, second.id, &second.lease_token, 60_000)
            .await
            .expect("heartbeat");
        assert!(until > second.lease_until_ms);
        s.queue()
            .ack(robot, second.id, &second.lease_token, &Outcome::Succeeded)
            .await
            .expect("ack");
        // The same ack again: nothing changes; a contradicting one is refused.
        assert_eq!(
            s.queue()
                .ack(robot, second.id, &second.lease_token, &Outcome::Succeeded)
                .await
                .expect("repeat"),
            Acked::AlreadyRecorded
        );
        let contra = s
            .queue()
            .ack(
                robot,
                second.id,
                &second.lease_token,
                &Outcome::Failed("x".into()),
            )
            .await;
        assert!(
            matches!(contra, Err(QueueError::Conflict { .. })),
            "{name}: {contra:?}"
        );
        assert_eq!(
            s.queue().plan_status("p").await.expect("st")[0].1,
            CommandStatus::Done
        );
    }
}

#[tokio::test]
async fn after_the_last_attempt_the_command_fails_the_rest_waits_and_an_alert_is_raised() {
    for (name, s) in stores().await {
        let (robot, _) = s.robots().register_robot("r1").await.expect("robot");
        s.queue()
            .enqueue("p", robot, &commands(3), 2, &Actor::from("caregiver:1"))
            .await
            .expect("enqueue");
        for attempt in 1..=2 {
            let l = s
                .queue()
                .lease(robot, 1)
                .await
                .expect("lease")
                .expect("cmd");
            assert_eq!(l.attempt, attempt, "{name}");
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        assert!(
            s.queue()
                .lease(robot, 30_000)
                .await
                .expect("lease")
                .is_none(),
            "{name}"
        );
        let st: Vec<&str> = s
            .queue()
            .plan_status("p")
            .await
            .expect("st")
            .into_iter()
            .map(|r| r.1.as_str())
            .collect();
        // The rest waits for the caregiver, undelivered.
        assert_eq!(st, ["failed", "queued", "queued"], "{name}");
        let alerts: Vec<String> = s
            .alerts()
            .alert_list(&OPEN)
            .await
            .expect("alerts")
            .into_iter()
            .map(|a| a.message)
            .collect();
        assert!(
            alerts.iter().any(|a| a.contains("2 attempts")
                && a.contains(
                    "the rest of the plan waits: retry the command, skip it, or cancel the rest"
                )),
            "{name}: {alerts:?}"
        );
        // A robot reporting failure (it aborted) holds its plan too.
        s.queue()
            .enqueue("q", robot, &commands(2), 3, &Actor::from("caregiver:1"))
            .await
            .expect("enqueue");
        let l = s
            .queue()
            .lease(robot, 30_000)
            .await
            .expect("lease")
            .expect("cmd");
        s.queue()
            .ack(
                robot,
                l.id,
                &l.lease_token,
                &Outcome::Failed("door locked".into()),
            )
            .await
            .expect("ack");
        let st: Vec<&str> = s
            .queue()
            .plan_status("q")
            .await
            .expect("st")
            .into_iter()
            .map(|r| r.1.as_str())
            .collect();
        assert_eq!(st, ["failed", "queued"], "{name}");
        assert!(
            s.queue()
                .lease(robot, 30_000)
                .await
                .expect("lease")
                .is_none(),
            "{name}"
        );
        assert!(
            s.alerts()
                .alert_list(&OPEN)
                .await
                .expect("alerts")
                .iter()
                .any(|a| a.message.contains("door locked"))
        );
    }
}

#[tokio::test]
async fn a_robot_that_never_comes_back_has_its_command_failed_by_the_sweeper() {
    for (name, url, s) in stores_with_urls().await {
        let other = Store::connect(&url).await.expect("second instance");
        let (robot, _) = s.robots().register_robot("r1").await.expect("robot");
        s.queue()
            .enqueue(
                "plan-1",
                robot,
                &commands(3),
                1,
                &Actor::from("caregiver:1"),
            )
            .await
            .expect("enqueue");
        // The robot takes its last attempt and vanishes.
        let l = s
            .queue()
            .lease(robot, 1)
            .await
            .expect("lease")
            .expect("a command");
        assert_eq!(l.attempt, 1);
        tokio::time::sleep(Duration::from_millis(20)).await;
        // Two instances sweep at once; the robot never polls again.
        let (a, b) = tokio::join!(s.queue().sweep_expired(), other.queue().sweep_expired());
        assert_eq!(
            a.expect("sweep") + b.expect("sweep"),
            1,
            "{name}: failed once"
        );
        let states = statuses(&s, "plan-1").await;
        assert_eq!(states[0], CommandStatus::Failed, "{name}");
        assert!(
            states[1..].iter().all(|st| *st == CommandStatus::Queued),
            "{name}: the rest waits for the caregiver: {states:?}"
        );
        let alerts = s
            .alerts()
            .alert_list(&Default::default())
            .await
            .expect("alerts");
        let about: Vec<_> = alerts
            .iter()
            .filter(|a| a.subject.to_string() == format!("command:{}", l.id))
            .collect();
        assert_eq!(about.len(), 1, "{name}: one alert");
        assert_eq!(
            s.queue().sweep_expired().await.expect("sweep"),
            0,
            "{name}: nothing left"
        );
    }
}

#[tokio::test]
async fn a_robot_back_after_its_last_lease_expired_finds_the_command_failed() {
    for (name, s) in stores().await {
        let (robot, _) = s.robots().register_robot("r1").await.expect("robot");
        s.queue()
            .enqueue(
                "plan-1",
                robot,
                &commands(2),
                1,
                &Actor::from("caregiver:1"),
            )
            .await
            .expect("enqueue");
        let l = s
            .queue()
            .lease(robot, 1)
            .await
            .expect("lease")
            .expect("a command");
        tokio::time::sleep(Duration::from_millis(20)).await;
        // No sweeper ran: the robot's next lease fails the command itself,
        // and the rest of the plan waits for the caregiver.
        assert!(
            s.queue()
                .lease(robot, 30_000)
                .await
                .expect("lease")
                .is_none(),
            "{name}"
        );
        let states = statuses(&s, "plan-1").await;
        assert_eq!(
            states,
            [CommandStatus::Failed, CommandStatus::Queued],
            "{name}"
        );
        let alerts = s
            .alerts()
            .alert_list(&Default::default())
            .await
            .expect("alerts");
        assert_eq!(
            alerts
                .iter()
                .filter(|a| a.subject.to_string() == format!("command:{}", l.id))
                .count(),
            1,
            "{name}: one alert"
        );
        let log = s.audit_log().await.expect("audit");
        assert!(
            log.iter().any(|r| r.action == "dead_letter"
                && r.subject.to_string() == format!("command:{}", l.id)),
            "{name}"
        );
        // Its ack now comes too late.
        assert!(
            s.queue()
                .ack(robot, l.id, &l.lease_token, &Outcome::Succeeded)
                .await
                .is_err(),
            "{name}"
        );
        assert_eq!(s.queue().sweep_expired().await.expect("sweep"), 0, "{name}");
    }
}

#[tokio::test]
async fn a_robot_never_sees_another_robots_commands_and_tokens_are_stored_hashed() {
    for (name, s) in stores().await {
        let (a, token_a) = s.robots().register_robot("a").await.expect("robot");
        let (b, _) = s.robots().register_robot("b").await.expect("robot");
        s.queue()
            .enqueue("p", a, &commands(1), 3, &Actor::from("caregiver:1"))
            .await
            .expect("enqueue");
        assert!(
            s.queue().lease(b, 30_000).await.expect("lease").is_none(),
            "{name}"
        );
        let l = s
            .queue()
            .lease(a, 30_000)
            .await
            .expect("lease")
            .expect("cmd");
        assert!(
            matches!(
                s.queue()
                    .ack(b, l.id, &l.lease_token, &Outcome::Succeeded)
                    .await,
                Err(QueueError::NotFound(_))
            ),
            "{name}"
        );
        assert!(
            matches!(
                s.queue().heartbeat(b, l.id, &l.lease_token, 1000).await,
                Err(QueueError::NotFound(_))
            ),
            "{name}"
        );
        assert_eq!(
            s.robots().authenticate_robot(&token_a).await.expect("auth"),
            Some(a)
        );
        assert_eq!(
            s.robots()
                .authenticate_robot(&Token::from_presented("mars_wrong"))
                .await
                .expect("auth"),
            None
        );
        let stored: Vec<(String,)> = sqlx::query_as("SELECT token_hash FROM robots")
            .fetch_all(s.pool())
            .await
            .expect("rows");
        assert!(
            stored
                .iter()
                .all(|(h,)| h.len() == 64 && !h.contains(token_a.expose())),
            "{name}"
        );
        assert_eq!(format!("{token_a:?}"), "Token(<redacted>)");
    }
}

/// Robots and two server instances (two pools on one database) lease and ack
/// concurrently: no command is ever leased twice in one attempt, every
/// command ends done exactly once.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn concurrent_robots_and_instances_never_lease_the_same_command_twice() {
    for (name, url, s) in stores_with_urls().await {
        // A second server instance: its own pool on the same database.
        let url_pool2 = Store::connect(&url).await.expect("second instance");
        let mut robots = Vec::new();
        for i in 0..4 {
            let (r, _) = s
                .robots()
                .register_robot(&format!("r{i}"))
                .await
                .expect("robot");
            for p in 0..3 {
                s.queue()
                    .enqueue(
                        &format!("plan-{i}-{p}"),
                        r,
                        &commands(4),
                        5,
                        &Actor::from("caregiver:1"),
                    )
                    .await
                    .expect("enqueue");
            }
            robots.push(r);
        }
        let seen = std::sync::Arc::new(tokio::sync::Mutex::new(HashSet::new()));
        let mut tasks = Vec::new();
        for (k, r) in robots.iter().copied().enumerate() {
            for instance in 0..2 {
                let store = if instance == 0 {
                    s.clone()
                } else {
                    url_pool2.clone()
                };
                let seen = seen.clone();
                let name = name.clone();
                tasks.push(tokio::spawn(async move {
                    let mut idle = 0;
                    while idle < 50 {
                        match store.queue().lease(r, 30_000).await.expect("lease") {
                            Some(l) => {
                                idle = 0;
                                assert!(
                                    seen.lock().await.insert((l.id, l.attempt)),
                                    "{name}: command {} leased twice",
                                    l.id
                                );
                                store
                                    .queue()
                                    .ack(r, l.id, &l.lease_token, &Outcome::Succeeded)
                                    .await
                                    .expect("ack");
                            }
                            None => {
                                idle += 1;
                                tokio::time::sleep(Duration::from_millis(2 + k as u64)).await;
                            }
                        }
                    }
                }));
            }
        }
        for t in tasks {
            t.await.expect("task");
        }
        assert_eq!(
            seen.lock().await.len(),
            4 * 3 * 4,
            "{name}: every command once"
        );
        for i in 0..4 {
            for p in 0..3 {
                let st = s
                    .queue()
                    .plan_status(&format!("plan-{i}-{p}"))
                    .await
                    .expect("st");
                assert!(
                    st.iter()
                        .all(|(_, status, attempts)| *status == CommandStatus::Done
                            && *attempts == 1),
                    "{name}: {st:?}"
                );
            }
        }
    }
}

/// A server that stops while a command is leased loses nothing: a new
/// instance on the same database redelivers it once the lease expires.
#[tokio::test]
async fn a_lease_outlives_the_server_that_granted_it() {
    let file = std::env::temp_dir().join(format!("mars-restart-{}.db", rand_suffix()));
    let url = format!("sqlite://{}", file.display());
    let first = Store::connect(&url).await.expect("store");
    let (robot, _) = first.robots().register_robot("r").await.expect("robot");
    first
        .queue()
        .enqueue("p", robot, &commands(1), 3, &Actor::from("caregiver:1"))
        .await
        .expect("enqueue");
    let l = first
        .queue()
        .lease(robot, 1)
        .await
        .expect("lease")
        .expect("cmd");
    first.pool().close().await;
    drop(first);
    tokio::time::sleep(Duration::from_millis(20)).await;
    let second = Store::connect(&url).await.expect("reopen");
    let again = second
        .queue()
        .lease(robot, 30_000)
        .await
        .expect("lease")
        .expect("redelivered");
    assert_eq!((again.id, again.attempt), (l.id, 2));
}

#[tokio::test]
async fn two_instances_approving_one_plan_at_once_queue_it_once() {
    let report = doorway_report();
    for (name, url, s) in stores_with_urls().await {
        let other = Store::connect(&url).await.expect("second instance");
        let (robot, _) = s.robots().register_robot("r1").await.expect("robot");
        for round in 0..5 {
            let plan = draft_plan(&s, &report).await;
            let (a, b) = (Actor::user("a"), Actor::user("b"));
            let (x, y) = tokio::join!(
                mars_storage::testing::approve(&s, &plan, robot, None, &a, 3),
                mars_storage::testing::approve(&other, &plan, robot, None, &b, 3)
            );
            let wins = [x.is_ok(), y.is_ok()].iter().filter(|w| **w).count();
            assert_eq!(wins, 1, "{name} round {round}: {x:?} {y:?}");
            let loser = if x.is_ok() { y } else { x };
            assert!(
                loser.is_err_and(|e| e.to_string().contains("already approved")),
                "{name}: the loser is told why"
            );
            let queued = s.queue().plan_status(&plan).await.expect("status");
            let n = queued.len();
            assert!(n >= 2);
            let seqs: HashSet<u32> = queued.iter().map(|(seq, _, _)| *seq).collect();
            assert_eq!(seqs.len(), n, "{name}: each command queued once");
        }
    }
}

/// An approval and an emergency stop of the same robot at once, the stop
/// through another instance as with two servers: whichever comes first,
/// nothing approved around the stop runs after it is resumed. Each starts
/// after a delay drawn from 0 to twice an unraced approval's time, so both
/// orders happen; the test fails when either never does.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn nothing_approved_before_or_during_an_emergency_stop_runs_after_resume() {
    const ROUNDS: usize = 40;
    let report = doorway_report();
    for (name, url, s) in stores_with_urls().await {
        let other = Store::connect(&url).await.expect("second instance");
        let (robot, _) = s.robots().register_robot("r1").await.expect("robot");
        // How long an approval takes here, with nothing racing it.
        let plan = draft_plan(&s, &report).await;
        let started = std::time::Instant::now();
        mars_storage::testing::approve(&s, &plan, robot, None, &Actor::user("a"), 3)
            .await
            .expect("approve");
        let approval = started.elapsed();
        other
            .robots()
            .emergency_stop(robot, &Actor::user("b"))
            .await
            .expect("stop");
        s.robots()
            .resume_robot(robot, &Actor::user("b"))
            .await
            .expect("resume");
        let (mut approved_first, mut stopped_first) = (0, 0);
        for round in 0..ROUNDS {
            let plan = draft_plan(&s, &report).await;
            let jitter = || approval.mul_f64(2.0 * rand::random::<f64>());
            let (wait_a, wait_s) = (jitter(), jitter());
            let (s2, o2, p2) = (s.clone(), other.clone(), plan.clone());
            let approve = tokio::spawn(async move {
                tokio::time::sleep(wait_a).await;
                mars_storage::testing::approve(&s2, &p2, robot, None, &Actor::user("a"), 3).await
            });
            let stop = tokio::spawn(async move {
                tokio::time::sleep(wait_s).await;
                o2.robots().emergency_stop(robot, &Actor::user("b")).await
            });
            let (approved, stopped) = (approve.await.expect("task"), stop.await.expect("task"));
            assert!(stopped.expect("stop"), "{name} round {round}");
            match &approved {
                Ok(_) => approved_first += 1,
                Err(e) if e.to_string().contains("emergency stop") => stopped_first += 1,
                Err(e) => panic!("{name} round {round}: the approval failed otherwise: {e}"),
            }
            s.robots()
                .resume_robot(robot, &Actor::user("b"))
                .await
                .expect("resume");
            let leased = s.queue().lease(robot, 30_000).await.expect("lease");
            assert!(
                leased.is_none(),
                "{name} round {round}: a command approved ({}) around a stop ran after resume",
                approved.is_ok()
            );
        }
        assert!(
            approved_first > 0 && stopped_first > 0,
            "{name}: in {ROUNDS} rounds the approval came first {approved_first} times and the stop {stopped_first} (an approval takes {approval:?}): the race was not run both ways"
        );
    }
}

#[tokio::test]
async fn an_approval_on_one_instance_wakes_the_robots_poll_on_another() {
    let report = doorway_report();
    for (name, url, s) in stores_with_urls().await {
        let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel();
        let listening = Store::listen_robots(&url, move |robot| {
            let _ = tx.send(robot);
        })
        .await
        .expect("listen");
        if name == "sqlite" {
            assert!(listening.is_none(), "one SQLite instance needs no wake-ups");
            continue;
        }
        let other = Store::connect(&url).await.expect("second instance");
        let (robot, _) = s.robots().register_robot("r1").await.expect("robot");
        let plan = draft_plan(&other, &report).await;
        mars_storage::testing::approve(&other, &plan, robot, None, &Actor::user("a"), 3)
            .await
            .expect("approve");
        let woken = tokio::time::timeout(Duration::from_secs(10), rx.recv())
            .await
            .expect("a wake-up arrives");
        assert_eq!(woken, Some(robot.0), "{name}");
        if let Some(h) = listening {
            h.abort();
        }
    }
}

#[cfg(unix)]
#[tokio::test]
async fn the_sqlite_file_and_its_new_folder_are_private_to_their_owner() {
    use std::os::unix::fs::PermissionsExt;
    let root = std::env::temp_dir().join(format!(
        "mars-private-{}",
        mars_storage::testing::rand_suffix()
    ));
    let dir = root.join("data");
    let db = dir.join("mars.db");
    let store = mars_storage::Store::connect(&format!("sqlite://{}", db.display()))
        .await
        .expect("connect");
    store.users().user_count().await.expect("usable");
    let mode =
        |p: &std::path::Path| std::fs::metadata(p).expect("metadata").permissions().mode() & 0o777;
    assert_eq!(mode(&db), 0o600, "database file");
    assert_eq!(mode(&dir), 0o700, "database folder");
    for side in ["mars.db-wal", "mars.db-shm"] {
        let p = dir.join(side);
        if p.exists() {
            assert_eq!(mode(&p) & 0o077, 0, "{side} is readable by others");
        }
    }
    drop(store);
    let _ = std::fs::remove_dir_all(&root);
}

/// A robot's state reports: online while it reports within the
/// limit, "connection lost" once silent past it, with one alert however
/// many sweeps (High while it holds a command), in touch again at its next
/// report; signing off is offline, not lost. Out of service, nothing is
/// dispatched to it and its queue waits; back in service, it is.
#[tokio::test]
async fn robots_report_their_state_lose_their_connection_and_go_out_of_service() {
    use mars_storage::robots::{Connection, RobotMode};
    for (name, s) in stores().await {
        let (robot, _) = s.robots().register_robot("r1").await.expect("robot");
        let (other, _) = s.robots().register_robot("r2").await.expect("robot");
        let info = |v: Vec<mars_storage::robots::RobotInfo>, id: i64| {
            v.into_iter().find(|r| r.id == id).expect("robot")
        };
        let r = info(s.robots().list(30_000).await.expect("robots"), robot.0);
        assert_eq!(r.connection, Connection::Offline, "{name}: never reported");
        assert_eq!(
            s.robots()
                .report_state(robot, RobotMode::Idle, Some(87))
                .await
                .expect("report"),
            Some((false, false))
        );
        s.robots()
            .report_state(other, RobotMode::Offline, None)
            .await
            .expect("report");
        let r = info(s.robots().list(30_000).await.expect("robots"), robot.0);
        assert_eq!(
            (r.connection, r.mode, r.battery_pct),
            (Connection::Online, Some(RobotMode::Idle), Some(87)),
            "{name}"
        );
        // It holds a command and goes silent.
        s.queue()
            .enqueue(
                "plan-1",
                robot,
                &commands(2),
                3,
                &Actor::from("caregiver:1"),
            )
            .await
            .expect("enqueue");
        s.queue()
            .lease(robot, 30_000)
            .await
            .expect("lease")
            .expect("a command");
        tokio::time::sleep(Duration::from_millis(30)).await;
        let r = info(s.robots().list(10).await.expect("robots"), robot.0);
        assert_eq!(r.connection, Connection::ConnectionLost, "{name}");
        assert_eq!(
            s.robots().sweep_lost_robots(10).await.expect("sweep"),
            [robot.0],
            "{name}: r2 signed off"
        );
        assert!(
            s.robots()
                .sweep_lost_robots(10)
                .await
                .expect("sweep")
                .is_empty(),
            "{name}: alerted once"
        );
        let alerts = s
            .alerts()
            .alert_list(&Default::default())
            .await
            .expect("alerts");
        let lost: Vec<_> = alerts
            .iter()
            .filter(|a| a.message.contains("connection lost"))
            .collect();
        assert_eq!(lost.len(), 1, "{name}: {alerts:?}");
        assert_eq!(
            lost[0].level,
            mars_storage::alerts::AlertLevel::Critical,
            "{name}: lost while executing"
        );
        assert!(
            lost[0]
                .message
                .contains("holds a command that may be half done"),
            "{name}"
        );
        // Back: in touch again, said so, and a later silence is alerted anew.
        s.robots()
            .report_state(robot, RobotMode::Executing, Some(80))
            .await
            .expect("report");
        let back = s
            .alerts()
            .alert(lost[0].id)
            .await
            .expect("alert")
            .expect("there");
        assert_eq!(
            back.state,
            mars_storage::alerts::AlertState::Resolved,
            "{name}"
        );
        assert_eq!(
            back.resolved.map(|r| r.reason),
            Some(format!("robot {} is in touch again (executing)", robot.0)),
            "{name}: resolved by the robot being back"
        );
        assert_eq!(
            info(s.robots().list(30_000).await.expect("robots"), robot.0).connection,
            Connection::Online
        );

        // Out of service: its next command waits; the answer to a report says so.
        let (r3, _) = s.robots().register_robot("r3").await.expect("robot");
        s.queue()
            .enqueue("plan-3", r3, &commands(1), 3, &Actor::from("caregiver:1"))
            .await
            .expect("enqueue");
        assert!(
            s.robots()
                .set_in_service(r3, false, &Actor::from("caregiver:1"))
                .await
                .expect("service")
        );
        assert!(
            s.queue().lease(r3, 30_000).await.expect("lease").is_none(),
            "{name}"
        );
        assert_eq!(
            s.robots()
                .report_state(r3, RobotMode::Idle, None)
                .await
                .expect("report"),
            Some((true, false))
        );
        let r = info(s.robots().list(30_000).await.expect("robots"), r3.0);
        assert!(
            r.out_of_service_ms.is_some() && r.queued == 1,
            "{name}: {r:?}"
        );
        assert!(
            s.robots()
                .set_in_service(r3, true, &Actor::from("caregiver:1"))
                .await
                .expect("service")
        );
        assert!(
            s.queue().lease(r3, 30_000).await.expect("lease").is_some(),
            "{name}"
        );
        let log = s.audit_log().await.expect("audit");
        for action in ["out_of_service", "in_service"] {
            assert!(log.iter().any(|l| l.action == action), "{name}: {action}");
        }
        assert!(
            !s.robots()
                .set_in_service(
                    mars_storage::robots::RobotId(9999),
                    false,
                    &Actor::from("caregiver:1")
                )
                .await
                .expect("service"),
            "{name}: no such robot"
        );
        assert_eq!(
            s.robots()
                .report_state(mars_storage::robots::RobotId(9999), RobotMode::Idle, None)
                .await
                .expect("report"),
            None
        );
    }
}

/// Feedback on a running command is kept with it, the latest
/// replacing the one before; a heartbeat without any keeps the last.
#[tokio::test]
async fn feedback_on_a_running_command_is_kept_with_it() {
    use mars_storage::queue::Feedback;
    for (name, s) in stores().await {
        let (robot, _) = s.robots().register_robot("r1").await.expect("robot");
        s.queue()
            .enqueue(
                "plan-f",
                robot,
                &commands(2),
                3,
                &Actor::from("caregiver:1"),
            )
            .await
            .expect("enqueue");
        let l = s
            .queue()
            .lease(robot, 30_000)
            .await
            .expect("lease")
            .expect("a command");
        for left in [3.0, 1.5] {
            let f = Feedback {
                distance_remaining_m: Some(left),
                ..Feedback::default()
            };
            s.queue()
                .heartbeat_with(robot, l.id, &l.lease_token, 30_000, Some(&f))
                .await
                .expect("heartbeat");
        }
        s.queue()
            .heartbeat(robot, l.id, &l.lease_token, 30_000)
            .await
            .expect("heartbeat");
        let c = s.queue().plan_commands("plan-f").await.expect("commands");
        assert_eq!(
            c[0].feedback.and_then(|f| f.distance_remaining_m),
            Some(1.5),
            "{name}"
        );
        assert!(c[0].feedback_ms.is_some(), "{name}");
        assert_eq!((c[1].feedback, c[1].feedback_ms), (None, None), "{name}");
    }
}

/// Stale plans do not run: a plan approved for a room that has a
/// newer analysis, or whose view of the home is older than the limit, is
/// held before its first delivery, with an alert and an audit line; its
/// commands leave the queue and the robot gets its next plan. Approved
/// again, it runs (the caregiver vouched for the home as of now).
#[tokio::test]
async fn a_plan_for_a_room_with_a_newer_analysis_or_too_old_is_held_until_approved_again() {
    use mars_storage::plans::PlanStatus;
    let report = doorway_report();
    for (name, s) in stores().await {
        let (robot, _) = s.robots().register_robot("r1").await.expect("robot");
        let room = s
            .rooms()
            .create_room("kitchen", &Actor::from("caregiver:1"))
            .await
            .expect("room")
            .id;
        let old = mars_storage::testing::draft_plan(&s, &report, Some(room)).await;
        mars_storage::testing::approve(&s, &old, robot, None, &Actor::from("caregiver:1"), 3)
            .await
            .expect("approve");
        // A newer photo of the kitchen, after the approval.
        tokio::time::sleep(Duration::from_millis(5)).await;
        let _newer = mars_storage::testing::draft_plan(&s, &report, Some(room)).await;
        assert!(
            s.queue()
                .lease_with(robot, 30_000, i64::MAX)
                .await
                .expect("lease")
                .is_none(),
            "{name}: nothing else to deliver"
        );
        let p = s.plans().plan(&old).await.expect("plan");
        assert_eq!(p.status, PlanStatus::Held, "{name}");
        assert!(
            p.comment
                .as_deref()
                .is_some_and(|c| c.contains("its room has a newer analysis")),
            "{name}: {:?}",
            p.comment
        );
        assert!(
            s.queue()
                .plan_status(&old)
                .await
                .expect("status")
                .is_empty(),
            "{name}"
        );
        let alerts = s
            .alerts()
            .alert_list(&Default::default())
            .await
            .expect("alerts");
        assert!(
            alerts
                .iter()
                .any(|a| a.subject.to_string() == format!("plan:{old}")
                    && a.message.contains("approve it again if it still fits")),
            "{name}: {alerts:?}"
        );
        assert!(
            s.audit_log()
                .await
                .expect("audit")
                .iter()
                .any(|l| l.action == "hold"),
            "{name}"
        );
        // Approved again: it runs, though the newer analysis is still there.
        let again = mars_storage::testing::approve(
            &s,
            &old,
            robot,
            Some("still fits"),
            &Actor::from("caregiver:1"),
            3,
        )
        .await
        .expect("approve again");
        assert_eq!(again.status, PlanStatus::Queued, "{name}");
        let l = s
            .queue()
            .lease_with(robot, 30_000, i64::MAX)
            .await
            .expect("lease")
            .expect("its first command");
        assert_eq!((l.plan_id.as_str(), l.seq), (old.as_str(), 0), "{name}");

        // Too old: a plan of another room with a 1 ms age limit is held;
        // the robot's next plan (no room, within any limit) still comes.
        let (r2, _) = s.robots().register_robot("r2").await.expect("robot");
        let aged = draft_plan(&s, &report).await;
        mars_storage::testing::approve(&s, &aged, r2, None, &Actor::from("caregiver:1"), 3)
            .await
            .expect("approve");
        tokio::time::sleep(Duration::from_millis(5)).await;
        assert!(
            s.queue()
                .lease_with(r2, 30_000, 1)
                .await
                .expect("lease")
                .is_none(),
            "{name}"
        );
        let p = s.plans().plan(&aged).await.expect("plan");
        assert_eq!(p.status, PlanStatus::Held, "{name}");
        assert!(
            p.comment
                .as_deref()
                .is_some_and(|c| c.contains("max_plan_age")),
            "{name}: {:?}",
            p.comment
        );
        // A held plan can be rejected instead.
        s.plans()
            .reject(&aged, "the chair moved", &Actor::from("caregiver:1"))
            .await
            .expect("reject");
        assert_eq!(
            s.plans().plan(&aged).await.expect("plan").status,
            PlanStatus::Rejected
        );
    }
}

/// A failed command waits for the caregiver's choice: retry it
/// (delivered again with fresh attempts), skip it (the plan goes on, done
/// when nothing is left), or cancel the rest; a robot confirms a cancel of
/// the command it runs with an ack `canceled`, which changes nothing else.
#[tokio::test]
async fn a_failed_command_waits_for_retry_skip_or_cancel_and_a_cancel_is_confirmed() {
    use mars_storage::plans::PlanStatus;
    let report = doorway_report();
    for (name, s) in stores().await {
        let (robot, _) = s.robots().register_robot("r1").await.expect("robot");
        let plan = draft_plan(&s, &report).await;
        mars_storage::testing::approve(&s, &plan, robot, None, &Actor::from("caregiver:1"), 3)
            .await
            .expect("approve");
        let n = s.queue().plan_status(&plan).await.expect("status").len();
        assert!(n >= 2, "{name}: {n} commands");
        let fail = |l: mars_storage::queue::Leased| {
            let s = s.clone();
            async move {
                s.queue()
                    .ack(
                        robot,
                        l.id,
                        &l.lease_token,
                        &Outcome::Failed("door locked".into()),
                    )
                    .await
                    .expect("ack")
            }
        };
        let l = s
            .queue()
            .lease(robot, 30_000)
            .await
            .expect("lease")
            .expect("first");
        fail(l).await;
        assert_eq!(
            s.plans().plan(&plan).await.expect("plan").status,
            PlanStatus::Failed
        );
        // Retry: the same command again, from its first attempt.
        s.plans()
            .resolve_failed(&plan, true, &Actor::from("caregiver:1"))
            .await
            .expect("retry");
        let l = s
            .queue()
            .lease(robot, 30_000)
            .await
            .expect("lease")
            .expect("again");
        assert_eq!((l.seq, l.attempt), (0, 1), "{name}");
        fail(l).await;
        // Skip: the plan goes on with the next command.
        s.plans()
            .resolve_failed(&plan, false, &Actor::from("caregiver:1"))
            .await
            .expect("skip");
        assert_eq!(
            s.plans().plan(&plan).await.expect("plan").status,
            PlanStatus::InProgress
        );
        let l = s
            .queue()
            .lease(robot, 30_000)
            .await
            .expect("lease")
            .expect("next");
        assert_eq!(l.seq, 1, "{name}");
        // Not failed now: nothing to retry or skip, and the refusal says so.
        let refused = s
            .plans()
            .resolve_failed(&plan, true, &Actor::from("caregiver:1"))
            .await
            .expect_err("not failed");
        assert!(
            refused.to_string().ends_with(
                "is in_progress: only a plan whose command failed can be retried or skipped"
            ),
            "{name}: {refused}"
        );
        // Cancelled while it runs: the robot's heartbeat says so, its
        // confirmation is recorded, the rest is cancelled.
        s.plans()
            .cancel_plan(&plan, &Actor::from("caregiver:1"))
            .await
            .expect("cancel");
        assert!(matches!(
            s.queue()
                .heartbeat(robot, l.id, &l.lease_token, 30_000)
                .await,
            Err(QueueError::Cancelled { .. })
        ));
        assert_eq!(
            s.queue()
                .ack(robot, l.id, &l.lease_token, &Outcome::Canceled)
                .await
                .expect("confirm"),
            Acked::Recorded
        );
        let st = statuses(&s, &plan).await;
        assert_eq!(st[0], CommandStatus::Skipped, "{name}");
        assert!(
            st[1..].iter().all(|c| *c == CommandStatus::Cancelled),
            "{name}: {st:?}"
        );
        let log = s.audit_log().await.expect("audit");
        for action in ["retry", "skip", "cancel", "cancel_confirmed"] {
            assert!(log.iter().any(|l| l.action == action), "{name}: {action}");
        }

        // The rest of a plan whose command failed can be cancelled; a
        // robot cannot call a failure a cancel.
        let (r2, _) = s.robots().register_robot("r2").await.expect("robot");
        let other = draft_plan(&s, &report).await;
        mars_storage::testing::approve(&s, &other, r2, None, &Actor::from("caregiver:1"), 3)
            .await
            .expect("approve");
        let l = s
            .queue()
            .lease(r2, 30_000)
            .await
            .expect("lease")
            .expect("first");
        s.queue()
            .ack(r2, l.id, &l.lease_token, &Outcome::Canceled)
            .await
            .expect_err("nobody asked for a cancel");
        s.queue()
            .ack(r2, l.id, &l.lease_token, &Outcome::Failed("stuck".into()))
            .await
            .expect("ack");
        s.plans()
            .cancel_plan(&other, &Actor::from("caregiver:1"))
            .await
            .expect("cancel the rest");
        assert_eq!(
            s.plans().plan(&other).await.expect("plan").status,
            PlanStatus::Cancelled
        );
        assert!(
            s.queue().lease(r2, 30_000).await.expect("lease").is_none(),
            "{name}"
        );
    }
}

/// A robot's token is remembered by the instance it works on, and checked
/// again by every lease, heartbeat and ack: rotated or revoked on another
/// instance (another process: the command line), it stops at once, and
/// the refused request changes nothing.
#[tokio::test]
async fn a_token_rotated_or_revoked_elsewhere_stops_leases_heartbeats_and_acks_at_once() {
    for (name, url, s) in stores_with_urls().await {
        let other = Store::connect(&url).await.expect("second instance");
        let (robot, old) = s.robots().register_robot("r1").await.expect("robot");
        s.queue()
            .enqueue("p", robot, &commands(2), 3, &Actor::from("caregiver:1"))
            .await
            .expect("enqueue");
        let who = s
            .robots()
            .present_robot_token(&old)
            .await
            .expect("present")
            .expect("known token");
        assert_eq!(who.robot, robot, "{name}");
        let l = s
            .queue()
            .lease_as(&who, 30_000, i64::MAX)
            .await
            .expect("lease")
            .expect("cmd");
        s.queue()
            .heartbeat_as(&who, l.id, &l.lease_token, 30_000, None)
            .await
            .expect("heartbeat");
        let (_, new) = other
            .robots()
            .rotate_robot_token(robot, &Actor::from("admin:1"))
            .await
            .expect("rotate")
            .expect("robot");
        // The old token is still remembered here, and refused by each call.
        assert!(
            matches!(
                s.queue()
                    .heartbeat_as(&who, l.id, &l.lease_token, 30_000, None)
                    .await,
                Err(QueueError::Unauthorized)
            ),
            "{name}"
        );
        for outcome in [Outcome::Succeeded, Outcome::Failed("stuck".into())] {
            assert!(
                matches!(
                    s.queue().ack_as(&who, l.id, &l.lease_token, &outcome).await,
                    Err(QueueError::Unauthorized)
                ),
                "{name}: {outcome:?}"
            );
        }
        assert!(
            matches!(
                s.queue().lease_as(&who, 30_000, i64::MAX).await,
                Err(QueueError::Unauthorized)
            ),
            "{name}"
        );
        assert_eq!(
            statuses(&s, "p").await,
            [CommandStatus::Leased, CommandStatus::Queued],
            "{name}: a refused call changes nothing"
        );
        assert!(
            s.robots()
                .present_robot_token(&old)
                .await
                .expect("present")
                .is_none(),
            "{name}: the old token is forgotten"
        );
        // The new token carries on with the lease the robot holds.
        let who = s
            .robots()
            .present_robot_token(&new)
            .await
            .expect("present")
            .expect("new token");
        assert_eq!(
            s.queue()
                .ack_as(&who, l.id, &l.lease_token, &Outcome::Succeeded)
                .await
                .expect("ack"),
            Acked::Recorded,
            "{name}"
        );
        let l = s
            .queue()
            .lease_as(&who, 30_000, i64::MAX)
            .await
            .expect("lease")
            .expect("cmd");
        assert_eq!(l.seq, 1, "{name}");
        assert!(
            other
                .robots()
                .revoke_robot_token(robot, &Actor::from("admin:1"))
                .await
                .expect("revoke"),
            "{name}"
        );
        assert!(
            matches!(
                s.queue()
                    .ack_as(&who, l.id, &l.lease_token, &Outcome::Succeeded)
                    .await,
                Err(QueueError::Unauthorized)
            ),
            "{name}"
        );
        assert_eq!(
            statuses(&s, "p").await,
            [CommandStatus::Done, CommandStatus::Leased],
            "{name}"
        );
        let log = s.audit_log().await.expect("audit");
        assert_eq!(
            log.iter().filter(|l| l.action == "ack").count(),
            1,
            "{name}: one ack recorded"
        );
    }
}

/// A lease that finds another plan's command out of attempts fails that
/// command (its plan, an alert) and still hands out the next plan's.
#[tokio::test]
async fn a_lease_fails_an_expired_last_attempt_and_delivers_the_next_plan() {
    for (name, s) in stores().await {
        let (robot, _) = s.robots().register_robot("r1").await.expect("robot");
        s.queue()
            .enqueue("a", robot, &commands(2), 1, &Actor::from("caregiver:1"))
            .await
            .expect("enqueue");
        s.queue()
            .enqueue("b", robot, &commands(1), 3, &Actor::from("caregiver:1"))
            .await
            .expect("enqueue");
        let l = s
            .queue()
            .lease(robot, 1)
            .await
            .expect("lease")
            .expect("cmd");
        assert_eq!(l.plan_id, "a", "{name}");
        tokio::time::sleep(Duration::from_millis(20)).await;
        let l = s
            .queue()
            .lease(robot, 30_000)
            .await
            .expect("lease")
            .expect("cmd");
        assert_eq!((l.plan_id.as_str(), l.seq), ("b", 0), "{name}");
        assert_eq!(
            statuses(&s, "a").await,
            [CommandStatus::Failed, CommandStatus::Queued],
            "{name}"
        );
        assert!(
            s.alerts()
                .alert_list(&OPEN)
                .await
                .expect("alerts")
                .iter()
                .any(|a| a.message.contains("plan a failed") && a.message.contains("1 attempts")),
            "{name}"
        );
    }
}

/// A lease whose transaction fails part-way (here the audit log refuses
/// its line, as a full disk would) changes nothing, and leaves no
/// transaction open behind it: the command is still queued, the next
/// lease gets it, and writes after it are kept.
#[tokio::test]
async fn a_lease_that_fails_part_way_changes_nothing_and_the_queue_goes_on() {
    let file = std::env::temp_dir().join(format!("mars-queue-fail-{}.db", rand_suffix()));
    let s = Store::connect(&format!("sqlite://{}", file.display()))
        .await
        .expect("sqlite");
    let (robot, _) = s.robots().register_robot("r1").await.expect("robot");
    s.queue()
        .enqueue("p", robot, &commands(2), 3, &Actor::from("caregiver:1"))
        .await
        .expect("enqueue");
    sqlx::query(
        "CREATE TRIGGER no_audit BEFORE INSERT ON audit WHEN NEW.action = 'lease'
         BEGIN SELECT RAISE(ABORT, 'disk full'); END",
    )
    .execute(s.pool())
    .await
    .expect("trigger");
    let failed = s.queue().lease(robot, 30_000).await;
    assert!(
        matches!(&failed, Err(QueueError::Store(e)) if e.to_string().contains("disk full")),
        "{failed:?}"
    );
    assert_eq!(
        statuses(&s, "p").await,
        [CommandStatus::Queued, CommandStatus::Queued],
        "the claim was rolled back"
    );
    sqlx::query("DROP TRIGGER no_audit")
        .execute(s.pool())
        .await
        .expect("drop trigger");
    let l = s
        .queue()
        .lease(robot, 30_000)
        .await
        .expect("lease")
        .expect("cmd");
    assert_eq!((l.seq, l.attempt), (0, 1));
    s.queue()
        .ack(robot, l.id, &l.lease_token, &Outcome::Succeeded)
        .await
        .expect("ack");
    // Another process sees both: nothing waits in an open transaction.
    let other = Store::connect(&format!("sqlite://{}", file.display()))
        .await
        .expect("second instance");
    assert_eq!(
        statuses(&other, "p").await,
        [CommandStatus::Done, CommandStatus::Queued]
    );
    let _ = std::fs::remove_file(&file);
}

#[tokio::test]
async fn after_postgresql_ends_the_stores_connections_the_queue_goes_on() {
    for (name, url, s) in stores_with_urls().await {
        if name != "postgres" {
            continue;
        }
        let (robot, _) = s.robots().register_robot("r1").await.expect("robot");
        s.queue()
            .enqueue("p", robot, &commands(2), 3, &Actor::from("caregiver:1"))
            .await
            .expect("enqueue");
        let l = s
            .queue()
            .lease(robot, 30_000)
            .await
            .expect("lease")
            .expect("cmd");
        // Another session ends every other connection to the database, as
        // a restart of the server or a proxy's idle timeout would.
        let other = Store::connect(&url).await.expect("second instance");
        let ended: i64 = sqlx::query_scalar(
            "SELECT COUNT(*) FROM (SELECT pg_terminate_backend(pid) FROM pg_stat_activity
             WHERE datname = current_database() AND pid <> pg_backend_pid()) t",
        )
        .fetch_one(other.pool())
        .await
        .expect("terminate");
        assert!(ended >= 1, "the store held connections");
        // At once, before any connection has sat idle long enough to be
        // checked: the queue's statements find theirs ended, and run again
        // on another rather than failing the robot's calls.
        s.queue()
            .ack(robot, l.id, &l.lease_token, &Outcome::Succeeded)
            .await
            .expect("ack after the connections ended");
        let next = s
            .queue()
            .lease(robot, 30_000)
            .await
            .expect("lease")
            .expect("cmd");
        assert_eq!(next.seq, 1);
    }
}
