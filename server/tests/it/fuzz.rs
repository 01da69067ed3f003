//! Random bytes, random JSON, random multipart bodies and random queries
//! to every route the OpenAPI document lists, random forms to every `/ui/*`
//! form route, as a signed-in caregiver and administrator (CSRF token
//! included) and as a robot with a valid token: never a 5xx (a form never
//! redirects with "failed"), never a hang (each request has 10 s),
//! whatever the body. On SQLite and PostgreSQL.
//!
//! A case may end the session (a sign-out, the account disabled), the
//! robot's token (rotated, revoked) or the robot's service (an emergency
//! stop): after each case the world is put back, so every case is asked
//! by someone the server lets in, and most cases must reach past sign-in.

use axum::body::Body;
use axum::http::{Request, StatusCode, header};
use http_body_util::BodyExt;
use mars_server::http::router;
use mars_server::state::{AppState, Settings};
use mars_storage::Store;
use mars_storage::robots::{RobotId, Token};
use mars_storage::users::Role;
use mars_wire::Actor;
use mars_wire::Refusal;
use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};
use serde_json::Value;
use std::sync::Mutex;
use tower::ServiceExt;

const USER: &str = "fuzz";
const PASSWORD: &str = "correct horse battery";

/// Any JSON value, a few levels deep.
fn json() -> impl Strategy<Value = Value> {
    let leaf = prop_oneof![
        Just(Value::Null),
        any::<bool>().prop_map(Value::Bool),
        any::<i64>().prop_map(Value::from),
        any::<f64>()
            .prop_filter("finite", |f| f.is_finite())
            .prop_map(Value::from),
        ".{0,40}".prop_map(Value::String),
    ];
    leaf.prop_recursive(3, 24, 6, |inner| {
        prop_oneof![
            prop::collection::vec(inner.clone(), 0..6).prop_map(Value::Array),
            prop::collection::btree_map(
                prop_oneof![
                    Just("photo".to_owned()),
                    Just("scene".to_owned()),
                    Just("depth".to_owned()),
                    Just("scale".to_owned()),
                    Just("intrinsics".to_owned()),
                    Just("robot_id".to_owned()),
                    Just("comment".to_owned()),
                    Just("body".to_owned()),
                    Just("name".to_owned()),
                    Just("kind".to_owned()),
                    Just("lease_token".to_owned()),
                    Just("outcome".to_owned()),
                    "[a-z_]{1,12}",
                ],
                inner,
                0..6,
            )
            .prop_map(|m| Value::Object(m.into_iter().collect())),
        ]
    })
}

/// A body: random bytes, or random JSON.
fn body() -> impl Strategy<Value = Vec<u8>> {
    prop_oneof![
        prop::collection::vec(any::<u8>(), 0..512),
        json().prop_map(|v| v.to_string().into_bytes()),
    ]
}

const BOUNDARY: &str = "mars-fuzz-boundary";

/// One part of a multipart body: a field name the readers know (or not),
/// a file name and type or none, and bytes (random, JSON, a tiny PNG).
fn part() -> impl Strategy<Value = Vec<u8>> {
    let name = prop_oneof![
        Just("photo"),
        Just("depth"),
        Just("meta"),
        Just("camera"),
        Just("robot"),
        Just("detections"),
        Just("intrinsics"),
        Just("scale"),
        Just("encoding"),
        Just("captured_ms"),
        Just("profile_id"),
        Just("room_id"),
        Just("x"),
    ];
    let file = prop_oneof![
        Just(String::new()),
        Just("; filename=\"a.jpg\"\r\nContent-Type: image/jpeg".to_owned()),
        Just("; filename=\"d.png\"\r\nContent-Type: image/png".to_owned()),
        Just("\r\nContent-Type: application/json".to_owned()),
    ];
    let bytes = prop_oneof![
        prop::collection::vec(any::<u8>(), 0..300),
        json().prop_map(|v| v.to_string().into_bytes()),
        Just(tiny_png()),
        "[0-9.-]{0,8}".prop_map(String::into_bytes),
    ];
    (name, file, bytes).prop_map(|(name, file, bytes)| {
        let mut out = format!(
            "--{BOUNDARY}\r\nContent-Disposition: form-data; name=\"{name}\"{file}\r\n\r\n"
        )
        .into_bytes();
        out.extend(bytes);
        out.extend(b"\r\n");
        out
    })
}

