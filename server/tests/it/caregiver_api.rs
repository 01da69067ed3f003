//! The caregiver API through the real router, on SQLite and PostgreSQL:
//! sign-in, CSRF, throttling and roles; profiles and their versions;
//! analyses and the plan lifecycle up to a robot running the commands;
//! emergency stop, alerts and the audit log; and every kind of bad request
//! getting a clear 4xx with the database unchanged.

use axum::body::Body;
use axum::http::{HeaderMap, Request, StatusCode, header};
use http_body_util::BodyExt;
use mars_server::http::router;
use mars_server::state::{AppState, Settings};
use mars_storage::Store;
use mars_storage::users::Role;
use mars_wire::Actor;
use serde_json::{Value, json};
use tower::ServiceExt;

use crate::common;

pub(crate) const PASSWORD: &str = "correct horse battery";

pub(crate) fn fixture(name: &str) -> Value {
    let path = format!(
        "{}/../tests/fixtures/{name}.json",
        env!("CARGO_MANIFEST_DIR")
    );
    serde_json::from_str(&std::fs::read_to_string(&path).expect("fixture")).expect("json")
}

/// A browser-like client: keeps the session cookie and sends the CSRF token.
#[derive(Clone)]
pub(crate) struct Client {
    app: axum::Router,
    pub(crate) cookie: Option<String>,
    csrf: Option<String>,
}

pub(crate) struct Reply {
    pub(crate) status: StatusCode,
    pub(crate) headers: HeaderMap,
    pub(crate) json: Value,
}

impl Client {
    pub(crate) fn anonymous(app: &axum::Router) -> Self {
        Client {
            app: app.clone(),
            cookie: None,
            csrf: None,
        }
    }

    pub(crate) async fn raw(
        &self,
        method: &str,
        uri: &str,
        content_type: Option<&str>,
        body: Vec<u8>,
        csrf: bool,
    ) -> Reply {
        let mut req = Request::builder().method(method).uri(uri);
        if let Some(c) = &self.cookie {
            req = req.header(header::COOKIE, c);
        }
        if let (true, Some(t)) = (csrf, &self.csrf) {
            req = req.header("x-csrf-token", t);
        }
        if let Some(ct) = content_type {
            req = req.header(header::CONTENT_TYPE, ct);
        }
        send(&self.app, req.body(Body::from(body)).expect("request")).await
    }

    /// The session's CSRF token ("" before signing in).
    pub(crate) fn csrf(&self) -> String {
        self.csrf.clone().unwrap_or_default()
    }

    pub(crate) async fn post(&self, uri: &str, body: Value) -> Reply {
        self.raw(
            "POST",
            uri,
            Some("application/json"),
            body.to_string().into_bytes(),
            true,
        )
        .await
    }

    async fn put(&self, uri: &str, body: Value) -> Reply {
        self.raw(
            "PUT",
            uri,
            Some("application/json"),
            body.to_string().into_bytes(),
            true,
        )
        .await
    }

    pub(crate) async fn get(&self, uri: &str) -> Reply {
        self.raw("GET", uri, None, Vec::new(), false).await
    }

    /// A client holding the session `cookie` (`name=value`) and its `csrf` token.
    pub(crate) fn signed_in(app: &axum::Router, cookie: String, csrf: &str) -> Self {
        Client {
            app: app.clone(),
            cookie: Some(cookie),
            csrf: Some(csrf.to_owned()),
        }
    }

    pub(crate) async fn login(app: &axum::Router, user: &str, password: &str) -> Self {
        let anon = Client::anonymous(app);
        let r = anon
            .post(
                "/api/v1/auth/login",
                json!({ "username": user, "password": password }),
            )
            .await;
        assert_eq!(r.status, StatusCode::OK, "login {user}: {}", r.json);
        let set = r
            .headers
            .get(header::SET_COOKIE)
            .and_then(|v| v.to_str().ok())
            .expect("cookie")
            .to_owned();
        Client {
            app: app.clone(),
            cookie: Some(set.split(';').next().expect("pair").to_owned()),
            csrf: r.json["csrf_token"].as_str().map(str::to_owned),
        }
    }
}

pub(crate) struct World {
    pub(crate) name: String,
    pub(crate) store: Store,
    pub(crate) app: axum::Router,
}

/// Per backend: accounts admin (admin + caregiver), carol (caregiver),
/// ivan (admin only).
pub(crate) async fn worlds() -> Vec<World> {
    let mut out = Vec::new();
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
        store
            .users()
            .create_user("carol", PASSWORD, &[Role::Caregiver], &Actor::from("test"))
            .await
            .expect("carol");
        store
            .users()
            .create_user("ivan", PASSWORD, &[Role::Admin], &Actor::from("test"))
            .await
            .expect("ivan");
        let app = router(AppState::new(store.clone(), Settings::default()));
        out.push(World { name, store, app });
    }
    out
}

async fn register_robot(admin: &Client, name: &str) -> (i64, String) {
    let r = admin.post("/api/v1/robots", json!({ "name": name })).await;
    assert_eq!(r.status, StatusCode::CREATED, "{}", r.json);
    (
        r.json["id"].as_i64().expect("id"),
        r.json["token"].as_str().expect("token").to_owned(),
    )
}

pub(crate) async fn analyse(c: &Client, scene: &str) -> Value {
    let r = c
        .post("/api/v1/analyses", json!({ "scene": fixture(scene) }))
        .await;
    assert_eq!(r.status, StatusCode::CREATED, "{}", r.json);
    r.json
}

/// The caregiver approves `plan` for `robot`.
pub(crate) async fn approve(c: &Client, plan: &str, robot: i64) -> Reply {
    c.post(
        &format!("/api/v1/plans/{plan}/approve"),
        json!({ "robot_id": robot }),
    )
    .await
}

pub(crate) async fn robot_call(
    app: &axum::Router,
    token: &str,
    uri: &str,
    body: Option<Value>,
) -> Reply {
    let mut req = Request::builder()
        .method("POST")
        .uri(uri)
        .header(header::AUTHORIZATION, format!("Bearer {token}"));
    if body.is_some() {
        req = req.header(header::CONTENT_TYPE, "application/json");
    }
    let body = body.map_or_else(Vec::new, |b| b.to_string().into_bytes());
    send(app, req.body(Body::from(body)).expect("request")).await
}

/// Sends a request through the router; the reply with its JSON body (null when not JSON).
pub(crate) async fn send(app: &axum::Router, req: Request<Body>) -> Reply {
    let res = app.clone().oneshot(req).await.expect("response");
    let status = res.status();
    let headers = res.headers().clone();
    let bytes = res.into_body().collect().await.expect("body").to_bytes();
    Reply {
        status,
        headers,
        json: serde_json::from_slice(&bytes).unwrap_or(Value::Null),
    }
}

fn actions(store_audit: &[mars_storage::AuditEntry]) -> Vec<String> {
    store_audit.iter().map(|a| a.action.clone()).collect()
}

#[tokio::test]
async fn sign_in_sets_a_secure_cookie_and_changes_need_the_csrf_token() {
    for w in worlds().await {
        let anon = Client::anonymous(&w.app);
        let r = anon.get("/api/v1/analyses").await;
        assert_eq!(r.status, StatusCode::UNAUTHORIZED, "{}", w.name);
        assert_eq!(r.json["error"], "sign in first");

        let raw = anon
            .post(
                "/api/v1/auth/login",
                json!({ "username": "carol", "password": PASSWORD }),
            )
            .await;
        let cookie = raw.headers[header::SET_COOKIE].to_str().expect("ascii");
        for attr in ["HttpOnly", "SameSite=Strict", "Secure", "Path=/"] {
            assert!(cookie.contains(attr), "{cookie} lacks {attr}");
        }

        let carol = Client::login(&w.app, "carol", PASSWORD).await;
        assert_eq!(carol.get("/api/v1/auth/me").await.json["username"], "carol");
        let before = w.store.row_counts().await.expect("counts");
        // No CSRF header: 403, nothing stored.
        let scene = json!({ "scene": fixture("doorway-blocked-by-chair") });
        let r = carol
            .raw(
                "POST",
                "/api/v1/analyses",
                Some("application/json"),
                scene.to_string().into_bytes(),
                false,
            )
            .await;
        assert_eq!(r.status, StatusCode::FORBIDDEN, "{}", r.json);
        assert!(r.json["error"].as_str().expect("text").contains("CSRF"));
        // A wrong CSRF token: 403 too.
        let forged = Client {
            csrf: Some("0".repeat(64)),
            ..carol.clone()
        };
        let r = forged.post("/api/v1/analyses", scene.clone()).await;
        assert_eq!(r.status, StatusCode::FORBIDDEN);
        assert_eq!(w.store.row_counts().await.expect("counts"), before);
        // With it: created.
        assert_eq!(
            carol.post("/api/v1/analyses", scene).await.status,
            StatusCode::CREATED
        );
        // Logged out: the old cookie is dead.
        assert_eq!(
            carol.post("/api/v1/auth/logout", json!({})).await.status,
            StatusCode::OK
        );
        assert_eq!(
            carol.get("/api/v1/analyses").await.status,
            StatusCode::UNAUTHORIZED
        );
    }
}

#[tokio::test]
async fn wrong_passwords_are_throttled_and_audited() {
    for w in worlds().await {
        let anon = Client::anonymous(&w.app);
        let wrong = json!({ "username": "carol", "password": "not the password" });
        for _ in 0..mars_server::service::accounts::MAX_FAILURES {
            let r = anon.post("/api/v1/auth/login", wrong.clone()).await;
            assert_eq!(r.status, StatusCode::UNAUTHORIZED, "{}", w.name);
            assert_eq!(r.json["error"], "wrong user name or password");
        }
        // Now the next try waits a second (the delay doubles with each
        // further failure, up to a minute): even the right password.
        let r = anon
            .post(
                "/api/v1/auth/login",
                json!({ "username": "carol", "password": PASSWORD }),
            )
            .await;
        assert_eq!(r.status, StatusCode::TOO_MANY_REQUESTS, "{}", r.json);
        let retry: i64 = r.headers[header::RETRY_AFTER]
            .to_str()
            .expect("ascii")
            .parse()
            .expect("seconds");
        assert!(retry > 0 && retry <= 2, "{retry}");
        // Another user is not locked out by carol's failures.
        Client::login(&w.app, "admin", PASSWORD).await;
        // An unknown user gets the same answer as a wrong password.
        let r = anon
            .post(
                "/api/v1/auth/login",
                json!({ "username": "nobody", "password": PASSWORD }),
            )
            .await;
        assert_eq!(r.json["error"], "wrong user name or password");
        // More refused tries in the window add no audit rows of their own.
        for _ in 0..3 {
            let r = anon.post("/api/v1/auth/login", wrong.clone()).await;
            assert_eq!(r.status, StatusCode::TOO_MANY_REQUESTS, "{}", w.name);
        }
        let log = actions(&w.store.audit_log().await.expect("audit"));
        assert!(log.iter().filter(|a| *a == "login_failed").count() >= 5);
        assert_eq!(
            log.iter().filter(|a| *a == "login_throttled").count(),
            1,
            "{}: one row for the window",
            w.name
        );
        assert!(log.contains(&"login".to_string()));
    }
}

/// A login request from `ip` (as the socket layer records it).
fn login_from(ip: impl Into<std::net::IpAddr>, user: &str, password: &str) -> Request<Body> {
    Request::post("/api/v1/auth/login")
        .header(header::CONTENT_TYPE, "application/json")
        .extension(axum::extract::ConnectInfo(std::net::SocketAddr::new(
            ip.into(),
            40_000,
        )))
        .body(Body::from(
            json!({ "username": user, "password": password }).to_string(),
        ))
        .expect("request")
}

/// [`login_from`] from a browser that carries `device` (a device cookie).
fn login_with(
    ip: impl Into<std::net::IpAddr>,
    user: &str,
    password: &str,
    device: &str,
) -> Request<Body> {
    let mut req = login_from(ip, user, password);
    req.headers_mut().insert(
        header::COOKIE,
        format!("mars_session=gone; {device}")
            .parse()
            .expect("cookie"),
    );
    req
}

