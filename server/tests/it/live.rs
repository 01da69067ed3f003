//! Live pages' events (`GET /api/v1/events`) through the real router, on
//! SQLite and PostgreSQL: a caregiver's open stream hears a robot's state
//! report, an approval, a lease and feedback as they happen, without
//! asking; a visitor who is not signed in gets nothing; on PostgreSQL a
//! change on one instance reaches a stream served by another.

use crate::caregiver_api::{Client, PASSWORD, analyse, approve, robot_call};
use crate::common;
use axum::body::Body;
use axum::http::{Request, StatusCode, header};
use http_body_util::BodyExt;
use mars_server::http::router;
use mars_server::state::{AppState, Settings};
use mars_storage::users::Role;
use mars_wire::Actor;
use mars_wire::Change;
use serde_json::json;
use tower::ServiceExt;

/// An open event stream: its body, read frame by frame.
struct Stream(Body);

impl Stream {
    async fn open(app: &axum::Router, cookie: Option<&str>) -> (StatusCode, Self) {
        let mut req = Request::get("/api/v1/events");
        if let Some(c) = cookie {
            req = req.header(header::COOKIE, c);
        }
        let res = app
            .clone()
            .oneshot(req.body(Body::empty()).expect("request"))
            .await
            .expect("response");
        let status = res.status();
        if status == StatusCode::OK {
            assert_eq!(res.headers()[header::CONTENT_TYPE], "text/event-stream");
        }
        (status, Stream(res.into_body()))
    }

    /// Whether the stream ends within 10 s (data before the end is skipped).
    async fn ends(&mut self) -> bool {
        let deadline = tokio::time::Instant::now() + std::time::Duration::from_secs(10);
        loop {
            match tokio::time::timeout_at(deadline, self.0.frame()).await {
                Err(_) => return false,
                Ok(None) => return true,
                Ok(Some(_)) => {}
            }
        }
    }

    /// The changes that arrive until `want` does (or 10 s pass: a failure).
    async fn until(&mut self, want: &Change) -> Vec<Change> {
        self.until_one(|c| c == want, &format!("{want:?}")).await
    }

    /// The changes that arrive until one is `wanted` (or 10 s pass: a failure).
    async fn until_one(&mut self, wanted: impl Fn(&Change) -> bool, want: &str) -> Vec<Change> {
        let mut seen = Vec::new();
        let deadline = tokio::time::Instant::now() + std::time::Duration::from_secs(10);
        loop {
            let frame = tokio::time::timeout_at(deadline, self.0.frame())
                .await
                .unwrap_or_else(|_| panic!("{want:?} did not come; heard {seen:?}"))
                .expect("a frame")
                .expect("readable");
            let Ok(data) = frame.into_data() else {
                continue;
            };
            let text = String::from_utf8_lossy(&data).into_owned();
            for line in text.lines() {
                if let Some(json) = line.strip_prefix("data: ") {
                    let c: Change = serde_json::from_str(json).expect("a change");
                    let done = wanted(&c);
                    seen.push(c);
                    if done {
                        return seen;
                    }
                }
            }
        }
    }
}

async fn robot_post(
    app: &axum::Router,
    token: &str,
    uri: &str,
    body: serde_json::Value,
) -> StatusCode {
    robot_call(app, token, uri, Some(body)).await.status
}

#[tokio::test]
async fn an_open_dashboard_hears_state_approvals_leases_and_feedback_as_they_happen() {
    for (name, store) in common::stores().await {
        store
            .users()
            .create_user("carol", PASSWORD, &[Role::Caregiver], &Actor::from("test"))
            .await
            .expect("carol");
        let (robot, token) = store.robots().register_robot("rover").await.expect("robot");
        let token = token.expose().to_owned();
        let app = router(AppState::new(store.clone(), Settings::default()));
        let carol = Client::login(&app, "carol", PASSWORD).await;
        let (s, _) = Stream::open(&app, None).await;
        assert_eq!(
            s,
            StatusCode::UNAUTHORIZED,
            "{name}: not signed in, no events"
        );
        let (s, mut events) = Stream::open(&app, carol.cookie.as_deref()).await;
        assert_eq!(s, StatusCode::OK, "{name}");
        let robot_changed = Change::Robot { id: robot.0 };
        // A state report.
        let s = robot_post(&app, &token, "/api/v1/robot/state", json!({"mode": "idle"})).await;
        assert_eq!(s, StatusCode::OK);
        events.until(&robot_changed).await;
        // An analysis, its approval, the robot's lease and feedback.
        let a = analyse(&carol, "doorway-blocked-by-chair").await;
        let id = a["id"].as_i64().expect("id");
        events.until(&Change::Analysis { id }).await;
        let plan = format!("plan-{id}");
        let ok = approve(&carol, &plan, robot.0).await;
        assert_eq!(ok.status, StatusCode::OK, "{name}: {}", ok.json);
        events.until(&Change::Plan { id: plan.clone() }).await;
        let lease = robot_call(&app, &token, "/api/v1/robot/lease", None).await;
        assert_eq!(lease.status, StatusCode::OK, "{name}");
        events.until(&Change::Plan { id: plan.clone() }).await;
        let s = robot_post(
            &app,
            &token,
            &format!("/api/v1/robot/commands/{}/heartbeat", lease.json["id"]),
            json!({"lease_token": lease.json["lease_token"], "feedback": {"distance_remaining_m": 1.0}}),
        )
        .await;
        assert_eq!(s, StatusCode::OK, "{name}");
        events.until(&robot_changed).await;
    }
}

