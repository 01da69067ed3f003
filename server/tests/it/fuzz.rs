//! Random bytes, random JSON and random queries to every route the OpenAPI
//! document lists, as a signed-in caregiver and administrator (CSRF token
//! included) and as a robot with a valid token: never a 5xx, never a hang
//! (each request has 10 s), whatever the body. Runs on SQLite.

use axum::body::Body;
use axum::http::{Request, StatusCode, header};
use http_body_util::BodyExt;
use mars_server::http::{AppState, Settings, router};
use mars_storage::users::Role;
use proptest::prelude::*;
use serde_json::Value;
use tower::ServiceExt;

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

struct World {
    rt: tokio::runtime::Runtime,
    app: axum::Router,
    cookie: String,
    csrf: String,
    robot_token: String,
    routes: Vec<(String, String)>,
}

fn world() -> World {
    let rt = tokio::runtime::Runtime::new().expect("runtime");
    let file = std::env::temp_dir().join(format!(
        "mars-fuzz-{}-{}.db",
        std::process::id(),
        mars_storage::testing::rand_suffix()
    ));
    let (app, cookie, csrf, robot_token) = rt.block_on(async {
        let store = mars_storage::Store::connect(&format!("sqlite://{}", file.display()))
            .await
            .expect("store");
        store
            .create_user(
                "fuzz",
                "correct horse battery",
                &[Role::Caregiver, Role::Admin],
                "t",
            )
            .await
            .expect("user");
        let (_, token) = store.register_robot("fuzzbot").await.expect("robot");
        let app = router(AppState::new(store, Settings::default()));
        let (cookie, csrf) = crate::common::sign_in(&app, "fuzz", "correct horse battery").await;
        (app, cookie, csrf, token.expose().to_owned())
    });
    let doc = mars_server::http::openapi::spec();
    let mut routes = Vec::new();
    for (path, ops) in doc["paths"].as_object().expect("paths") {
        for method in ops.as_object().expect("ops").keys() {
            routes.push((method.to_uppercase(), path.clone()));
        }
    }
    routes.sort();
    World {
        rt,
        app,
        cookie,
        csrf,
        robot_token,
        routes,
    }
}

fn thread_world() -> &'static World {
    static W: std::sync::OnceLock<World> = std::sync::OnceLock::new();
    W.get_or_init(world)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn no_body_query_or_id_makes_a_5xx_or_a_hang(
        route in any::<prop::sample::Index>(),
        id in prop_oneof![Just("1".to_owned()), Just("plan-1".to_owned()), "[a-zA-Z0-9%._-]{0,12}"],
        query in prop_oneof![Just(String::new()), "[a-z_]{1,8}=[a-zA-Z0-9%.-]{0,10}"],
        content_type in prop_oneof![
            Just("application/json"), Just("image/png"), Just("image/jpeg"),
            Just("text/plain"), Just("application/x-www-form-urlencoded")
        ],
        body in body(),
    ) {
        let w = thread_world();
        let (method, path) = route.get(&w.routes).clone();
        let path = path.replace("{id}", &id).replace("{hash}", &id);
        let robot = path.starts_with("/api/v1/robot/");
        // A robot's long poll answers at once; any other query is random.
        let query = if path.ends_with("/lease") { "wait_s=0".to_owned() } else { query };
        let uri = if query.is_empty() { path.clone() } else { format!("{path}?{query}") };
        let Ok(mut req) = Request::builder().method(method.as_str()).uri(&uri)
            .header(header::CONTENT_TYPE, content_type)
            .body(Body::from(body.clone())) else {
            // Not a request the HTTP layer would pass on at all.
            return Ok(());
        };
        let h = req.headers_mut();
        if robot {
            h.insert(header::AUTHORIZATION, format!("Bearer {}", w.robot_token).parse().expect("header"));
        } else {
            h.insert(header::COOKIE, w.cookie.parse().expect("header"));
            h.insert("x-csrf-token", w.csrf.parse().expect("header"));
        }
        let res = w.rt.block_on(async {
            tokio::time::timeout(std::time::Duration::from_secs(10), w.app.clone().oneshot(req)).await
        });
        let res = res.map_err(|_| TestCaseError::fail(format!("{method} {uri} hung")))?
            .expect("infallible");
        let status = res.status();
        // The change stream never ends by design: its head is the answer.
        if path == "/api/v1/events" {
            prop_assert!(!status.is_server_error(), "{} {}: {}", method, uri, status);
            return Ok(());
        }
        let text = w.rt.block_on(res.into_body().collect()).map(|b| b.to_bytes()).unwrap_or_default();
        prop_assert!(
            !status.is_server_error(),
            "{} {} with {} bytes of {}: {} {}",
            method, uri, body.len(), content_type, status, String::from_utf8_lossy(&text)
        );
        prop_assert_ne!(status, StatusCode::INTERNAL_SERVER_ERROR);
    }
}