/// A multipart body of a few parts, ended properly or cut short.
fn multipart() -> impl Strategy<Value = Vec<u8>> {
    (
        prop::collection::vec(part(), 0..5),
        any::<bool>(),
        0usize..64,
    )
        .prop_map(|(parts, ended, cut)| {
            let mut out = parts.concat();
            if ended {
                out.extend(format!("--{BOUNDARY}--\r\n").into_bytes());
            } else {
                out.truncate(out.len().saturating_sub(cut));
            }
            out
        })
}

/// An 8x8 grey PNG.
fn tiny_png() -> Vec<u8> {
    let img = image::GrayImage::from_pixel(8, 8, image::Luma([128]));
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png)
        .expect("png");
    out.into_inner()
}

/// A form: random fields, some of the names the form routes read, and the
/// right `csrf` field or none.
fn form() -> impl Strategy<Value = Vec<(String, String)>> {
    let name = prop_oneof![
        Just("robot_id".to_owned()),
        Just("profile_id".to_owned()),
        Just("room_id".to_owned()),
        Just("reason".to_owned()),
        Just("comment".to_owned()),
        Just("kind".to_owned()),
        Just("x0".to_owned()),
        Just("y".to_owned()),
        Just("present".to_owned()),
        Just("room_ids[]".to_owned()),
        Just("viewpoint.x_m".to_owned()),
        Just("thumbnail".to_owned()),
        Just("back".to_owned()),
        Just("name".to_owned()),
        Just("username".to_owned()),
        Just("password".to_owned()),
        "[a-z_.]{1,10}",
    ];
    let value = prop_oneof![
        Just("1".to_owned()),
        Just("yes".to_owned()),
        Just("/".to_owned()),
        "[ -~]{0,16}",
        "-?[0-9]{1,12}(\\.[0-9]{1,3})?",
    ];
    prop::collection::vec((name, value), 0..8)
}

/// Who may ask: the caregiver's session and the robot's token, replaced
/// when a case ends them.
struct Creds {
    cookie: String,
    csrf: String,
    robot_token: String,
}

struct World {
    backend: String,
    store: Store,
    app: axum::Router,
    user_id: i64,
    robot: RobotId,
    creds: Mutex<Creds>,
    /// Every (method, path) the OpenAPI document lists.
    routes: Vec<(String, String)>,
    /// The routes that read a multipart body, and `/ui/upload`.
    multipart_routes: Vec<String>,
    /// `/ui/{path}` for every POST route of the caregiver API.
    form_routes: Vec<String>,
    /// Cases answered, and of those answered past sign-in (not 401 or 423).
    answered: Mutex<(usize, usize)>,
    /// Times the session, the token or the robot's service was put back.
    restored: Mutex<usize>,
}

async fn worlds() -> Vec<World> {
    let doc = mars_server::http::routes::spec();
    let mut routes = Vec::new();
    let mut multipart_routes = vec!["/ui/upload".to_owned()];
    let mut form_routes = Vec::new();
    for (path, ops) in doc["paths"].as_object().expect("paths") {
        for (method, op) in ops.as_object().expect("ops") {
            routes.push((method.to_uppercase(), path.clone()));
            if op["requestBody"]["content"]
                .get("multipart/form-data")
                .is_some()
            {
                multipart_routes.push(path.clone());
            }
            if let Some(rest) = path.strip_prefix("/api/v1/")
                && method == "post"
                && !rest.starts_with("robot/")
            {
                form_routes.push(format!("/ui/{rest}"));
            }
        }
    }
    routes.sort();
    assert!(
        multipart_routes.len() >= 2,
        "the observation route reads multipart: {multipart_routes:?}"
    );
    let mut out = Vec::new();
    for (backend, store) in crate::common::stores().await {
        let user_id = store
            .users()
            .create_user(
                USER,
                PASSWORD,
                &[Role::Caregiver, Role::Admin],
                &Actor::from("t"),
            )
            .await
            .expect("user")
            .id;
        let (robot, token) = store
            .robots()
            .register_robot("fuzzbot")
            .await
            .expect("robot");
        let app = router(AppState::new(store.clone(), Settings::default()));
        let (cookie, csrf) = crate::common::sign_in(&app, USER, PASSWORD).await;
        out.push(World {
            backend,
            store,
            app,
            user_id,
            robot,
            creds: Mutex::new(Creds {
                cookie,
                csrf,
                robot_token: token.expose().to_owned(),
            }),
            routes: routes.clone(),
            multipart_routes: multipart_routes.clone(),
            form_routes: form_routes.clone(),
            answered: Mutex::new((0, 0)),
            restored: Mutex::new(0),
        });
    }
    out
}

