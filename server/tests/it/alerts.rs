//! Alerts on SQLite and PostgreSQL: one alert per place and hazard that
//! lives from raised to acknowledged to resolved by a later analysis; the
//! dispatcher's webhooks (signed, retried, delivered once per idempotency
//! key, after a restart too) and ntfy pushes (the headers ntfy's
//! documentation defines), the ladder driven by a clock the test sets
//! (re-sent, escalated, stopped by an acknowledgement, quiet hours), and
//! the single-use acknowledge link. Receivers are real HTTP servers on
//! loopback.

use crate::caregiver_api::{Client, PASSWORD, fixture, worlds};
use axum::http::StatusCode;
use mars_server::alerting::Dispatcher;
use mars_server::alerting::channels::{AlertsConfig, ChannelConfig, ContactConfig, check};
use mars_storage::alerts::Raise;
use mars_wire::Actor;
use mars_wire::{AlertLevel, ChannelKind};
use serde_json::{Value, json};
use std::sync::{Arc, Mutex};

/// One request a receiver got.
#[derive(Debug, Clone)]
struct Got {
    path: String,
    headers: axum::http::HeaderMap,
    body: Vec<u8>,
}

/// An HTTP receiver on loopback that answers 503 to its first `fail`
/// requests and 200 after, keeping every request.
struct Receiver {
    url: String,
    got: Arc<Mutex<Vec<Got>>>,
    task: tokio::task::JoinHandle<()>,
}

impl Receiver {
    async fn start(fail: usize) -> Receiver {
        let got: Arc<Mutex<Vec<Got>>> = Arc::default();
        let g = got.clone();
        let app = axum::Router::new().fallback(
            move |uri: axum::http::Uri, headers: axum::http::HeaderMap, body: axum::body::Bytes| {
                let g = g.clone();
                async move {
                    let mut v = g.lock().expect("lock");
                    v.push(Got {
                        path: uri.path().to_owned(),
                        headers,
                        body: body.to_vec(),
                    });
                    if v.len() <= fail {
                        StatusCode::SERVICE_UNAVAILABLE
                    } else {
                        StatusCode::OK
                    }
                }
            },
        );
        let l = tokio::net::TcpListener::bind("127.0.0.1:0")
            .await
            .expect("bind");
        let url = format!("http://{}", l.local_addr().expect("addr"));
        let task = tokio::spawn(async move {
            let _ = axum::serve(l, app).await;
        });
        Receiver { url, got, task }
    }
    fn got(&self) -> Vec<Got> {
        self.got.lock().expect("lock").clone()
    }
}

impl Drop for Receiver {
    fn drop(&mut self) {
        self.task.abort();
    }
}

const SECRET_VAR: &str = "MARS_TEST_WEBHOOK_SECRET";
const SECRET: &str = "a webhook secret for tests";

fn env(v: &str) -> Option<String> {
    (v == SECRET_VAR).then(|| SECRET.to_owned())
}

/// A channel with nothing set: tests fill in what they need.
pub(crate) fn channel_base() -> ChannelConfig {
    ChannelConfig {
        name: String::new(),
        kind: ChannelKind::Webhook,
        url: String::new(),
        secret_env: None,
        token_env: None,
        username: None,
        password_env: None,
        topic_prefix: None,
        discovery_prefix: None,
        from: None,
        to: None,
        thumbnail: false,
        secret: None,
        unusable: None,
        from_page: false,
    }
}

fn webhook(url: &str) -> ChannelConfig {
    ChannelConfig {
        name: "hooks".into(),
        kind: ChannelKind::Webhook,
        url: url.into(),
        secret_env: Some(SECRET_VAR.into()),
        ..channel_base()
    }
}

fn ntfy(name: &str, url: &str) -> ChannelConfig {
    ChannelConfig {
        name: name.into(),
        kind: ChannelKind::Ntfy,
        url: url.into(),
        ..channel_base()
    }
}

fn contact(name: &str, channel: &str, quiet: Option<String>) -> ContactConfig {
    ContactConfig {
        name: name.into(),
        channels: vec![channel.into()],
        min_level: None,
        quiet_hours: quiet,
        from_page: false,
    }
}

pub(crate) async fn make_room(c: &Client, name: &str) -> i64 {
    let r = c.post("/api/v1/rooms", json!({ "name": name })).await;
    assert_eq!(r.status, StatusCode::CREATED, "{}", r.json);
    r.json["id"].as_i64().expect("id")
}

pub(crate) async fn analyse_in(c: &Client, scene: &str, room: i64) -> i64 {
    let r = c
        .post(
            "/api/v1/analyses",
            json!({ "scene": fixture(scene), "room_id": room }),
        )
        .await;
    assert_eq!(r.status, StatusCode::CREATED, "{}", r.json);
    r.json["id"].as_i64().expect("id")
}

pub(crate) fn people_alerts(list: &Value, room: i64) -> Vec<Value> {
    list.as_array()
        .expect("alerts")
        .iter()
        .filter(|a| a["key"] == format!("room:{room}/people"))
        .cloned()
        .collect()
}

/// A trial analysis of fixture `scene` in `room` with `agents`.
async fn trial(c: &Client, scene: &str, room: i64, agents: Value) -> crate::caregiver_api::Reply {
    c.post(
        "/api/v1/analyses/trial",
        json!({ "analysis": { "scene": fixture(scene), "room_id": room }, "agents": agents }),
    )
    .await
}

#[tokio::test]
async fn a_trial_with_agents_off_is_answered_and_raises_resolves_and_keeps_nothing() {
    for w in worlds().await {
        let carol = Client::login(&w.app, "carol", PASSWORD).await;
        let hall = make_room(&carol, "hall").await;
        analyse_in(&carol, "person-lying-on-floor", hall).await;
        let analyses = carol.get("/api/v1/analyses").await.json;
        let alerts = carol.get("/api/v1/alerts").await.json;
        assert_eq!(people_alerts(&alerts, hall).len(), 1, "{}", w.name);

        // The room clear, every agent on: the fall alert is not resolved.
        let clear = trial(&carol, "clear-room", hall, json!({})).await;
        assert_eq!(clear.status, StatusCode::OK, "{}", clear.json);
        assert_eq!(clear.json["skipped"], json!([]));
        // The fall again with planning off: not seen again, no new alert.
        let fall = trial(
            &carol,
            "person-lying-on-floor",
            hall,
            json!({ "planning": false }),
        )
        .await;
        assert_eq!(fall.status, StatusCode::OK, "{}", fall.json);
        let skipped: Vec<&str> = fall.json["skipped"]
            .as_array()
            .expect("skipped")
            .iter()
            .map(|s| s["agent"].as_str().expect("agent"))
            .collect();
        assert_eq!(skipped, ["planning", "evaluation"], "{}", fall.json);
        assert_eq!(fall.json["iterations"], json!([]));
        // Perception off: the agents saw nothing, and said nothing is clear.
        let blind = trial(
            &carol,
            "person-lying-on-floor",
            hall,
            json!({ "perception": false }),
        )
        .await;
        assert_eq!(blind.status, StatusCode::OK, "{}", blind.json);
        assert_eq!(blind.json["skipped"][0]["agent"], "perception");
        assert_eq!(blind.json["scene"]["objects"], json!([]));
        assert!(blind.json["scene"].get("user").is_none(), "{}", blind.json);
        assert!(
            blind.json["risks"]["coverage"]["families"]
                .as_array()
                .expect("coverage")
                .iter()
                .all(|f| f["status"] == "not_checkable"),
            "{}",
            blind.json["risks"]["coverage"]
        );

        assert_eq!(
            carol.get("/api/v1/alerts").await.json,
            alerts,
            "{}: trials raise, see again and resolve nothing",
            w.name
        );
        assert_eq!(
            carol.get("/api/v1/analyses").await.json,
            analyses,
            "{}: nothing is stored, so there is no plan to approve",
            w.name
        );
        let log = carol.get("/api/v1/audit?limit=500").await.json;
        let said: Vec<&str> = log
            .as_array()
            .expect("audit")
            .iter()
            .filter(|e| e["action"] == "trial")
            .map(|e| e["detail"].as_str().expect("detail"))
            .collect();
        assert_eq!(
            said,
            ["off: perception", "off: planning", "every agent on"],
            "{}: newest first",
            w.name
        );

        // An agent MARS does not have is refused, not ignored.
        let typo = trial(&carol, "clear-room", hall, json!({ "risks": false })).await;
        assert_eq!(
            typo.status,
            StatusCode::UNPROCESSABLE_ENTITY,
            "{}",
            typo.json
        );
        assert!(typo.json.to_string().contains("risks"), "{}", typo.json);
    }
}