/// Someone guessing carol's password from two addresses delays only
/// those two: carol signs in at once from a browser she never used. Only
/// when guesses from very many addresses exceed the account's own limit
/// does a new browser wait, and the browser she signed in from before
/// still gets in, since its tries count against it alone. A thief of that
/// cookie is slowed by it too.
#[tokio::test]
async fn guesses_from_two_addresses_do_not_keep_the_owner_out() {
    use mars_server::service::accounts::{MAX_ACCOUNT_FAILURES, MAX_FAILURES};
    for w in worlds().await {
        let tablet = [192, 168, 1, 5];
        let r = send(&w.app, login_from(tablet, "carol", PASSWORD)).await;
        assert_eq!(r.status, StatusCode::OK, "{}", w.name);
        let device = r
            .headers
            .get_all(header::SET_COOKIE)
            .iter()
            .filter_map(|v| v.to_str().ok())
            .find(|v| v.starts_with("mars_device="))
            .and_then(|v| v.split(';').next())
            .expect("a device cookie")
            .to_owned();
        let attackers = [[10, 0, 0, 1], [10, 0, 0, 2]];
        for from in attackers {
            for _ in 0..MAX_FAILURES {
                let r = send(&w.app, login_from(from, "carol", "a wrong guess")).await;
                assert_eq!(r.status, StatusCode::UNAUTHORIZED, "{}", w.name);
            }
            // Each guessing address now waits, even with the right password.
            let r = send(&w.app, login_from(from, "carol", PASSWORD)).await;
            assert_eq!(r.status, StatusCode::TOO_MANY_REQUESTS, "{}", w.name);
        }
        let phone = [192, 168, 1, 6];
        let r = send(&w.app, login_from(phone, "carol", PASSWORD)).await;
        assert_eq!(
            r.status,
            StatusCode::OK,
            "{}: a browser carol never used is not held back by guesses elsewhere: {}",
            w.name,
            r.json
        );

        // Guesses from many addresses, one each, up to the account's limit;
        // then, after each delay the account asks, one more, so the delay
        // doubles to 4 s.
        let many = (0..MAX_ACCOUNT_FAILURES).map(|i| {
            let app = w.app.clone();
            let from = [10, 1, (i / 250) as u8, (i % 250) as u8 + 1];
            async move { send(&app, login_from(from, "carol", "a wrong guess")).await }
        });
        for r in join_all(many).await {
            assert_eq!(r.status, StatusCode::UNAUTHORIZED, "{}", w.name);
        }
        for (n, wait_ms) in [(1u8, 1100), (2, 2100)] {
            tokio::time::sleep(std::time::Duration::from_millis(wait_ms)).await;
            let r = send(&w.app, login_from([10, 2, 0, n], "carol", "a wrong guess")).await;
            assert_eq!(r.status, StatusCode::UNAUTHORIZED, "{}", w.name);
        }
        let r = send(&w.app, login_from([192, 168, 1, 7], "carol", PASSWORD)).await;
        assert_eq!(
            r.status,
            StatusCode::TOO_MANY_REQUESTS,
            "{}: past the account's limit, a new browser waits",
            w.name
        );
        let r = send(&w.app, login_with(tablet, "carol", PASSWORD, &device)).await;
        assert_eq!(r.status, StatusCode::OK, "{}: {}", w.name, r.json);
        // Another account's cookie, or a forged one, is no exemption.
        let last = if device.ends_with('0') { '1' } else { '0' };
        let forged = format!("{}{last}", &device[..device.len() - 1]);
        for other in [forged.as_str(), "mars_device=6361726f6c.00.00"] {
            let r = send(&w.app, login_with(tablet, "carol", PASSWORD, other)).await;
            assert_eq!(
                r.status,
                StatusCode::TOO_MANY_REQUESTS,
                "{}: {other}",
                w.name
            );
        }
        // With the cookie, wrong passwords are counted against the browser.
        for _ in 0..MAX_FAILURES {
            let r = send(
                &w.app,
                login_with(tablet, "carol", "a wrong guess", &device),
            )
            .await;
            assert_eq!(r.status, StatusCode::UNAUTHORIZED, "{}", w.name);
        }
        let r = send(&w.app, login_with(tablet, "carol", PASSWORD, &device)).await;
        assert_eq!(r.status, StatusCode::TOO_MANY_REQUESTS, "{}", w.name);
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn parallel_guesses_are_counted_and_the_owner_still_gets_in() {
    for w in worlds().await {
        // 30 wrong guesses at once from one address: each is counted
        // before its check, so only the first few are checked at all; the
        // rest wait.
        let guesses = (0..30).map(|_| {
            let app = w.app.clone();
            async move { send(&app, login_from([10, 0, 0, 1], "admin", "a wrong guess")).await }
        });
        let replies = join_all(guesses).await;
        let checked = replies
            .iter()
            .filter(|r| r.status == StatusCode::UNAUTHORIZED)
            .count();
        let waited = replies
            .iter()
            .filter(|r| r.status == StatusCode::TOO_MANY_REQUESTS)
            .count();
        assert_eq!(checked + waited, 30, "{}", w.name);
        assert!(
            checked as i64 <= mars_server::service::accounts::MAX_FAILURES,
            "{}: {checked} guesses were checked",
            w.name
        );
        // The owner is not locked out for 15 minutes: after the short wait
        // the answer asks for, the right password works.
        let mut waited_s = 0;
        let ok = loop {
            let r = send(&w.app, login_from([192, 168, 1, 5], "admin", PASSWORD)).await;
            if r.status != StatusCode::TOO_MANY_REQUESTS || waited_s > 4 {
                break r;
            }
            let s: u64 = r.headers[header::RETRY_AFTER]
                .to_str()
                .expect("ascii")
                .parse()
                .expect("seconds");
            waited_s += s;
            tokio::time::sleep(std::time::Duration::from_millis(s * 1000 + 50)).await;
        };
        assert_eq!(ok.status, StatusCode::OK, "{}: {}", w.name, ok.json);
        assert!(waited_s <= 2, "{}: waited {waited_s} s", w.name);
    }
}

#[tokio::test]
async fn one_address_guessing_many_names_is_slowed_and_others_are_not() {
    for w in worlds().await {
        let before = w.store.row_counts().await.expect("counts");
        for i in 0..mars_server::service::accounts::MAX_SOURCE_FAILURES {
            let r = send(
                &w.app,
                login_from([10, 9, 9, 9], &format!("nobody{i}"), "guess"),
            )
            .await;
            assert_eq!(r.status, StatusCode::UNAUTHORIZED, "{}", w.name);
        }
        let r = send(&w.app, login_from([10, 9, 9, 9], "carol", PASSWORD)).await;
        assert_eq!(r.status, StatusCode::TOO_MANY_REQUESTS, "{}", w.name);
        let r = send(&w.app, login_from([10, 1, 1, 1], "carol", PASSWORD)).await;
        assert_eq!(r.status, StatusCode::OK, "{}: {}", w.name, r.json);
        // Each try counted against the address, against its name from that
        // address and against its name from everywhere (a made-up name is
        // counted as an account's is), one row marks the address's refusal
        // as audited, and carol's sign-in from elsewhere cleared nothing of
        // them.
        let rows = |c: &[(&str, i64)]| c.iter().find(|(t, _)| *t == "login_failures").map(|t| t.1);
        let after = w.store.row_counts().await.expect("counts");
        assert_eq!(
            rows(&after).zip(rows(&before)).map(|(a, b)| a - b),
            Some(3 * mars_server::service::accounts::MAX_SOURCE_FAILURES + 1),
            "{}",
            w.name
        );
    }
}

/// An address already throttled floods carol's name with wrong passwords
/// while carol signs in from elsewhere: the refused tries write nothing, so
/// none of hers is refused on their account.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_flood_of_refused_tries_does_not_refuse_the_owner() {
    for w in worlds().await {
        let flooder = [10, 9, 9, 9];
        for i in 0..mars_server::service::accounts::MAX_SOURCE_FAILURES {
            let r = send(&w.app, login_from(flooder, &format!("nobody{i}"), "guess")).await;
            assert_eq!(r.status, StatusCode::UNAUTHORIZED, "{}", w.name);
        }
        let flood: Vec<_> = (0..150)
            .map(|_| {
                let app = w.app.clone();
                tokio::spawn(async move {
                    send(&app, login_from(flooder, "carol", "a wrong guess"))
                        .await
                        .status
                })
            })
            .collect();
        let mut refused = 0;
        for _ in 0..15 {
            let r = send(&w.app, login_from([192, 168, 1, 5], "carol", PASSWORD)).await;
            if r.status == StatusCode::TOO_MANY_REQUESTS {
                refused += 1;
            } else {
                assert_eq!(r.status, StatusCode::OK, "{}: {}", w.name, r.json);
            }
        }
        for f in flood {
            assert_eq!(
                f.await.expect("task"),
                StatusCode::TOO_MANY_REQUESTS,
                "{}",
                w.name
            );
        }
        assert_eq!(
            refused, 0,
            "{}: carol refused {refused} of 15 times",
            w.name
        );
    }
}

#[tokio::test]
async fn a_made_up_name_is_throttled_as_a_real_account_is() {
    for w in worlds().await {
        let anon = Client::anonymous(&w.app);
        for name in ["carol", "nobody-here"] {
            let wrong = json!({ "username": name, "password": "not the password" });
            for _ in 0..mars_server::service::accounts::MAX_FAILURES {
                let r = anon.post("/api/v1/auth/login", wrong.clone()).await;
                assert_eq!(r.status, StatusCode::UNAUTHORIZED, "{}: {name}", w.name);
            }
            let r = anon.post("/api/v1/auth/login", wrong).await;
            assert_eq!(
                r.status,
                StatusCode::TOO_MANY_REQUESTS,
                "{}: the sixth wrong try for {name}",
                w.name
            );
            assert!(r.headers.contains_key(header::RETRY_AFTER), "{name}");
        }
    }
}

#[tokio::test]
async fn an_ipv6_address_is_limited_by_its_slash_64() {
    for w in worlds().await {
        // Every guess from another address of one /64, each at another name.
        for i in 0..mars_server::service::accounts::MAX_SOURCE_FAILURES {
            let ip = [0x2001, 0xdb8, 0, 7, 0, 0, 0, 1 + i as u16];
            let r = send(&w.app, login_from(ip, &format!("guess{i}"), "guess")).await;
            assert_eq!(r.status, StatusCode::UNAUTHORIZED, "{}", w.name);
        }
        let same_block = [0x2001, 0xdb8, 0, 7, 0xffff, 1, 2, 3];
        let r = send(&w.app, login_from(same_block, "carol", PASSWORD)).await;
        assert_eq!(r.status, StatusCode::TOO_MANY_REQUESTS, "{}", w.name);
        let next_block = [0x2001, 0xdb8, 0, 8, 0, 0, 0, 1];
        let r = send(&w.app, login_from(next_block, "carol", PASSWORD)).await;
        assert_eq!(r.status, StatusCode::OK, "{}: {}", w.name, r.json);
    }
}

#[tokio::test]
async fn a_huge_user_name_is_refused_without_being_stored() {
    for w in worlds().await {
        let anon = Client::anonymous(&w.app);
        let before = w.store.row_counts().await.expect("counts");
        let huge = "a".repeat(3 * 1024 * 1024);
        for _ in 0..6 {
            let r = anon
                .post(
                    "/api/v1/auth/login",
                    json!({ "username": huge, "password": "x" }),
                )
                .await;
            assert_eq!(r.status, StatusCode::UNAUTHORIZED, "{}", w.name);
        }
        let after = w.store.row_counts().await.expect("counts");
        let rows = |c: &[(&str, i64)], t: &str| c.iter().find(|(n, _)| *n == t).map(|n| n.1);
        assert_eq!(
            rows(&after, "login_failures"),
            rows(&before, "login_failures"),
            "{}",
            w.name
        );
        // The audit log records the tries, not the name.
        let log = w.store.audit_log().await.expect("audit");
        assert!(
            log.iter().all(|e| e.actor.to_string().len() < 100),
            "{}",
            w.name
        );
        let admin = Client::login(&w.app, "admin", PASSWORD).await;
        let page = admin.get("/api/v1/audit").await;
        assert_eq!(page.status, StatusCode::OK, "{}", w.name);
        assert!(page.json.to_string().len() < 64 * 1024, "{}", w.name);
        // A password longer than any account may have is wrong, not hashed.
        let r = anon
            .post(
                "/api/v1/auth/login",
                json!({ "username": "carol", "password": "p".repeat(100_000) }),
            )
            .await;
        assert_eq!(r.status, StatusCode::UNAUTHORIZED, "{}", w.name);
    }
}

#[tokio::test]
async fn stored_texts_are_bounded_where_they_come_in() {
    for w in worlds().await {
        let carol = Client::login(&w.app, "carol", PASSWORD).await;
        let a = analyse(&carol, "doorway-blocked-by-chair").await;
        let plan = a["plan"]["id"].as_str().expect("plan").to_owned();
        let long = "x".repeat(2001);
        let r = carol
            .post(
                &format!("/api/v1/plans/{plan}/reject"),
                json!({ "comment": long }),
            )
            .await;
        assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", w.name);
        assert!(
            r.json["error"].as_str().expect("text").contains("comment"),
            "{}",
            w.name
        );
        let r = carol
            .post(
                "/api/v1/profiles",
                json!({ "name": "n".repeat(101), "kind": "person", "body": {} }),
            )
            .await;
        assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", w.name);
        let status = w.store.plans().plan(&plan).await.expect("plan").status;
        assert_eq!(status, mars_wire::PlanStatus::Draft, "{}", w.name);
    }
}

#[tokio::test]
async fn a_session_cannot_guess_the_current_password() {
    for w in worlds().await {
        let carol = Client::login(&w.app, "carol", PASSWORD).await;
        let change = |current: &str| json!({ "current_password": current, "new_password": "a new long password" });
        for _ in 0..mars_server::service::accounts::MAX_FAILURES {
            let r = carol.post("/api/v1/auth/password", change("a guess")).await;
            assert_eq!(r.status, StatusCode::UNAUTHORIZED, "{}", w.name);
        }
        // Past the free tries even the right one waits, as a login would.
        for _ in 0..3 {
            let r = carol.post("/api/v1/auth/password", change(PASSWORD)).await;
            assert_eq!(r.status, StatusCode::TOO_MANY_REQUESTS, "{}", w.name);
            assert!(r.headers.contains_key(header::RETRY_AFTER));
        }
        // Three refusals, one audit row for the window.
        let log = actions(&w.store.audit_log().await.expect("audit"));
        let throttled = log
            .iter()
            .filter(|a| *a == "change_password_throttled")
            .count();
        assert_eq!(throttled, 1, "{}", w.name);
        // After the wait, the right password changes it.
        tokio::time::sleep(std::time::Duration::from_millis(1_100)).await;
        let r = carol.post("/api/v1/auth/password", change(PASSWORD)).await;
        assert_eq!(r.status, StatusCode::OK, "{}: {}", w.name, r.json);
    }
}

#[tokio::test]
async fn passwords_change_accounts_disable_sessions_end_and_robot_tokens_rotate() {
    for w in worlds().await {
        let name = &w.name;
        // Change password: the current one is checked, other sessions end.
        let carol = Client::login(&w.app, "carol", PASSWORD).await;
        let elsewhere = Client::login(&w.app, "carol", PASSWORD).await;
        let r = carol
            .post(
                "/api/v1/auth/password",
                json!({ "current_password": "not it at all", "new_password": "a new long password" }),
            )
            .await;
        assert_eq!(r.status, StatusCode::UNAUTHORIZED, "{name}");
        let r = carol
            .post(
                "/api/v1/auth/password",
                json!({ "current_password": PASSWORD, "new_password": "a new long password" }),
            )
            .await;
        assert_eq!(r.status, StatusCode::OK, "{name}: {}", r.json);
        assert_eq!(r.json["ended"], 1, "{name}");
        assert_eq!(
            carol.get("/api/v1/auth/me").await.status,
            StatusCode::OK,
            "{name}"
        );
        assert_eq!(
            elsewhere.get("/api/v1/auth/me").await.status,
            StatusCode::UNAUTHORIZED,
            "{name}"
        );
        let anon = Client::anonymous(&w.app);
        let old = anon
            .post(
                "/api/v1/auth/login",
                json!({ "username": "carol", "password": PASSWORD }),
            )
            .await;
        assert_eq!(old.status, StatusCode::UNAUTHORIZED, "{name}");
        let carol = Client::login(&w.app, "carol", "a new long password").await;
        // Sign out everywhere.
        let other = Client::login(&w.app, "carol", "a new long password").await;
        let r = carol
            .post("/api/v1/auth/logout-everywhere", json!({}))
            .await;
        assert_eq!(r.status, StatusCode::OK, "{name}");
        // This one, the other, and the one the password change kept.
        assert_eq!(r.json["ended"], 3, "{name}");
        for c in [&carol, &other] {
            assert_eq!(
                c.get("/api/v1/auth/me").await.status,
                StatusCode::UNAUTHORIZED,
                "{name}"
            );
        }
        // Disable an account: its sessions end and it cannot sign in.
        let admin = Client::login(&w.app, "admin", PASSWORD).await;
        let carol = Client::login(&w.app, "carol", "a new long password").await;
        let carol_id = w
            .store
            .users()
            .session(
                carol
                    .cookie
                    .as_deref()
                    .expect("cookie")
                    .trim_start_matches("mars_session="),
            )
            .await
            .expect("session")
            .expect("live")
            .0
            .id;
        let r = carol
            .post(&format!("/api/v1/users/{carol_id}/disable"), json!({}))
            .await;
        assert_eq!(r.status, StatusCode::FORBIDDEN, "{name}: only an admin");
        let r = admin
            .post(&format!("/api/v1/users/{carol_id}/disable"), json!({}))
            .await;
        assert_eq!(r.status, StatusCode::OK, "{name}: {}", r.json);
        assert_eq!(
            carol.get("/api/v1/auth/me").await.status,
            StatusCode::UNAUTHORIZED,
            "{name}"
        );
        let r = anon
            .post(
                "/api/v1/auth/login",
                json!({ "username": "carol", "password": "a new long password" }),
            )
            .await;
        assert_eq!(r.status, StatusCode::UNAUTHORIZED, "{name}");
        let r = admin
            .post(&format!("/api/v1/users/{carol_id}/enable"), json!({}))
            .await;
        assert_eq!(r.status, StatusCode::OK, "{name}");
        Client::login(&w.app, "carol", "a new long password").await;
        // An idle session ends (its last use 31 minutes ago).
        let idle = Client::login(&w.app, "carol", "a new long password").await;
        sqlx::query("UPDATE sessions SET seen_ms = $1")
            .bind(mars_storage::now_ms() - mars_storage::users::IDLE_MS - 60_000)
            .execute(w.store.pool())
            .await
            .expect("age the sessions");
        assert_eq!(
            idle.get("/api/v1/auth/me").await.status,
            StatusCode::UNAUTHORIZED,
            "{name}"
        );
        // Robot tokens: rotated (the old one stops at once), then revoked.
        let admin = Client::login(&w.app, "admin", PASSWORD).await;
        let (robot, old_token) = register_robot(&admin, "rotating").await;
        let lease = |t: String| {
            let app = w.app.clone();
            async move {
                robot_call(&app, &t, "/api/v1/robot/lease", None)
                    .await
                    .status
            }
        };
        assert_eq!(
            lease(old_token.clone()).await,
            StatusCode::NO_CONTENT,
            "{name}"
        );
        let r = admin
            .post(&format!("/api/v1/robots/{robot}/token"), json!({}))
            .await;
        assert_eq!(r.status, StatusCode::OK, "{name}: {}", r.json);
        let new_token = r.json["token"].as_str().expect("token").to_owned();
        assert_eq!(lease(old_token).await, StatusCode::UNAUTHORIZED, "{name}");
        assert_eq!(
            lease(new_token.clone()).await,
            StatusCode::NO_CONTENT,
            "{name}"
        );
        let r = admin
            .post(&format!("/api/v1/robots/{robot}/revoke"), json!({}))
            .await;
        assert_eq!(r.status, StatusCode::OK, "{name}");
        assert_eq!(lease(new_token).await, StatusCode::UNAUTHORIZED, "{name}");
        let log = actions(&w.store.audit_log().await.expect("audit"));
        for a in [
            "change_password",
            "end_sessions",
            "disable_user",
            "rotate_robot_token",
            "revoke_robot_token",
        ] {
            assert!(log.iter().any(|l| l == a), "{name}: {a} not audited");
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn parallel_logins_approvals_and_stops_count_once_and_nothing_runs_after_a_stop() {
    for w in worlds().await {
        let name = w.name.clone();
        let carol = Client::login(&w.app, "carol", PASSWORD).await;
        let admin = Client::login(&w.app, "admin", PASSWORD).await;
        let (robot, token) = register_robot(&admin, "busy").await;
        let mut plans = Vec::new();
        for _ in 0..8 {
            let a = analyse(&carol, "doorway-blocked-by-chair").await;
            plans.push(a["plan"]["id"].as_str().expect("plan").to_owned());
        }
        let before = actions(&w.store.audit_log().await.expect("audit"));
        // Each plan approved twice at once, two stops, and logins, all together.
        enum Outcome {
            Approve(String, StatusCode),
            Stop(StatusCode),
            Login(bool, StatusCode),
        }
        let mut jobs: Vec<std::pin::Pin<Box<dyn std::future::Future<Output = Outcome> + Send>>> =
            Vec::new();
        for p in plans.iter().chain(plans.iter()) {
            let (c, p) = (carol.clone(), p.clone());
            jobs.push(Box::pin(async move {
                let r = c
                    .post(
                        &format!("/api/v1/plans/{p}/approve"),
                        json!({ "robot_id": robot }),
                    )
                    .await;
                Outcome::Approve(p, r.status)
            }));
        }
        for _ in 0..2 {
            let c = carol.clone();
            jobs.push(Box::pin(async move {
                Outcome::Stop(
                    c.post(&format!("/api/v1/robots/{robot}/stop"), json!({}))
                        .await
                        .status,
                )
            }));
        }
        for k in 0..8 {
            let app = w.app.clone();
            jobs.push(Box::pin(async move {
                let right = k % 2 == 0;
                let password = if right { PASSWORD } else { "not the password" };
                let r = Client::anonymous(&app)
                    .post(
                        "/api/v1/auth/login",
                        json!({ "username": "admin", "password": password }),
                    )
                    .await;
                Outcome::Login(right, r.status)
            }));
        }
        let outcomes = join_all(jobs.into_iter()).await;
        let mut approved = std::collections::HashMap::<String, usize>::new();
        let mut logins = 0;
        for o in &outcomes {
            match o {
                Outcome::Approve(p, s) => {
                    assert!(!s.is_server_error(), "{name}: approve {p}: {s}");
                    if *s == StatusCode::OK {
                        *approved.entry(p.clone()).or_default() += 1;
                    }
                }
                Outcome::Stop(s) => assert_eq!(*s, StatusCode::OK, "{name}"),
                Outcome::Login(right, s) => {
                    assert!(!s.is_server_error(), "{name}: login {s}");
                    if *right && *s == StatusCode::OK {
                        logins += 1;
                    }
                    if !*right {
                        assert_ne!(*s, StatusCode::OK, "{name}");
                    }
                }
            }
        }
        // Nothing double-counted: a plan approved at most once, one audit
        // line per approval and per successful login.
        assert!(approved.values().all(|n| *n == 1), "{name}: {approved:?}");
        let after = actions(&w.store.audit_log().await.expect("audit"));
        let count = |log: &[String], a: &str| log.iter().filter(|l| *l == a).count();
        assert_eq!(
            count(&after, "approve") - count(&before, "approve"),
            approved.len(),
            "{name}"
        );
        assert_eq!(
            count(&after, "login") - count(&before, "login"),
            logins,
            "{name}"
        );
        // Nothing approved before or during the stops runs after resume:
        // what the robot gets was approved after the last stop (audit order).
        let log = w.store.audit_log().await.expect("audit");
        let last_stop = log
            .iter()
            .rposition(|e| e.action == "emergency_stop")
            .expect("a stop");
        let after_stop: std::collections::HashSet<String> = log[last_stop..]
            .iter()
            .filter(|e| e.action == "approve")
            .filter_map(|e| match &e.subject {
                mars_wire::Subject::Plan(p) => Some(p.clone()),
                _ => None,
            })
            .collect();
        let r = carol
            .post(&format!("/api/v1/robots/{robot}/resume"), json!({}))
            .await;
        assert_eq!(r.status, StatusCode::OK, "{name}");
        let lease = robot_call(&w.app, &token, "/api/v1/robot/lease", None).await;
        if lease.status == StatusCode::OK {
            let plan = lease.json["plan_id"].as_str().expect("plan");
            assert!(
                after_stop.contains(plan),
                "{name}: {plan} was approved before or during a stop and still ran"
            );
        } else {
            assert_eq!(
                lease.status,
                StatusCode::NO_CONTENT,
                "{name}: {}",
                lease.json
            );
        }
    }
}

#[tokio::test]
async fn two_administrators_disabling_each_other_leave_one_enabled() {
    /// The account id behind a signed-in client.
    async fn id_of(w: &World, c: &Client) -> i64 {
        let token = c.cookie.as_deref().expect("cookie");
        w.store
            .users()
            .session(token.trim_start_matches("mars_session="))
            .await
            .expect("session")
            .expect("live")
            .0
            .id
    }
    for w in worlds().await {
        // admin and ivan are the two administrators.
        let admin = Client::login(&w.app, "admin", PASSWORD).await;
        let ivan = Client::login(&w.app, "ivan", PASSWORD).await;
        let carol = Client::login(&w.app, "carol", PASSWORD).await;
        let (admin_id, ivan_id, carol_id) = (
            id_of(&w, &admin).await,
            id_of(&w, &ivan).await,
            id_of(&w, &carol).await,
        );
        // At once, each disables the other: one is refused, so an
        // administrator is left to manage accounts and robots.
        let (to_ivan, to_admin) = (
            format!("/api/v1/users/{ivan_id}/disable"),
            format!("/api/v1/users/{admin_id}/disable"),
        );
        let (a, b) = tokio::join!(
            admin.post(&to_ivan, json!({})),
            ivan.post(&to_admin, json!({})),
        );
        // One disable goes through. The other is refused as the last
        // administrator's, or, when the first had already ended the
        // other's session, as signed out.
        let (kept, kept_id, refused) = if a.status == StatusCode::OK {
            (&admin, admin_id, &b)
        } else {
            (&ivan, ivan_id, &a)
        };
        assert!(
            [a.status, b.status].contains(&StatusCode::OK)
                && (refused.status == StatusCode::CONFLICT
                    && refused.json["error"]
                        .as_str()
                        .is_some_and(|e| e.contains("last enabled administrator"))
                    || refused.status == StatusCode::UNAUTHORIZED),
            "{}: {} {} / {} {}",
            w.name,
            a.status,
            a.json,
            b.status,
            b.json
        );
        // Whichever way it went, the one left is the last administrator,
        // and nothing disables them.
        assert_eq!(
            w.store
                .users()
                .set_disabled(kept_id, true, &Actor::from("test"))
                .await
                .expect("store"),
            mars_storage::users::SetDisabled::LastAdmin
        );
        // Disabling a caregiver is still fine; two disables are audited.
        let r = kept
            .post(&format!("/api/v1/users/{carol_id}/disable"), json!({}))
            .await;
        assert_eq!(r.status, StatusCode::OK, "{}", r.json);
        let disables = w
            .store
            .audit_log()
            .await
            .expect("audit")
            .into_iter()
            .filter(|e| e.action == "disable_user")
            .count();
        assert_eq!(disables, 2, "{}", w.name);
    }
}

#[tokio::test]
async fn the_audit_api_pages_by_size() {
    for w in worlds().await {
        let detail = "d".repeat(2000);
        for k in 0..300 {
            w.store
                .audit(
                    &Actor::user("test"),
                    "note",
                    &format!("thing:{k}").into(),
                    &detail,
                )
                .await
                .expect("audit");
        }
        let admin = Client::login(&w.app, "admin", PASSWORD).await;
        let page = admin.get("/api/v1/audit?limit=1000").await;
        assert_eq!(page.status, StatusCode::OK, "{}", w.name);
        let first = page.json.as_array().expect("entries");
        assert!(first.len() < 300, "{}: {} entries", w.name, first.len());
        assert!(page.json.to_string().len() <= 300 * 1024, "{}", w.name);
        // The next page starts before the last id given; together they hold all.
        let last = first.last().expect("one")["id"].as_i64().expect("id");
        let mut seen = first.len();
        let mut before = last;
        loop {
            let next = admin
                .get(&format!("/api/v1/audit?limit=1000&before={before}"))
                .await;
            let entries = next.json.as_array().expect("entries");
            if entries.is_empty() {
                break;
            }
            seen += entries.len();
            before = entries.last().expect("one")["id"].as_i64().expect("id");
        }
        let all = w.store.audit_log().await.expect("audit").len();
        assert_eq!(seen, all, "{}", w.name);
    }
}

/// Runs the futures at once on the runtime's threads; their outputs in order.
async fn join_all<F>(fs: impl Iterator<Item = F>) -> Vec<F::Output>
where
    F: std::future::Future + Send + 'static,
    F::Output: Send + 'static,
{
    let handles: Vec<_> = fs.map(tokio::spawn).collect();
    let mut out = Vec::new();
    for h in handles {
        out.push(h.await.expect("task"));
    }
    out
}

#[tokio::test]
async fn secrets_are_hashed_at_rest() {
    for w in worlds().await {
        let admin = Client::login(&w.app, "admin", PASSWORD).await;
        let (_, token) = register_robot(&admin, "r1").await;
        let hashes: Vec<(String,)> = sqlx::query_as("SELECT password_hash FROM users")
            .fetch_all(w.store.pool())
            .await
            .expect("users");
        for (h,) in &hashes {
            assert!(h.starts_with("$argon2id$"), "{} {h}", w.name);
            assert!(!h.contains(PASSWORD));
        }
        let (robot_hash,): (String,) = sqlx::query_as("SELECT token_hash FROM robots")
            .fetch_one(w.store.pool())
            .await
            .expect("robot");
        assert_ne!(robot_hash, token);
        assert!(!robot_hash.contains(&token[5..]));
        let session = admin.cookie.as_deref().expect("cookie");
        let session = session.split_once('=').expect("pair").1;
        let stored: Vec<(String,)> = sqlx::query_as("SELECT token_hash FROM sessions")
            .fetch_all(w.store.pool())
            .await
            .expect("sessions");
        assert!(stored.iter().all(|(h,)| h != session));
        // The token works, so the hash is of the right thing.
        let r = robot_call(&w.app, &token, "/api/v1/robot/lease", None).await;
        assert_eq!(r.status, StatusCode::NO_CONTENT);
        let r = robot_call(&w.app, &robot_hash, "/api/v1/robot/lease", None).await;
        assert_eq!(
            r.status,
            StatusCode::UNAUTHORIZED,
            "the hash is not a token"
        );
    }
}

/// Every header stamp (`stamp_s`) anywhere in a command, seconds.
fn stamps(v: &Value) -> Vec<f64> {
    match v {
        Value::Object(m) => m
            .iter()
            .flat_map(|(k, v)| match (k.as_str(), v.as_f64()) {
                ("stamp_s", Some(s)) => vec![s],
                _ => stamps(v),
            })
            .collect(),
        Value::Array(a) => a.iter().flat_map(stamps).collect(),
        _ => Vec::new(),
    }
}

#[tokio::test]
async fn an_approved_plan_reaches_its_robot_in_order_and_finishes() {
    for w in worlds().await {
        let admin = Client::login(&w.app, "admin", PASSWORD).await;
        let carol = Client::login(&w.app, "carol", PASSWORD).await;
        let (robot, token) = register_robot(&admin, "r1").await;
        let a = analyse(&carol, "doorway-blocked-by-chair").await;
        let plan = a["plan"]["id"].as_str().expect("plan").to_owned();
        assert_eq!(a["plan"]["status"], "draft");
        assert!(
            !a["plan"]["guidance"]
                .as_array()
                .expect("guidance")
                .is_empty()
        );
        assert!(
            !a["report"]["iterations"]
                .as_array()
                .expect("its")
                .is_empty()
        );
        // Nothing reaches the robot before approval.
        let r = robot_call(&w.app, &token, "/api/v1/robot/lease", None).await;
        assert_eq!(r.status, StatusCode::NO_CONTENT, "{}", w.name);
        // Approved later than assessed: the commands carry the assessment's time.
        tokio::time::sleep(std::time::Duration::from_millis(30)).await;
        let assessed_s = a["created_ms"].as_f64().expect("created_ms") / 1000.0;

        let r = carol
            .post(
                &format!("/api/v1/plans/{plan}/approve"),
                json!({ "robot_id": robot, "comment": "go ahead" }),
            )
            .await;
        assert_eq!(r.status, StatusCode::OK, "{}", r.json);
        assert_eq!(r.json["status"], "queued");
        assert_eq!(r.json["decided_by"], "user:carol");
        assert_eq!(r.json["comment"], "go ahead");
        let n = r.json["commands"].as_array().expect("commands").len();
        assert!(n >= 2, "{}", r.json);

        // A second approval is refused and says why; nothing is queued twice.
        let again = admin
            .post(
                &format!("/api/v1/plans/{plan}/approve"),
                json!({ "robot_id": robot }),
            )
            .await;
        assert_eq!(again.status, StatusCode::CONFLICT);
        let msg = again.json["error"].as_str().expect("text");
        assert!(
            msg.contains("already approved") && msg.contains("user:carol"),
            "{msg}"
        );
        assert_eq!(
            w.store
                .queue()
                .plan_status(&plan)
                .await
                .expect("status")
                .len(),
            n
        );

        let mut stamped = 0;
        for seq in 0..n {
            let l = robot_call(&w.app, &token, "/api/v1/robot/lease", None).await;
            assert_eq!(l.status, StatusCode::OK);
            assert_eq!(l.json["command"]["seq"], seq as u64);
            for stamp in stamps(&l.json["command"]) {
                assert_eq!(stamp, assessed_s, "{}", l.json);
                stamped += 1;
            }
            assert_eq!(l.json["plan_id"], plan.as_str());
            let status = carol.get(&format!("/api/v1/plans/{plan}")).await.json;
            assert_eq!(status["status"], "in_progress");
            assert_eq!(status["commands"][seq]["status"], "leased");
            let id = l.json["id"].as_i64().expect("id");
            let ack = robot_call(
                &w.app,
                &token,
                &format!("/api/v1/robot/commands/{id}/ack"),
                Some(json!({ "lease_token": l.json["lease_token"], "outcome": "succeeded" })),
            )
            .await;
            assert_eq!(ack.status, StatusCode::OK);
        }
        assert!(stamped > 0, "the plan's paths and zones carry headers");
        let done = carol.get(&format!("/api/v1/plans/{plan}")).await.json;
        assert_eq!(done["status"], "done", "{done}");
        let log = actions(&w.store.audit_log().await.expect("audit"));
        for a in ["login", "analyze", "approve", "lease", "ack"] {
            assert!(log.contains(&a.to_string()), "{a} missing from {log:?}");
        }
        // The audit endpoint shows the same, newest first.
        let page = carol.get("/api/v1/audit?limit=3").await.json;
        assert_eq!(page.as_array().expect("page").len(), 3);
        assert_eq!(page[0]["action"], "ack");
    }
}

/// Leases and acknowledges every command queued for the robot, in order;
/// the kinds of command it was given.
async fn run_queue(app: &axum::Router, token: &str) -> Vec<String> {
    let mut kinds = Vec::new();
    loop {
        let l = robot_call(app, token, "/api/v1/robot/lease", None).await;
        if l.status != StatusCode::OK {
            return kinds;
        }
        kinds.push(
            l.json["command"]["kind"]["type"]
                .as_str()
                .unwrap_or("")
                .to_owned(),
        );
        let id = l.json["id"].as_i64().expect("id");
        robot_call(
            app,
            token,
            &format!("/api/v1/robot/commands/{id}/ack"),
            Some(json!({ "lease_token": l.json["lease_token"], "outcome": "succeeded" })),
        )
        .await;
    }
}

#[tokio::test]
async fn the_caregiver_chooses_which_checks_go_to_the_robot() {
    for w in worlds().await {
        let carol = Client::login(&w.app, "carol", PASSWORD).await;
        let admin = Client::login(&w.app, "admin", PASSWORD).await;
        let (robot, token) = register_robot(&admin, "r1").await;
        // A person on the floor: the plan calls a person into the room.
        let a = analyse(&carol, "person-lying-on-floor").await;
        let plan = a["plan"]["id"].as_str().expect("plan").to_owned();
        let checks: Vec<String> = a["plan"]["plan"]["actions"]
            .as_array()
            .expect("actions")
            .iter()
            .filter(|x| x["kind"] == "request_human")
            .map(|x| x["id"].as_str().expect("id").to_owned())
            .collect();
        assert!(!checks.is_empty(), "{}", a["plan"]);
        // A name that is not one of the plan's checks is refused, and
        // nothing is approved or queued.
        let bad = carol
            .post(
                &format!("/api/v1/plans/{plan}/approve"),
                json!({ "robot_id": robot, "checks": ["risk-9/nothing"] }),
            )
            .await;
        assert_eq!(bad.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", bad.json);
        assert!(
            bad.json["error"]
                .as_str()
                .is_some_and(|e| e.contains("risk-9/nothing")),
            "{}",
            bad.json
        );
        assert!(
            w.store
                .queue()
                .plan_status(&plan)
                .await
                .expect("status")
                .is_empty()
        );
        // No check ticked: the caregiver takes them on; the rest is queued.
        let r = carol
            .post(
                &format!("/api/v1/plans/{plan}/approve"),
                json!({ "robot_id": robot, "checks": [] }),
            )
            .await;
        assert_eq!(r.status, StatusCode::OK, "{}", r.json);
        let n = r.json["commands"].as_array().expect("commands").len();
        let kinds = run_queue(&w.app, &token).await;
        assert_eq!(kinds.len(), n);
        assert!(
            !kinds.is_empty() && kinds.iter().all(|k| k != "request_human" && !k.is_empty()),
            "{kinds:?}"
        );
        // The audit says which checks stayed with the caregiver.
        let approval = w
            .store
            .audit_log()
            .await
            .expect("audit")
            .into_iter()
            .find(|e| e.action == "approve")
            .expect("approval");
        for c in &checks {
            assert!(approval.detail.contains(c.as_str()), "{}", approval.detail);
        }

        // Approved without naming checks, every check goes to the robot.
        let b = analyse(&carol, "person-lying-on-floor").await;
        let plan = b["plan"]["id"].as_str().expect("plan").to_owned();
        let r = approve(&carol, &plan, robot).await;
        assert_eq!(r.status, StatusCode::OK, "{}", r.json);
        let seen = run_queue(&w.app, &token).await;
        assert!(seen.iter().any(|k| k == "request_human"), "{seen:?}");
    }
}

#[tokio::test]
async fn roles_decide_who_may_approve_and_register() {
    for w in worlds().await {
        let admin = Client::login(&w.app, "admin", PASSWORD).await;
        let ivan = Client::login(&w.app, "ivan", PASSWORD).await;
        let carol = Client::login(&w.app, "carol", PASSWORD).await;
        let (robot, _) = register_robot(&admin, "r1").await;
        let a = analyse(&carol, "doorway-blocked-by-chair").await;
        let plan = a["plan"]["id"].as_str().expect("plan").to_owned();
        let before = w.store.row_counts().await.expect("counts");
        let r = ivan
            .post(
                &format!("/api/v1/plans/{plan}/approve"),
                json!({ "robot_id": robot }),
            )
            .await;
        assert_eq!(r.status, StatusCode::FORBIDDEN, "{}", w.name);
        assert_eq!(
            r.json["error"],
            "approving a plan needs the caregiver role, which ivan does not have"
        );
        let r = carol.post("/api/v1/robots", json!({ "name": "r2" })).await;
        assert_eq!(r.status, StatusCode::FORBIDDEN);
        let r = carol
            .post(
                "/api/v1/users",
                json!({ "username": "eve", "password": PASSWORD, "roles": ["admin"] }),
            )
            .await;
        assert_eq!(r.status, StatusCode::FORBIDDEN);
        assert_eq!(w.store.row_counts().await.expect("counts"), before);
        assert_eq!(
            carol.get(&format!("/api/v1/plans/{plan}")).await.json["status"],
            "draft"
        );
        // An admin creates a caregiver, who can sign in.
        let r = ivan
            .post(
                "/api/v1/users",
                json!({ "username": "dana", "password": PASSWORD, "roles": ["caregiver"] }),
            )
            .await;
        assert_eq!(r.status, StatusCode::CREATED, "{}", r.json);
        Client::login(&w.app, "dana", PASSWORD).await;
        // Any signed-in user may stop a robot, even without the caregiver role.
        let r = ivan
            .post(&format!("/api/v1/robots/{robot}/stop"), json!({}))
            .await;
        assert_eq!(r.status, StatusCode::OK);
    }
}

#[tokio::test]
async fn a_rejected_plan_never_reaches_the_robot() {
    for w in worlds().await {
        let admin = Client::login(&w.app, "admin", PASSWORD).await;
        let (robot, token) = register_robot(&admin, "r1").await;
        let a = analyse(&admin, "doorway-blocked-by-chair").await;
        let plan = a["plan"]["id"].as_str().expect("plan").to_owned();
        let r = admin
            .post(
                &format!("/api/v1/plans/{plan}/reject"),
                json!({ "comment": "  " }),
            )
            .await;
        assert_eq!(
            r.status,
            StatusCode::UNPROCESSABLE_ENTITY,
            "a reason is required"
        );
        let r = admin
            .post(
                &format!("/api/v1/plans/{plan}/reject"),
                json!({ "comment": "that chair stays" }),
            )
            .await;
        assert_eq!(r.status, StatusCode::OK, "{}", r.json);
        assert_eq!(r.json["status"], "rejected");
        let r = admin
            .post(
                &format!("/api/v1/plans/{plan}/approve"),
                json!({ "robot_id": robot }),
            )
            .await;
        assert_eq!(r.status, StatusCode::CONFLICT, "{}", w.name);
        assert!(r.json["error"].as_str().expect("text").contains("rejected"));
        let r = robot_call(&w.app, &token, "/api/v1/robot/lease", None).await;
        assert_eq!(r.status, StatusCode::NO_CONTENT);
        assert!(
            w.store
                .queue()
                .plan_status(&plan)
                .await
                .expect("status")
                .is_empty()
        );
        assert!(actions(&w.store.audit_log().await.expect("audit")).contains(&"reject".into()));
    }
}

#[tokio::test]
async fn a_rerun_with_a_new_profile_version_keeps_the_old_result() {
    for w in worlds().await {
        let carol = Client::login(&w.app, "carol", PASSWORD).await;
        let admin = Client::login(&w.app, "admin", PASSWORD).await;
        let (robot, _) = register_robot(&admin, "r1").await;
        let profiles = carol.get("/api/v1/profiles").await.json;
        let default = profiles
            .as_array()
            .expect("list")
            .iter()
            .find(|p| p["kind"] == "person" && p["name"] == "default")
            .expect("default preset seeded")
            .clone();
        assert_eq!(default["version"], 1);
        let first = analyse(&carol, "doorway-blocked-by-chair").await;
        assert_eq!(first["profile_version_id"], default["version_id"]);

        let mut body = default["body"].clone();
        body["thresholds"]["passage_width_m"] = json!(1.2);
        let pid = default["profile_id"].as_i64().expect("id");
        let v2 = carol
            .put(&format!("/api/v1/profiles/{pid}"), json!({ "body": body }))
            .await;
        assert_eq!(v2.status, StatusCode::OK, "{}", v2.json);
        assert_eq!(v2.json["version"], 2);
        // An invalid body is refused with the field named, and no version is made.
        let mut bad = default["body"].clone();
        bad["thresholds"]["passage_width_m"] = json!(-1.0);
        let r = carol
            .put(&format!("/api/v1/profiles/{pid}"), json!({ "body": bad }))
            .await;
        assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY);
        assert!(
            r.json["error"]
                .as_str()
                .expect("text")
                .contains("passage_width_m"),
            "{}",
            r.json
        );

        let id = first["id"].as_i64().expect("id");
        let second = carol
            .post(&format!("/api/v1/analyses/{id}/rerun"), json!({}))
            .await;
        assert_eq!(
            second.status,
            StatusCode::CREATED,
            "{} {}",
            w.name,
            second.json
        );
        let second = second.json;
        assert_eq!(second["parent_id"], id);
        assert_eq!(second["profile_version_id"], v2.json["version_id"]);
        assert_eq!(
            second["report"]["profile"]["thresholds"]["passage_width_m"],
            1.2
        );
        // The old analysis is unchanged, with its own profile version and result.
        let old = carol.get(&format!("/api/v1/analyses/{id}")).await.json;
        assert_eq!(old["profile_version_id"], default["version_id"]);
        assert_eq!(old["report"], first["report"]);
        assert_eq!(old["plan"]["status"], "superseded");
        assert_eq!(old["plan"]["superseded_by"], second["plan"]["id"]);
        let old_plan = old["plan"]["id"].as_str().expect("id");
        let r = carol
            .post(
                &format!("/api/v1/plans/{old_plan}/approve"),
                json!({ "robot_id": robot }),
            )
            .await;
        assert_eq!(r.status, StatusCode::CONFLICT);
        let msg = r.json["error"].as_str().expect("text");
        assert!(msg.contains("superseded"), "{msg}");
        // Version 1 is still there as it was.
        let v1 = carol
            .get(&format!(
                "/api/v1/profile-versions/{}",
                default["version_id"]
            ))
            .await
            .json;
        assert_eq!(v1["body"], default["body"]);
        let history = carol.get(&format!("/api/v1/profiles/{pid}")).await.json;
        assert_eq!(history.as_array().expect("versions").len(), 2);
    }
}

#[tokio::test]
async fn a_plan_for_another_robot_profile_is_refused() {
    for w in worlds().await {
        let admin = Client::login(&w.app, "admin", PASSWORD).await;
        let profiles = admin.get("/api/v1/profiles").await.json;
        let base = profiles
            .as_array()
            .expect("list")
            .iter()
            .find(|p| p["kind"] == "robot" && p["name"] == "base")
            .expect("base preset")["profile_id"]
            .clone();
        let r = admin
            .post(
                "/api/v1/robots",
                json!({ "name": "armless", "profile_id": base }),
            )
            .await;
        assert_eq!(r.status, StatusCode::CREATED);
        let robot = r.json["id"].clone();
        // Planned for the default "assistant" robot, which can lift.
        let a = analyse(&admin, "doorway-blocked-by-chair").await;
        let plan = a["plan"]["id"].as_str().expect("plan").to_owned();
        let r = admin
            .post(
                &format!("/api/v1/plans/{plan}/approve"),
                json!({ "robot_id": robot }),
            )
            .await;
        assert_eq!(r.status, StatusCode::CONFLICT, "{}", w.name);
        assert!(
            r.json["error"]
                .as_str()
                .expect("text")
                .contains("robot profile")
        );
        assert_eq!(
            admin.get(&format!("/api/v1/plans/{plan}")).await.json["status"],
            "draft",
            "a refused approval leaves the plan a draft"
        );
    }
}

#[tokio::test]
async fn emergency_stop_cancels_the_running_command_and_alerts() {
    for w in worlds().await {
        let admin = Client::login(&w.app, "admin", PASSWORD).await;
        let (robot, token) = register_robot(&admin, "r1").await;
        let a = analyse(&admin, "doorway-blocked-by-chair").await;
        let plan = a["plan"]["id"].as_str().expect("plan").to_owned();
        admin
            .post(
                &format!("/api/v1/plans/{plan}/approve"),
                json!({ "robot_id": robot }),
            )
            .await;
        let l = robot_call(&w.app, &token, "/api/v1/robot/lease", None).await;
        assert_eq!(l.status, StatusCode::OK);
        let id = l.json["id"].as_i64().expect("id");

        let r = admin
            .post(&format!("/api/v1/robots/{robot}/stop"), json!({}))
            .await;
        assert_eq!(r.status, StatusCode::OK, "{}", w.name);
        // The robot's next heartbeat tells it to stop, and why.
        let hb = robot_call(
            &w.app,
            &token,
            &format!("/api/v1/robot/commands/{id}/heartbeat"),
            Some(json!({ "lease_token": l.json["lease_token"] })),
        )
        .await;
        assert_eq!(hb.status, StatusCode::CONFLICT);
        let msg = hb.json["error"].as_str().expect("text");
        assert!(
            msg.contains("cancelled") && msg.contains("emergency stop by user:admin"),
            "{msg}"
        );
        // No lease while stopped.
        let r = robot_call(&w.app, &token, "/api/v1/robot/lease", None).await;
        assert_eq!(r.status, StatusCode::LOCKED, "{}", r.json);
        let robots = admin.get("/api/v1/robots").await.json;
        assert!(robots[0]["stopped_ms"].is_i64());
        assert_eq!(
            admin.get(&format!("/api/v1/plans/{plan}")).await.json["status"],
            "cancelled"
        );
        let alerts = admin.get("/api/v1/alerts?state=open").await.json;
        assert!(
            alerts
                .as_array()
                .expect("alerts")
                .iter()
                .any(|a| a["subject"] == format!("robot:{robot}")),
            "{alerts}"
        );
        // Resumed: leases answer again, and nothing cancelled comes back.
        let r = admin
            .post(&format!("/api/v1/robots/{robot}/resume"), json!({}))
            .await;
        assert_eq!(r.status, StatusCode::OK);
        let r = robot_call(&w.app, &token, "/api/v1/robot/lease", None).await;
        assert_eq!(r.status, StatusCode::NO_CONTENT);
        let log = actions(&w.store.audit_log().await.expect("audit"));
        assert!(log.contains(&"emergency_stop".into()) && log.contains(&"resume".into()));
    }
}

#[tokio::test]
async fn cancel_stops_a_queued_plan() {
    for w in worlds().await {
        let admin = Client::login(&w.app, "admin", PASSWORD).await;
        let (robot, token) = register_robot(&admin, "r1").await;
        let a = analyse(&admin, "doorway-blocked-by-chair").await;
        let plan = a["plan"]["id"].as_str().expect("plan").to_owned();
        let r = admin
            .post(&format!("/api/v1/plans/{plan}/cancel"), json!({}))
            .await;
        assert_eq!(
            r.status,
            StatusCode::CONFLICT,
            "a draft is rejected, not cancelled"
        );
        admin
            .post(
                &format!("/api/v1/plans/{plan}/approve"),
                json!({ "robot_id": robot }),
            )
            .await;
        let r = admin
            .post(&format!("/api/v1/plans/{plan}/cancel"), json!({}))
            .await;
        assert_eq!(r.status, StatusCode::OK, "{}", w.name);
        assert!(
            r.json["commands"]
                .as_array()
                .expect("commands")
                .iter()
                .all(|c| c["status"] == "cancelled")
        );
        let r = robot_call(&w.app, &token, "/api/v1/robot/lease", None).await;
        assert_eq!(r.status, StatusCode::NO_CONTENT);
    }
}

#[tokio::test]
async fn high_risks_raise_one_alert_per_hazard_family_that_can_be_acknowledged() {
    for w in worlds().await {
        let carol = Client::login(&w.app, "carol", PASSWORD).await;
        let a = analyse(&carol, "person-lying-on-floor").await;
        let high: Vec<&Value> = a["report"]["risks"]["risks"]
            .as_array()
            .expect("risks")
            .iter()
            .filter(|r| r["level"] == "high")
            .collect();
        assert!(!high.is_empty(), "{}", w.name);
        let alerts = carol.get("/api/v1/alerts?state=open").await.json;
        let alerts = alerts.as_array().expect("alerts").clone();
        for r in &high {
            let id = r["id"].as_str().expect("id");
            assert!(
                alerts
                    .iter()
                    .any(|a| a["message"].as_str().expect("text").contains(id)),
                "no alert for {id}"
            );
        }
        let families: std::collections::BTreeSet<&str> = alerts
            .iter()
            .map(|a| a["family"].as_str().expect("family"))
            .collect();
        assert_eq!(
            families.len(),
            alerts.len(),
            "one alert per family: {alerts:?}"
        );
        let first = alerts[0]["id"].as_i64().expect("id");
        let r = carol
            .post(&format!("/api/v1/alerts/{first}/acknowledge"), json!({}))
            .await;
        assert_eq!(r.status, StatusCode::OK);
        let open = carol.get("/api/v1/alerts?state=open").await.json;
        assert_eq!(open.as_array().expect("alerts").len(), alerts.len() - 1);
        let active = carol.get("/api/v1/alerts?active=true").await.json;
        assert_eq!(active.as_array().expect("alerts").len(), alerts.len());
        let r = carol
            .post("/api/v1/alerts/999999/acknowledge", json!({}))
            .await;
        assert_eq!(r.status, StatusCode::NOT_FOUND);
    }
}

/// Every endpoint that takes a body, for the bad-input table.
const BODY_ENDPOINTS: &[(&str, &str)] = &[
    ("POST", "/api/v1/auth/login"),
    ("POST", "/api/v1/users"),
    ("POST", "/api/v1/profiles"),
    ("PUT", "/api/v1/profiles/1"),
    ("POST", "/api/v1/analyses"),
    ("POST", "/api/v1/analyses/trial"),
    ("POST", "/api/v1/analyses/1/rerun"),
    ("POST", "/api/v1/plans/plan-1/approve"),
    ("POST", "/api/v1/plans/plan-1/reject"),
    ("POST", "/api/v1/robots"),
];

#[tokio::test]
async fn bad_input_gets_a_clear_4xx_and_changes_nothing() {
    for w in worlds().await {
        let admin = Client::login(&w.app, "admin", PASSWORD).await;
        let (_, token) = register_robot(&admin, "r1").await;
        analyse(&admin, "doorway-blocked-by-chair").await;
        let before = w.store.row_counts().await.expect("counts");
        let huge = vec![b' '; mars_server::http::routes::MAX_BODY_BYTES + 1];
        for (method, uri) in BODY_ENDPOINTS {
            let cases: [(&str, Option<&str>, Vec<u8>, StatusCode); 4] = [
                (
                    "wrong type",
                    Some("text/plain"),
                    b"{}".to_vec(),
                    StatusCode::UNSUPPORTED_MEDIA_TYPE,
                ),
                (
                    "no type",
                    None,
                    b"{}".to_vec(),
                    StatusCode::UNSUPPORTED_MEDIA_TYPE,
                ),
                (
                    "malformed",
                    Some("application/json"),
                    b"{,}".to_vec(),
                    StatusCode::BAD_REQUEST,
                ),
                (
                    "oversized",
                    Some("application/json"),
                    huge.clone(),
                    StatusCode::PAYLOAD_TOO_LARGE,
                ),
            ];
            for (what, ct, body, want) in cases {
                let r = admin.raw(method, uri, ct, body, true).await;
                assert_eq!(
                    r.status, want,
                    "{} {method} {uri} {what}: {}",
                    w.name, r.json
                );
                assert!(
                    r.json["error"].as_str().is_some_and(|e| !e.is_empty()),
                    "{method} {uri} {what}: no error message"
                );
            }
            // Well-formed JSON of the wrong shape: 422 naming the problem.
            let r = admin
                .raw(
                    method,
                    uri,
                    Some("application/json"),
                    b"{\"bogus\": 1}".to_vec(),
                    true,
                )
                .await;
            assert_eq!(
                r.status,
                StatusCode::UNPROCESSABLE_ENTITY,
                "{method} {uri}: {}",
                r.json
            );
            assert!(
                r.json["error"].as_str().expect("text").contains("bogus"),
                "{}",
                r.json
            );
        }
        // A robot name that is taken: 409.
        let r = admin.post("/api/v1/robots", json!({ "name": "r1" })).await;
        assert_eq!(r.status, StatusCode::CONFLICT, "{}", r.json);
        assert!(
            r.json["error"]
                .as_str()
                .expect("text")
                .contains("exists already")
        );
        // Unknown ids: 404; ids that are not numbers: 400.
        for (method, uri, body) in [
            ("GET", "/api/v1/analyses/999999", None),
            ("GET", "/api/v1/plans/plan-999999", None),
            ("GET", "/api/v1/profiles/999999", None),
            ("GET", "/api/v1/profile-versions/999999", None),
            ("GET", "/api/v1/photos/0000", None),
            (
                "PUT",
                "/api/v1/profiles/999999",
                Some(json!({ "body": {} })),
            ),
            ("POST", "/api/v1/analyses/999999/rerun", Some(json!({}))),
            (
                "POST",
                "/api/v1/plans/plan-999999/approve",
                Some(json!({ "robot_id": 1 })),
            ),
            (
                "POST",
                "/api/v1/plans/plan-999999/reject",
                Some(json!({ "comment": "no" })),
            ),
            ("POST", "/api/v1/plans/plan-999999/cancel", None),
            ("POST", "/api/v1/robots/999999/stop", None),
            ("POST", "/api/v1/robots/999999/resume", None),
            ("POST", "/api/v1/alerts/999999/acknowledge", None),
            (
                "POST",
                "/api/v1/plans/plan-1/approve",
                Some(json!({ "robot_id": 999999 })),
            ),
            ("POST", "/api/v1/analyses", Some(json!({ "photo": "ab12" }))),
            (
                "POST",
                "/api/v1/analyses",
                Some(json!({ "scene": fixture("clear-room"), "profile_id": 999999 })),
            ),
            ("GET", "/api/v1/no-such-thing", None),
        ] {
            let body = body.unwrap_or(json!({}));
            let r = admin
                .raw(
                    method,
                    uri,
                    Some("application/json"),
                    body.to_string().into_bytes(),
                    true,
                )
                .await;
            assert_eq!(
                r.status,
                StatusCode::NOT_FOUND,
                "{} {method} {uri}: {}",
                w.name,
                r.json
            );
            assert!(r.json["error"].is_string());
        }
        for uri in [
            "/api/v1/analyses/abc",
            "/api/v1/profiles/1.5",
            "/api/v1/alerts?state=maybe",
        ] {
            let r = admin.get(uri).await;
            assert_eq!(r.status, StatusCode::BAD_REQUEST, "{uri}: {}", r.json);
            assert!(r.json["error"].is_string());
        }
        // Content that parses but is wrong: 422 with the reason.
        for body in [
            json!({}),
            json!({ "photo": "x", "scene": fixture("clear-room") }),
            json!({ "scene": { "objects": "many" } }),
            json!({ "scene": fixture("clear-room"), "profile_id": 6 }),
        ] {
            let r = admin.post("/api/v1/analyses", body.clone()).await;
            assert_eq!(
                r.status,
                StatusCode::UNPROCESSABLE_ENTITY,
                "{body}: {}",
                r.json
            );
        }
        let r = admin
            .post(
                "/api/v1/users",
                json!({ "username": "x", "password": "short", "roles": ["caregiver"] }),
            )
            .await;
        assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY);
        assert!(
            r.json["error"]
                .as_str()
                .expect("text")
                .contains("10 characters")
        );
        // The robot API too.
        let r = robot_call(&w.app, &token, "/api/v1/robot/lease?wait_s=soon", None).await;
        assert_eq!(r.status, StatusCode::BAD_REQUEST);
        let r = robot_call(
            &w.app,
            &token,
            "/api/v1/robot/commands/999999/ack",
            Some(json!({ "lease_token": "x", "outcome": "succeeded" })),
        )
        .await;
        assert_eq!(r.status, StatusCode::NOT_FOUND);
        assert_eq!(
            w.store.row_counts().await.expect("counts"),
            before,
            "{}: a refused request changed the database",
            w.name
        );
    }
}

pub(crate) fn png(w: u32, h: u32) -> Vec<u8> {
    let img = image::RgbImage::from_fn(w, h, |x, y| {
        image::Rgb([(x % 256) as u8, (y % 256) as u8, 90])
    });
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png)
        .expect("png");
    out.into_inner()
}

#[tokio::test]
async fn photos_are_stored_once_by_content_hash_and_bad_images_are_refused() {
    for w in worlds().await {
        let carol = Client::login(&w.app, "carol", PASSWORD).await;
        let bytes = png(64, 48);
        let up = carol
            .raw(
                "POST",
                "/api/v1/photos",
                Some("image/png"),
                bytes.clone(),
                true,
            )
            .await;
        assert_eq!(up.status, StatusCode::CREATED, "{} {}", w.name, up.json);
        assert_eq!(up.json["width_px"], 64);
        let hash = up.json["hash"].as_str().expect("hash").to_owned();
        assert_eq!(hash, mars_storage::photos::content_hash(&bytes));
        let again = carol
            .raw(
                "POST",
                "/api/v1/photos",
                Some("image/png"),
                bytes.clone(),
                true,
            )
            .await;
        assert_eq!(again.json["hash"], hash.as_str());
        let (n,): (i64,) = sqlx::query_as("SELECT COUNT(*) FROM photos")
            .fetch_one(w.store.pool())
            .await
            .expect("count");
        assert_eq!(n, 1, "the same photo is stored once");
        let got = carol
            .raw(
                "GET",
                &format!("/api/v1/photos/{hash}"),
                None,
                Vec::new(),
                false,
            )
            .await;
        assert_eq!(got.status, StatusCode::OK);
        assert_eq!(got.headers[header::CONTENT_TYPE], "image/png");

        let before = w.store.row_counts().await.expect("counts");
        let mut truncated = png(64, 48);
        truncated.truncate(truncated.len() / 2);
        let gif = b"GIF89a\x01\x00\x01\x00\x00\x00\x00;".to_vec();
        let huge = vec![0u8; mars_perception::image_input::MAX_BYTES + 2048];
        let cases: Vec<(&str, &str, Vec<u8>, StatusCode)> = vec![
            (
                "empty",
                "image/png",
                Vec::new(),
                StatusCode::UNPROCESSABLE_ENTITY,
            ),
            (
                "truncated",
                "image/png",
                truncated,
                StatusCode::UNPROCESSABLE_ENTITY,
            ),
            (
                "gif",
                "image/png",
                gif.clone(),
                StatusCode::UNSUPPORTED_MEDIA_TYPE,
            ),
            (
                "gif declared",
                "image/gif",
                gif,
                StatusCode::UNSUPPORTED_MEDIA_TYPE,
            ),
            (
                "text",
                "text/plain",
                b"hello".to_vec(),
                StatusCode::UNSUPPORTED_MEDIA_TYPE,
            ),
            (
                "over 32 MiB",
                "image/png",
                huge,
                StatusCode::PAYLOAD_TOO_LARGE,
            ),
        ];
        for (what, ct, body, want) in cases {
            let r = carol
                .raw("POST", "/api/v1/photos", Some(ct), body, true)
                .await;
            assert_eq!(r.status, want, "{what}: {}", r.json);
            assert!(r.json["error"].is_string(), "{what}");
        }
        assert_eq!(w.store.row_counts().await.expect("counts"), before);

        // A photo is what its bytes are: a PNG sent as image/jpeg (a WebP
        // saved as .png, a phone's wrong type) is stored as a PNG, and the
        // answer says that the declared type was wrong.
        let odd = png(10, 6);
        for declared in ["image/jpeg", "image/webp", "application/octet-stream"] {
            let r = carol
                .raw("POST", "/api/v1/photos", Some(declared), odd.clone(), true)
                .await;
            assert_eq!(r.status, StatusCode::CREATED, "{declared}: {}", r.json);
            assert_eq!(r.json["content_type"], "image/png");
            assert_eq!(r.json["width_px"], 10);
            match declared {
                "application/octet-stream" => assert!(r.json.get("note").is_none()),
                _ => assert_eq!(
                    r.json["note"],
                    format!(
                        "sent as {declared}, but the file is image/png: MARS read it by its content"
                    )
                ),
            }
        }
    }
}

/// The analysis service with the models loaded, when they are there;
/// `None` (with the reason printed) when not, which `MARS_REQUIRE_MODELS=1`
/// makes a failure.
pub(crate) fn shared_perception() -> Option<std::sync::Arc<mars_server::analyzer::Analyzer>> {
    let dir = common::models_dir();
    match mars_perception::Perception::load(&dir) {
        Ok(p) => Some(std::sync::Arc::new(
            mars_server::analyzer::Analyzer::with_perception(
                mars_server::analyzer::PerceptionSettings {
                    models: dir,
                    ..Default::default()
                },
                p,
                None,
            ),
        )),
        Err(e) => {
            crate::skip::skip_unless_required(
                "MARS_REQUIRE_MODELS",
                &format!("no models in {} ({e})", dir.display()),
            );
            None
        }
    }
}

/// Per backend, a router with perception and a signed-in caregiver.
async fn perception_worlds(
    shared: &std::sync::Arc<mars_server::analyzer::Analyzer>,
) -> Vec<(String, Store, Client)> {
    let mut out = Vec::new();
    for (name, store) in common::stores().await {
        store
            .users()
            .create_user("carol", PASSWORD, &[Role::Caregiver], &Actor::from("test"))
            .await
            .expect("carol");
        let state = AppState::with_analyzer(store.clone(), Settings::default(), shared.clone());
        let app = router(state);
        let carol = Client::login(&app, "carol", PASSWORD).await;
        out.push((name, store, carol));
    }
    out
}

#[tokio::test]
async fn a_photo_runs_through_perception_into_a_stored_analysis() {
    let photo = std::path::Path::new("/usr/share/darknet/data/person.jpg");
    let Some(shared) = shared_perception() else {
        return;
    };
    if !photo.exists() {
        crate::skip::skip_unless_required(
            "MARS_REQUIRE_MODELS",
            &format!("no {}", photo.display()),
        );
        return;
    }
    for (name, _store, carol) in perception_worlds(&shared).await {
        let bytes = std::fs::read(photo).expect("photo");
        let up = carol
            .raw("POST", "/api/v1/photos", Some("image/jpeg"), bytes, true)
            .await;
        assert_eq!(up.status, StatusCode::CREATED);
        let a = carol
            .post("/api/v1/analyses", json!({ "photo": up.json["hash"] }))
            .await;
        assert_eq!(a.status, StatusCode::CREATED, "{name}: {}", a.json);
        let labels: Vec<&str> = a.json["report"]["scene"]["objects"]
            .as_array()
            .expect("objects")
            .iter()
            .filter_map(|o| o["label"].as_str())
            .collect();
        assert!(labels.contains(&"person"), "{labels:?}");
        assert_eq!(a.json["photo_hash"], up.json["hash"]);
        let listed = carol.get("/api/v1/analyses").await.json;
        assert_eq!(listed[0]["photo_hash"], up.json["hash"]);
    }
}

#[tokio::test]
async fn without_models_a_photo_analysis_says_what_to_run() {
    for w in worlds().await {
        let carol = Client::login(&w.app, "carol", PASSWORD).await;
        let up = carol
            .raw(
                "POST",
                "/api/v1/photos",
                Some("image/png"),
                png(32, 32),
                true,
            )
            .await;
        let before = w.store.row_counts().await.expect("counts");
        let r = carol
            .post("/api/v1/analyses", json!({ "photo": up.json["hash"] }))
            .await;
        assert_eq!(r.status, StatusCode::SERVICE_UNAVAILABLE, "{}", w.name);
        assert!(
            r.json["error"]
                .as_str()
                .expect("text")
                .contains("setup-models")
        );
        assert_eq!(w.store.row_counts().await.expect("counts"), before);
    }
}

#[tokio::test]
async fn the_openapi_document_covers_every_route_with_real_examples() {
    let worlds = worlds().await;
    let w = &worlds[0];
    let anon = Client::anonymous(&w.app);
    let doc = anon.get("/api/v1/openapi.json").await;
    assert_eq!(doc.status, StatusCode::OK);
    let paths = doc.json["paths"].as_object().expect("paths");
    assert!(paths.len() >= 20, "{}", paths.len());
    for (path, ops) in paths {
        let uri = path
            .replace("{id}", "1")
            .replace("{hash}", "00")
            .replace("{fact}", "1");
        for (method, op) in ops.as_object().expect("ops") {
            assert!(op["summary"].is_string(), "{method} {path}");
            // Routed: an unauthenticated call is refused for auth or input,
            // never "no such endpoint" (404 from the fallback) or 405.
            let r = anon
                .raw(
                    &method.to_uppercase(),
                    &uri,
                    Some("application/json"),
                    b"{}".to_vec(),
                    false,
                )
                .await;
            assert_ne!(r.status, StatusCode::METHOD_NOT_ALLOWED, "{method} {path}");
            let fallback = r.json["error"]
                .as_str()
                .is_some_and(|e| e.starts_with("no such endpoint"));
            assert!(!fallback, "{method} {path} is documented but not routed");
        }
    }
    let examples = doc.json["components"]["schemas"]["Command"]["examples"]
        .as_array()
        .expect("examples");
    assert!(examples.len() >= 3);
    let kinds: Vec<&str> = examples
        .iter()
        .map(|e| {
            let c: mars_core::command::Command =
                serde_json::from_value(e.clone()).expect("an example is a real command");
            assert_eq!(c.protocol, mars_core::command::PROTOCOL_VERSION);
            e["kind"]["type"].as_str().expect("type")
        })
        .collect();
    for k in ["navigate", "manipulate", "speak"] {
        assert!(kinds.contains(&k), "{kinds:?}");
    }
    let nav = examples
        .iter()
        .find(|e| e["kind"]["type"] == "navigate")
        .expect("navigate");
    assert_eq!(nav["kind"]["path"]["header"]["frame_id"], "mars_floor");
    // The corrections and room facts documented are real ones.
    let example = |name: &str| {
        let s = &doc.json["components"]["schemas"][name];
        if s["examples"].is_array() {
            s["examples"][0].clone()
        } else {
            s["example"].clone()
        }
    };
    let ex = &example("CorrectionsRequest");
    let req: mars_wire::CorrectionsRequest =
        serde_json::from_value(ex.clone()).expect("a real corrections request");
    assert!(req.corrections.len() >= 9, "{ex}");
    for kind in ["assisted", "child"] {
        assert!(
            ex["corrections"]
                .as_array()
                .expect("corrections")
                .iter()
                .any(|c| c["kind"] == kind),
            "{kind} is not shown: {ex}"
        );
    }
    let ex = &example("NewFactsRequest");
    let _: mars_wire::NewFactsRequest = serde_json::from_value(ex.clone()).expect("real facts");
    for p in [
        "/api/v1/analyses/{id}/corrections",
        "/api/v1/rooms",
        "/api/v1/rooms/{id}/facts",
        "/api/v1/vocabulary",
        "/api/v1/robot/state",
        "/api/v1/robot/observations",
        "/api/v1/events",
        "/api/v1/robots/{id}/out-of-service",
        "/api/v1/robots/{id}/in-service",
    ] {
        assert!(paths.contains_key(p), "{p} is not documented");
    }
    // The observation's example is a real one, and the multipart body is documented.
    let obs = &example("Observation");
    let _: mars_wire::Observation =
        serde_json::from_value(obs.clone()).expect("a real observation");
    let post = &paths["/api/v1/robot/observations"]["post"];
    assert!(
        post["requestBody"]["content"]["multipart/form-data"].is_object(),
        "{post}"
    );
    assert!(post["responses"]["429"].is_object(), "{post}");
    // The state report's example is a real report.
    let report = &example("StateReport");
    let _: mars_wire::StateReport =
        serde_json::from_value(report.clone()).expect("a real state report");
    // The lease a robot receives: its example is a real lease.
    let lease = &doc.json["components"]["schemas"]["Lease"];
    let example: mars_wire::Lease =
        serde_json::from_value(lease["examples"][0].clone()).expect("a real lease");
    assert_eq!(
        example.command.protocol,
        mars_core::command::PROTOCOL_VERSION
    );
    // Generated from the wire types: bodies and answers name their schema,
    // and every reference resolves.
    let login = &paths["/api/v1/auth/login"]["post"];
    assert_eq!(
        login["requestBody"]["content"]["application/json"]["schema"]["$ref"],
        "#/components/schemas/LoginRequest"
    );
    assert_eq!(
        login["responses"]["200"]["content"]["application/json"]["schema"]["$ref"],
        "#/components/schemas/SessionInfo"
    );
    let lease_props = lease["properties"].as_object().expect("lease properties");
    for field in [
        "id",
        "plan_id",
        "attempt",
        "lease_token",
        "lease_until_ms",
        "command",
    ] {
        assert!(lease_props.contains_key(field), "Lease lacks {field}");
    }
    let status = &doc.json["components"]["schemas"]["PlanStatus"]["enum"];
    let names: Vec<&str> = mars_wire::PlanStatus::ALL
        .iter()
        .map(|s| s.as_str())
        .collect();
    assert_eq!(status, &serde_json::json!(names));
    fn refs<'a>(v: &'a serde_json::Value, out: &mut Vec<&'a str>) {
        match v {
            serde_json::Value::Object(m) => {
                if let Some(r) = m.get("$ref").and_then(|r| r.as_str()) {
                    out.push(r);
                }
                m.values().for_each(|v| refs(v, out));
            }
            serde_json::Value::Array(a) => a.iter().for_each(|v| refs(v, out)),
            _ => {}
        }
    }
    let mut found = Vec::new();
    refs(&doc.json, &mut found);
    assert!(found.len() > 50, "{}", found.len());
    for r in found {
        let pointer = r.strip_prefix('#').expect("a local reference");
        assert!(doc.json.pointer(pointer).is_some(), "{r} does not resolve");
    }
}

/// A 16-bit depth PNG of a flat floor seen by a camera 1.0 m up, pitched 30
/// degrees down, f = 150 px per 160 px of width; and its camera matrix.
fn floor_depth(w: u32, h: u32) -> (Vec<u8>, [f64; 9]) {
    let (s, c) = 30f64.to_radians().sin_cos();
    let (fx, cx, cy) = (
        150.0 * f64::from(w) / 160.0,
        f64::from(w) / 2.0,
        f64::from(h) / 2.0,
    );
    let depth = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_fn(w, h, |_u, v| {
        let down = (f64::from(v) - cy) / fx * c + s;
        let mm = if down > 1e-3 {
            (1000.0 / down).min(10_000.0)
        } else {
            0.0
        };
        image::Luma([mm as u16])
    });
    let mut out = std::io::Cursor::new(Vec::new());
    depth
        .write_to(&mut out, image::ImageFormat::Png)
        .expect("png");
    (out.into_inner(), [fx, 0.0, cx, 0.0, fx, cy, 0.0, 0.0, 1.0])
}

#[tokio::test]
async fn a_photo_with_a_depth_map_is_measured_and_a_mismatched_one_refused() {
    let Some(shared) = shared_perception() else {
        return;
    };
    for (name, store, carol) in perception_worlds(&shared).await {
        let photo = carol
            .raw(
                "POST",
                "/api/v1/photos",
                Some("image/png"),
                png(160, 120),
                true,
            )
            .await;
        let (depth, k) = floor_depth(160, 120);
        let d = carol
            .raw("POST", "/api/v1/photos", Some("image/png"), depth, true)
            .await;
        assert_eq!(d.status, StatusCode::CREATED, "{}", d.json);
        let a = carol
            .post(
                "/api/v1/analyses",
                json!({ "photo": photo.json["hash"], "depth": { "photo": d.json["hash"], "intrinsics": k } }),
            )
            .await;
        assert_eq!(a.status, StatusCode::CREATED, "{name}: {}", a.json);
        assert_eq!(a.json["depth_hash"], d.json["hash"]);
        let floor = &a.json["report"]["scene"]["floor"];
        assert!(
            !floor.is_null(),
            "depth gives the floor: {}",
            a.json["report"]["scene"]
        );

        let before = store.row_counts().await.expect("counts");
        // A depth map of another size, without a scale: refused, nothing stored.
        let (small, k2) = floor_depth(80, 60);
        let s = carol
            .raw("POST", "/api/v1/photos", Some("image/png"), small, true)
            .await;
        let before_mismatch = store.row_counts().await.expect("counts");
        let r = carol
            .post(
                "/api/v1/analyses",
                json!({ "photo": photo.json["hash"], "depth": { "photo": s.json["hash"], "intrinsics": k2 } }),
            )
            .await;
        assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.json);
        assert!(
            r.json["error"].as_str().expect("text").contains("(80, 60)"),
            "{}",
            r.json
        );
        // A colour PNG as depth: refused.
        let r = carol
            .post(
                "/api/v1/analyses",
                json!({ "photo": photo.json["hash"], "depth": { "photo": photo.json["hash"], "intrinsics": k } }),
            )
            .await;
        assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY);
        assert!(
            r.json["error"]
                .as_str()
                .expect("text")
                .contains("16-bit greyscale"),
            "{}",
            r.json
        );
        // A camera matrix with a zero focal length: refused.
        let r = carol
            .post(
                "/api/v1/analyses",
                json!({ "photo": photo.json["hash"], "depth": { "photo": d.json["hash"], "intrinsics": [0, 0, 80, 0, 0, 60, 0, 0, 1] } }),
            )
            .await;
        assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.json);
        // Scales that once sampled forever (1e308) or until memory ran out
        // (-1e308) while holding perception: refused by name, at once.
        for scale in [1e308, -1e308, 0.0, 1000.0] {
            let r = carol
                .post(
                    "/api/v1/analyses",
                    json!({ "photo": photo.json["hash"], "depth": { "photo": s.json["hash"], "intrinsics": k2, "scale": scale } }),
                )
                .await;
            assert_eq!(
                r.status,
                StatusCode::UNPROCESSABLE_ENTITY,
                "{scale}: {}",
                r.json
            );
            assert!(
                r.json["error"]
                    .as_str()
                    .expect("text")
                    .contains("depth scale"),
                "{}",
                r.json
            );
        }
        // A matrix with an infinite focal length (JSON cannot say inf; 1e308 is as bad).
        let r = carol
            .post(
                "/api/v1/analyses",
                json!({ "photo": photo.json["hash"], "depth": { "photo": d.json["hash"], "intrinsics": [1e308, 0, 80, 0, 1e308, 60, 0, 0, 1] } }),
            )
            .await;
        assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.json);
        assert_ne!(
            before, before_mismatch,
            "the small depth upload is a photo row"
        );
        assert_eq!(store.row_counts().await.expect("counts"), before_mismatch);
    }
}