#[tokio::test]
async fn a_change_on_one_instance_reaches_a_dashboard_served_by_another() {
    for (name, url, store) in mars_storage::testing::stores_with_urls().await {
        if store.backend() != mars_storage::Backend::Postgres {
            continue;
        }
        store
            .users()
            .create_user("carol", PASSWORD, &[Role::Caregiver], &Actor::from("test"))
            .await
            .expect("carol");
        let (robot, token) = store.robots().register_robot("rover").await.expect("robot");
        // Two instances over one database; the second listens, as `mars serve` does.
        let a = router(AppState::new(store.clone(), Settings::default()));
        let other = mars_storage::Store::connect(&url)
            .await
            .expect("second instance");
        let b_state = AppState::new(other, Settings::default());
        let changes = b_state.changes.clone();
        let listening = mars_storage::Store::listen_changes(&url, move |n| changes.heard(n))
            .await
            .expect("listen")
            .expect("a listener on PostgreSQL");
        let b = router(b_state);
        let carol = Client::login(&b, "carol", PASSWORD).await;
        let (s, mut events) = Stream::open(&b, carol.cookie.as_deref()).await;
        assert_eq!(s, StatusCode::OK, "{name}");
        // The robot reports to instance a; the page on b hears it.
        let s = robot_post(
            &a,
            token.expose(),
            "/api/v1/robot/state",
            json!({"mode": "charging"}),
        )
        .await;
        assert_eq!(s, StatusCode::OK);
        events.until(&Change::Robot { id: robot.0 }).await;
        listening.abort();
    }
}

#[tokio::test]
async fn an_alert_event_carries_the_alert_as_it_is_raised_and_taken_on() {
    for (name, store) in common::stores().await {
        store
            .users()
            .create_user("carol", PASSWORD, &[Role::Caregiver], &Actor::from("test"))
            .await
            .expect("carol");
        let app = router(AppState::new(store.clone(), Settings::default()));
        let carol = Client::login(&app, "carol", PASSWORD).await;
        let (_, mut events) = Stream::open(&app, carol.cookie.as_deref()).await;
        analyse(&carol, "person-lying-on-floor").await;
        let heard = events
            .until_one(
                |c| matches!(c, Change::Alert { alert: Some(a) } if a.state == mars_wire::AlertState::Open),
                "an open alert",
            )
            .await;
        let Some(Change::Alert {
            alert: Some(raised),
        }) = heard.last().cloned()
        else {
            panic!("{name}: {heard:?}");
        };
        assert_eq!(raised.level, mars_wire::AlertLevel::Critical, "{name}");
        assert!(raised.key.ends_with("/people"), "{name}: {}", raised.key);
        assert!(!raised.message.is_empty());
        let r = carol
            .post(
                &format!("/api/v1/alerts/{}/acknowledge", raised.id),
                json!({}),
            )
            .await;
        assert_eq!(r.status, StatusCode::OK, "{}", r.json);
        events
            .until_one(
                |c| matches!(c, Change::Alert { alert: Some(a) } if a.id == raised.id && a.state == mars_wire::AlertState::Acknowledged),
                "the acknowledged alert",
            )
            .await;
    }
}

#[tokio::test]
async fn event_streams_are_capped_per_account_and_end_with_their_session() {
    for (name, store) in common::stores().await {
        store
            .users()
            .create_user(
                "admin",
                PASSWORD,
                &[Role::Admin, Role::Caregiver],
                &Actor::from("test"),
            )
            .await
            .expect("admin");
        let carol_id = store
            .users()
            .create_user("carol", PASSWORD, &[Role::Caregiver], &Actor::from("test"))
            .await
            .expect("carol")
            .id;
        let app = router(AppState::new(store.clone(), Settings::default()));
        let admin = Client::login(&app, "admin", PASSWORD).await;
        let carol = Client::login(&app, "carol", PASSWORD).await;
        let mut open = Vec::new();
        for _ in 0..mars_server::changes::MAX_STREAMS_PER_USER {
            let (s, stream) = Stream::open(&app, carol.cookie.as_deref()).await;
            assert_eq!(s, StatusCode::OK, "{name}");
            open.push(stream);
        }
        let (s, _) = Stream::open(&app, carol.cookie.as_deref()).await;
        assert_eq!(s, StatusCode::TOO_MANY_REQUESTS, "{name}: one too many");
        // Closing one frees its place.
        open.pop();
        let (s, last) = Stream::open(&app, carol.cookie.as_deref()).await;
        assert_eq!(s, StatusCode::OK, "{name}");
        open.push(last);
        // Another session of carol signs out: her other streams go on.
        let other = Client::login(&app, "carol", PASSWORD).await;
        let (_, mut others) = Stream::open(&app, other.cookie.as_deref()).await;
        let r = other.post("/api/v1/auth/logout", json!({})).await;
        assert_eq!(r.status, StatusCode::OK, "{}", r.json);
        assert!(
            others.ends().await,
            "{name}: the signed-out session's stream ends"
        );
        let id = analyse(&admin, "clear-room").await["id"]
            .as_i64()
            .expect("id");
        open[0].until(&Change::Analysis { id }).await;
        // Her account disabled: every stream of hers ends.
        let r = admin
            .post(&format!("/api/v1/users/{carol_id}/disable"), json!({}))
            .await;
        assert_eq!(r.status, StatusCode::OK, "{}", r.json);
        for s in &mut open {
            assert!(s.ends().await, "{name}: a disabled account's stream ends");
        }
    }
}
