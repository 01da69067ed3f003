//! The robot HTTP API through the real router (no socket): authentication,
//! the lease/heartbeat/ack cycle, and every kind of bad request getting a
//! clear 4xx with the database unchanged.

use axum::body::Body;
use axum::http::{Request, StatusCode, header};
use http_body_util::BodyExt;
use mars_core::command::{Command, CommandKind, PROTOCOL_VERSION};
use mars_server::http::router;
use mars_server::state::{AppState, Settings};
use mars_storage::Store;
use mars_storage::queue::CommandStatus;
use mars_wire::Actor;
use tower::ServiceExt;

async fn setup() -> (axum::Router, Store, String, String) {
    let file = std::env::temp_dir().join(format!(
        "mars-api-{}-{}.db",
        std::process::id(),
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos())
    ));
    let store = Store::connect(&format!("sqlite://{}", file.display()))
        .await
        .expect("store");
    let (a, token_a) = store.robots().register_robot("a").await.expect("robot");
    let (_, token_b) = store.robots().register_robot("b").await.expect("robot");
    let cmds: Vec<Command> = (0..2)
        .map(|seq| Command {
            protocol: PROTOCOL_VERSION,
            seq,
            action_id: format!("a{seq}"),
            kind: CommandKind::Speak {
                audience: mars_core::planning::action::Audience::User,
                text: "hello".into(),
            },
            zones: Vec::new(),
            max_speed_mps: None,
            force_limit_n: None,
            requires_consent: false,
            reason: "test".into(),
            answers: vec!["safety:x".into()],
        })
        .collect();
    store
        .queue()
        .enqueue("plan-1", a, &cmds, 3, &Actor::from("caregiver:1"))
        .await
        .expect("enqueue");
    let app = router(AppState::new(store.clone(), Settings::default()));
    (
        app,
        store,
        token_a.expose().to_owned(),
        token_b.expose().to_owned(),
    )
}

async fn call(
    app: &axum::Router,
    method: &str,
    uri: &str,
    token: Option<&str>,
    body: Option<&str>,
) -> (StatusCode, serde_json::Value) {
    let mut req = Request::builder().method(method).uri(uri);
    if let Some(t) = token {
        req = req.header(header::AUTHORIZATION, format!("Bearer {t}"));
    }
    if body.is_some() {
        req = req.header(header::CONTENT_TYPE, "application/json");
    }
    let req = req
        .body(Body::from(body.unwrap_or("").to_owned()))
        .expect("request");
    let res = app.clone().oneshot(req).await.expect("response");
    let status = res.status();
    let bytes = res.into_body().collect().await.expect("body").to_bytes();
    let json = serde_json::from_slice(&bytes).unwrap_or(serde_json::Value::Null);
    (status, json)
}

