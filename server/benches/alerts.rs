//! How fast an alert reaches people, through the real server and real
//! receivers on loopback: `cargo bench -p mars-server --bench alerts`.
//!
//! For each backend (SQLite; PostgreSQL at `MARS_TEST_POSTGRES` when
//! reachable) a `mars`-like server (the router on a socket, the dispatcher
//! running as `mars serve` runs it) with a webhook receiver and, when
//! Debian's mosquitto is installed, a broker:
//! - `latency`: `MARS_BENCH_ROUNDS` (default 50) analyses of a person on
//!   the floor, each in a room of its own; from the analysis's answer to
//!   the webhook's arrival and to the room's `person_on_floor` turning ON
//!   on the broker, p50 / p99 in ms.
//! - `repeats`: 100 analyses of the same fallen person in one room; how
//!   many notifications a contact (ntfy) and the webhook got (one each:
//!   the same alert seen again is not sent again; re-sends wait for their
//!   time).
//!
//! Under `cargo test` it runs a few rounds as a smoke test.

mod common;

use common::{PASSWORD, fresh, percentile, sign_in};
use mars_server::alerting::Dispatcher;
use mars_server::alerting::channels::{AlertsConfig, ChannelConfig, ContactConfig, check};
use mars_server::http::router;
use mars_server::state::{AppState, Settings};
use mars_storage::users::Role;
use mars_wire::Actor;
use mars_wire::ChannelKind;
use serde_json::{Value, json};
use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

const FALL: &str = include_str!("../../tests/fixtures/person-lying-on-floor.json");

/// When each alert key first arrived, and how many requests came per path.
#[derive(Default)]
struct Arrivals {
    first: HashMap<String, Instant>,
    per_path: HashMap<String, usize>,
}

async fn receiver(arr: Arc<Mutex<Arrivals>>) -> anyhow::Result<String> {
    let app = axum::Router::new().fallback(move |uri: axum::http::Uri, body: axum::body::Bytes| {
        let arr = arr.clone();
        async move {
            let now = Instant::now();
            let mut a = arr
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner);
            *a.per_path.entry(uri.path().to_owned()).or_default() += 1;
            if let Ok(v) = serde_json::from_slice::<Value>(&body)
                && let Some(k) = v["alert"]["key"].as_str()
            {
                a.first.entry(k.to_owned()).or_insert(now);
            }
            axum::http::StatusCode::OK
        }
    });
    let l = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
    let url = format!("http://{}", l.local_addr()?);
    tokio::spawn(async move {
        let _ = axum::serve(l, app).await;
    });
    Ok(url)
}

/// An anonymous loopback mosquitto, if installed; killed on drop.
struct Broker(std::process::Child, u16);