impl World {
    fn creds(&self) -> (String, String, String) {
        let c = self.creds.lock().expect("creds");
        (c.cookie.clone(), c.csrf.clone(), c.robot_token.clone())
    }

    /// Puts back what a case ended: the account enabled and signed in, the
    /// robot's token, the robot out of its emergency stop.
    async fn restore(&self) {
        let (cookie, _, token) = self.creds();
        let session = cookie.split_once('=').map_or("", |(_, v)| v);
        let mut restored = 0;
        if self
            .store
            .users()
            .session(session)
            .await
            .expect("session")
            .is_none()
        {
            self.store
                .users()
                .set_disabled(self.user_id, false, &Actor::from("fuzz"))
                .await
                .expect("enable");
            mars_server::service::accounts::unlock(&self.store, Some(USER), &Actor::from("fuzz"))
                .await
                .expect("unlock");
            let (cookie, csrf) = crate::common::sign_in(&self.app, USER, PASSWORD).await;
            let mut c = self.creds.lock().expect("creds");
            (c.cookie, c.csrf) = (cookie, csrf);
            restored += 1;
        }
        let known = self
            .store
            .robots()
            .authenticate_robot(&Token::from_presented(&token))
            .await
            .expect("robot");
        if known != Some(self.robot) {
            let (_, token) = self
                .store
                .robots()
                .rotate_robot_token(self.robot, &Actor::from("fuzz"))
                .await
                .expect("rotate")
                .expect("the robot is there");
            self.creds.lock().expect("creds").robot_token = token.expose().to_owned();
            restored += 1;
        }
        let stopped = self
            .store
            .robots()
            .list(60_000)
            .await
            .expect("robots")
            .iter()
            .any(|r| r.id == self.robot.0 && r.stopped_ms.is_some());
        if stopped {
            self.store
                .robots()
                .resume_robot(self.robot, &Actor::from("fuzz"))
                .await
                .expect("resume");
            restored += 1;
        }
        *self.restored.lock().expect("restored") += restored;
    }

    /// Sends one request as the caregiver (or, under `/api/v1/robot/`, the
    /// robot) and checks the answer; then puts the world back.
    async fn ask(
        &self,
        method: &str,
        uri: &str,
        content_type: &str,
        body: Vec<u8>,
    ) -> Result<(), TestCaseError> {
        let (cookie, csrf, token) = self.creds();
        let path = uri.split('?').next().unwrap_or(uri);
        let Ok(mut req) = Request::builder()
            .method(method)
            .uri(uri)
            .header(header::CONTENT_TYPE, content_type)
            .body(Body::from(body.clone()))
        else {
            // Not a request the HTTP layer would pass on at all.
            return Ok(());
        };
        let h = req.headers_mut();
        if path.starts_with("/api/v1/robot/") {
            h.insert(
                header::AUTHORIZATION,
                format!("Bearer {token}").parse().expect("header"),
            );
        } else {
            h.insert(header::COOKIE, cookie.parse().expect("header"));
            h.insert("x-csrf-token", csrf.parse().expect("header"));
        }
        let res = tokio::time::timeout(
            std::time::Duration::from_secs(10),
            self.app.clone().oneshot(req),
        )
        .await
        .map_err(|_| TestCaseError::fail(format!("{}: {method} {uri} hung", self.backend)))?
        .expect("infallible");
        let status = res.status();
        let location = res
            .headers()
            .get(header::LOCATION)
            .and_then(|v| v.to_str().ok())
            .unwrap_or("")
            .to_owned();
        // The change stream never ends by design: its head is the answer.
        let text = if path == "/api/v1/events" {
            Default::default()
        } else {
            res.into_body()
                .collect()
                .await
                .map(|b| b.to_bytes())
                .unwrap_or_default()
        };
        {
            let mut a = self.answered.lock().expect("answered");
            a.0 += 1;
            let refused = matches!(status, StatusCode::UNAUTHORIZED | StatusCode::LOCKED)
                || location.contains(&format!("error={}", Refusal::SignInFirst.as_str()));
            a.1 += usize::from(!refused);
        }
        self.restore().await;
        prop_assert!(
            !status.is_server_error(),
            "{}: {} {} with {} bytes of {}: {} {}",
            self.backend,
            method,
            uri,
            body.len(),
            content_type,
            status,
            String::from_utf8_lossy(&text)
        );
        prop_assert!(
            !location.contains(&format!("error={}", Refusal::Failed.as_str())),
            "{}: {} {} with {} bytes of {}: redirected to {}",
            self.backend,
            method,
            uri,
            body.len(),
            content_type,
            location
        );
        Ok(())
    }
}