#[tokio::test]
async fn a_robot_leases_heartbeats_and_acks_its_commands_in_order() {
    let (app, store, a, _) = setup().await;
    let (s, l) = call(&app, "POST", "/api/v1/robot/lease", Some(&a), None).await;
    assert_eq!(s, StatusCode::OK, "{l}");
    assert_eq!(l["command"]["seq"], 0);
    assert_eq!(l["attempt"], 1);
    let id = l["id"].as_i64().expect("id");
    let token = l["lease_token"].as_str().expect("token").to_owned();
    // Nothing more while this lease lives.
    let (s, _) = call(&app, "POST", "/api/v1/robot/lease", Some(&a), None).await;
    assert_eq!(s, StatusCode::NO_CONTENT);
    let hb = format!(r#"{{"lease_token": "{token}"}}"#);
    let (s, h) = call(
        &app,
        "POST",
        &format!("/api/v1/robot/commands/{id}/heartbeat"),
        Some(&a),
        Some(&hb),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{h}");
    // Feedback rides on heartbeats (as Nav2's NavigateToPose feedback); a
    // nonsense one is refused and changes nothing, a later plain heartbeat
    // keeps the last.
    let hb_with = |f: &str| format!(r#"{{"lease_token": "{token}", "feedback": {f}}}"#);
    for bad in [
        r#"{"distance_remaining_m": -1.0}"#,
        r#"{"current_pose": {"x_m": 1e9, "y_m": 0.0, "yaw_rad": 0.0}}"#,
        r#"{"number_of_recoveries": 99999}"#,
        r#"{"distance_remaining_m": 1.0, "speed": 3}"#,
    ] {
        let (s, e) = call(
            &app,
            "POST",
            &format!("/api/v1/robot/commands/{id}/heartbeat"),
            Some(&a),
            Some(&hb_with(bad)),
        )
        .await;
        assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY, "{bad}: {e}");
    }
    assert_eq!(
        store
            .queue()
            .plan_commands("plan-1")
            .await
            .expect("commands")[0]
            .feedback,
        None
    );
    for body in [
        hb_with(
            r#"{"current_pose": {"x_m": 1.2, "y_m": 0.4, "yaw_rad": 1.57}, "distance_remaining_m": 2.3, "estimated_time_remaining_s": 6.5, "number_of_recoveries": 1}"#,
        ),
        hb.clone(),
    ] {
        let (s, h) = call(
            &app,
            "POST",
            &format!("/api/v1/robot/commands/{id}/heartbeat"),
            Some(&a),
            Some(&body),
        )
        .await;
        assert_eq!(s, StatusCode::OK, "{h}");
    }
    let c = &store
        .queue()
        .plan_commands("plan-1")
        .await
        .expect("commands")[0];
    let f = c.feedback.expect("feedback kept");
    assert_eq!(
        f.words(),
        "2.30 m to go, about 6 s, 1 recovery, at (1.20, 0.40) m"
    );
    assert!(c.feedback_ms.is_some());
    let ack = format!(r#"{{"lease_token": "{token}", "outcome": "succeeded"}}"#);
    let (s, r) = call(
        &app,
        "POST",
        &format!("/api/v1/robot/commands/{id}/ack"),
        Some(&a),
        Some(&ack),
    )
    .await;
    assert_eq!((s, r["recorded"].as_str()), (StatusCode::OK, Some("now")));
    // Repeated ack: idempotent.
    let (s, r) = call(
        &app,
        "POST",
        &format!("/api/v1/robot/commands/{id}/ack"),
        Some(&a),
        Some(&ack),
    )
    .await;
    assert_eq!(
        (s, r["recorded"].as_str()),
        (StatusCode::OK, Some("before"))
    );
    let (s, l) = call(&app, "POST", "/api/v1/robot/lease", Some(&a), None).await;
    assert_eq!((s, l["command"]["seq"].as_i64()), (StatusCode::OK, Some(1)));
    let st = store.queue().plan_status("plan-1").await.expect("status");
    assert_eq!(st[0].1, CommandStatus::Done);
}

#[tokio::test]
async fn wrong_or_missing_tokens_get_401_and_another_robots_command_404() {
    let (app, store, a, b) = setup().await;
    assert_eq!(
        call(&app, "POST", "/api/v1/robot/lease", None, None)
            .await
            .0,
        StatusCode::UNAUTHORIZED
    );
    assert_eq!(
        call(&app, "POST", "/api/v1/robot/lease", Some("mars_nope"), None)
            .await
            .0,
        StatusCode::UNAUTHORIZED
    );
    let (_, l) = call(&app, "POST", "/api/v1/robot/lease", Some(&a), None).await;
    let id = l["id"].as_i64().expect("id");
    let token = l["lease_token"].as_str().expect("token");
    // Robot b has no commands, and cannot touch a's.
    assert_eq!(
        call(&app, "POST", "/api/v1/robot/lease", Some(&b), None)
            .await
            .0,
        StatusCode::NO_CONTENT
    );
    let ack = format!(r#"{{"lease_token": "{token}", "outcome": "succeeded"}}"#);
    let (s, e) = call(
        &app,
        "POST",
        &format!("/api/v1/robot/commands/{id}/ack"),
        Some(&b),
        Some(&ack),
    )
    .await;
    assert_eq!(s, StatusCode::NOT_FOUND, "{e}");
    assert_eq!(
        store.queue().plan_status("plan-1").await.expect("st")[0].1,
        CommandStatus::Leased,
        "unchanged"
    );
}

#[tokio::test]
async fn bad_requests_get_clear_4xx_and_change_nothing() {
    let (app, store, a, _) = setup().await;
    let (_, l) = call(&app, "POST", "/api/v1/robot/lease", Some(&a), None).await;
    let id = l["id"].as_i64().expect("id");
    let token = l["lease_token"].as_str().expect("token").to_owned();
    let url = format!("/api/v1/robot/commands/{id}/ack");
    // Malformed JSON, unknown fields, a failure without a reason, a stale token, an unknown id.
    let (s, _) = call(&app, "POST", &url, Some(&a), Some("{not json")).await;
    assert_eq!(s, StatusCode::BAD_REQUEST);
    let (s, _) = call(
        &app,
        "POST",
        &url,
        Some(&a),
        Some(r#"{"lease_token": "x", "outcome": "done", "extra": 1}"#),
    )
    .await;
    assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY);
    let (s, e) = call(
        &app,
        "POST",
        &url,
        Some(&a),
        Some(&format!(
            r#"{{"lease_token": "{token}", "outcome": "failed"}}"#
        )),
    )
    .await;
    assert_eq!(s, StatusCode::BAD_REQUEST, "{e}");
    assert!(e["error"].as_str().is_some_and(|m| m.contains("reason")));
    let (s, _) = call(
        &app,
        "POST",
        &url,
        Some(&a),
        Some(r#"{"lease_token": "stale", "outcome": "succeeded"}"#),
    )
    .await;
    assert_eq!(s, StatusCode::CONFLICT);
    let (s, _) = call(
        &app,
        "POST",
        "/api/v1/robot/commands/999999/ack",
        Some(&a),
        Some(r#"{"lease_token": "x", "outcome": "succeeded"}"#),
    )
    .await;
    assert_eq!(s, StatusCode::NOT_FOUND);
    // Wrong content type and an oversized body.
    let req = Request::builder()
        .method("POST")
        .uri(&url)
        .header(header::AUTHORIZATION, format!("Bearer {a}"))
        .header(header::CONTENT_TYPE, "text/plain")
        .body(Body::from(format!(
            r#"{{"lease_token": "{token}", "outcome": "succeeded"}}"#
        )))
        .expect("req");
    assert_eq!(
        app.clone().oneshot(req).await.expect("res").status(),
        StatusCode::UNSUPPORTED_MEDIA_TYPE
    );
    let huge = format!(
        r#"{{"lease_token": "{}", "outcome": "succeeded"}}"#,
        "x".repeat(100_000)
    );
    let (s, _) = call(&app, "POST", &url, Some(&a), Some(&huge)).await;
    assert_eq!(s, StatusCode::PAYLOAD_TOO_LARGE);
    assert_eq!(
        store.queue().plan_status("plan-1").await.expect("st")[0].1,
        CommandStatus::Leased,
        "unchanged"
    );
}

/// 200 robots long-polling at once (the SQLite pool has 4 connections,
/// PostgreSQL's 16) while eight more robots lease and ack commands as fast
/// as they can: an emergency stop still answers at once and the stopped
/// robot's poll answers 423 straight away; a second poll of one robot ends
/// its first. On both backends.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn an_emergency_stop_is_not_starved_by_200_long_polls_and_a_busy_queue() {
    for (name, store) in crate::common::stores().await {
        stop_under_load(&name, store).await;
    }
}

async fn stop_under_load(name: &str, store: Store) {
    use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
    store
        .users()
        .create_user(
            "carol",
            "correct horse battery",
            &[mars_storage::users::Role::Caregiver],
            &Actor::from("t"),
        )
        .await
        .expect("user");
    let state = AppState::new(store.clone(), Settings::default());
    let wakers = state.wakers.clone();
    let app = router(state);
    let mut tokens = Vec::new();
    for i in 0..200 {
        let (id, t) = store
            .robots()
            .register_robot(&format!("poller-{i}"))
            .await
            .expect("robot");
        tokens.push((id.0, t.expose().to_owned()));
    }
    let polls: Vec<_> = tokens
        .iter()
        .map(|(_, t)| {
            let (app, t) = (app.clone(), t.clone());
            tokio::spawn(async move {
                call(
                    &app,
                    "POST",
                    "/api/v1/robot/lease?wait_s=30",
                    Some(&t),
                    None,
                )
                .await
                .0
            })
        })
        .collect();
    for _ in 0..200 {
        if wakers.waiting() >= 200 {
            break;
        }
        tokio::time::sleep(std::time::Duration::from_millis(50)).await;
    }
    assert_eq!(wakers.waiting(), 200, "{name}: every poll is waiting");
    // Eight busy robots: each enqueues a plan, leases and acks its commands,
    // again and again, until the stop has been answered.
    let done = std::sync::Arc::new(AtomicBool::new(false));
    let acks = std::sync::Arc::new(AtomicUsize::new(0));
    let mut busy = Vec::new();
    for i in 0..8 {
        let (robot, token) = store
            .robots()
            .register_robot(&format!("busy-{i}"))
            .await
            .expect("robot");
        let (app, store, done, acks) = (app.clone(), store.clone(), done.clone(), acks.clone());
        let token = token.expose().to_owned();
        busy.push(tokio::spawn(async move {
            let mut k = 0;
            while !done.load(Ordering::SeqCst) {
                store
                    .queue()
                    .enqueue(
                        &format!("busy-{i}-{k}"),
                        robot,
                        &mars_storage::testing::commands(2),
                        3,
                        &Actor::from("caregiver:1"),
                    )
                    .await
                    .expect("enqueue");
                k += 1;
                for _ in 0..2 {
                    let (status, lease) =
                        call(&app, "POST", "/api/v1/robot/lease", Some(&token), None).await;
                    assert_eq!(status, StatusCode::OK, "{lease}");
                    let body = serde_json::json!({
                        "lease_token": lease["lease_token"], "outcome": "succeeded"
                    })
                    .to_string();
                    let uri = format!("/api/v1/robot/commands/{}/ack", lease["id"]);
                    let (status, answer) =
                        call(&app, "POST", &uri, Some(&token), Some(&body)).await;
                    assert_eq!(status, StatusCode::OK, "{answer}");
                    acks.fetch_add(1, Ordering::SeqCst);
                }
            }
        }));
    }
    while acks.load(Ordering::SeqCst) < 16 {
        tokio::time::sleep(std::time::Duration::from_millis(10)).await;
    }
    // A caregiver signs in and stops the first poller, amid all of it.
    let (cookie, csrf) = crate::common::sign_in(&app, "carol", "correct horse battery").await;
    let (stopped, _) = &tokens[0];
    let stop = Request::post(format!("/api/v1/robots/{stopped}/stop"))
        .header(header::COOKIE, &cookie)
        .header("x-csrf-token", &csrf)
        .body(Body::empty())
        .expect("request");
    let before = acks.load(Ordering::SeqCst);
    let res = tokio::time::timeout(std::time::Duration::from_secs(5), app.clone().oneshot(stop))
        .await
        .unwrap_or_else(|_| panic!("{name}: the stop did not answer within 5 s"))
        .expect("response");
    assert_eq!(res.status(), StatusCode::OK, "{name}");
    let mut polls = polls.into_iter();
    let first = polls.next().expect("first poll");
    let status = tokio::time::timeout(std::time::Duration::from_secs(5), first)
        .await
        .unwrap_or_else(|_| panic!("{name}: the stopped robot's poll did not answer at once"))
        .expect("task");
    assert_eq!(status, StatusCode::LOCKED, "{name}");
    // The busy robots went on while the stop was asked and answered.
    for _ in 0..500 {
        if acks.load(Ordering::SeqCst) > before + 16 {
            break;
        }
        tokio::time::sleep(std::time::Duration::from_millis(10)).await;
    }
    assert!(
        acks.load(Ordering::SeqCst) > before + 16,
        "{name}: the queue stood still around the stop"
    );
    done.store(true, Ordering::SeqCst);
    for b in busy {
        b.await.expect("a busy robot's calls all succeeded");
    }
    // A second poll of one robot ends the robot's first (204), not both waiting.
    let (_, t) = &tokens[1];
    let again = tokio::spawn({
        let (app, t) = (app.clone(), t.clone());
        async move {
            call(
                &app,
                "POST",
                "/api/v1/robot/lease?wait_s=30",
                Some(&t),
                None,
            )
            .await
            .0
        }
    });
    let second = polls.next().expect("second poll");
    let status = tokio::time::timeout(std::time::Duration::from_secs(5), second)
        .await
        .expect("the older poll ended")
        .expect("task");
    assert_eq!(status, StatusCode::NO_CONTENT, "{name}");
    again.abort();
    for p in polls {
        p.abort();
    }
}

/// Forty clients polling with one robot's token at once: a newer poll ends
/// the older, so unchecked they would end each other as fast as they can
/// send. Polls of one robot start at most every 250 ms and the rest are
/// refused with Retry-After, while one robot polling again after each answer
/// is only ever held, never refused.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn polls_sharing_one_token_take_turns_instead_of_ending_each_other() {
    let (_, store, _, _) = setup().await;
    let app = router(AppState::new(store.clone(), Settings::default()));
    let (_, token) = store
        .robots()
        .register_robot("shared")
        .await
        .expect("robot");
    let token = token.expose().to_owned();
    let polls: Vec<_> = (0..40)
        .map(|_| {
            let (app, t) = (app.clone(), token.clone());
            tokio::spawn(async move {
                let res = app
                    .oneshot(
                        Request::post("/api/v1/robot/lease?wait_s=2")
                            .header(header::AUTHORIZATION, format!("Bearer {t}"))
                            .body(Body::empty())
                            .expect("request"),
                    )
                    .await
                    .expect("response");
                (
                    res.status(),
                    res.headers().get(header::RETRY_AFTER).cloned(),
                )
            })
        })
        .collect();
    let mut refused = 0;
    let mut answered = 0;
    for p in polls {
        let (status, retry) = tokio::time::timeout(std::time::Duration::from_secs(10), p)
            .await
            .expect("every poll answers within its wait")
            .expect("task");
        match status {
            StatusCode::TOO_MANY_REQUESTS => {
                assert_eq!(retry.expect("Retry-After"), "1");
                refused += 1;
            }
            StatusCode::NO_CONTENT => answered += 1,
            other => panic!("unexpected {other}"),
        }
    }
    // Turns at 0, 250, 500, 750 and 1000 ms: five polls ran (a few more if
    // the forty came in over more than a moment), the rest were refused.
    assert!((1..=8).contains(&answered), "{answered} polls ran");
    assert_eq!(refused + answered, 40);
    // One robot asking again right after each answer is held, not refused.
    tokio::time::sleep(std::time::Duration::from_millis(1_500)).await;
    for _ in 0..6 {
        let (status, _) = call(&app, "POST", "/api/v1/robot/lease", Some(&token), None).await;
        assert_eq!(status, StatusCode::NO_CONTENT);
    }
}

/// A long poll sleeps until woken or until one of its robot's leases ends
/// (no re-check on a timer): a command whose lease ran out comes again to
/// the poll that waits for it, as its second delivery.
#[tokio::test]
async fn a_waiting_poll_gets_the_command_whose_lease_ran_out() {
    let (_, store, a, _) = setup().await;
    let app = router(AppState::new(
        store.clone(),
        Settings {
            lease_ms: 300,
            ..Settings::default()
        },
    ));
    let (s, first) = call(&app, "POST", "/api/v1/robot/lease", Some(&a), None).await;
    assert_eq!(s, StatusCode::OK, "{first}");
    // Never acked: the next poll waits, and is handed it again after 300 ms.
    let (s, again) = call(
        &app,
        "POST",
        "/api/v1/robot/lease?wait_s=10",
        Some(&a),
        None,
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{again}");
    assert_eq!(again["id"], first["id"]);
    assert_eq!(again["attempt"], 2);
    assert_eq!(
        store
            .queue()
            .next_redelivery_ms(mars_storage::robots::RobotId(1))
            .await
            .expect("due"),
        again["lease_until_ms"].as_i64().map(|t| t + 1)
    );
}