/// A photo's scene as perception leaves it: two "knives" (stair spindles),
/// a person seen at 25% and nothing else, by the detector and the fire rule.
fn spindles_scene() -> Value {
    json!({
        "image": {"width_px": 640, "height_px": 480},
        "objects": [
            {"id": "knife-1", "category": "sharp", "label": "knife", "confidence": 0.6, "box_px": [100, 50, 120, 200]},
            {"id": "knife-2", "category": "sharp", "label": "knife", "confidence": 0.5, "box_px": [140, 50, 160, 200]},
            {"id": "person-1", "category": "person", "label": "person", "confidence": 0.25, "box_px": [200, 380, 520, 470]}
        ],
        "user": {"object": "person-1"},
        "sensing": {"signals": [
            {"kind": "object_detector", "name": "yolov3-tiny (COCO-80)"},
            {"kind": "fire_colour", "name": "YCbCr fire-colour rule"}
        ]}
    })
}

fn rules(a: &Value) -> Vec<String> {
    a["report"]["risks"]["risks"]
        .as_array()
        .expect("risks")
        .iter()
        .map(|r| r["findings"][0]["rule"].as_str().unwrap_or("").to_owned())
        .collect()
}

#[tokio::test]
async fn corrections_make_a_new_version_that_is_audited_and_bad_ones_change_nothing() {
    for w in worlds().await {
        let carol = Client::login(&w.app, "carol", PASSWORD).await;
        let first = carol
            .post("/api/v1/analyses", json!({ "scene": spindles_scene() }))
            .await;
        assert_eq!(first.status, StatusCode::CREATED, "{}", first.json);
        let id = first.json["id"].as_i64().expect("id");
        // Honest before any correction: the spindles are one Sharp risk of
        // two members, the person is unsure, five families that can be High
        // are unresolved (fire, stairs, passages, wet floors, things out of
        // reach), and the plan is not accepted.
        let r = rules(&first.json);
        assert!(r.contains(&"unsure_person".to_owned()), "{r:?}");
        assert_eq!(r.iter().filter(|x| *x == "sharp").count(), 1, "{r:?}");
        let cov = &first.json["report"]["risks"]["coverage"];
        assert_eq!(cov["families"].as_array().expect("families").len(), 13);
        assert_eq!(cov["unresolved"].as_array().expect("unresolved").len(), 6);
        assert_eq!(first.json["report"]["outcome"]["status"], "best_effort");

        let ivan = Client::login(&w.app, "ivan", PASSWORD).await;
        let before = w.store.row_counts().await.expect("counts");
        let uri = format!("/api/v1/analyses/{id}/corrections");
        let bad: [(&str, Value, StatusCode, &str); 8] = [
            (
                "box outside the photo",
                json!({"corrections": [{"kind": "add", "label": "cable", "box_px": [600, 400, 700, 420]}]}),
                StatusCode::UNPROCESSABLE_ENTITY,
                "outside the 640x480 photo",
            ),
            (
                "unknown label",
                json!({"corrections": [{"kind": "add", "label": "spaceship", "box_px": [10, 10, 20, 20]}]}),
                StatusCode::UNPROCESSABLE_ENTITY,
                "not a known label",
            ),
            (
                "off the floor",
                json!({"corrections": [{"kind": "place", "what": "person", "at_px": [320, 5]}]}),
                StatusCode::UNPROCESSABLE_ENTITY,
                "not on the floor",
            ),
            (
                "no such object",
                json!({"corrections": [{"kind": "confirm", "object": "knife-9"}]}),
                StatusCode::UNPROCESSABLE_ENTITY,
                "no object \"knife-9\"",
            ),
            (
                "dismissal without a reason",
                json!({"corrections": [{"kind": "dismiss", "object": "knife-1", "reason": " "}]}),
                StatusCode::UNPROCESSABLE_ENTITY,
                "needs a reason",
            ),
            (
                "unknown kind",
                json!({"corrections": [{"kind": "teleport"}]}),
                StatusCode::UNPROCESSABLE_ENTITY,
                "corrections[0]",
            ),
            (
                "nothing to apply",
                json!({"corrections": []}),
                StatusCode::UNPROCESSABLE_ENTITY,
                "between 1 and 100",
            ),
            (
                "remember without a room",
                json!({"corrections": [{"kind": "confirm", "object": "knife-1"}], "remember": true}),
                StatusCode::UNPROCESSABLE_ENTITY,
                "belongs to no room",
            ),
        ];
        for (what, body, status, says) in bad {
            let r = carol.post(&uri, body).await;
            assert_eq!(r.status, status, "{}: {what}: {}", w.name, r.json);
            let e = r.json["error"].as_str().unwrap_or_default();
            assert!(e.contains(says), "{what}: {e}");
        }
        let r = ivan
            .post(
                &uri,
                json!({"corrections": [{"kind": "confirm", "object": "knife-1"}]}),
            )
            .await;
        assert_eq!(
            r.status,
            StatusCode::FORBIDDEN,
            "an admin without the caregiver role"
        );
        let r = carol
            .post(
                "/api/v1/analyses/99999/corrections",
                json!({"corrections": [{"kind": "confirm", "object": "knife-1"}]}),
            )
            .await;
        assert_eq!(r.status, StatusCode::NOT_FOUND);
        assert_eq!(
            w.store.row_counts().await.expect("counts"),
            before,
            "{}",
            w.name
        );

        // Dismiss the spindles with a reason and set the person's posture:
        // a new version; the old one stays with its draft superseded.
        let fixed = carol
            .post(
                &uri,
                json!({"corrections": [
                    {"kind": "dismiss", "object": "knife-1", "reason": "stair spindles, not knives"},
                    {"kind": "dismiss", "object": "knife-2", "reason": "stair spindles, not knives"},
                    {"kind": "posture", "posture": "lying"}
                ]}),
            )
            .await;
        assert_eq!(fixed.status, StatusCode::CREATED, "{}", fixed.json);
        let new = &fixed.json["analysis"];
        assert_eq!(new["parent_id"], id);
        assert_eq!(new["root_id"], id);
        let r = rules(new);
        assert!(
            !r.contains(&"sharp".to_owned()) && !r.contains(&"unsure_person".to_owned()),
            "{r:?}"
        );
        assert_eq!(r[0], "person_lying");
        let changes: Vec<&str> = fixed.json["changes"]
            .as_array()
            .expect("changes")
            .iter()
            .filter_map(Value::as_str)
            .collect();
        assert!(
            changes.contains(&"knife-1 (knife) dismissed: stair spindles, not knives"),
            "{changes:?}"
        );
        assert!(
            changes.contains(&"person-1 is lying on the floor"),
            "{changes:?}"
        );
        assert!(
            changes
                .iter()
                .any(|c| c.starts_with("new High risk safety:user")),
            "{changes:?}"
        );
        assert!(
            changes
                .iter()
                .any(|c| c.starts_with("gone: Medium risk safety:knife")),
            "{changes:?}"
        );
        assert_eq!(
            new["report"]["changes"].as_array().map(Vec::len),
            Some(changes.len())
        );
        let dismissed = &new["report"]["scene"]["dismissed"][0];
        assert_eq!(dismissed["by"]["by"], "user:carol");
        assert_eq!(dismissed["by"]["source"], "caregiver");
        let old = carol.get(&format!("/api/v1/analyses/{id}")).await.json;
        assert_eq!(old["plan"]["status"], "superseded");
        assert_eq!(new["plan"]["status"], "draft");
        // The old version cannot be corrected any more: its newer one can.
        let again = carol
            .post(
                &uri,
                json!({"corrections": [{"kind": "answer", "family": "stairs", "present": true}]}),
            )
            .await;
        assert_eq!(again.status, StatusCode::CONFLICT, "{}", again.json);
        assert!(
            again.json["error"]
                .as_str()
                .unwrap_or("")
                .contains("newer version")
        );
        // Every correction is in the audit log with who made it.
        let log = w.store.audit_log().await.expect("audit");
        let corrected: Vec<_> = log.iter().filter(|a| a.action == "correct").collect();
        assert_eq!(corrected.len(), 1);
        assert_eq!(corrected[0].actor.to_string(), "user:carol");
        assert!(
            corrected[0].detail.contains("stair spindles"),
            "{}",
            corrected[0].detail
        );
        // The vocabulary lists the labels to draw with.
        let v = carol.get("/api/v1/vocabulary").await;
        assert_eq!(v.status, StatusCode::OK);
        assert!(
            v.json
                .as_array()
                .expect("terms")
                .iter()
                .any(|t| t["label"] == "cable" && t["family"] == "cables")
        );
    }
}

