//! Robots' long polls over real HTTP (the router served on a loopback
//! socket, reqwest as the robot and the caregiver), on SQLite and
//! PostgreSQL: a waiting poll is woken by an approval, and by the cancel
//! of the running plan that held the robot's next one, well before its
//! wait ends; with `MAX_WAITING_POLLS` polls waiting, one more looks once and
//! answers at once; polls whose robots hang up give their places back.

use mars_server::http::router;
use mars_server::state::{AppState, MAX_WAITING_POLLS, Settings, Wakers};
use mars_storage::Store;
use mars_wire::Actor;
use serde_json::{Value, json};
use std::time::Duration;

/// Longer than any wake-up takes and shorter than a poll's wait: a poll
/// answered within it was woken, not answered at the end of its 30 s.
const WOKEN_WITHIN: Duration = Duration::from_secs(15);

/// A served router and a caregiver signed in to it.
struct Live {
    base: String,
    http: reqwest::Client,
    cookie: String,
    csrf: String,
    wakers: Wakers,
}

async fn live(store: &Store) -> Live {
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
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
        .await
        .expect("bind");
    let base = format!("http://{}", listener.local_addr().expect("addr"));
    tokio::spawn(async move {
        let _ = axum::serve(
            listener,
            app.into_make_service_with_connect_info::<std::net::SocketAddr>(),
        )
        .await;
    });
    let http = reqwest::Client::new();
    let res = http
        .post(format!("{base}/api/v1/auth/login"))
        .json(&json!({ "username": "carol", "password": "correct horse battery" }))
        .send()
        .await
        .expect("login");
    assert_eq!(res.status(), 200);
    let cookie = res.headers()["set-cookie"]
        .to_str()
        .expect("cookie")
        .split(';')
        .next()
        .expect("pair")
        .to_owned();
    let me: Value = res.json().await.expect("session");
    let csrf = me["csrf_token"].as_str().expect("csrf").to_owned();
    Live {
        base,
        http,
        cookie,
        csrf,
        wakers,
    }
}

impl Live {
    /// A caregiver's POST; the status.
    async fn caregiver(&self, path: &str, body: Value) -> u16 {
        self.http
            .post(format!("{}/api/v1{path}", self.base))
            .header("cookie", &self.cookie)
            .header("x-csrf-token", &self.csrf)
            .json(&body)
            .send()
            .await
            .expect("caregiver request")
            .status()
            .as_u16()
    }

    /// A robot's long poll of up to 30 s, started; its status and body.
    fn poll(&self, token: &str) -> tokio::task::JoinHandle<(u16, Value)> {
        let req = self
            .http
            .post(format!("{}/api/v1/robot/lease?wait_s=30", self.base))
            .bearer_auth(token);
        tokio::spawn(async move {
            let res = req.send().await.expect("poll");
            let status = res.status().as_u16();
            (status, res.json().await.unwrap_or(Value::Null))
        })
    }

    /// Waits (at most 10 s) until `n` polls wait, and still do 200 ms
    /// later (a poll holds its place while it looks, too).
    async fn until_waiting(&self, n: usize, what: &str) {
        for _ in 0..1000 {
            if self.wakers.waiting() == n {
                tokio::time::sleep(Duration::from_millis(200)).await;
                if self.wakers.waiting() == n {
                    return;
                }
            }
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
        panic!("{what}: {} polls wait, not {n}", self.wakers.waiting());
    }
}

/// The answer of a poll that must have been woken.
async fn woken(poll: tokio::task::JoinHandle<(u16, Value)>, what: &str) -> (u16, Value) {
    tokio::time::timeout(WOKEN_WITHIN, poll)
        .await
        .unwrap_or_else(|_| panic!("{what}: the poll was not woken"))
        .expect("poll task")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn long_polls_over_http_wake_for_an_approval_and_a_cancel_and_the_cap_answers_at_once() {
    for (name, store) in crate::common::stores().await {
        let live = live(&store).await;
        let (robot, token) = store.robots().register_robot("rover").await.expect("robot");
        let token = token.expose().to_owned();
        let report = mars_storage::testing::doorway_report();

        // An approval wakes the waiting poll with the plan's first command.
        let poll = live.poll(&token);
        live.until_waiting(1, &name).await;
        let first = mars_storage::testing::draft_plan(&store, &report, None).await;
        let approve = json!({ "robot_id": robot.0 });
        assert_eq!(
            live.caregiver(&format!("/plans/{first}/approve"), approve.clone())
                .await,
            200
        );
        let (status, lease) = woken(poll, &format!("{name}: approval")).await;
        assert_eq!(
            (status, lease["plan_id"].as_str()),
            (200, Some(first.as_str())),
            "{name}: {lease}"
        );

        // The robot holds that command's lease, so its next plan waits
        // behind it, and so does a poll for it.
        let next = mars_storage::testing::draft_plan(&store, &report, None).await;
        assert_eq!(
            live.caregiver(&format!("/plans/{next}/approve"), approve)
                .await,
            200
        );
        let poll = live.poll(&token);
        live.until_waiting(1, &format!("{name}: behind the failed plan"))
            .await;
        // Cancelling the running plan frees the robot: the poll gets the next.
        assert_eq!(
            live.caregiver(&format!("/plans/{first}/cancel"), json!({}))
                .await,
            200
        );
        let (status, lease) = woken(poll, &format!("{name}: cancel")).await;
        assert_eq!(
            (status, lease["plan_id"].as_str()),
            (200, Some(next.as_str())),
            "{name}: {lease}"
        );

        // The cap: MAX_WAITING_POLLS polls of as many robots wait; one more
        // looks once and answers at once; hung-up polls give places back.
        let mut polls = Vec::new();
        for i in 0..MAX_WAITING_POLLS {
            let (_, t) = store
                .robots()
                .register_robot(&format!("poller-{i}"))
                .await
                .expect("robot");
            polls.push(live.poll(t.expose()));
        }
        live.until_waiting(MAX_WAITING_POLLS, &format!("{name}: the cap"))
            .await;
        let (_, late) = store
            .robots()
            .register_robot("one-too-many")
            .await
            .expect("robot");
        let (status, _) = tokio::time::timeout(Duration::from_secs(5), live.poll(late.expose()))
            .await
            .unwrap_or_else(|_| panic!("{name}: the poll over the cap waited"))
            .expect("poll task");
        assert_eq!(status, 204, "{name}: nothing for it, answered at once");
        assert_eq!(live.wakers.waiting(), MAX_WAITING_POLLS, "{name}");
        for p in polls {
            p.abort();
        }
        live.until_waiting(0, &format!("{name}: hung up")).await;
    }
}