#[tokio::test]
async fn a_fall_alert_is_raised_once_taken_on_and_resolved_by_a_later_analysis_without_it() {
    for w in worlds().await {
        let carol = Client::login(&w.app, "carol", PASSWORD).await;
        let hall = make_room(&carol, "hall").await;
        let first = analyse_in(&carol, "person-lying-on-floor", hall).await;
        let second = analyse_in(&carol, "person-lying-on-floor", hall).await;
        let open = people_alerts(&carol.get("/api/v1/alerts?active=true").await.json, hall);
        assert_eq!(
            open.len(),
            1,
            "{}: one alert for the same fall, {open:?}",
            w.name
        );
        let a = &open[0];
        assert_eq!(a["level"], "critical", "{}: a person on the floor", w.name);
        assert_eq!(a["state"], "open");
        assert_eq!(a["times_seen"], 2);
        assert_eq!(a["first_analysis_id"], first);
        assert_eq!(a["last_analysis_id"], second);
        assert!(
            a["message"].as_str().expect("text").contains("PersonLying"),
            "the rule behind it: {a}"
        );
        let id = a["id"].as_i64().expect("id");
        let r = carol
            .post(
                &format!("/api/v1/alerts/{id}/acknowledge"),
                json!({ "note": "on my way" }),
            )
            .await;
        assert_eq!(r.status, StatusCode::OK, "{}", r.json);
        assert_eq!(r.json["state"], "acknowledged");
        assert_eq!(r.json["acknowledged"]["by"], "user:carol");
        assert_eq!(r.json["acknowledged"]["note"], "on my way");
        // The room again, nobody on the floor: resolved, both analyses linked.
        let third = analyse_in(&carol, "clear-room", hall).await;
        let d = carol.get(&format!("/api/v1/alerts/{id}")).await;
        assert_eq!(d.status, StatusCode::OK);
        let alert = &d.json["alert"];
        assert_eq!(alert["state"], "resolved", "{}: {}", w.name, d.json);
        assert_eq!(alert["resolved"]["by"], "mars");
        assert_eq!(alert["resolved"]["analysis_id"], third);
        assert!(
            alert["resolved"]["reason"]
                .as_str()
                .expect("reason")
                .contains(&format!("in analysis {third}")),
            "{alert}"
        );
        let kinds: Vec<&str> = d.json["events"]
            .as_array()
            .expect("events")
            .iter()
            .map(|e| e["kind"].as_str().expect("kind"))
            .collect();
        assert_eq!(kinds, ["raised", "acknowledged", "resolved"]);
        // A resolved alert cannot be resolved again; a missing one is 404.
        let r = carol
            .post(
                &format!("/api/v1/alerts/{id}/resolve"),
                json!({ "reason": "again" }),
            )
            .await;
        assert_eq!(r.status, StatusCode::CONFLICT);
        let r = carol
            .post("/api/v1/alerts/999999/acknowledge", json!({}))
            .await;
        assert_eq!(r.status, StatusCode::NOT_FOUND);
        let r = carol
            .post(
                &format!("/api/v1/alerts/{id}/resolve"),
                json!({ "reason": " " }),
            )
            .await;
        assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY);
        // The same fall again later is a new alert.
        analyse_in(&carol, "person-lying-on-floor", hall).await;
        let open = people_alerts(&carol.get("/api/v1/alerts?state=open").await.json, hall);
        assert_eq!(open.len(), 1);
        assert_ne!(open[0]["id"], id);
        let audit = w.store.audit_log().await.expect("audit");
        for action in ["alert_raised", "alert_acknowledged", "alert_resolved"] {
            assert!(
                audit
                    .iter()
                    .any(|e| e.action == action && e.subject.to_string() == format!("alert:{id}")),
                "{}: {action} audited",
                w.name
            );
        }
    }
}

#[tokio::test]
async fn an_unsure_person_is_a_question_on_the_page_not_an_alert() {
    for w in worlds().await {
        let carol = Client::login(&w.app, "carol", PASSWORD).await;
        let mut scene = fixture("person-lying-on-floor");
        // The same person too unsurely seen to judge: a question, not evidence.
        for o in scene["objects"].as_array_mut().expect("objects") {
            if o["category"] == "person" {
                o["confidence"] = json!(0.2);
                o.as_object_mut().expect("object").remove("attributes");
            }
        }
        let r = carol
            .post("/api/v1/analyses", json!({ "scene": scene }))
            .await;
        assert_eq!(r.status, StatusCode::CREATED, "{}", r.json);
        let list = carol.get("/api/v1/alerts").await.json;
        assert!(
            !list
                .as_array()
                .expect("alerts")
                .iter()
                .any(|a| a["family"] == "people"),
            "{}: {list}",
            w.name
        );
    }
}

fn verify(g: &Got) -> Value {
    let ts = g.headers["x-mars-timestamp"].to_str().expect("ts");
    let sig = g.headers["x-mars-signature"].to_str().expect("sig");
    let mut signed = ts.as_bytes().to_vec();
    signed.push(b'.');
    signed.extend_from_slice(&g.body);
    use hmac::Mac;
    let mut mac = hmac::Hmac::<sha2::Sha256>::new_from_slice(SECRET.as_bytes()).expect("key");
    mac.update(&signed);
    let want = format!("v1={}", hex::encode(mac.finalize().into_bytes()));
    assert_eq!(sig, want, "a valid signature");
    let body: Value = serde_json::from_slice(&g.body).expect("json");
    assert_eq!(
        g.headers["idempotency-key"].to_str().expect("key"),
        body["idempotency_key"]
    );
    body
}

#[tokio::test]
async fn webhooks_are_signed_retried_while_the_receiver_is_down_and_delivered_once_after_a_restart()
{
    for (name, url, store) in mars_storage::testing::stores_with_urls().await {
        let hook = Receiver::start(3).await;
        let cfg = AlertsConfig {
            channels: vec![webhook(&format!("{}/mars", hook.url))],
            ..AlertsConfig::default()
        };
        let d = Dispatcher::new(store.clone(), check(&cfg, env));
        assert!(
            d.settings().problems.is_empty(),
            "{:?}",
            d.settings().problems
        );
        let raised = robot_stopped(&store).await;
        let t0 = mars_storage::now_ms();
        let mut t = t0;
        // Three tries fail (503), each put back by its backoff.
        for attempt in 0..3 {
            let done = d.tick(t).await.expect("tick");
            assert_eq!(
                (done.tries, done.delivered),
                (1, 0),
                "{name}: try {attempt}"
            );
            let again = d.tick(t).await.expect("tick");
            assert_eq!(again.tries, 0, "{name}: not before its backoff");
            t += mars_server::alerting::policy::backoff_ms(attempt, 30_000);
        }
        // A restart: a new store and dispatcher over the same database.
        drop(d);
        let store2 = mars_storage::Store::connect(&url).await.expect("reconnect");
        let d2 = Dispatcher::new(store2.clone(), check(&cfg, env));
        let done = d2.tick(t).await.expect("tick");
        assert_eq!((done.tries, done.delivered), (1, 1), "{name}");
        assert_eq!(
            d2.tick(t + 3_600_000).await.expect("tick").tries,
            0,
            "delivered once"
        );
        let got = hook.got();
        assert_eq!(got.len(), 4, "{name}: three failures and one delivery");
        let keys: std::collections::BTreeSet<String> = got
            .iter()
            .map(|g| verify(g)["idempotency_key"].as_str().expect("k").to_owned())
            .collect();
        assert_eq!(keys.len(), 1, "one idempotency key for every try");
        let body = verify(&got[3]);
        assert_eq!(body["schema"], "mars.alert/1");
        assert_eq!(body["reason"], "raised");
        assert_eq!(body["alert"]["id"], raised.id());
        assert_eq!(body["alert"]["level"], "critical");
        let detail = store2
            .alerts()
            .alert_detail(raised.id())
            .await
            .expect("detail")
            .expect("alert");
        let dl = &detail.deliveries[0];
        assert_eq!(dl.attempts, 4);
        assert_eq!(dl.status, mars_wire::DeliveryStatus::Delivered);
        assert_eq!(dl.host, hook.url.trim_start_matches("http://"));
        assert!(dl.bytes > 0);
        // A receiver that never answers well is given up on after the retry
        // time, and administrators get an alert about the channel.
        let down = Receiver::start(usize::MAX).await;
        let cfg = AlertsConfig {
            retry_for_s: Some(60),
            channels: vec![webhook(&format!("{}/mars", down.url))],
            ..AlertsConfig::default()
        };
        let d3 = Dispatcher::new(store2.clone(), check(&cfg, env));
        store2
            .alerts()
            .raise_alert(&Raise::event(
                AlertLevel::Warning,
                "plan:plan-9".into(),
                "held",
                "held".into(),
            ))
            .await
            .expect("raise");
        let mut t = mars_storage::now_ms();
        for _ in 0..4 {
            d3.tick(t).await.expect("tick");
            t += 120_000;
        }
        let failing = store2
            .alerts()
            .active_alerts()
            .await
            .expect("alerts")
            .into_iter()
            .find(|a| a.key == "channel:hooks/failing");
        assert!(failing.is_some(), "{name}: the failing channel is an alert");
    }
}

/// Raises the critical alert of robot 1's emergency stop.
async fn robot_stopped(store: &mars_storage::Store) -> mars_storage::alerts::Raised {
    store
        .alerts()
        .raise_alert(&Raise::event(
            AlertLevel::Critical,
            "robot:1".into(),
            "stop",
            "robot 1 stopped".into(),
        ))
        .await
        .expect("raise")
}

fn header(g: &Got, name: &str) -> String {
    g.headers
        .get(name)
        .map(|v| v.to_str().expect("ascii").to_owned())
        .unwrap_or_default()
}