/// Runs `cases` of `strategy` against every backend's world through `case`,
/// then checks most of them were answered past sign-in.
fn run<S, F>(what: &str, cases: u32, strategy: S, case: F)
where
    S: Strategy,
    S::Value: Clone + std::fmt::Debug,
    F: Fn(&World, &tokio::runtime::Runtime, S::Value) -> Result<(), TestCaseError>,
{
    let rt = tokio::runtime::Runtime::new().expect("runtime");
    let worlds = rt.block_on(worlds());
    for w in &worlds {
        let mut runner = TestRunner::new(Config {
            cases,
            ..Config::default()
        });
        if let Err(e) = runner.run(&strategy, |v| case(w, &rt, v)) {
            panic!("{what}, {}: {e}", w.backend);
        }
        let (answered, past) = *w.answered.lock().expect("answered");
        let restored = *w.restored.lock().expect("restored");
        eprintln!(
            "{what}, {}: {past} of {answered} past sign-in, {restored} put back",
            w.backend
        );
        assert!(
            past * 10 >= answered * 9,
            "{what}, {}: only {past} of {answered} cases got past sign-in",
            w.backend
        );
    }
}

/// A path of `routes` with its ids filled in.
fn fill(path: &str, id: &str) -> String {
    path.replace("{id}", id).replace("{hash}", id)
}

fn id() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("1".to_owned()),
        Just("plan-1".to_owned()),
        "[a-zA-Z0-9%._-]{0,12}"
    ]
}

#[test]
fn no_body_query_or_id_makes_a_5xx_or_a_hang() {
    let strategy = (
        any::<prop::sample::Index>(),
        id(),
        prop_oneof![Just(String::new()), "[a-z_]{1,8}=[a-zA-Z0-9%.-]{0,10}"],
        prop_oneof![
            Just("application/json"),
            Just("image/png"),
            Just("image/jpeg"),
            Just("text/plain"),
            Just("application/x-www-form-urlencoded")
        ],
        body(),
    );
    run(
        "api",
        256,
        strategy,
        |w, rt, (route, id, query, content_type, body)| {
            let (method, path) = route.get(&w.routes).clone();
            let path = fill(&path, &id);
            // A robot's long poll answers at once; any other query is random.
            let query = if path.ends_with("/lease") {
                "wait_s=0".to_owned()
            } else {
                query
            };
            let uri = if query.is_empty() {
                path
            } else {
                format!("{path}?{query}")
            };
            rt.block_on(w.ask(&method, &uri, content_type, body))
        },
    );
}

#[test]
fn no_multipart_body_makes_a_5xx_or_a_hang() {
    let strategy = (any::<prop::sample::Index>(), id(), multipart());
    run("multipart", 96, strategy, |w, rt, (route, id, body)| {
        let path = fill(route.get::<String>(&w.multipart_routes), &id);
        let ct = format!("multipart/form-data; boundary={BOUNDARY}");
        rt.block_on(w.ask("POST", &path, &ct, body))
    });
}

#[test]
fn no_form_makes_a_5xx_a_failure_or_a_hang() {
    let strategy = (any::<prop::sample::Index>(), id(), form(), any::<bool>());
    run(
        "forms",
        160,
        strategy,
        |w, rt, (route, id, mut fields, with_csrf)| {
            let path = fill(route.get::<String>(&w.form_routes), &id);
            if with_csrf {
                fields.push(("csrf".to_owned(), w.creds().1));
            }
            let body = serde_urlencoded::to_string(&fields)
                .expect("form")
                .into_bytes();
            rt.block_on(w.ask("POST", &path, "application/x-www-form-urlencoded", body))
        },
    );
}
