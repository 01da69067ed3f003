//! The dashboard's two user-facing waits, through the whole site router
//! in-process (no socket): the server rendering the analysis page (all its
//! API calls, the overlay, the risk list, the plan, the scores), and a
//! 640 x 480 photo from upload to ranked risks (store the photo, then
//! perception, risk, the plan/evaluate loop, storing the analysis).
//!
//! `cargo bench -p mars-server --bench dashboard` after
//! `./scripts/setup-models.sh`; the photo is Debian darknet's dog.jpg
//! resized to 640 x 480. Without models or photo it says so and measures
//! nothing.

#[path = "../../tests/support/skip.rs"]
mod skip;

use axum::Router;
use axum::body::Body;
use criterion::{Criterion, criterion_group, criterion_main};
use mars_perception::Perception;
use mars_server::analyzer::{Analyzer, PerceptionSettings};
use mars_server::http::site;
use mars_server::state::{AppState, Settings};
use mars_storage::Store;
use mars_storage::users::Role;
use mars_wire::Actor;
use serde_json::{Value, json};
use std::path::PathBuf;
use std::sync::Arc;
use tower::ServiceExt;

const PASSWORD: &str = "correct horse battery";

fn photo_640x480() -> Option<Vec<u8>> {
    let src = std::fs::read("/usr/share/darknet/data/dog.jpg").ok()?;
    let img = image::load_from_memory(&src).ok()?.resize_exact(
        640,
        480,
        image::imageops::FilterType::Triangle,
    );
    let mut out = std::io::Cursor::new(Vec::new());
    img.to_rgb8()
        .write_to(&mut out, image::ImageFormat::Jpeg)
        .ok()?;
    Some(out.into_inner())
}

struct Session {
    app: Router,
    cookie: String,
    csrf: String,
}

impl Session {
    async fn send(&self, req: http::request::Builder, body: Body) -> (u16, Vec<u8>) {
        let req = req
            .header("cookie", &self.cookie)
            .header("x-csrf-token", &self.csrf)
            .body(body)
            .expect("request");
        let resp = self.app.clone().oneshot(req).await.expect("infallible");
        let status = resp.status().as_u16();
        let bytes = axum::body::to_bytes(resp.into_body(), usize::MAX)
            .await
            .expect("body");
        (status, bytes.to_vec())
    }

    /// Upload and analyse; the analysis id.
    async fn analyse(&self, photo: &[u8]) -> i64 {
        let (s, b) = self
            .send(
                http::Request::post("/api/v1/photos").header("content-type", "image/jpeg"),
                Body::from(photo.to_vec()),
            )
            .await;
        assert!(
            s == 201 || s == 200,
            "photo: {s} {}",
            String::from_utf8_lossy(&b)
        );
        let hash = serde_json::from_slice::<Value>(&b).expect("json")["hash"].clone();
        let (s, b) = self
            .send(
                http::Request::post("/api/v1/analyses").header("content-type", "application/json"),
                Body::from(json!({ "photo": hash }).to_string()),
            )
            .await;
        assert_eq!(s, 201, "analysis: {}", String::from_utf8_lossy(&b));
        let a: Value = serde_json::from_slice(&b).expect("json");
        assert!(
            a["report"]["risks"]["risks"]
                .as_array()
                .is_some_and(|r| !r.is_empty())
        );
        a["id"].as_i64().expect("id")
    }
}

async fn session(perception: Perception) -> Session {
    let file = std::env::temp_dir().join(format!("mars-bench-dashboard-{}.db", std::process::id()));
    let _ = std::fs::remove_file(&file);
    let store = Store::connect(&format!("sqlite://{}", file.display()))
        .await
        .expect("store");
    store
        .users()
        .create_user(
            "bench",
            PASSWORD,
            &[Role::Caregiver, Role::Admin],
            &Actor::from("bench"),
        )
        .await
        .expect("user");
    let analyzer = Analyzer::with_perception(PerceptionSettings::default(), perception, None);
    let state = AppState::with_analyzer(store, Settings::default(), Arc::new(analyzer));
    let site_root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../target/site");
    let app = site(state, &site_root);
    let login = http::Request::post("/api/v1/auth/login")
        .header("content-type", "application/json")
        .body(Body::from(
            json!({ "username": "bench", "password": PASSWORD }).to_string(),
        ))
        .expect("request");
    let resp = app.clone().oneshot(login).await.expect("infallible");
    let cookie = resp.headers()["set-cookie"]
        .to_str()
        .expect("cookie")
        .split(';')
        .next()
        .unwrap_or_default()
        .to_owned();
    let body = axum::body::to_bytes(resp.into_body(), usize::MAX)
        .await
        .expect("body");
    let csrf = serde_json::from_slice::<Value>(&body).expect("json")["csrf_token"]
        .as_str()
        .expect("csrf")
        .to_owned();
    Session { app, cookie, csrf }
}

fn bench(c: &mut Criterion) {
    let dir = std::env::var_os("MARS_MODELS_DIR")
        .filter(|v| !v.is_empty())
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../models"));
    let (Some(photo), Ok(perception)) = (photo_640x480(), Perception::load(&dir)) else {
        skip::skip_unless_required(
            "MARS_REQUIRE_MODELS",
            "needs ./scripts/setup-models.sh and /usr/share/darknet/data/dog.jpg",
        );
        return;
    };
    let rt = tokio::runtime::Runtime::new().expect("runtime");
    let s = rt.block_on(session(perception));
    let id = rt.block_on(s.analyse(&photo));
    let mut g = c.benchmark_group("dashboard");
    g.sample_size(20);
    g.bench_function("render_analysis_page", |b| {
        b.iter(|| {
            let (status, html) = rt.block_on(s.send(
                http::Request::get(format!("/analyses/{id}")).header("accept", "text/html"),
                Body::empty(),
            ));
            assert_eq!(status, 200);
            assert!(html.windows(12).any(|w| w == b"Ranked risks"));
        })
    });
    g.bench_function("upload_to_ranked_risks_640x480", |b| {
        b.iter(|| rt.block_on(s.analyse(&photo)))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