#[tokio::test]
async fn a_critical_alert_is_resent_escalated_and_stopped_by_an_acknowledgement_from_its_link() {
    for w in worlds().await {
        let phone = Receiver::start(0).await;
        let cfg = AlertsConfig {
            public_url: Some("http://localhost:8080".into()),
            channels: vec![
                ntfy("anna-phone", &format!("{}/anna", phone.url)),
                ntfy("ben-phone", &format!("{}/ben", phone.url)),
            ],
            contacts: vec![
                contact("anna", "anna-phone", None),
                contact("ben", "ben-phone", None),
            ],
            ..AlertsConfig::default()
        };
        let d = Dispatcher::new(w.store.clone(), check(&cfg, env));
        let carol = Client::login(&w.app, "carol", PASSWORD).await;
        let hall = make_room(&carol, "hall").await;
        let fall = analyse_in(&carol, "person-lying-on-floor", hall).await;
        let alert = people_alerts(&carol.get("/api/v1/alerts").await.json, hall)[0].clone();
        let t0 = alert["at_ms"].as_i64().expect("at");
        let min = 60_000;
        d.tick(t0).await.expect("tick");
        let paths = |from: usize| -> Vec<String> {
            phone.got()[from..].iter().map(|g| g.path.clone()).collect()
        };
        assert_eq!(paths(0), ["/anna"], "{}: the first contact at once", w.name);
        let push = &phone.got()[0];
        assert_eq!(header(push, "priority"), "5");
        assert_eq!(header(push, "tags"), "rotating_light");
        assert!(
            header(push, "title").starts_with("MARS critical: people"),
            "{}",
            header(push, "title")
        );
        assert_eq!(
            header(push, "click"),
            format!("http://localhost:8080/alerts/{}", alert["id"])
        );
        let actions = header(push, "actions");
        assert!(
            actions.starts_with("http, Acknowledge, http://localhost:8080/ack/"),
            "{actions}"
        );
        assert!(actions.ends_with(", method=POST, clear=true"), "{actions}");
        assert!(String::from_utf8_lossy(&push.body).contains("PersonLying"));
        // Nothing before the re-send time; at 5 min anna again.
        d.tick(t0 + 4 * min).await.expect("tick");
        assert_eq!(phone.got().len(), 1);
        d.tick(t0 + 5 * min).await.expect("tick");
        assert_eq!(paths(1), ["/anna"], "re-sent");
        d.tick(t0 + 10 * min).await.expect("tick");
        assert_eq!(paths(2), ["/anna"]);
        // 15 min unanswered: ben too.
        d.tick(t0 + 15 * min).await.expect("tick");
        let mut p = paths(3);
        p.sort();
        assert_eq!(
            p,
            ["/anna", "/ben"],
            "{}: escalated to the second contact",
            w.name
        );
        // Ben acknowledges from his phone's link: single use.
        let ben = phone
            .got()
            .into_iter()
            .rev()
            .find(|g| g.path == "/ben")
            .expect("ben");
        let link = header(&ben, "actions");
        let token = link
            .split(", ")
            .nth(2)
            .and_then(|u| u.rsplit('/').next())
            .expect("token")
            .to_owned();
        let anon = Client::anonymous(&w.app);
        let page = anon.get(&format!("/ack/{token}")).await;
        assert_eq!(page.status, StatusCode::OK, "the confirm page");
        let r = anon
            .raw("POST", &format!("/ack/{token}"), None, Vec::new(), false)
            .await;
        assert_eq!(r.status, StatusCode::OK);
        let a = carol
            .get(&format!("/api/v1/alerts/{}", alert["id"]))
            .await
            .json;
        assert_eq!(a["alert"]["state"], "acknowledged");
        assert_eq!(a["alert"]["acknowledged"]["by"], "link:ben");
        let r = anon
            .raw("POST", &format!("/ack/{token}"), None, Vec::new(), false)
            .await;
        assert_eq!(r.status, StatusCode::NOT_FOUND, "a link works once");
        // Acknowledged: no more re-sends.
        let before = phone.got().len();
        for m in [20, 25, 30, 60] {
            d.tick(t0 + m * min).await.expect("tick");
        }
        assert_eq!(
            phone.got().len(),
            before,
            "{}: stopped by the acknowledgement",
            w.name
        );
        let kinds: Vec<String> = a["events"]
            .as_array()
            .expect("events")
            .iter()
            .map(|e| e["kind"].as_str().expect("kind").to_owned())
            .collect();
        assert!(kinds.contains(&"escalated".to_owned()), "{kinds:?}");
        assert_eq!(
            kinds.iter().filter(|k| *k == "delivered").count(),
            5,
            "{kinds:?}"
        );
        // The analysis says what left the machine for its alert: where, how much.
        let sent = carol
            .get(&format!("/api/v1/analyses/{fall}/alerts"))
            .await
            .json;
        assert_eq!(sent["alerts"][0]["id"], alert["id"]);
        let sent = sent["sent"].as_array().expect("sent").clone();
        assert_eq!(sent.len(), 5, "{}: {sent:?}", w.name);
        let host = phone.url.trim_start_matches("http://");
        assert!(
            sent.iter()
                .all(|d| d["host"] == host && d["bytes"].as_i64() > Some(0)),
            "{sent:?}"
        );
    }
}

#[tokio::test]
async fn quiet_hours_hold_a_warning_and_not_a_critical_alert() {
    for w in worlds().await {
        let phone = Receiver::start(0).await;
        let now = mars_storage::now_ms();
        // Quiet from an hour ago to an hour from now, in UTC.
        let minute = now.div_euclid(60_000).rem_euclid(24 * 60);
        let at = |m: i64| {
            let m = m.rem_euclid(24 * 60);
            format!("{:02}:{:02}", m / 60, m % 60)
        };
        let quiet = format!("{}-{}", at(minute - 60), at(minute + 60));
        let cfg = AlertsConfig {
            channels: vec![ntfy("anna-phone", &format!("{}/anna", phone.url))],
            contacts: vec![contact("anna", "anna-phone", Some(quiet))],
            ..AlertsConfig::default()
        };
        let d = Dispatcher::new(w.store.clone(), check(&cfg, env));
        let warn = w
            .store
            .alerts()
            .raise_alert(&Raise::event(
                AlertLevel::Warning,
                "plan:plan-1".into(),
                "failed",
                "a command failed".into(),
            ))
            .await
            .expect("raise");
        let crit = robot_stopped(&w.store).await;
        d.tick(now).await.expect("tick");
        let got = phone.got();
        assert_eq!(got.len(), 1, "{}: only the critical one now", w.name);
        assert!(String::from_utf8_lossy(&got[0].body).contains("robot 1 stopped"));
        let held = w
            .store
            .alerts()
            .alert_detail(warn.id())
            .await
            .expect("d")
            .expect("alert");
        assert!(
            held.events
                .iter()
                .any(|e| e.kind == mars_wire::AlertEventKind::Held
                    && e.detail.contains("quiet hours")),
            "{:?}",
            held.events
        );
        // At the end of the quiet hours the warning goes.
        d.tick(now + 61 * 60_000).await.expect("tick");
        let bodies: Vec<String> = phone
            .got()
            .iter()
            .map(|g| String::from_utf8_lossy(&g.body).into_owned())
            .collect();
        assert!(
            bodies.iter().any(|b| b.contains("a command failed")),
            "{bodies:?}"
        );
        let _ = crit;
    }
}

/// A real mosquitto on a free loopback port with a password file and an
/// ACL: `mars` writes MARS's topics, `ha` (Home Assistant) reads them and
/// may press stop, `intruder` may only read.
struct Broker {
    port: u16,
    child: std::process::Child,
    _dir: std::path::PathBuf,
}

impl Drop for Broker {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn mosquitto() -> Option<std::path::PathBuf> {
    ["/usr/sbin/mosquitto", "/usr/bin/mosquitto"]
        .iter()
        .map(std::path::PathBuf::from)
        .find(|p| p.exists())
}

impl Broker {
    fn start() -> Option<Broker> {
        let Some(bin) = mosquitto() else {
            crate::skip::skip_unless_required(
                "MARS_REQUIRE_MQTT",
                "mosquitto is not installed (apt-get install mosquitto)",
            );
            return None;
        };
        let dir = std::env::temp_dir().join(format!("mars-mqtt-{:08x}", rand::random::<u32>()));
        std::fs::create_dir_all(&dir).expect("dir");
        let passwd = dir.join("passwd");
        for (i, (user, pass)) in [
            ("mars", "mars-pass"),
            ("ha", "ha-pass"),
            ("intruder", "intruder-pass"),
        ]
        .iter()
        .enumerate()
        {
            let mut c = std::process::Command::new("mosquitto_passwd");
            c.arg("-b");
            if i == 0 {
                c.arg("-c");
            }
            let ok = c
                .arg(&passwd)
                .arg(user)
                .arg(pass)
                .status()
                .expect("mosquitto_passwd");
            assert!(ok.success());
        }
        std::fs::write(
            dir.join("acl"),
            "user mars\ntopic readwrite mars/#\ntopic readwrite homeassistant/#\n\n\
             user ha\ntopic read mars/#\ntopic read homeassistant/#\ntopic write mars/robot/+/stop/set\n\n\
             user intruder\ntopic read mars/#\n",
        )
        .expect("acl");
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .and_then(|l| l.local_addr())
            .expect("port")
            .port();
        std::fs::write(
            dir.join("mosquitto.conf"),
            format!(
                "listener {port} 127.0.0.1\nallow_anonymous false\npassword_file {}\nacl_file {}\npersistence false\n",
                passwd.display(),
                dir.join("acl").display()
            ),
        )
        .expect("conf");
        let child = std::process::Command::new(bin)
            .arg("-c")
            .arg(dir.join("mosquitto.conf"))
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .expect("mosquitto");
        // Killed and waited for on drop, also when it does not start.
        let b = Broker {
            port,
            child,
            _dir: dir,
        };
        for _ in 0..100 {
            if std::net::TcpStream::connect(("127.0.0.1", port)).is_ok() {
                return Some(b);
            }
            std::thread::sleep(std::time::Duration::from_millis(50));
        }
        panic!("mosquitto did not start on port {port}");
    }
}

/// A broker client as Home Assistant is one: every retained message it sees.
struct Watcher {
    client: rumqttc::AsyncClient,
    seen: Arc<Mutex<std::collections::BTreeMap<String, Vec<u8>>>>,
    task: tokio::task::JoinHandle<()>,
}

impl Drop for Watcher {
    fn drop(&mut self) {
        self.task.abort();
    }
}

impl Watcher {
    async fn start(port: u16, user: &str, pass: &str) -> Watcher {
        let mut o = rumqttc::MqttOptions::new(
            format!("test-{user}-{:x}", rand::random::<u32>()),
            "127.0.0.1",
            port,
        );
        o.set_credentials(user, pass);
        let (client, mut events) = rumqttc::AsyncClient::new(o, 64);
        client
            .subscribe("mars/#", rumqttc::QoS::AtLeastOnce)
            .await
            .expect("sub");
        client
            .subscribe("homeassistant/#", rumqttc::QoS::AtLeastOnce)
            .await
            .expect("sub");
        let seen: Arc<Mutex<std::collections::BTreeMap<String, Vec<u8>>>> = Arc::default();
        let s = seen.clone();
        let task = tokio::spawn(async move {
            loop {
                match events.poll().await {
                    Ok(rumqttc::Event::Incoming(rumqttc::Packet::Publish(p))) => {
                        s.lock()
                            .expect("lock")
                            .insert(p.topic.clone(), p.payload.to_vec());
                    }
                    Ok(_) => {}
                    Err(_) => tokio::time::sleep(std::time::Duration::from_millis(200)).await,
                }
            }
        });
        Watcher { client, seen, task }
    }