#[tokio::test]
async fn rooms_remember_what_the_caregiver_said_for_the_next_photo() {
    for w in worlds().await {
        let carol = Client::login(&w.app, "carol", PASSWORD).await;
        let room = carol.post("/api/v1/rooms", json!({"name": "hall"})).await;
        assert_eq!(room.status, StatusCode::CREATED, "{}", room.json);
        let room_id = room.json["id"].as_i64().expect("id");
        let taken = carol.post("/api/v1/rooms", json!({"name": "hall"})).await;
        assert_eq!(taken.status, StatusCode::CONFLICT);
        let blank = carol.post("/api/v1/rooms", json!({"name": "  "})).await;
        assert_eq!(blank.status, StatusCode::UNPROCESSABLE_ENTITY);

        let first = carol
            .post(
                "/api/v1/analyses",
                json!({"scene": spindles_scene(), "room_id": room_id}),
            )
            .await;
        assert_eq!(first.status, StatusCode::CREATED, "{}", first.json);
        assert_eq!(first.json["room_id"], room_id);
        let id = first.json["id"].as_i64().expect("id");
        let fixed = carol
            .post(
                &format!("/api/v1/analyses/{id}/corrections"),
                json!({"corrections": [
                    {"kind": "dismiss", "object": "knife-1", "reason": "stair spindles"},
                    {"kind": "dismiss", "object": "knife-2", "reason": "stair spindles"},
                    {"kind": "add", "label": "stairs", "box_px": [90, 40, 220, 300]},
                    {"kind": "answer", "family": "wet_floor", "present": false}
                ], "remember": true}),
            )
            .await;
        assert_eq!(fixed.status, StatusCode::CREATED, "{}", fixed.json);
        assert_eq!(fixed.json["analysis"]["room_id"], room_id);
        let detail = carol.get(&format!("/api/v1/rooms/{room_id}")).await.json;
        let kinds: Vec<&str> = detail["facts"]
            .as_array()
            .expect("facts")
            .iter()
            .filter_map(|f| f["fact"]["kind"].as_str())
            .collect();
        assert_eq!(
            kinds,
            ["dismissed_region", "dismissed_region", "hazard", "answer"]
        );

        // The next photo of the hall: the spindles are dismissed by the room,
        // the stairs are there, the wet floor is answered; the page can say which came from the room.
        let second = carol
            .post(
                "/api/v1/analyses",
                json!({"scene": spindles_scene(), "room_id": room_id}),
            )
            .await;
        assert_eq!(second.status, StatusCode::CREATED, "{}", second.json);
        let r = rules(&second.json);
        assert!(!r.contains(&"sharp".to_owned()), "{r:?}");
        assert!(r.contains(&"stairs".to_owned()), "{r:?}");
        let changes = second.json["report"]["changes"]
            .as_array()
            .expect("changes");
        assert!(
            changes
                .iter()
                .all(|c| c.as_str().unwrap_or("").starts_with("from room \"hall\""))
        );
        assert_eq!(changes.len(), 4, "{changes:?}");
        let list = carol.get("/api/v1/rooms").await.json;
        assert_eq!(list[0]["latest_analysis"], second.json["id"]);
        assert_eq!(list[0]["facts"], 4);
        let unchecked: Vec<&str> = list[0]["unchecked"]
            .as_array()
            .expect("unchecked")
            .iter()
            .filter_map(Value::as_str)
            .collect();
        assert!(
            unchecked.contains(&"passages") && !unchecked.contains(&"wet_floor"),
            "{unchecked:?}"
        );

        // Removing the stairs fact: the next photo has no stairs from the room.
        let stairs = detail["facts"][2]["id"].as_i64().expect("fact id");
        let removed = carol
            .post(
                &format!("/api/v1/rooms/{room_id}/facts/{stairs}/remove"),
                json!({}),
            )
            .await;
        assert_eq!(removed.status, StatusCode::OK, "{}", removed.json);
        assert_eq!(removed.json["facts"].as_array().map(Vec::len), Some(3));
        let again = carol
            .post(
                &format!("/api/v1/rooms/{room_id}/facts/{stairs}/remove"),
                json!({}),
            )
            .await;
        assert_eq!(again.status, StatusCode::NOT_FOUND);
        let third = carol
            .post(
                "/api/v1/analyses",
                json!({"scene": spindles_scene(), "room_id": room_id}),
            )
            .await;
        assert!(!rules(&third.json).contains(&"stairs".to_owned()));

        // Facts can be given directly; bad ones are refused whole.
        let before = w.store.row_counts().await.expect("counts");
        let bad = carol
            .post(
                &format!("/api/v1/rooms/{room_id}/facts"),
                json!({"facts": [
                    {"kind": "doorway", "box_px": [300, 60, 420, 400], "width_m": 0.74},
                    {"kind": "hazard", "label": "spaceship", "box_px": [1, 1, 2, 2]}
                ]}),
            )
            .await;
        assert_eq!(bad.status, StatusCode::UNPROCESSABLE_ENTITY);
        assert!(
            bad.json["error"]
                .as_str()
                .unwrap_or("")
                .starts_with("facts[1]")
        );
        assert_eq!(w.store.row_counts().await.expect("counts"), before);
        let good = carol
            .post(
                &format!("/api/v1/rooms/{room_id}/facts"),
                json!({"facts": [{"kind": "doorway", "box_px": [300, 300, 420, 400], "width_m": 0.74}]}),
            )
            .await;
        assert_eq!(good.status, StatusCode::CREATED, "{}", good.json);
        let missing = carol
            .post(
                "/api/v1/analyses",
                json!({"scene": spindles_scene(), "room_id": 999}),
            )
            .await;
        assert_eq!(missing.status, StatusCode::NOT_FOUND);
        let log = actions(&w.store.audit_log().await.expect("audit"));
        for a in [
            "room.create",
            "room.fact.add",
            "room.fact.remove",
            "correct",
        ] {
            assert!(log.iter().any(|x| x == a), "{a} not audited: {log:?}");
        }
    }
}