impl Drop for Broker {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn broker() -> Option<Broker> {
    let bin = std::path::Path::new("/usr/sbin/mosquitto");
    if !bin.exists() {
        return None;
    }
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .ok()?
        .port();
    let conf = std::env::temp_dir().join(format!("mars-bench-mqtt-{port}.conf"));
    std::fs::write(
        &conf,
        format!("listener {port} 127.0.0.1\nallow_anonymous true\npersistence false\n"),
    )
    .ok()?;
    let child = std::process::Command::new(bin)
        .arg("-c")
        .arg(&conf)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .ok()?;
    let b = Broker(child, port);
    for _ in 0..100 {
        if std::net::TcpStream::connect(("127.0.0.1", port)).is_ok() {
            return Some(b);
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    None
}

/// When each room's `person_on_floor` first read ON.
async fn watch_mqtt(port: u16, on: Arc<Mutex<HashMap<String, Instant>>>) -> anyhow::Result<()> {
    let o = rumqttc::MqttOptions::new("mars-bench-watch", "127.0.0.1", port);
    let (client, mut events) = rumqttc::AsyncClient::new(o, 256);
    client
        .subscribe("mars/room/+/person_on_floor", rumqttc::QoS::AtLeastOnce)
        .await?;
    tokio::spawn(async move {
        loop {
            match events.poll().await {
                Ok(rumqttc::Event::Incoming(rumqttc::Packet::Publish(p)))
                    if &p.payload[..] == b"ON" =>
                {
                    on.lock()
                        .unwrap_or_else(std::sync::PoisonError::into_inner)
                        .entry(p.topic.clone())
                        .or_insert_with(Instant::now);
                }
                Ok(_) => {}
                Err(_) => tokio::time::sleep(Duration::from_millis(100)).await,
            }
        }
    });
    Ok(())
}

fn channel(name: &str, kind: ChannelKind, url: String) -> ChannelConfig {
    ChannelConfig {
        name: name.into(),
        kind,
        url,
        secret_env: (kind == ChannelKind::Webhook).then(|| "MARS_BENCH_SECRET".into()),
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

async fn run(backend: &str, rounds: usize, repeats: usize) -> anyhow::Result<()> {
    let Some(store) = fresh(backend, "alerts").await else {
        println!("{backend:<8}  skipped: database not reachable (said above)");
        return Ok(());
    };
    store
        .users()
        .create_user("bench", PASSWORD, &[Role::Caregiver], &Actor::from("bench"))
        .await?;
    let arr: Arc<Mutex<Arrivals>> = Arc::default();
    let hook = receiver(arr.clone()).await?;
    let mqtt = broker();
    let on: Arc<Mutex<HashMap<String, Instant>>> = Arc::default();
    let mut channels = vec![
        channel("hooks", ChannelKind::Webhook, format!("{hook}/hook")),
        channel("anna-phone", ChannelKind::Ntfy, format!("{hook}/anna")),
    ];
    if let Some(b) = &mqtt {
        channels.push(channel(
            "broker",
            ChannelKind::Mqtt,
            format!("mqtt://127.0.0.1:{}", b.1),
        ));
        watch_mqtt(b.1, on.clone()).await?;
    }
    let cfg = AlertsConfig {
        channels,
        contacts: vec![ContactConfig {
            name: "anna".into(),
            channels: vec!["anna-phone".into()],
            min_level: None,
            quiet_hours: None,
            from_page: false,
        }],
        ..AlertsConfig::default()
    };
    let alerting = check(&cfg, |_| Some("bench secret".into()));
    let state = AppState::new(
        store.clone(),
        Settings {
            secure_cookies: false,
            ..Settings::default()
        },
    );
    let d = Dispatcher::new(store.clone(), alerting);
    tokio::spawn(mars_server::alerting::run(d.clone(), state.changes.clone()));
    let l = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
    let base = format!("http://{}", l.local_addr()?);
    let app = router(state);
    tokio::spawn(async move {
        let _ = axum::serve(
            l,
            app.into_make_service_with_connect_info::<std::net::SocketAddr>(),
        )
        .await;
    });
    if let Some(link) = d.mqtt("broker") {
        for _ in 0..200 {
            if link.state().connected {
                break;
            }
            tokio::time::sleep(Duration::from_millis(25)).await;
        }
    }
    let http = reqwest::Client::new();
    let (cookie, csrf) = sign_in(&http, &base).await?;
    let post = |path: &str, body: Value| {
        http.post(format!("{base}{path}"))
            .header("cookie", &cookie)
            .header("x-csrf-token", &csrf)
            .json(&body)
            .send()
    };
    let scene: Value = serde_json::from_str(FALL)?;
    let wait = |key: String, topic: Option<String>| {
        let (arr, on) = (arr.clone(), on.clone());
        async move {
            let start = Instant::now();
            let (mut hook, mut mq) = (None, None);
            while start.elapsed() < Duration::from_secs(10) {
                hook = hook.or_else(|| arr.lock().ok()?.first.get(&key).copied());
                mq = mq.or_else(|| on.lock().ok()?.get(topic.as_deref()?).copied());
                if hook.is_some() && (mq.is_some() || topic.is_none()) {
                    break;
                }
                tokio::time::sleep(Duration::from_micros(200)).await;
            }
            (hook, mq)
        }
    };
    let (mut to_hook, mut to_mqtt) = (Vec::new(), Vec::new());
    for i in 0..rounds {
        let room = post("/api/v1/rooms", json!({ "name": format!("room {i}") }))
            .await?
            .json::<Value>()
            .await?;
        let room = room["id"].as_i64().unwrap_or_default();
        let r = post(
            "/api/v1/analyses",
            json!({ "scene": scene, "room_id": room }),
        )
        .await?;
        let stored = Instant::now();
        anyhow::ensure!(r.status().is_success(), "analysis: {}", r.text().await?);
        let topic = mqtt
            .as_ref()
            .map(|_| format!("mars/room/{room}/person_on_floor"));
        let (h, m) = wait(format!("room:{room}/people"), topic).await;
        if let Some(h) = h {
            to_hook.push(h.saturating_duration_since(stored).as_secs_f64() * 1e3);
        }
        if let Some(m) = m {
            to_mqtt.push(m.saturating_duration_since(stored).as_secs_f64() * 1e3);
        }
    }
    let ms = |v: &mut Vec<f64>| format!("{:6.1} / {:6.1}", percentile(v, 0.5), percentile(v, 0.99));
    println!(
        "{backend:<8}  latency  {rounds:>4} rounds  webhook {} ms ({} arrived)  mqtt {} ms ({} arrived{})",
        ms(&mut to_hook.clone()),
        to_hook.len(),
        ms(&mut to_mqtt.clone()),
        to_mqtt.len(),
        if mqtt.is_none() { ", no mosquitto" } else { "" }
    );
    // The same fallen person seen again and again.
    let room = post("/api/v1/rooms", json!({ "name": "hall" }))
        .await?
        .json::<Value>()
        .await?;
    let room = room["id"].as_i64().unwrap_or_default();
    // The latency rounds' pushes to the contact first, so none is counted below.
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(10)
        && arr
            .lock()
            .map(|a| a.per_path.get("/anna").copied().unwrap_or(0))
            .unwrap_or(0)
            < rounds
    {
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    let before = arr.lock().map(|a| a.per_path.clone()).unwrap_or_default();
    for _ in 0..repeats {
        let r = post(
            "/api/v1/analyses",
            json!({ "scene": scene, "room_id": room }),
        )
        .await?;
        anyhow::ensure!(r.status().is_success(), "analysis: {}", r.text().await?);
    }
    tokio::time::sleep(Duration::from_secs(2)).await;
    let after = arr.lock().map(|a| a.per_path.clone()).unwrap_or_default();
    let got = |p: &str| after.get(p).copied().unwrap_or(0) - before.get(p).copied().unwrap_or(0);
    let alert = store
        .alerts()
        .active_alerts()
        .await?
        .into_iter()
        .find(|a| a.key == format!("room:{room}/people"));
    println!(
        "{backend:<8}  repeats  {repeats:>4} analyses of one fall: 1 alert seen {} times; the contact got {} notification(s), the webhook {}",
        alert.map_or(0, |a| a.times_seen),
        got("/anna"),
        got("/hook")
    );
    Ok(())
}

fn main() -> anyhow::Result<()> {
    let bench = std::env::args().any(|a| a == "--bench");
    let rounds = if bench {
        std::env::var("MARS_BENCH_ROUNDS")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(50)
    } else {
        3
    };
    let repeats = if bench { 100 } else { 5 };
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    println!("times from the analysis's answer to arrival, p50 / p99");
    for backend in ["sqlite", "postgres"] {
        rt.block_on(run(backend, rounds, repeats))?;
    }
    Ok(())
}