    /// Waits (at most 10 s) until `topic` holds what `want` accepts.
    async fn until(&self, topic: &str, want: impl Fn(&[u8]) -> bool) -> Vec<u8> {
        for _ in 0..200 {
            if let Some(v) = self
                .seen
                .lock()
                .expect("lock")
                .get(topic)
                .filter(|v| want(v))
            {
                return v.clone();
            }
            tokio::time::sleep(std::time::Duration::from_millis(50)).await;
        }
        panic!(
            "{topic} never matched; seen: {:?}",
            self.seen
                .lock()
                .expect("lock")
                .get(topic)
                .map(|v| String::from_utf8_lossy(v).into_owned())
        );
    }
}

const MQTT_PASS_VAR: &str = "MARS_TEST_MQTT_PASSWORD";

fn mqtt_channel(port: u16) -> ChannelConfig {
    ChannelConfig {
        name: "broker".into(),
        kind: ChannelKind::Mqtt,
        url: format!("mqtt://127.0.0.1:{port}"),
        username: Some("mars".into()),
        password_env: Some(MQTT_PASS_VAR.into()),
        ..channel_base()
    }
}

async fn connected(d: &Dispatcher) -> mars_server::alerting::mqtt::LinkState {
    let link = d.mqtt("broker").expect("link");
    for _ in 0..200 {
        let s = link.state();
        if s.connected && s.syncs > 0 {
            return s;
        }
        tokio::time::sleep(std::time::Duration::from_millis(50)).await;
    }
    panic!("never connected: {:?}", link.state());
}

#[tokio::test]
async fn home_assistant_sees_a_fall_on_mqtt_who_took_it_on_and_its_end_and_only_trusted_clients_stop_robots()
 {
    let Some(broker) = Broker::start() else {
        return;
    };
    let pass = |v: &str| match v {
        MQTT_PASS_VAR => Some("mars-pass".to_owned()),
        _ => None,
    };
    for w in worlds().await {
        let ha = Watcher::start(broker.port, "ha", "ha-pass").await;
        let cfg = AlertsConfig {
            channels: vec![mqtt_channel(broker.port)],
            ..AlertsConfig::default()
        };
        let d = Dispatcher::new(w.store.clone(), check(&cfg, pass));
        connected(&d).await;
        ha.until("mars/status", |v| v == b"online").await;
        let carol = Client::login(&w.app, "carol", PASSWORD).await;
        let hall = make_room(&carol, "hall").await;
        let attic = make_room(&carol, "attic").await;
        analyse_in(&carol, "person-lying-on-floor", hall).await;
        let done = d.tick(mars_storage::now_ms()).await.expect("tick");
        // A room nobody has looked at is unknown, never "nobody on the floor".
        ha.until(&format!("mars/room/{attic}/person_on_floor"), |v| {
            v == b"None"
        })
        .await;
        ha.until(&format!("mars/room/{attic}/fire"), |v| v == b"None")
            .await;
        assert_eq!(done.delivered, done.tries, "{}: {done:?}", w.name);
        ha.until(&format!("mars/room/{hall}/person_on_floor"), |v| v == b"ON")
            .await;
        let config = ha
            .until(
                &format!("homeassistant/binary_sensor/mars_room_{hall}/person_on_floor/config"),
                |_| true,
            )
            .await;
        let config: Value = serde_json::from_slice(&config).expect("json");
        assert_eq!(
            config["state_topic"],
            format!("mars/room/{hall}/person_on_floor")
        );
        assert_eq!(config["availability_topic"], "mars/status");
        assert_eq!(config["device"]["name"], "MARS hall");
        ha.until(
            &format!("homeassistant/binary_sensor/mars_room_{hall}/fire/config"),
            |_| true,
        )
        .await;
        ha.until(
            &format!("homeassistant/sensor/mars_room_{hall}/unchecked/config"),
            |_| true,
        )
        .await;
        // The caregiver takes it on: the state says who.
        let alert = people_alerts(&carol.get("/api/v1/alerts").await.json, hall)[0].clone();
        let id = alert["id"].as_i64().expect("id");
        carol
            .post(&format!("/api/v1/alerts/{id}/acknowledge"), json!({}))
            .await;
        d.tick(mars_storage::now_ms()).await.expect("tick");
        let attrs = ha
            .until(
                &format!("mars/room/{hall}/person_on_floor/attributes"),
                |v| {
                    serde_json::from_slice::<Value>(v)
                        .is_ok_and(|j| j["acknowledged_by"] == "user:carol")
                },
            )
            .await;
        assert_eq!(
            serde_json::from_slice::<Value>(&attrs).expect("json")["alert"],
            id
        );
        // The hall again without anyone on the floor: off, the alert's topic emptied.
        analyse_in(&carol, "clear-room", hall).await;
        d.tick(mars_storage::now_ms()).await.expect("tick");
        ha.until(&format!("mars/room/{hall}/person_on_floor"), |v| {
            v == b"OFF"
        })
        .await;
        ha.until(&format!("mars/alert/{id}"), <[u8]>::is_empty)
            .await;
        // A robot's stop button: the intruder's press is dropped by the broker, HA's stops it.
        let (robot, _token) = w
            .store
            .robots()
            .register_robot("kitchen-bot")
            .await
            .expect("robot");
        d.mqtt("broker")
            .expect("link")
            .sync_all()
            .await
            .expect("sync");
        ha.until(
            &format!("homeassistant/button/mars_robot_{}/stop/config", robot.0),
            |_| true,
        )
        .await;
        let intruder = Watcher::start(broker.port, "intruder", "intruder-pass").await;
        tokio::time::sleep(std::time::Duration::from_millis(300)).await;
        intruder
            .client
            .publish(
                format!("mars/robot/{}/stop/set", robot.0),
                rumqttc::QoS::AtLeastOnce,
                false,
                "STOP",
            )
            .await
            .expect("publish");
        tokio::time::sleep(std::time::Duration::from_millis(800)).await;
        let stopped = |store: mars_storage::Store| async move {
            store
                .robots()
                .list(30_000)
                .await
                .expect("robots")
                .iter()
                .any(|r| r.stopped_ms.is_some())
        };
        assert!(
            !stopped(w.store.clone()).await,
            "{}: no stop from a client the ACL refuses",
            w.name
        );
        ha.client
            .publish(
                format!("mars/robot/{}/stop/set", robot.0),
                rumqttc::QoS::AtLeastOnce,
                false,
                "STOP",
            )
            .await
            .expect("publish");
        let mut ok = false;
        for _ in 0..100 {
            if stopped(w.store.clone()).await {
                ok = true;
                break;
            }
            tokio::time::sleep(std::time::Duration::from_millis(50)).await;
        }
        assert!(
            ok,
            "{}: Home Assistant's stop button stops the robot",
            w.name
        );
        assert!(
            w.store
                .audit_log()
                .await
                .expect("audit")
                .iter()
                .any(|e| e.actor.to_string() == "mqtt" && e.action == "emergency_stop"),
            "the stop is audited"
        );
    }
}

#[tokio::test]
async fn a_wrong_broker_password_or_an_unreachable_broker_is_said_and_alerts_are_still_kept() {
    let Some(broker) = Broker::start() else {
        return;
    };
    for w in worlds().await {
        let wrong = |v: &str| (v == MQTT_PASS_VAR).then(|| "not the password".to_owned());
        let closed = std::net::TcpListener::bind("127.0.0.1:0")
            .expect("port")
            .local_addr()
            .expect("a")
            .port();
        for (port, words) in [
            (broker.port, "the broker refused the user name or password"),
            (closed, "the broker cannot be reached"),
        ] {
            let cfg = AlertsConfig {
                channels: vec![mqtt_channel(port)],
                ..AlertsConfig::default()
            };
            let d = Dispatcher::new(w.store.clone(), check(&cfg, wrong));
            let link = d.mqtt("broker").expect("link");
            let mut said = String::new();
            for _ in 0..100 {
                said = link.state().last_error;
                if !said.is_empty() {
                    break;
                }
                tokio::time::sleep(std::time::Duration::from_millis(50)).await;
            }
            assert!(said.contains(words), "{}: {said}", w.name);
            let a = w
                .store
                .alerts()
                .raise_alert(&Raise::event(
                    AlertLevel::Critical,
                    format!("robot:{port}"),
                    "stop",
                    "stopped".into(),
                ))
                .await
                .expect("the alert is kept");
            d.tick(mars_storage::now_ms()).await.expect("tick");
            let detail = w
                .store
                .alerts()
                .alert_detail(a.id())
                .await
                .expect("d")
                .expect("alert");
            let dl = &detail.deliveries[0];
            assert_eq!(
                dl.status,
                mars_wire::DeliveryStatus::Pending,
                "tried again later"
            );
            assert!(dl.last_result.contains(words), "{}", dl.last_result);
        }
    }
}

/// Debian's aiosmtpd as a local mail sink: every message it took, as text.
struct MailSink {
    port: u16,
    child: std::process::Child,
    out: Arc<Mutex<String>>,
}

impl Drop for MailSink {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl MailSink {
    fn start() -> Option<MailSink> {
        let py = std::path::Path::new("/usr/bin/python3");
        let has = py.exists()
            && std::process::Command::new(py)
                .args(["-c", "import aiosmtpd"])
                .status()
                .is_ok_and(|s| s.success());
        if !has {
            crate::skip::skip_unless_required(
                "MARS_REQUIRE_SMTP",
                "no SMTP sink (apt-get install python3-aiosmtpd)",
            );
            return None;
        }
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .and_then(|l| l.local_addr())
            .expect("port")
            .port();
        let mut child = std::process::Command::new(py)
            .args([
                "-u",
                "-m",
                "aiosmtpd",
                "-n",
                "-l",
                &format!("127.0.0.1:{port}"),
            ])
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::null())
            .spawn()
            .expect("aiosmtpd");
        let out: Arc<Mutex<String>> = Arc::default();
        let mut stdout = child.stdout.take().expect("stdout");
        let o = out.clone();
        std::thread::spawn(move || {
            use std::io::Read;
            let mut buf = [0u8; 4096];
            while let Ok(n) = stdout.read(&mut buf) {
                if n == 0 {
                    break;
                }
                o.lock()
                    .expect("lock")
                    .push_str(&String::from_utf8_lossy(&buf[..n]));
            }
        });
        // Killed and waited for on drop, also when it does not start.
        let sink = MailSink { port, child, out };
        for _ in 0..200 {
            if std::net::TcpStream::connect(("127.0.0.1", port)).is_ok() {
                return Some(sink);
            }
            std::thread::sleep(std::time::Duration::from_millis(50));
        }
        panic!("aiosmtpd did not start on port {port}");
    }
}

#[tokio::test]
async fn a_contact_is_mailed_through_a_real_smtp_server_with_the_alert_and_its_links() {
    let Some(sink) = MailSink::start() else {
        return;
    };
    for w in worlds().await {
        let cfg = AlertsConfig {
            public_url: Some("http://localhost:8080".into()),
            channels: vec![ChannelConfig {
                name: "anna-mail".into(),
                kind: ChannelKind::Email,
                url: format!("smtp://127.0.0.1:{}", sink.port),
                from: Some("MARS <mars@home.example>".into()),
                to: Some("Anna <anna@home.example>".into()),
                ..channel_base()
            }],
            contacts: vec![contact("anna", "anna-mail", None)],
            ..AlertsConfig::default()
        };
        let d = Dispatcher::new(w.store.clone(), check(&cfg, env));
        assert!(
            d.settings().problems.is_empty(),
            "{:?}",
            d.settings().problems
        );
        let marker = format!("robot {} stopped", rand::random::<u32>());
        let a = w
            .store
            .alerts()
            .raise_alert(&Raise::event(
                AlertLevel::Critical,
                "robot:7".into(),
                "stop",
                marker.clone(),
            ))
            .await
            .expect("raise");
        let done = d.tick(mars_storage::now_ms()).await.expect("tick");
        assert_eq!((done.tries, done.delivered), (1, 1), "{}: {done:?}", w.name);
        let mut text = String::new();
        for _ in 0..100 {
            text = sink.out.lock().expect("lock").clone();
            if text.contains(&marker) {
                break;
            }
            tokio::time::sleep(std::time::Duration::from_millis(50)).await;
        }
        assert!(
            text.contains(&marker),
            "{}: the sink got it: {text}",
            w.name
        );
        assert!(
            text.contains("Subject: MARS critical: robot:7/stop"),
            "{text}"
        );
        assert!(text.contains("anna@home.example"));
        assert!(
            text.contains("http://localhost:8080/ack/"),
            "the acknowledge link: {text}"
        );
        let detail = w
            .store
            .alerts()
            .alert_detail(a.id())
            .await
            .expect("d")
            .expect("alert");
        assert_eq!(
            detail.deliveries[0].host,
            format!("127.0.0.1:{}", sink.port)
        );
        assert!(
            detail.deliveries[0].last_result.starts_with("SMTP 250"),
            "{:?}",
            detail.deliveries[0]
        );
    }
}

#[tokio::test]
async fn the_settings_say_what_could_not_be_used_and_a_test_shows_each_channels_result() {
    for w in worlds().await {
        let up = Receiver::start(0).await;
        let closed = std::net::TcpListener::bind("127.0.0.1:0")
            .expect("port")
            .local_addr()
            .expect("addr")
            .port();
        let cfg = AlertsConfig {
            channels: vec![
                webhook(&format!("{}/hook", up.url)),
                ntfy("down-phone", &format!("http://127.0.0.1:{closed}/x")),
                ChannelConfig {
                    name: "typo".into(),
                    kind: ChannelKind::Webhook,
                    url: "htp://example.invalid".into(),
                    secret_env: Some(SECRET_VAR.into()),
                    ..channel_base()
                },
            ],
            contacts: vec![contact("anna", "down-phone", Some("22:00-07:00".into()))],
            ..AlertsConfig::default()
        };
        let d = Dispatcher::new(w.store.clone(), check(&cfg, env));
        let app = mars_server::http::router(
            mars_server::state::AppState::new(
                w.store.clone(),
                mars_server::state::Settings::default(),
            )
            .with_alerting(d),
        );
        let admin = Client::login(&app, "admin", PASSWORD).await;
        let v = admin.get("/api/v1/alerts/channels").await;
        assert_eq!(v.status, StatusCode::OK, "{}", v.json);
        let problems = v.json["problems"].to_string();
        assert!(
            problems.contains(
                r#"channel \"typo\": url \"htp://example.invalid\" is not a http or https address"#
            ),
            "{problems}"
        );
        assert_eq!(
            v.json["channels"].as_array().expect("channels").len(),
            2,
            "the rest work"
        );
        assert_eq!(v.json["contacts"][0]["quiet_hours"], "22:00-07:00");
        assert_eq!(v.json["contacts"][0]["from_page"], false);
        let ok = admin
            .post("/api/v1/alerts/channels/hooks/test", json!({}))
            .await;
        assert_eq!(ok.status, StatusCode::OK, "{}", ok.json);
        assert_eq!(ok.json["ok"], true);
        assert_eq!(ok.json["result"], "HTTP 200");
        assert!(
            verify(&up.got()[0])["alert"]["message"]
                .as_str()
                .expect("m")
                .contains("A test from MARS")
        );
        let bad = admin
            .post("/api/v1/alerts/channels/down-phone/test", json!({}))
            .await;
        assert_eq!(bad.status, StatusCode::OK);
        assert_eq!(bad.json["ok"], false);
        assert_eq!(bad.json["result"], "could not connect");
        let v = admin.get("/api/v1/alerts/channels").await.json;
        let down = v["channels"]
            .as_array()
            .expect("channels")
            .iter()
            .find(|c| c["name"] == "down-phone")
            .expect("listed")
            .clone();
        assert_eq!(
            down["test"]["result"], "could not connect",
            "the page shows the result"
        );
        let r = admin
            .post("/api/v1/alerts/channels/nope/test", json!({}))
            .await;
        assert_eq!(r.status, StatusCode::NOT_FOUND);
        let carol = Client::login(&app, "carol", PASSWORD).await;
        let r = carol
            .post("/api/v1/alerts/channels/hooks/test", json!({}))
            .await;
        assert_eq!(r.status, StatusCode::FORBIDDEN, "administrators only");
        let audit = w.store.audit_log().await.expect("audit");
        assert_eq!(
            audit
                .iter()
                .filter(|e| e.action == "notification_test")
                .count(),
            2,
            "{}: both tests audited",
            w.name
        );
    }
}

/// Signs `user` in to a `mars serve` over HTTP: its cookie and CSRF token.
async fn http_sign_in(http: &reqwest::Client, base: &str, user: &str) -> (String, String) {
    let r = http
        .post(format!("{base}/api/v1/auth/login"))
        .json(&json!({ "username": user, "password": PASSWORD }))
        .send()
        .await
        .expect("login");
    assert!(r.status().is_success(), "login: {}", r.status());
    let cookie = r.headers()["set-cookie"]
        .to_str()
        .expect("cookie")
        .split(';')
        .next()
        .expect("pair")
        .to_owned();
    let csrf = r.json::<Value>().await.expect("json")["csrf_token"]
        .as_str()
        .expect("csrf")
        .to_owned();
    (cookie, csrf)
}

#[tokio::test(flavor = "multi_thread")]
async fn a_notification_raised_before_a_sigkill_is_delivered_by_the_next_server() {
    for (name, url, store) in mars_storage::testing::stores_with_urls().await {
        store
            .users()
            .create_user(
                "carol",
                PASSWORD,
                &[mars_storage::users::Role::Caregiver],
                &Actor::from("test"),
            )
            .await
            .expect("user");
        // The receiver's port, free for now: the first tries find nobody there.
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .expect("port")
            .local_addr()
            .expect("addr")
            .port();
        let dir = std::env::temp_dir().join(format!("mars-kill-{name}-{port}"));
        std::fs::create_dir_all(&dir).expect("dir");
        let config = dir.join("mars.toml");
        std::fs::write(
            &config,
            format!(
                "[alerts]\nretry_after_s = 1\n[[alerts.channels]]\nname = \"hooks\"\nkind = \"webhook\"\nurl = \"http://127.0.0.1:{port}/mars\"\nsecret_env = \"{SECRET_VAR}\"\n"
            ),
        )
        .expect("config");
        let config = config.display().to_string();
        let args = ["--config", config.as_str(), "--insecure-cookies"];
        let env = [(SECRET_VAR, SECRET)];
        let (mut first, addr) = crate::serve::start_env(&url, &args, &env);
        let base = format!("http://{addr}");
        let http = reqwest::Client::new();
        let (cookie, csrf) = http_sign_in(&http, &base, "carol").await;
        let r = http
            .post(format!("{base}/api/v1/analyses"))
            .header("cookie", &cookie)
            .header("x-csrf-token", &csrf)
            .json(&json!({ "scene": fixture("person-lying-on-floor") }))
            .send()
            .await
            .expect("analysis");
        assert!(r.status().is_success(), "{name}: {}", r.status());
        // Wait for the first failed try, then kill the server outright.
        let alert = loop {
            let a = store
                .alerts()
                .active_alerts()
                .await
                .expect("alerts")
                .into_iter()
                .find(|a| a.family.as_deref() == Some("people"));
            if let Some(a) = a {
                let d = store
                    .alerts()
                    .alert_detail(a.id)
                    .await
                    .expect("d")
                    .expect("alert");
                if d.deliveries.first().is_some_and(|n| n.attempts >= 1) {
                    break a;
                }
            }
            tokio::time::sleep(std::time::Duration::from_millis(20)).await;
        };
        first.kill().expect("SIGKILL");
        first.wait().expect("reaped");
        // The receiver comes up on that port, then a new server on the same database.
        let got: Arc<Mutex<Vec<Got>>> = Arc::default();
        let g = got.clone();
        let app = axum::Router::new().fallback(
            move |uri: axum::http::Uri, headers: axum::http::HeaderMap, body: axum::body::Bytes| {
                let g = g.clone();
                async move {
                    g.lock().expect("lock").push(Got {
                        path: uri.path().to_owned(),
                        headers,
                        body: body.to_vec(),
                    });
                    StatusCode::OK
                }
            },
        );
        let l = tokio::net::TcpListener::bind(("127.0.0.1", port))
            .await
            .expect("the receiver's port");
        let rx = tokio::spawn(async move {
            let _ = axum::serve(l, app).await;
        });
        let (mut second, _) = crate::serve::start_env(&url, &args, &env);
        let mut delivered = false;
        for _ in 0..200 {
            let d = store
                .alerts()
                .alert_detail(alert.id)
                .await
                .expect("d")
                .expect("alert");
            if d.deliveries[0].status == mars_wire::DeliveryStatus::Delivered {
                delivered = true;
                break;
            }
            tokio::time::sleep(std::time::Duration::from_millis(50)).await;
        }
        let _ = second.kill();
        let _ = second.wait();
        rx.abort();
        assert!(delivered, "{name}: delivered by the server after the kill");
        let got = got.lock().expect("lock").clone();
        assert_eq!(got.len(), 1, "{name}: delivered once");
        let body = verify(&got[0]);
        assert_eq!(body["alert"]["id"], alert.id);
        assert_eq!(body["reason"], "raised");
        let _ = std::fs::remove_dir_all(&dir);
    }
}

#[tokio::test]
async fn a_rising_level_opens_the_alert_again_and_the_same_level_is_only_counted() {
    for (name, store) in mars_storage::testing::stores().await {
        let raise = |level| Raise::event(level, "robot:3".into(), "connection", format!("{level}"));
        let first = store
            .alerts()
            .raise_alert(&raise(AlertLevel::Warning))
            .await
            .expect("raise");
        assert!(
            matches!(first, mars_storage::alerts::Raised::New(_)),
            "{name}"
        );
        store
            .alerts()
            .acknowledge_alert(first.id(), &Actor::user("carol"), "")
            .await
            .expect("ack");
        let again = store
            .alerts()
            .raise_alert(&raise(AlertLevel::Warning))
            .await
            .expect("raise");
        assert_eq!(
            again,
            mars_storage::alerts::Raised::Seen(first.id()),
            "{name}"
        );
        let a = store
            .alerts()
            .alert(first.id())
            .await
            .expect("a")
            .expect("alert");
        assert_eq!(
            (a.state, a.times_seen),
            (mars_wire::AlertState::Acknowledged, 2)
        );
        let rose = store
            .alerts()
            .raise_alert(&raise(AlertLevel::Critical))
            .await
            .expect("raise");
        assert_eq!(
            rose,
            mars_storage::alerts::Raised::Rose(first.id()),
            "{name}"
        );
        let a = store
            .alerts()
            .alert(first.id())
            .await
            .expect("a")
            .expect("alert");
        assert_eq!(a.level, AlertLevel::Critical);
        assert_eq!(a.state, mars_wire::AlertState::Open, "{name}: open again");
        assert!(a.acknowledged.is_none());
        let lower = store
            .alerts()
            .raise_alert(&raise(AlertLevel::Info))
            .await
            .expect("raise");
        assert_eq!(lower, mars_storage::alerts::Raised::Seen(first.id()));
        let d = store
            .alerts()
            .alert_detail(first.id())
            .await
            .expect("d")
            .expect("alert");
        assert_eq!(
            d.alert.level,
            AlertLevel::Critical,
            "the highest level stays"
        );
        let kinds: Vec<_> = d.events.iter().map(|e| e.kind.as_str()).collect();
        assert_eq!(kinds, ["raised", "acknowledged", "rose"], "{name}");
    }
}

#[tokio::test]
async fn bad_acknowledgements_get_clear_errors_and_change_nothing() {
    for w in worlds().await {
        let carol = Client::login(&w.app, "carol", PASSWORD).await;
        let a = w
            .store
            .alerts()
            .raise_alert(&Raise::event(
                AlertLevel::Critical,
                "robot:4".into(),
                "stop",
                "stopped".into(),
            ))
            .await
            .expect("raise");
        let path = format!("/api/v1/alerts/{}/acknowledge", a.id());
        let long = carol.post(&path, json!({ "note": "x".repeat(501) })).await;
        assert_eq!(
            long.status,
            StatusCode::UNPROCESSABLE_ENTITY,
            "{}",
            long.json
        );
        assert!(
            long.json["error"]
                .as_str()
                .expect("error")
                .contains("500 characters")
        );
        let bad = carol
            .raw(
                "POST",
                &path,
                Some("application/json"),
                b"{not json".to_vec(),
                true,
            )
            .await;
        assert_eq!(bad.status, StatusCode::BAD_REQUEST, "{}", bad.json);
        let unknown = carol.post(&path, json!({ "who": "me" })).await;
        assert_eq!(
            unknown.status,
            StatusCode::BAD_REQUEST,
            "unknown fields are refused"
        );
        let alert = w
            .store
            .alerts()
            .alert(a.id())
            .await
            .expect("a")
            .expect("alert");
        assert_eq!(
            alert.state,
            mars_wire::AlertState::Open,
            "{}: unchanged",
            w.name
        );
        // A link that was never issued, and one that is not a token at all.
        let anon = Client::anonymous(&w.app);
        for token in ["0".repeat(64), "not-a-token".to_owned()] {
            let r = anon
                .raw("POST", &format!("/ack/{token}"), None, Vec::new(), false)
                .await;
            assert_eq!(r.status, StatusCode::NOT_FOUND, "{token}");
        }
        let alert = w
            .store
            .alerts()
            .alert(a.id())
            .await
            .expect("a")
            .expect("alert");
        assert_eq!(alert.state, mars_wire::AlertState::Open);
    }
}

#[tokio::test]
async fn channels_and_contacts_set_on_the_dashboard_reach_people_keep_their_secret_sealed_and_survive_a_restart()
 {
    use mars_server::alerting::sealed::SecretKey;
    for w in worlds().await {
        let hook = Receiver::start(0).await;
        let file = AlertsConfig {
            channels: vec![ntfy("house-phone", &format!("{}/house", hook.url))],
            ..AlertsConfig::default()
        };
        let key = SecretKey::from_bytes([42; 32]);
        let d = Dispatcher::new(w.store.clone(), check(&file, env)).with_key(key.clone());
        let app = mars_server::http::router(
            mars_server::state::AppState::new(
                w.store.clone(),
                mars_server::state::Settings::default(),
            )
            .with_alerting(d.clone()),
        );
        let admin = Client::login(&app, "admin", PASSWORD).await;
        let carol = Client::login(&app, "carol", PASSWORD).await;
        let hooks = json!({
            "name": "family-hooks", "kind": "webhook",
            "url": format!("{}/family", hook.url), "secret": SECRET,
        });
        let r = carol.post("/api/v1/alerts/channels", hooks.clone()).await;
        assert_eq!(r.status, StatusCode::FORBIDDEN, "administrators only");
        // Settings that cannot work are refused with the reason, and nothing is kept.
        for (bad, why) in [
            (
                json!({ "name": "x", "kind": "webhook", "url": "ftp://a/b", "secret": "s" }),
                "is not a http or https address",
            ),
            (
                json!({ "name": "x", "kind": "webhook", "url": "http://127.0.0.1:9/x" }),
                "a webhook needs its signing secret",
            ),
            (
                json!({ "name": "x", "kind": "email", "url": "smtp://127.0.0.1:25", "from": "mars@home" }),
                "an email channel needs to",
            ),
            (
                json!({ "name": "a/b", "kind": "ntfy", "url": "http://127.0.0.1:9/x" }),
                "letters, digits",
            ),
            (
                json!({ "name": "house-phone", "kind": "ntfy", "url": "http://127.0.0.1:9/x" }),
                "configuration file",
            ),
        ] {
            let r = admin.post("/api/v1/alerts/channels", bad.clone()).await;
            assert!(
                r.status == StatusCode::UNPROCESSABLE_ENTITY || r.status == StatusCode::CONFLICT,
                "{}: {bad} -> {} {}",
                w.name,
                r.status,
                r.json
            );
            assert!(
                r.json["error"].as_str().expect("error").contains(why),
                "{}: {}",
                w.name,
                r.json
            );
        }
        assert!(
            w.store
                .alert_settings()
                .alert_channels()
                .await
                .expect("channels")
                .is_empty(),
            "nothing kept"
        );
        let r = admin.post("/api/v1/alerts/channels", hooks.clone()).await;
        assert_eq!(r.status, StatusCode::OK, "{}", r.json);
        let listed = r.json["channels"].as_array().expect("channels").clone();
        let mine = listed
            .iter()
            .find(|c| c["name"] == "family-hooks")
            .expect("listed");
        assert_eq!(mine["has_secret"], true);
        assert_eq!(mine["page"]["url"], format!("{}/family", hook.url));
        assert!(
            !r.json.to_string().contains(SECRET),
            "the secret is never shown"
        );
        let stored = w
            .store
            .alert_settings()
            .alert_channels()
            .await
            .expect("channels");
        let sealed = stored[0].sealed_secret.clone().expect("sealed");
        assert!(
            !String::from_utf8_lossy(&sealed).contains(SECRET),
            "sealed at rest"
        );
        // Changing it without a secret keeps the secret.
        let mut thumb = hooks.clone();
        thumb.as_object_mut().expect("o").remove("secret");
        thumb["thumbnail"] = json!(true);
        let r = admin.post("/api/v1/alerts/channels", thumb).await;
        assert_eq!(r.status, StatusCode::OK, "{}", r.json);
        // Caregivers choose their own channels, levels and quiet hours.
        let me = carol.get("/api/v1/alerts/contacts/me").await;
        assert_eq!(me.status, StatusCode::OK, "{}", me.json);
        assert!(me.json.get("contact").is_none());
        assert_eq!(me.json["channels"].as_array().expect("choices").len(), 2);
        for (bad, why) in [
            (
                json!({ "channels": [], "min_level": "warning" }),
                "at least one channel",
            ),
            (
                json!({ "channels": ["gone"], "min_level": "warning" }),
                "no usable channel is named \"gone\"",
            ),
            (
                json!({ "channels": ["family-hooks"], "min_level": "warning", "quiet_hours": "late" }),
                "HH:MM-HH:MM",
            ),
        ] {
            let r = carol.post("/api/v1/alerts/contacts/me", bad).await;
            assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.json);
            assert!(
                r.json["error"].as_str().expect("e").contains(why),
                "{}",
                r.json
            );
        }
        let r = carol
            .post("/api/v1/alerts/contacts/me", json!({ "channels": ["family-hooks"], "min_level": "critical", "quiet_hours": "22:00-07:00" }))
            .await;
        assert_eq!(r.status, StatusCode::OK, "{}", r.json);
        assert_eq!(r.json["position"], 1);
        let r = admin
            .post(
                "/api/v1/alerts/contacts/me",
                json!({ "channels": ["house-phone"], "min_level": "warning" }),
            )
            .await;
        assert_eq!(r.json["position"], 2, "a new contact is asked last");
        // A critical alert reaches carol, asked first, through the channel set here, signed with its sealed secret.
        robot_stopped(&w.store).await;
        let now = mars_storage::now_ms();
        d.tick(now).await.expect("tick");
        d.tick(now).await.expect("tick");
        let family: Vec<Got> = hook
            .got()
            .into_iter()
            .filter(|g| g.path == "/family")
            .collect();
        assert_eq!(family.len(), 1, "{}: carol is told once", w.name);
        let body = verify(&family[0]);
        assert_eq!(body["alert"]["level"], "critical");
        let r = carol
            .post(
                "/api/v1/alerts/contacts/admin/move",
                json!({ "direction": "up" }),
            )
            .await;
        assert_eq!(
            r.status,
            StatusCode::FORBIDDEN,
            "administrators order contacts"
        );
        let r = admin
            .post(
                "/api/v1/alerts/contacts/admin/move",
                json!({ "direction": "up" }),
            )
            .await;
        assert_eq!(r.status, StatusCode::OK, "{}", r.json);
        let order: Vec<&str> = r.json["contacts"]
            .as_array()
            .expect("c")
            .iter()
            .map(|c| c["name"].as_str().expect("n"))
            .collect();
        assert_eq!(order, ["admin", "carol"]);
        // A restart with the same key: the same channels and contacts, the secret opens.
        let again = Dispatcher::new(w.store.clone(), check(&file, env)).with_key(key.clone());
        again.reload().await.expect("reload");
        let s = again.settings();
        assert!(s.problems.is_empty(), "{:?}", s.problems);
        assert!(s.channel("family-hooks").expect("there").thumbnail);
        assert_eq!(
            s.contacts
                .iter()
                .map(|k| k.name.as_str())
                .collect::<Vec<_>>(),
            ["admin", "carol"]
        );
        // With another key the channel is left out, and said why.
        let other = Dispatcher::new(w.store.clone(), check(&file, env))
            .with_key(SecretKey::from_bytes([1; 32]));
        other.reload().await.expect("reload");
        let problems = other.settings().problems.join("\n");
        assert!(
            problems.contains("does not open with this installation's key"),
            "{problems}"
        );
        assert!(other.settings().channel("family-hooks").is_none());
        // Removing: a file channel stays; the dashboard's goes.
        let r = admin
            .post("/api/v1/alerts/channels/house-phone/remove", json!({}))
            .await;
        assert_eq!(r.status, StatusCode::CONFLICT, "{}", r.json);
        let r = admin
            .post("/api/v1/alerts/channels/family-hooks/remove", json!({}))
            .await;
        assert_eq!(r.status, StatusCode::NO_CONTENT);
        let r = admin
            .post("/api/v1/alerts/channels/family-hooks/remove", json!({}))
            .await;
        assert_eq!(r.status, StatusCode::NOT_FOUND);
        let r = carol
            .post("/api/v1/alerts/contacts/me/remove", json!({}))
            .await;
        assert_eq!(r.status, StatusCode::NO_CONTENT);
        let actions: Vec<String> = w
            .store
            .audit_log()
            .await
            .expect("audit")
            .into_iter()
            .filter(|e| e.action.starts_with("alert_c"))
            .map(|e| {
                assert!(!e.detail.contains(SECRET), "no secret in the audit log");
                format!("{} {} {}", e.actor, e.action, e.subject)
            })
            .collect();
        assert_eq!(
            actions,
            [
                "user:admin alert_channel.add channel:family-hooks",
                "user:admin alert_channel.change channel:family-hooks",
                "user:carol alert_contact.set contact:carol",
                "user:admin alert_contact.set contact:admin",
                "user:admin alert_contact.move contact:admin",
                "user:admin alert_channel.remove channel:family-hooks",
                "user:carol alert_contact.remove contact:carol",
            ],
            "{}",
            w.name
        );
    }
}

/// A 640x480 PNG of fine noise, its bytes.
fn noise_photo() -> Vec<u8> {
    use image::ImageEncoder;
    let mut state = 0x9e37_79b9_u32;
    let img = image::RgbImage::from_fn(640, 480, |_, _| {
        state ^= state << 13;
        state ^= state >> 17;
        state ^= state << 5;
        image::Rgb([state as u8, (state >> 8) as u8, (state >> 16) as u8])
    });
    let mut out = Vec::new();
    image::codecs::png::PngEncoder::new(&mut out)
        .write_image(img.as_raw(), 640, 480, image::ExtendedColorType::Rgb8)
        .expect("png");
    out
}

#[tokio::test]
async fn only_a_channel_marked_for_thumbnails_gets_the_photo_small_with_the_person_pixelated_and_the_page_says_so()
 {
    use base64::Engine;
    for w in worlds().await {
        let rx = Receiver::start(0).await;
        let cfg = AlertsConfig {
            channels: vec![
                ChannelConfig {
                    thumbnail: true,
                    ..webhook(&format!("{}/hook", rx.url))
                },
                ChannelConfig {
                    thumbnail: true,
                    ..ntfy("anna-phone", &format!("{}/anna", rx.url))
                },
                ntfy("ben-phone", &format!("{}/ben", rx.url)),
            ],
            // ben-phone, used by no contact, hears of every change.
            contacts: vec![contact("anna", "anna-phone", None)],
            ..AlertsConfig::default()
        };
        let d = Dispatcher::new(w.store.clone(), check(&cfg, env));
        assert!(
            d.settings().problems.is_empty(),
            "{:?}",
            d.settings().problems
        );
        let carol = Client::login(&w.app, "carol", PASSWORD).await;
        // The fall fixture's report, stored again with a photo, as an upload is.
        let first = crate::caregiver_api::analyse(&carol, "person-lying-on-floor").await;
        let rec = w
            .store
            .plans()
            .analysis(first["id"].as_i64().expect("id"))
            .await
            .expect("record");
        let photo = noise_photo();
        let info = w
            .store
            .photos()
            .put_photo(&photo, "image/png", 640, 480)
            .await
            .expect("photo");
        let with_photo = w
            .store
            .plans()
            .create_analysis(
                &mars_storage::plans::NewAnalysis {
                    created_by: "user:carol",
                    parent_id: None,
                    photo_hash: Some(&info.hash),
                    depth_hash: None,
                    profile_version_id: rec.profile_version_id,
                    robot_version_id: rec.robot_version_id,
                    report: &rec.report,
                    room_id: None,
                },
                &mars_server::alerting::policy::analysis_alerts(&rec.report),
            )
            .await
            .expect("stored");
        let now = mars_storage::now_ms();
        d.tick(now).await.expect("tick");
        d.tick(now).await.expect("tick");
        let alerts = w
            .store
            .alerts()
            .analysis_alerts(with_photo.id)
            .await
            .expect("alerts")
            .0;
        let alert = alerts
            .iter()
            .find(|a| a.level == AlertLevel::Critical)
            .expect("the fall");
        let got = rx.got();
        let hooks: Vec<Value> = got
            .iter()
            .filter(|g| g.path == "/hook")
            .map(verify)
            .filter(|b| b["alert"]["id"] == alert.id)
            .collect();
        assert_eq!(hooks.len(), 1, "{}", w.name);
        let jpeg = base64::engine::general_purpose::STANDARD
            .decode(
                hooks[0]["thumbnail_jpeg_base64"]
                    .as_str()
                    .expect("a thumbnail"),
            )
            .expect("base64");
        let small = image::load_from_memory(&jpeg).expect("a photo").to_rgb8();
        assert_eq!(small.dimensions(), (320, 240), "small");
        // The person's box [200, 300, 520, 420] at half scale is flat
        // blocks; the noise around it keeps its detail.
        let detail = |x0: u32, y0: u32, x1: u32, y1: u32| {
            let mut sum = 0u64;
            let mut n = 0u64;
            for y in y0..y1 {
                for x in x0..x1 {
                    let (a, b) = (small.get_pixel(x, y).0[1], small.get_pixel(x + 1, y).0[1]);
                    sum += u64::from(a.abs_diff(b));
                    n += 1;
                }
            }
            sum as f64 / n as f64
        };
        let (person, rest) = (detail(100, 150, 260, 210), detail(0, 0, 80, 140));
        assert!(
            person * 4.0 < rest,
            "{}: person {person:.1}, rest {rest:.1}",
            w.name
        );
        let anna: Vec<&Got> = got.iter().filter(|g| g.path == "/anna").collect();
        let with_file: Vec<&&Got> = anna
            .iter()
            .filter(|g| g.body.starts_with(&[0xff, 0xd8]))
            .collect();
        assert_eq!(
            with_file.len(),
            1,
            "{}: anna's push carries the JPEG",
            w.name
        );
        assert_eq!(header(with_file[0], "filename"), "mars-alert.jpg");
        assert!(
            !header(with_file[0], "message").is_empty(),
            "the text rides in a header"
        );
        let ben: Vec<&Got> = got.iter().filter(|g| g.path == "/ben").collect();
        assert!(!ben.is_empty());
        assert!(
            ben.iter().all(|g| !g.body.starts_with(&[0xff, 0xd8])),
            "a channel not marked gets no photo"
        );
        // The analysis page's list says what left, and with what.
        let left = carol
            .get(&format!("/api/v1/analyses/{}/alerts", with_photo.id))
            .await
            .json;
        let sent = left["sent"].as_array().expect("sent");
        let hook = sent
            .iter()
            .find(|s| s["channel"] == "hooks")
            .expect("the webhook");
        assert!(
            hook["last_result"]
                .as_str()
                .expect("r")
                .contains("with a thumbnail (people pixelated)")
        );
        assert!(hook["bytes"].as_i64().expect("bytes") > jpeg.len() as i64);
        let ben_sent = sent
            .iter()
            .find(|s| s["channel"] == "ben-phone")
            .expect("ben");
        assert!(
            !ben_sent["last_result"]
                .as_str()
                .expect("r")
                .contains("thumbnail")
        );
        // An acknowledgement carries no photo.
        let r = carol
            .post(
                &format!("/api/v1/alerts/{}/acknowledge", alert.id),
                json!({}),
            )
            .await;
        assert_eq!(r.status, StatusCode::OK);
        let before = rx.got().len();
        d.tick(now + 1).await.expect("tick");
        d.tick(now + 1).await.expect("tick");
        let later: Vec<Got> = rx.got().into_iter().skip(before).collect();
        assert!(!later.is_empty(), "the acknowledgement is told");
        for g in later.iter().filter(|g| g.path == "/hook") {
            assert!(verify(g).get("thumbnail_jpeg_base64").is_none());
        }
        // Where people could not be checked, someone may be in the photo
        // unboxed: the notification goes without it.
        let mut unsure = rec.report.clone();
        let coverage = &mut unsure.risks.as_mut().expect("risks").coverage;
        for c in &mut coverage.families {
            if c.family == mars_core::hazard::HazardFamily::People {
                c.status = mars_core::coverage::CoverageStatus::NotCheckable;
            }
        }
        let unchecked = w
            .store
            .plans()
            .create_analysis(
                &mars_storage::plans::NewAnalysis {
                    created_by: "user:carol",
                    parent_id: None,
                    photo_hash: Some(&info.hash),
                    depth_hash: None,
                    profile_version_id: rec.profile_version_id,
                    robot_version_id: rec.robot_version_id,
                    report: &unsure,
                    room_id: None,
                },
                &mars_server::alerting::policy::analysis_alerts(&unsure),
            )
            .await
            .expect("stored");
        let before = rx.got().len();
        d.tick(now + 2).await.expect("tick");
        d.tick(now + 2).await.expect("tick");
        let raised: Vec<Value> = rx
            .got()
            .into_iter()
            .skip(before)
            .filter(|g| g.path == "/hook")
            .map(|g| verify(&g))
            .filter(|b| b["alert"]["last_analysis_id"] == unchecked.id)
            .collect();
        assert!(!raised.is_empty(), "{}: its alert is told", w.name);
        assert!(
            raised
                .iter()
                .all(|b| b.get("thumbnail_jpeg_base64").is_none()),
            "{}: no photo where people were not checked",
            w.name
        );
    }
}

#[tokio::test]
async fn one_instance_holds_the_broker_connection_and_another_takes_it_over_when_it_is_gone() {
    use mars_storage::leadership::Leadership;
    let Some(broker) = Broker::start() else {
        return;
    };
    for (name, url, store) in mars_storage::testing::stores_with_urls().await {
        let cfg = AlertsConfig {
            channels: vec![ChannelConfig {
                topic_prefix: Some(format!("mars/{name}")),
                ..mqtt_channel(broker.port)
            }],
            ..AlertsConfig::default()
        };
        let pass = |v: &str| (v == MQTT_PASS_VAR).then(|| "mars-pass".to_owned());
        let watcher = Watcher::start(broker.port, "ha", "ha-pass").await;
        let status = format!("mars/{name}/status");
        let quiet: mars_server::alerting::mqtt::OnStop = Arc::new(|_| {});
        let other = mars_storage::Store::connect(&url)
            .await
            .expect("second instance");
        let d1 = Dispatcher::led(store.clone(), check(&cfg, pass), 30_000, quiet.clone());
        let d2 = Dispatcher::led(other.clone(), check(&cfg, pass), 30_000, quiet);
        assert!(d1.mqtt("broker").is_none(), "no connection before leading");
        let (mut l1, mut l2) = (
            Leadership::new(&store, "mars:alerts:mqtt"),
            Leadership::new(&other, "mars:alerts:mqtt"),
        );
        assert!(l1.check().await, "{name}: the first to ask leads");
        d1.set_mqtt_leader(true);
        connected(&d1).await;
        watcher.until(&status, |v| v == b"online").await;
        if name == "sqlite" {
            // One instance: it always leads.
            assert!(l2.check().await);
            continue;
        }
        assert!(!l2.check().await, "one leader at a time");
        d2.set_mqtt_leader(false);
        assert!(
            d2.mqtt("broker").is_none(),
            "the second holds no connection"
        );
        // The leader goes: its lock is free, its link closes without
        // speaking for MARS, and the second takes over.
        l1.release().await;
        d1.set_mqtt_leader(false);
        assert!(d1.mqtt("broker").is_none());
        tokio::time::sleep(std::time::Duration::from_millis(300)).await;
        assert_eq!(
            watcher.seen.lock().expect("lock").get(&status).cloned(),
            Some(b"online".to_vec()),
            "a handover never says MARS is offline"
        );
        assert!(l2.check().await, "the next instance takes the lock");
        assert!(l2.check().await, "and keeps it");
        d2.set_mqtt_leader(true);
        let s = connected(&d2).await;
        assert!(s.connected);
        watcher.until(&status, |v| v == b"online").await;
        assert!(!l1.check().await, "the old leader asks again and waits");
    }
}
