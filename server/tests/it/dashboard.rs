//! The dashboard's server side through the whole site router, on SQLite and
//! PostgreSQL: pages render whole on the server from the API (so they read
//! without JavaScript), and the `/ui` forms sign in, approve and reject
//! through the same checks as the API, with the outcome in the redirect.
//! The browser half is tested in `end2end/`.

use axum::body::Body;
use axum::http::{Request, StatusCode, header};
use http_body_util::BodyExt;
use mars_server::http::site;
use mars_server::state::{AppState, Settings};
use mars_storage::Store;
use mars_storage::users::Role;
use mars_wire::Actor;
use serde_json::{Value, json};
use tower::ServiceExt;

use crate::common;

const PASSWORD: &str = "correct horse battery";
/// The dashboard's pages that need no id.
const PAGES: [&str; 11] = [
    "/",
    "/upload",
    "/profiles",
    "/approvals",
    "/robots",
    "/alerts",
    "/settings/alerts",
    "/settings/notifications",
    "/audit",
    "/account",
    "/people",
];

struct Reply {
    status: StatusCode,
    location: String,
    cookie: Option<String>,
    /// The Content-Security-Policy header ("" when none).
    csp: String,
    body: String,
}

async fn send(app: &axum::Router, req: Request<Body>) -> Reply {
    let resp = app.clone().oneshot(req).await.expect("infallible");
    let status = resp.status();
    let location = resp
        .headers()
        .get(header::LOCATION)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("")
        .to_owned();
    let cookie = resp
        .headers()
        .get(header::SET_COOKIE)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.split(';').next())
        .map(str::to_owned);
    let csp = resp
        .headers()
        .get(header::CONTENT_SECURITY_POLICY)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("")
        .to_owned();
    let body = resp.into_body().collect().await.expect("body").to_bytes();
    Reply {
        status,
        location,
        cookie,
        csp,
        body: String::from_utf8_lossy(&body).into_owned(),
    }
}

fn form(uri: &str, cookie: Option<&str>, fields: &[(&str, &str)]) -> Request<Body> {
    let mut r =
        Request::post(uri).header(header::CONTENT_TYPE, "application/x-www-form-urlencoded");
    if let Some(c) = cookie {
        r = r.header(header::COOKIE, c);
    }
    r.body(Body::from(
        serde_urlencoded::to_string(fields).expect("form"),
    ))
    .expect("request")
}

fn get(uri: &str, cookie: Option<&str>) -> Request<Body> {
    let mut r = Request::get(uri).header(header::ACCEPT, "text/html");
    if let Some(c) = cookie {
        r = r.header(header::COOKIE, c);
    }
    r.body(Body::empty()).expect("request")
}

/// The query parameter `key` of a redirect, decoded.
fn param(location: &str, key: &str) -> Option<String> {
    let q = location.split_once('?')?.1;
    serde_urlencoded::from_str::<Vec<(String, String)>>(q)
        .ok()?
        .into_iter()
        .find(|(k, _)| k == key)
        .map(|(_, v)| v)
}

async fn app_with_user(store: &Store) -> axum::Router {
    store
        .users()
        .create_user(
            "carol",
            PASSWORD,
            &[Role::Caregiver, Role::Admin],
            &Actor::from("test"),
        )
        .await
        .expect("user");
    let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../target/site");
    site(AppState::new(store.clone(), Settings::default()), &root)
}

/// Stores an analysis of `scene` through the API; its id.
async fn create_analysis(app: &axum::Router, cookie: &str, csrf: &str, scene: &Value) -> i64 {
    let created = send(
        app,
        Request::post("/api/v1/analyses")
            .header(header::COOKIE, cookie)
            .header("x-csrf-token", csrf)
            .header(header::CONTENT_TYPE, "application/json")
            .body(Body::from(json!({ "scene": scene }).to_string()))
            .expect("request"),
    )
    .await;
    assert_eq!(created.status, StatusCode::CREATED, "{}", created.body);
    serde_json::from_str::<Value>(&created.body).expect("json")["id"]
        .as_i64()
        .expect("id")
}

async fn sign_in(app: &axum::Router) -> (String, String) {
    sign_in_as(app, "carol").await
}

/// Signs `username` in through the form: the session cookie and CSRF token.
async fn sign_in_as(app: &axum::Router, username: &str) -> (String, String) {
    let r = send(
        app,
        form(
            "/ui/auth/login",
            None,
            &[
                ("username", username),
                ("password", PASSWORD),
                ("back", "/sign-in"),
            ],
        ),
    )
    .await;
    assert_eq!(r.status, StatusCode::SEE_OTHER);
    assert_eq!(param(&r.location, "notice").as_deref(), Some("signed_in"));
    assert!(r.location.starts_with("/?"), "{}", r.location);
    let cookie = r.cookie.expect("session cookie");
    let me = send(app, get("/api/v1/auth/me", Some(&cookie))).await;
    let csrf = serde_json::from_str::<Value>(&me.body).expect("json")["csrf_token"]
        .as_str()
        .expect("csrf")
        .to_owned();
    (cookie, csrf)
}

/// An analysis of the doorway fixture through the API: the stored record.
async fn analyse_doorway(app: &axum::Router, cookie: &str, csrf: &str) -> Value {
    let scene: Value = serde_json::from_str(include_str!(
        "../../../tests/fixtures/doorway-blocked-by-chair.json"
    ))
    .expect("fixture");
    let created = send(
        app,
        Request::post("/api/v1/analyses")
            .header(header::COOKIE, cookie)
            .header("x-csrf-token", csrf)
            .header(header::CONTENT_TYPE, "application/json")
            .body(Body::from(json!({ "scene": scene }).to_string()))
            .expect("request"),
    )
    .await;
    assert_eq!(created.status, StatusCode::CREATED, "{}", created.body);
    serde_json::from_str(&created.body).expect("json")
}

#[tokio::test]
async fn pages_render_whole_on_the_server_and_ask_for_sign_in_without_a_session() {
    for (name, store) in common::stores().await {
        let app = app_with_user(&store).await;
        let home = send(&app, get("/", None)).await;
        assert_eq!(home.status, StatusCode::OK, "{name}");
        assert!(
            home.body.contains(r#"action="/ui/auth/login""#),
            "{name}: sign-in form"
        );
        let missing = send(&app, get("/no/such/page", None)).await;
        assert_eq!(missing.status, StatusCode::NOT_FOUND, "{name}");
        assert!(missing.body.contains("Not found"), "{name}");
        let api = send(&app, get("/api/v1/no-such-endpoint", None)).await;
        assert_eq!(api.status, StatusCode::NOT_FOUND, "{name}");
        assert!(
            api.body.contains(r#""error""#),
            "{name}: the API's 404 stays JSON"
        );

        let (cookie, csrf) = sign_in(&app).await;
        let id = analyse_doorway(&app, &cookie, &csrf).await["id"]
            .as_i64()
            .expect("id");
        let page = send(&app, get(&format!("/analyses/{id}"), Some(&cookie))).await;
        assert_eq!(page.status, StatusCode::OK, "{name}");
        for needle in [
            "Ranked risks",
            "narrow_passage",
            "Answers: ",
            "Approve and send to the robot",
            "waiting for approval",
            "Iterations of the loop",
        ] {
            assert!(
                page.body.contains(needle),
                "{name}: the page lacks {needle:?}"
            );
        }
        for path in PAGES {
            let p = send(&app, get(path, Some(&cookie))).await;
            assert_eq!(p.status, StatusCode::OK, "{name} {path}");
            if path == "/upload" {
                // What perception looks with (or why it cannot), for the signed-in caregiver.
                assert!(
                    p.body.contains(r#"class="models">Perception: "#),
                    "{name}: {}",
                    p.body
                );
            }
            assert!(
                !p.body.contains(r#"role="alert""#),
                "{name} {path}: {}",
                p.body
            );
        }
    }
}

#[tokio::test]
async fn forms_go_through_the_api_checks_and_say_the_outcome_in_the_redirect() {
    for (name, store) in common::stores().await {
        let app = app_with_user(&store).await;
        // A wrong password comes back to the form with the API's reason.
        let wrong = send(
            &app,
            form(
                "/ui/auth/login",
                None,
                &[
                    ("username", "carol"),
                    ("password", "wrong password!"),
                    ("back", "/sign-in"),
                ],
            ),
        )
        .await;
        assert_eq!(wrong.status, StatusCode::SEE_OTHER, "{name}");
        assert!(
            wrong.location.starts_with("/sign-in?"),
            "{name}: {}",
            wrong.location
        );
        assert_eq!(
            param(&wrong.location, "error").as_deref(),
            Some("wrong_password"),
            "{name}"
        );
        assert!(wrong.cookie.is_none(), "{name}");

        let (cookie, csrf) = sign_in(&app).await;
        let (robot, _) = store.robots().register_robot("robo").await.expect("robot");
        let a = analyse_doorway(&app, &cookie, &csrf).await;
        let plan = a["plan"]["id"].as_str().expect("plan").to_owned();
        let back = format!("/analyses/{}", a["id"]);
        let rid = robot.0.to_string();
        let counts = store.row_counts().await.expect("counts");

        // Without the session's CSRF token: refused, nothing changes.
        let forged = send(
            &app,
            form(
                &format!("/ui/plans/{plan}/approve"),
                Some(&cookie),
                &[("csrf", "forged"), ("back", &back), ("robot_id", &rid)],
            ),
        )
        .await;
        assert_eq!(forged.status, StatusCode::SEE_OTHER, "{name}");
        assert!(
            param(&forged.location, "error").as_deref() == Some("stale_page"),
            "{name}: {}",
            forged.location
        );
        assert_eq!(store.row_counts().await.expect("counts"), counts, "{name}");
        // Not a way into the robot API, and `back` never leaves the site.
        let sneaky = send(
            &app,
            form(
                "/ui/robot/lease",
                Some(&cookie),
                &[("csrf", &csrf), ("back", "//evil.example/")],
            ),
        )
        .await;
        assert_eq!(sneaky.location, "/?error=no_such_form", "{name}");

        // Approve: queued, once; a second approval is refused with who decided.
        let ok = send(
            &app,
            form(
                &format!("/ui/plans/{plan}/approve"),
                Some(&cookie),
                &[
                    ("csrf", &csrf),
                    ("back", &back),
                    ("robot_id", &rid),
                    ("comment", ""),
                ],
            ),
        )
        .await;
        assert_eq!(ok.location.split('?').next(), Some(back.as_str()), "{name}");
        assert_eq!(
            param(&ok.location, "notice").as_deref(),
            Some("approved"),
            "{name}: {}",
            ok.location
        );
        let again = send(
            &app,
            form(
                &format!("/ui/plans/{plan}/approve"),
                Some(&cookie),
                &[("csrf", &csrf), ("back", &back), ("robot_id", &rid)],
            ),
        )
        .await;
        let e = param(&again.location, "error").unwrap_or_default();
        assert_eq!(e, "already_decided", "{name}");
        let status = store.plans().plan(&plan).await.expect("plan").status;
        assert_eq!(format!("{status:?}"), "Queued", "{name}");
        // The page shows it, with the commands, without JavaScript.
        let page = send(&app, get(&back, Some(&cookie))).await;
        assert!(
            page.body.contains(r#"data-status="queued""#),
            "{name}: {}",
            page.body
        );
        assert!(
            page.body.contains("Command 0: queued (deliveries: 0)"),
            "{name}"
        );
        // Who decided is on the page, not in the address.
        assert!(page.body.contains("(by user:carol"), "{name}");
        // The banner shows fixed words for a code, never words from a link.
        let coded = send(
            &app,
            get(&format!("{back}?error=already_decided"), Some(&cookie)),
        )
        .await;
        assert!(
            coded
                .body
                .contains(mars_wire::Refusal::AlreadyDecided.text()),
            "{name}"
        );
        let phishing = "Your password expired. Re-enter it at http://evil.example";
        let forged = send(
            &app,
            get(
                &format!(
                    "{back}?error=Your+password+expired.+Re-enter+it+at+http%3A%2F%2Fevil.example"
                ),
                Some(&cookie),
            ),
        )
        .await;
        assert_eq!(forged.status, StatusCode::OK, "{name}");
        assert!(!forged.body.contains(phishing), "{name}");
        assert!(!forged.body.contains("evil.example"), "{name}");
    }
}

#[tokio::test]
async fn a_non_image_upload_is_refused_with_the_reason_and_nothing_stored() {
    for (name, store) in common::stores().await {
        let app = app_with_user(&store).await;
        let (cookie, csrf) = sign_in(&app).await;
        let counts = store.row_counts().await.expect("counts");
        let boundary = "XMARSBOUNDARY";
        let body = format!(
            "--{boundary}\r\nContent-Disposition: form-data; name=\"csrf\"\r\n\r\n{csrf}\r\n\
             --{boundary}\r\nContent-Disposition: form-data; name=\"photo\"; filename=\"notes.txt\"\r\n\
             Content-Type: text/plain\r\n\r\nnot a photo\r\n--{boundary}--\r\n"
        );
        let req = |accept: &str| {
            Request::post("/ui/upload")
                .header(header::COOKIE, &cookie)
                .header(header::ACCEPT, accept)
                .header(
                    header::CONTENT_TYPE,
                    format!("multipart/form-data; boundary={boundary}"),
                )
                .body(Body::from(body.clone()))
                .expect("request")
        };
        let js = send(&app, req("application/json")).await;
        assert_eq!(
            js.status,
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            "{name}: {}",
            js.body
        );
        let e = serde_json::from_str::<Value>(&js.body).expect("json")["error"]
            .as_str()
            .unwrap_or_default()
            .to_owned();
        assert!(e.starts_with("notes.txt: "), "{name}: {e}");
        let plain = send(&app, req("text/html")).await;
        assert_eq!(plain.status, StatusCode::SEE_OTHER, "{name}");
        assert!(
            plain.location == "/upload?error=not_a_photo",
            "{name}: {}",
            plain.location
        );
        assert_eq!(store.row_counts().await.expect("counts"), counts, "{name}");
    }
}

#[tokio::test]
async fn cross_site_requests_and_foreign_hosts_are_refused_and_answers_carry_security_headers() {
    for (name, store) in common::stores().await {
        store
            .users()
            .create_user("carol", PASSWORD, &[Role::Caregiver], &Actor::from("test"))
            .await
            .expect("user");
        let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../target/site");
        let settings = Settings {
            allowed_hosts: vec!["localhost".into(), "127.0.0.1".into()],
            ..Settings::default()
        };
        let app = site(AppState::new(store.clone(), settings), &root);
        let login = |origin: Option<&str>, fetch_site: Option<&str>| {
            let mut r = form(
                "/ui/auth/login",
                None,
                &[
                    ("username", "carol"),
                    ("password", PASSWORD),
                    ("back", "/sign-in"),
                ],
            );
            r.headers_mut()
                .insert(header::HOST, "127.0.0.1:8080".parse().expect("host"));
            if let Some(o) = origin {
                r.headers_mut()
                    .insert(header::ORIGIN, o.parse().expect("origin"));
            }
            if let Some(s) = fetch_site {
                r.headers_mut()
                    .insert("sec-fetch-site", s.parse().expect("fetch site"));
            }
            r
        };
        let counts = store.row_counts().await.expect("counts");
        // Login CSRF: a form on another site signing the browser in.
        let forged = send(&app, login(Some("http://evil.example"), None)).await;
        assert_eq!(forged.status, StatusCode::FORBIDDEN, "{name}");
        assert!(forged.cookie.is_none(), "{name}");
        let forged = send(&app, login(None, Some("cross-site"))).await;
        assert_eq!(forged.status, StatusCode::FORBIDDEN, "{name}");
        assert!(forged.cookie.is_none(), "{name}");
        assert_eq!(store.row_counts().await.expect("counts"), counts, "{name}");
        // The same form from this origin signs in.
        let ok = send(
            &app,
            login(Some("http://127.0.0.1:8080"), Some("same-origin")),
        )
        .await;
        assert_eq!(ok.status, StatusCode::SEE_OTHER, "{name}");
        assert!(ok.cookie.is_some(), "{name}");
        // DNS rebinding: this address under another name answers nothing.
        let mut rebound = get("/", None);
        rebound
            .headers_mut()
            .insert(header::HOST, "evil.example:8080".parse().expect("host"));
        let r = app.clone().oneshot(rebound).await.expect("infallible");
        assert_eq!(r.status(), StatusCode::MISDIRECTED_REQUEST, "{name}");
        // Pages and API answers: not framed, not sniffed, not cached, no referrer.
        for uri in ["/sign-in", "/api/v1/status"] {
            let r = app
                .clone()
                .oneshot(get(uri, None))
                .await
                .expect("infallible");
            let h = r.headers();
            let csp = h[header::CONTENT_SECURITY_POLICY].to_str().expect("csp");
            assert!(
                csp.contains("frame-ancestors 'none'"),
                "{name} {uri}: {csp}"
            );
            assert!(csp.contains("default-src 'self'"), "{name} {uri}: {csp}");
            let scripts = csp
                .split(';')
                .find(|d| d.trim().starts_with("script-src"))
                .unwrap_or_default();
            assert!(
                !scripts.contains("'unsafe-inline'"),
                "{name} {uri}: inline scripts allowed: {csp}"
            );
            assert_eq!(
                scripts.contains("'nonce-"),
                uri == "/sign-in",
                "{name} {uri}: only a page names a nonce: {csp}"
            );
            assert_eq!(h[header::X_CONTENT_TYPE_OPTIONS], "nosniff", "{name} {uri}");
            assert_eq!(h[header::X_FRAME_OPTIONS], "DENY", "{name} {uri}");
            assert_eq!(h[header::REFERRER_POLICY], "same-origin", "{name} {uri}");
            assert_eq!(h[header::CACHE_CONTROL], "no-store", "{name} {uri}");
        }
        // A page's own scripts carry the nonce its policy names, a fresh one
        // per page, so a script injected into a page has none that runs.
        let mut nonces = Vec::new();
        for _ in 0..2 {
            let page = send(&app, get("/sign-in", None)).await;
            let nonce = page
                .csp
                .split("'nonce-")
                .nth(1)
                .and_then(|n| n.split('\'').next())
                .expect("a nonce")
                .to_owned();
            let scripts = page.body.matches("<script").count();
            assert!(scripts >= 1, "{name}: the page starts hydration");
            assert_eq!(
                page.body.matches(&format!(" nonce=\"{nonce}\"")).count(),
                scripts,
                "{name}: every script carries the page's nonce: {}",
                page.body
            );
            nonces.push(nonce);
        }
        assert_ne!(nonces[0], nonces[1], "{name}: a nonce per page");
        // A photo of a home: private and short-lived in the browser's cache.
        let cookie = ok.cookie.expect("cookie");
        let me = send(&app, get("/api/v1/auth/me", Some(&cookie))).await;
        let csrf = serde_json::from_str::<Value>(&me.body).expect("me")["csrf_token"]
            .as_str()
            .expect("csrf")
            .to_owned();
        let mut png = std::io::Cursor::new(Vec::new());
        image::RgbImage::new(8, 8)
            .write_to(&mut png, image::ImageFormat::Png)
            .expect("png");
        let up = Request::post("/api/v1/photos")
            .header(header::CONTENT_TYPE, "image/png")
            .header(header::COOKIE, &cookie)
            .header("x-csrf-token", &csrf)
            .body(Body::from(png.into_inner()))
            .expect("request");
        let up = send(&app, up).await;
        assert_eq!(up.status, StatusCode::CREATED, "{name}: {}", up.body);
        let hash = serde_json::from_str::<Value>(&up.body).expect("photo")["hash"]
            .as_str()
            .expect("hash")
            .to_owned();
        let r = app
            .clone()
            .oneshot(get(&format!("/api/v1/photos/{hash}"), Some(&cookie)))
            .await
            .expect("infallible");
        assert_eq!(r.status(), StatusCode::OK, "{name}");
        let cache = r.headers()[header::CACHE_CONTROL].to_str().expect("cache");
        assert!(
            cache.starts_with("private") && !cache.contains("immutable"),
            "{name}: {cache}"
        );
    }
}

#[tokio::test]
async fn an_upload_is_refused_before_its_files_are_read_without_a_session_or_token() {
    use futures_util::StreamExt;
    for (name, store) in common::stores().await {
        let app = app_with_user(&store).await;
        let (cookie, _csrf) = sign_in(&app).await;
        let boundary = "XMARSBOUNDARY";
        // The form's first part, then a photo that never ends: the server
        // must answer from the first part alone (before, it read the whole
        // body, up to 640 MiB, before looking at the session).
        let upload = |cookie: Option<&str>, token: &str| {
            let head = format!(
                "--{boundary}\r\nContent-Disposition: form-data; name=\"csrf\"\r\n\r\n{token}\r\n\
                 --{boundary}\r\nContent-Disposition: form-data; name=\"photo\"; filename=\"big.jpg\"\r\n\
                 Content-Type: image/jpeg\r\n\r\n"
            );
            let endless = futures_util::stream::iter([Ok::<_, std::io::Error>(
                axum::body::Bytes::from(head),
            )])
            .chain(futures_util::stream::pending());
            let mut r = Request::post("/ui/upload")
                .header(
                    header::CONTENT_TYPE,
                    format!("multipart/form-data; boundary={boundary}"),
                )
                .header(header::ACCEPT, "application/json");
            if let Some(c) = cookie {
                r = r.header(header::COOKIE, c);
            }
            r.body(Body::from_stream(endless)).expect("request")
        };
        let counts = store.row_counts().await.expect("counts");
        for (who, req, status) in [
            (
                "no session",
                upload(None, "anything"),
                StatusCode::UNAUTHORIZED,
            ),
            (
                "forged token",
                upload(Some(&cookie), "forged"),
                StatusCode::FORBIDDEN,
            ),
        ] {
            let r = tokio::time::timeout(std::time::Duration::from_secs(10), send(&app, req))
                .await
                .unwrap_or_else(|_| panic!("{name}, {who}: the server waited for the whole body"));
            assert_eq!(r.status, status, "{name}, {who}: {}", r.body);
        }
        assert_eq!(store.row_counts().await.expect("counts"), counts, "{name}");
    }
}

#[tokio::test]
async fn the_analysis_page_says_what_was_not_checked_and_its_forms_correct_the_scene() {
    for (name, store) in common::stores().await {
        let app = app_with_user(&store).await;
        let (cookie, csrf) = sign_in(&app).await;
        // A photo's scene: two "knives" that are stair spindles, a person seen at 25%.
        let scene = json!({
            "image": {"width_px": 640, "height_px": 480},
            "objects": [
                {"id": "knife-1", "category": "sharp", "label": "knife", "confidence": 0.6, "box_px": [100, 50, 120, 200]},
                {"id": "person-1", "category": "person", "label": "person", "confidence": 0.25, "box_px": [200, 380, 520, 470]}
            ],
            "user": {"object": "person-1"},
            "sensing": {"signals": [{"kind": "object_detector", "name": "yolov3-tiny (COCO-80)"}]}
        });
        let id = create_analysis(&app, &cookie, &csrf, &scene).await;
        let page = send(&app, get(&format!("/analyses/{id}"), Some(&cookie))).await;
        assert_eq!(page.status, StatusCode::OK, "{name}");
        for says in [
            "What MARS checked",
            "MARS could not check — please check these",
            "Are there stairs or steps in this room?",
            "Look at the person in the photo: MARS could not tell whether they are on the floor",
            "Unresolved (",
            "best effort, not accepted",
            "Correct and complete what MARS saw",
            "distance to the person not measured: 2.0 m assumed",
        ] {
            assert!(
                page.body.contains(says),
                "{name}: the page does not say {says:?}"
            );
        }
        // No fire model ran (only the detector): fire can be High, so it is asked.
        assert!(page.body.contains(r#"data-family="fire""#), "{name}");

        // Answer "stairs: yes" by the form, as a keyboard user would submit it.
        let back = format!("/analyses/{id}");
        let r = send(
            &app,
            form(
                &format!("/ui/analyses/{id}/correct"),
                Some(&cookie),
                &[
                    ("csrf", &csrf),
                    ("back", &back),
                    ("kind", "answer"),
                    ("family", "stairs"),
                    ("present", "yes"),
                ],
            ),
        )
        .await;
        assert_eq!(r.status, StatusCode::SEE_OTHER, "{name}");
        assert_eq!(param(&r.location, "notice").as_deref(), Some("corrected"));
        let new = r.location.split('?').next().unwrap_or("").to_owned();
        assert_ne!(new, back, "a new version");
        let page = send(&app, get(&r.location, Some(&cookie))).await;
        assert!(page.body.contains("What changed"), "{name}");
        assert!(
            page.body.contains("stairs and steps: yes, present"),
            "{name}"
        );
        assert!(page.body.contains("Stairs in the room"), "{name}");
        assert!(
            page.body.contains("Correction applied"),
            "{name}: the notice banner"
        );

        // A point off the floor is refused with a fixed, clear banner and nothing changes.
        let before = store.row_counts().await.expect("counts");
        let new_id = new.trim_start_matches("/analyses/");
        let r = send(
            &app,
            form(
                &format!("/ui/analyses/{new_id}/correct"),
                Some(&cookie),
                &[
                    ("csrf", &csrf),
                    ("back", &new),
                    ("kind", "place"),
                    ("what", "person"),
                    ("x", "320"),
                    ("y", "3"),
                ],
            ),
        )
        .await;
        assert_eq!(r.status, StatusCode::SEE_OTHER);
        assert_eq!(
            param(&r.location, "error").as_deref(),
            Some("off_the_floor")
        );
        // The old version refuses corrections: the banner says to open the newest.
        let r = send(
            &app,
            form(
                &format!("/ui/analyses/{id}/correct"),
                Some(&cookie),
                &[
                    ("csrf", &csrf),
                    ("back", &back),
                    ("kind", "confirm"),
                    ("object", "knife-1"),
                ],
            ),
        )
        .await;
        assert_eq!(
            param(&r.location, "error").as_deref(),
            Some("newer_version")
        );
        assert_eq!(store.row_counts().await.expect("counts"), before, "{name}");
        let page = send(&app, get(&r.location, Some(&cookie))).await;
        assert!(
            page.body.contains("This is not the newest version"),
            "{name}"
        );
    }
}

/// Two people in the photo: the caregiver says by the page's forms which
/// one MARS looks after and that she is a child; each is a new version that
/// says so, and the oven beside her is High by the child rule.
#[tokio::test]
async fn the_forms_choose_the_assisted_person_and_say_who_is_a_child() {
    for (name, store) in common::stores().await {
        let app = app_with_user(&store).await;
        let (cookie, csrf) = sign_in(&app).await;
        let scene = json!({
            "image": {"width_px": 640, "height_px": 480},
            "objects": [
                {"id": "person-1", "category": "person", "label": "person", "confidence": 0.9, "box_px": [60, 120, 220, 470], "attributes": {"posture": "standing"}},
                {"id": "person-2", "category": "person", "label": "person", "confidence": 0.9, "box_px": [420, 300, 470, 420], "attributes": {"posture": "standing"}},
                {"id": "oven-1", "category": "appliance", "label": "oven", "confidence": 0.8, "box_px": [250, 260, 400, 470]}
            ],
            "user": {"object": "person-1", "posture": "standing"},
            "sensing": {"signals": [{"kind": "object_detector", "name": "yolov3-tiny (COCO-80)"}]}
        });
        let id = create_analysis(&app, &cookie, &csrf, &scene).await;
        let page = send(&app, get(&format!("/analyses/{id}"), Some(&cookie))).await;
        assert!(page.body.contains("; the assisted person"), "{name}");
        assert!(
            page.body.contains("person-2 is the assisted person"),
            "{name}: person-2 has the form to choose her"
        );
        assert!(
            !page.body.contains("person-1 is the assisted person"),
            "{name}: person-1 is already the assisted one"
        );
        let mut at = format!("/analyses/{id}");
        for (fields, says) in [
            (
                [("kind", "assisted"), ("object", "person-2"), ("child", "")],
                "person-2 is the assisted person, not person-1",
            ),
            (
                [("kind", "child"), ("object", "person-2"), ("child", "yes")],
                "person-2 is a child",
            ),
        ] {
            let v = at.trim_start_matches("/analyses/").to_owned();
            let mut f = vec![("csrf", csrf.as_str()), ("back", at.as_str())];
            f.extend(fields.iter().filter(|(_, v)| !v.is_empty()).copied());
            let r = send(
                &app,
                form(&format!("/ui/analyses/{v}/correct"), Some(&cookie), &f),
            )
            .await;
            assert_eq!(r.status, StatusCode::SEE_OTHER, "{name}");
            assert_eq!(
                param(&r.location, "notice").as_deref(),
                Some("corrected"),
                "{name}: {}",
                r.location
            );
            at = r.location.split('?').next().unwrap_or("").to_owned();
            let page = send(&app, get(&at, Some(&cookie))).await;
            assert!(
                page.body.contains(says),
                "{name}: the new version does not say {says:?}"
            );
        }
        let page = send(&app, get(&at, Some(&cookie))).await;
        for says in [
            "posture standing; a child; the assisted person",
            "oven can be hot (person-2 is a child)",
            "Not a child",
        ] {
            assert!(
                page.body.contains(says),
                "{name}: the page does not say {says:?}"
            );
        }
    }
}

/// The robots page says whether each robot is in touch, what it last
/// reported, and takes one out of service and back by its forms.
#[tokio::test]
async fn the_robots_page_shows_each_robots_state_and_its_forms_take_it_out_of_service() {
    for (name, store) in common::stores().await {
        let app = app_with_user(&store).await;
        let (cookie, csrf) = sign_in(&app).await;
        let (robot, _) = store.robots().register_robot("rosie").await.expect("robot");
        store
            .robots()
            .register_robot("idle-one")
            .await
            .expect("robot");
        store
            .robots()
            .report_state(robot, mars_storage::robots::RobotMode::Idle, Some(87))
            .await
            .expect("report");
        // It runs a command and says how it goes.
        let cmd: mars_core::command::Command = serde_json::from_value(json!({
            "protocol": mars_core::command::PROTOCOL_VERSION, "seq": 0, "action_id": "a0",
            "kind": {"type": "wait", "seconds": 5.0}, "zones": [], "requires_consent": false, "reason": "test", "answers": ["safety:x"]
        }))
        .expect("command");
        store
            .queue()
            .enqueue("plan-r", robot, &[cmd], 3, &Actor::from("caregiver:1"))
            .await
            .expect("enqueue");
        let l = store
            .queue()
            .lease(robot, 30_000)
            .await
            .expect("lease")
            .expect("leased");
        let feedback = mars_wire::Feedback {
            estimated_time_remaining_s: Some(4.0),
            ..mars_wire::Feedback::default()
        };
        store
            .queue()
            .heartbeat_with(robot, l.id, &l.lease_token, 30_000, Some(&feedback))
            .await
            .expect("heartbeat");
        let page = send(&app, get("/robots", Some(&cookie))).await;
        assert_eq!(page.status, StatusCode::OK, "{name}");
        for says in [
            "Running command 0 of plan-r: about 4 s, 0 recoveries",
            "Online: idle, battery 87%, last report ",
            "Offline: it has never reported",
            "Take rosie out of service",
        ] {
            assert!(
                page.body.contains(says),
                "{name}: the page does not say {says:?}"
            );
        }
        let r = send(
            &app,
            form(
                &format!("/ui/robots/{}/out-of-service", robot.0),
                Some(&cookie),
                &[("csrf", &csrf), ("back", "/robots")],
            ),
        )
        .await;
        assert_eq!(r.status, StatusCode::SEE_OTHER, "{name}");
        assert_eq!(
            param(&r.location, "notice").as_deref(),
            Some("done"),
            "{name}: {}",
            r.location
        );
        let page = send(&app, get("/robots", Some(&cookie))).await;
        assert!(page.body.contains("Out of service since"), "{name}");
        assert!(page.body.contains("Put rosie back in service"), "{name}");
        assert!(
            store
                .audit_log()
                .await
                .expect("audit")
                .iter()
                .any(|l| l.action == "out_of_service" && l.actor.to_string().contains("carol")),
            "{name}"
        );
        // The rooms it files into, chosen by form (no box ticked: none).
        let hall = store
            .rooms()
            .create_room("hall", &Actor::from("test"))
            .await
            .expect("room")
            .id;
        let page = send(&app, get("/robots", Some(&cookie))).await;
        assert!(
            page.body.contains("Files observations into no room"),
            "{name}"
        );
        assert!(page.body.contains("Rooms rosie files into"), "{name}");
        let rooms_form = |ids: &[&str]| {
            let mut fields = vec![
                ("csrf", csrf.as_str()),
                ("back", "/robots"),
                ("room_ids[]", ""),
            ];
            fields.extend(ids.iter().map(|id| ("room_ids[]", *id)));
            form(
                &format!("/ui/robots/{}/rooms", robot.0),
                Some(&cookie),
                &fields,
            )
        };
        let r = send(&app, rooms_form(&[&hall.to_string()])).await;
        assert_eq!(
            param(&r.location, "notice").as_deref(),
            Some("robot_rooms_saved"),
            "{name}: {}",
            r.location
        );
        assert!(
            store
                .robots()
                .robot_files_into(robot, hall)
                .await
                .expect("rooms"),
            "{name}"
        );
        let page = send(&app, get("/robots", Some(&cookie))).await;
        assert!(
            page.body.contains("Files observations into: hall."),
            "{name}"
        );
        send(&app, rooms_form(&[])).await;
        assert!(
            !store
                .robots()
                .robot_files_into(robot, hall)
                .await
                .expect("rooms"),
            "{name}"
        );
    }
}

/// A command the robot failed waits for the caregiver: the
/// analysis page offers retry, skip and cancel the rest; retrying by the
/// form delivers it again.
#[tokio::test]
async fn a_failed_command_is_retried_from_the_analysis_page() {
    for (name, store) in common::stores().await {
        let app = app_with_user(&store).await;
        let (cookie, csrf) = sign_in(&app).await;
        let (robot, _) = store.robots().register_robot("rosie").await.expect("robot");
        let fixture = std::fs::read_to_string(
            std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
                .join("../tests/fixtures/doorway-blocked-by-chair.json"),
        )
        .expect("fixture");
        let scene: Value = serde_json::from_str(&fixture).expect("scene");
        let id = create_analysis(&app, &cookie, &csrf, &scene).await;
        let plan = format!("plan-{id}");
        mars_server::service::plans::approve_for(
            &store,
            &plan,
            robot,
            None,
            &Actor::from("caregiver:1"),
            3,
            None,
        )
        .await
        .expect("approve");
        let l = store
            .queue()
            .lease(robot, 30_000)
            .await
            .expect("lease")
            .expect("leased");
        store
            .queue()
            .ack(
                robot,
                l.id,
                &l.lease_token,
                &mars_storage::queue::Outcome::Failed("door locked".into()),
            )
            .await
            .expect("ack");
        let at = format!("/analyses/{id}");
        let page = send(&app, get(&at, Some(&cookie))).await;
        for says in [
            "a command failed: retry it, skip it or cancel the rest",
            "Retry the failed command",
            "Skip it and go on",
            "Cancel the rest",
        ] {
            assert!(
                page.body.contains(says),
                "{name}: the page does not say {says:?}"
            );
        }
        let r = send(
            &app,
            form(
                &format!("/ui/plans/{plan}/retry"),
                Some(&cookie),
                &[("csrf", &csrf), ("back", &at)],
            ),
        )
        .await;
        assert_eq!(r.status, StatusCode::SEE_OTHER, "{name}");
        assert_eq!(
            param(&r.location, "notice").as_deref(),
            Some("done"),
            "{name}: {}",
            r.location
        );
        let again = store
            .queue()
            .lease(robot, 30_000)
            .await
            .expect("lease")
            .expect("again");
        assert_eq!((again.seq, again.attempt), (0, 1), "{name}");
    }
}

/// Pages render whole while other sites are being built and used on other
/// threads, many at once (tests build one site each; an instance may build
/// one per listener). Listing the routes of a new site used to stall a
/// render on another thread now and then, forever: the request timeout
/// (408) ended it. Each site's pages here are asked for all at once.
#[test]
fn pages_render_whole_while_other_sites_are_built_and_used() {
    let threads: Vec<_> = (0..2)
        .map(|_| {
            std::thread::spawn(move || {
                let rt = tokio::runtime::Builder::new_multi_thread()
                    .worker_threads(2)
                    .enable_all()
                    .build()
                    .expect("runtime");
                rt.block_on(async move {
                    let mut stalled = Vec::new();
                    for _ in 0..4 {
                        for (name, store) in common::stores().await {
                            let app = app_with_user(&store).await;
                            let (cookie, _) = sign_in(&app).await;
                            let mut renders = tokio::task::JoinSet::new();
                            for path in PAGES {
                                let (app, cookie) = (app.clone(), cookie.clone());
                                renders.spawn(async move {
                                    let r = tokio::time::timeout(
                                        std::time::Duration::from_secs(10),
                                        send(&app, get(path, Some(&cookie))),
                                    )
                                    .await;
                                    (path, r.map(|r| (r.status, r.body)))
                                });
                            }
                            while let Some(done) = renders.join_next().await {
                                match done.expect("render task") {
                                    (path, Ok((status, body))) => {
                                        assert_eq!(status, StatusCode::OK, "{name} {path}");
                                        assert!(
                                            body.contains("</main>"),
                                            "{name} {path}: not whole"
                                        );
                                    }
                                    (path, Err(_)) => stalled.push(format!("{name} {path}")),
                                }
                            }
                        }
                    }
                    stalled
                })
            })
        })
        .collect();
    let stalled: Vec<String> = threads
        .into_iter()
        .flat_map(|t| t.join().expect("thread"))
        .collect();
    assert!(stalled.is_empty(), "pages that never finished: {stalled:?}");
}

#[tokio::test]
async fn an_alert_is_listed_shown_with_its_timeline_and_acknowledged_from_its_page() {
    for (_, store) in common::stores().await {
        let app = app_with_user(&store).await;
        let (cookie, csrf) = sign_in(&app).await;
        let scene: Value = serde_json::from_str(
            &std::fs::read_to_string(format!(
                "{}/../tests/fixtures/person-lying-on-floor.json",
                env!("CARGO_MANIFEST_DIR")
            ))
            .expect("fixture"),
        )
        .expect("json");
        let analysis = create_analysis(&app, &cookie, &csrf, &scene).await;
        let page = send(&app, get(&format!("/analyses/{analysis}"), Some(&cookie))).await;
        assert!(
            page.body
                .contains("Alerts, and what left this machine for them"),
            "{}",
            page.body
        );
        assert!(page.body.contains("Nothing left this machine for them"));
        let id = fall_alert(&store).await;
        let list = send(&app, get("/alerts", Some(&cookie))).await;
        assert_eq!(list.status, StatusCode::OK);
        assert!(
            list.body.contains("Open (1)") || list.body.contains("Open ("),
            "{}",
            list.body
        );
        assert!(list.body.contains(&format!(r#"href="/alerts/{id}""#)));
        let page = send(&app, get(&format!("/alerts/{id}"), Some(&cookie))).await;
        assert_eq!(page.status, StatusCode::OK);
        assert!(page.body.contains("Critical"), "{}", page.body);
        assert!(page.body.contains("What left this machine"));
        assert!(
            page.body
                .contains("No notification was sent for this alert.")
        );
        let form_action = format!("/ui/alerts/{id}/acknowledge");
        assert!(page.body.contains(&form_action));
        let r = send(
            &app,
            form(
                &form_action,
                Some(&cookie),
                &[
                    ("csrf", &csrf),
                    ("back", &format!("/alerts/{id}")),
                    ("note", "coming"),
                ],
            ),
        )
        .await;
        assert_eq!(r.status, StatusCode::SEE_OTHER, "{}", r.body);
        let a = store
            .alerts()
            .alert(id)
            .await
            .expect("alert")
            .expect("there");
        assert_eq!(a.state, mars_storage::alerts::AlertState::Acknowledged);
        let k = a.acknowledged.expect("who");
        assert_eq!((k.by.as_str(), k.note.as_str()), ("user:carol", "coming"));
        let page = send(&app, get(&format!("/alerts/{id}"), Some(&cookie))).await;
        assert!(page.body.contains("Taken on by"), "{}", page.body);
        assert!(
            !page.body.contains(&form_action),
            "no second acknowledge button"
        );
    }
}

#[tokio::test]
async fn an_administrator_adds_a_channel_by_form_and_a_caregiver_chooses_it_on_their_own_page() {
    for (name, store) in common::stores().await {
        store
            .users()
            .create_user(
                "carol",
                PASSWORD,
                &[Role::Caregiver, Role::Admin],
                &Actor::from("test"),
            )
            .await
            .expect("user");
        let d = mars_server::alerting::Dispatcher::new(
            store.clone(),
            mars_server::alerting::channels::Alerting::default(),
        )
        .with_key(mars_server::alerting::sealed::SecretKey::from_bytes(
            [3; 32],
        ));
        let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../target/site");
        let app = site(
            AppState::new(store.clone(), Settings::default()).with_alerting(d),
            &root,
        );
        let (cookie, csrf) = sign_in(&app).await;
        let add = |fields: Vec<(&'static str, String)>| {
            let mut all = vec![
                ("csrf", csrf.clone()),
                ("back", "/settings/alerts".to_owned()),
            ];
            all.extend(fields);
            all
        };
        let bad = add(vec![
            ("name", "family-phone".into()),
            ("kind", "ntfy".into()),
            ("url", "ftp://127.0.0.1/x".into()),
        ]);
        let pairs: Vec<(&str, &str)> = bad.iter().map(|(k, v)| (*k, v.as_str())).collect();
        let r = send(&app, form("/ui/alerts/channels", Some(&cookie), &pairs)).await;
        assert_eq!(r.status, StatusCode::SEE_OTHER);
        assert_eq!(
            param(&r.location, "error").as_deref(),
            Some("bad_channel"),
            "{name}"
        );
        let good = add(vec![
            ("name", "family-phone".into()),
            ("kind", "ntfy".into()),
            ("url", "http://127.0.0.1:9/family".into()),
            ("secret", "".into()),
            ("thumbnail", "true".into()),
        ]);
        let pairs: Vec<(&str, &str)> = good.iter().map(|(k, v)| (*k, v.as_str())).collect();
        let r = send(&app, form("/ui/alerts/channels", Some(&cookie), &pairs)).await;
        assert_eq!(
            param(&r.location, "notice").as_deref(),
            Some("channel_saved"),
            "{name}: {}",
            r.location
        );
        let page = send(&app, get("/settings/alerts", Some(&cookie))).await;
        assert!(page.body.contains("Change family-phone"), "{}", page.body);
        assert!(page.body.contains("with thumbnails"));
        assert!(
            page.body
                .contains(r#"action="/ui/alerts/channels/family-phone/remove""#)
        );
        let mine = send(&app, get("/settings/notifications", Some(&cookie))).await;
        assert_eq!(mine.status, StatusCode::OK);
        assert!(
            mine.body
                .contains("You are not told outside this dashboard yet."),
            "{}",
            mine.body
        );
        assert!(mine.body.contains(r#"value="family-phone""#));
        let choose = |channels: &[&str], quiet: &str| {
            let mut f = vec![
                ("csrf", csrf.clone()),
                ("back", "/settings/notifications".to_owned()),
                ("channels[]", String::new()),
            ];
            f.extend(channels.iter().map(|c| ("channels[]", (*c).to_owned())));
            f.push(("min_level", "warning".into()));
            f.push(("quiet_hours", quiet.into()));
            f
        };
        for (fields, refusal) in [
            (choose(&[], ""), "bad_contact"),
            (choose(&["family-phone"], "after dinner"), "bad_contact"),
        ] {
            let pairs: Vec<(&str, &str)> = fields.iter().map(|(k, v)| (*k, v.as_str())).collect();
            let r = send(&app, form("/ui/alerts/contacts/me", Some(&cookie), &pairs)).await;
            assert_eq!(
                param(&r.location, "error").as_deref(),
                Some(refusal),
                "{name}"
            );
        }
        let fields = choose(&["family-phone"], "22:00-07:00");
        let pairs: Vec<(&str, &str)> = fields.iter().map(|(k, v)| (*k, v.as_str())).collect();
        let r = send(&app, form("/ui/alerts/contacts/me", Some(&cookie), &pairs)).await;
        assert_eq!(
            param(&r.location, "notice").as_deref(),
            Some("contact_saved"),
            "{name}"
        );
        let mine = send(&app, get("/settings/notifications", Some(&cookie))).await;
        assert!(
            mine.body.contains("You are told of warning alerts and above through family-phone; you are asked 1 of 1."),
            "{}",
            mine.body
        );
        assert!(mine.body.contains(r#"value="22:00-07:00""#));
        let page = send(&app, get("/settings/alerts", Some(&cookie))).await;
        assert!(
            page.body
                .contains("carol: warning and above through family-phone; quiet 22:00-07:00"),
            "{}",
            page.body
        );
    }
}

#[tokio::test]
async fn a_page_address_with_words_in_it_never_shows_those_words() {
    for (name, store) in common::stores().await {
        let app = app_with_user(&store).await;
        let (cookie, _) = sign_in(&app).await;
        for path in [
            "/analyses/Call-555-0100-to-unlock",
            "/alerts/Call-555-0100-to-unlock",
        ] {
            let page = send(&app, get(path, Some(&cookie))).await;
            assert!(
                !page.body.contains("555-0100"),
                "{name}: {path} echoes the address"
            );
            assert!(
                page.body.contains("bad path: "),
                "{name}: {path}: {}",
                page.body
            );
        }
        let api = send(
            &app,
            get(
                "/api/v1/analyses/Call%20555-0100%20to%20unlock",
                Some(&cookie),
            ),
        )
        .await;
        assert_eq!(api.status, StatusCode::BAD_REQUEST);
        assert!(!api.body.contains("555-0100"), "{}", api.body);
        assert!(api.body.contains("must be a whole number"), "{}", api.body);
    }
}

/// A room is watched from its card: a robot watch made by the form (its
/// viewpoint's numbers and interval read from the fields), shown with its
/// schedule and what it saw, looked at now and ended by its buttons; a
/// camera watch whose address carries a password is refused with the
/// reason.
#[tokio::test]
async fn a_room_is_watched_from_its_card_on_the_home_page() {
    for (name, store) in common::stores().await {
        let app = app_with_user(&store).await;
        let (cookie, csrf) = sign_in(&app).await;
        let (robot, _) = store.robots().register_robot("rosie").await.expect("robot");
        let room = store
            .rooms()
            .create_room("hall", &Actor::user("carol"))
            .await
            .expect("room");
        let at = format!("/ui/rooms/{}/watches", room.id);
        let robot_id = robot.0.to_string();
        let r = send(
            &app,
            form(
                &at,
                Some(&cookie),
                &[
                    ("csrf", &csrf),
                    ("back", "/"),
                    ("kind", "robot"),
                    ("robot_id", &robot_id),
                    ("viewpoint.x_m", "1.5"),
                    ("viewpoint.y_m", "0.5"),
                    ("viewpoint.z_m", "1.0"),
                    ("viewpoint.yaw_rad", "0"),
                    ("viewpoint.pitch_rad", "0.35"),
                    ("every_s", "300"),
                ],
            ),
        )
        .await;
        assert_eq!(
            param(&r.location, "notice").as_deref(),
            Some("watch_saved"),
            "{name}: {}",
            r.location
        );
        let page = send(&app, get("/", Some(&cookie))).await;
        for says in [
            "Watched by rosie (route approved by user:carol), every 5 minutes",
            "Last look not yet UTC",
            "0 frames: 0 analysed, 0 unchanged (no model ran), 0 superseded",
            "Look now",
            "End this watch",
            "route to the viewpoint once: its look commands are queued without another approval",
        ] {
            assert!(
                page.body.contains(says),
                "{name}: the page does not say {says:?}"
            );
        }
        let w = store.watches().list(Some(room.id)).await.expect("watches");
        assert_eq!(w.len(), 1, "{name}");
        assert_eq!(w[0].every_s, 300);
        assert_eq!(w[0].viewpoint.map(|v| v.x_m), Some(1.5));
        let r = send(
            &app,
            form(
                &format!("/ui/watches/{}/look", w[0].id),
                Some(&cookie),
                &[("csrf", &csrf), ("back", "/")],
            ),
        )
        .await;
        assert_eq!(
            param(&r.location, "notice").as_deref(),
            Some("looking"),
            "{name}"
        );
        let r = send(
            &app,
            form(
                &at,
                Some(&cookie),
                &[
                    ("csrf", &csrf),
                    ("back", "/"),
                    ("kind", "camera"),
                    ("url", "http://admin:hunter2@camera.local/snapshot.jpg"),
                    ("every_s", "60"),
                ],
            ),
        )
        .await;
        assert_eq!(
            param(&r.location, "error").as_deref(),
            Some("bad_watch"),
            "{name}: {}",
            r.location
        );
        let r = send(
            &app,
            form(
                &format!("/ui/watches/{}/remove", w[0].id),
                Some(&cookie),
                &[("csrf", &csrf), ("back", "/")],
            ),
        )
        .await;
        assert_eq!(
            param(&r.location, "notice").as_deref(),
            Some("watch_ended"),
            "{name}"
        );
        assert!(
            store
                .watches()
                .list(Some(room.id))
                .await
                .expect("watches")
                .is_empty(),
            "{name}"
        );
    }
}

#[tokio::test]
async fn a_viewer_sees_the_pages_without_the_controls_they_may_not_use() {
    for (name, store) in common::stores().await {
        let app = app_with_user(&store).await;
        store
            .users()
            .create_user("vera", PASSWORD, &[Role::Viewer], &Actor::from("test"))
            .await
            .expect("viewer");
        let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../target/site");
        let answering = site(
            AppState::new(
                store.clone(),
                Settings {
                    viewers: mars_server::service::access::ViewerRights {
                        acknowledge: true,
                        answer: true,
                    },
                    ..Settings::default()
                },
            ),
            &root,
        );
        let (carol, carol_csrf) = sign_in(&app).await;
        let (vera, vera_csrf) = sign_in_as(&app, "vera").await;
        let scene: Value = serde_json::from_str(include_str!(
            "../../../tests/fixtures/person-lying-on-floor.json"
        ))
        .expect("fixture");
        let fall = create_analysis(&app, &carol, &carol_csrf, &scene).await;
        // A photo's scene in a room, with questions MARS could not settle.
        let post = |uri: &str, body: Value| {
            Request::post(uri)
                .header(header::COOKIE, &carol)
                .header("x-csrf-token", &carol_csrf)
                .header(header::CONTENT_TYPE, "application/json")
                .body(Body::from(body.to_string()))
                .expect("request")
        };
        let room = send(&app, post("/api/v1/rooms", json!({ "name": "hall" }))).await;
        assert_eq!(room.status, StatusCode::CREATED, "{name}: {}", room.body);
        let room = serde_json::from_str::<Value>(&room.body).expect("json")["id"].clone();
        let scene = json!({
            "image": {"width_px": 640, "height_px": 480},
            "objects": [
                {"id": "knife-1", "category": "sharp", "label": "knife", "confidence": 0.6, "box_px": [100, 50, 120, 200]}
            ],
            "sensing": {"signals": [{"kind": "object_detector", "name": "yolov3-tiny (COCO-80)"}]}
        });
        let made = send(
            &app,
            post(
                "/api/v1/analyses",
                json!({ "scene": scene, "room_id": room }),
            ),
        )
        .await;
        assert_eq!(made.status, StatusCode::CREATED, "{name}: {}", made.body);
        let analysis = serde_json::from_str::<Value>(&made.body).expect("json")["id"]
            .as_i64()
            .expect("id");
        let answer = r#"name="kind" value="answer""#;
        let remember = r#"name="remember""#;

        // The caregiver's page has the decision and every correction.
        let page = send(&app, get(&format!("/analyses/{analysis}"), Some(&carol))).await;
        let erase = format!("/ui/analyses/{analysis}/erase");
        for needle in [
            "Approve and send to the robot",
            answer,
            r#"value="dismiss""#,
            remember,
            &erase,
        ] {
            assert!(
                page.body.contains(needle),
                "{name}: the caregiver's page lacks {needle:?}"
            );
        }
        // The viewer's shows the analysis and none of them.
        let page = send(&app, get(&format!("/analyses/{analysis}"), Some(&vera))).await;
        assert_eq!(page.status, StatusCode::OK, "{name}");
        assert!(page.body.contains("Ranked risks"), "{name}");
        for needle in [
            "Approve and send to the robot",
            "Reject",
            answer,
            r#"value="dismiss""#,
            &erase,
        ] {
            assert!(
                !page.body.contains(needle),
                "{name}: the viewer's page offers {needle:?}"
            );
        }
        // Where viewers may answer, the answers are there, for this
        // analysis only.
        let page = send(
            &answering,
            get(&format!("/analyses/{analysis}"), Some(&vera)),
        )
        .await;
        assert!(page.body.contains(answer), "{name}");
        assert!(
            !page.body.contains(remember),
            "{name}: a viewer's answer is kept for the room"
        );
        assert!(!page.body.contains(r#"value="dismiss""#), "{name}");

        // The alert: taken on, not resolved.
        let id = fall_alert(&store).await;
        let page = send(&app, get(&format!("/analyses/{fall}"), Some(&vera))).await;
        assert!(
            page.body
                .contains("Alerts, and what left this machine for them"),
            "{name}"
        );
        assert!(
            !page.body.contains("Approve and send to the robot"),
            "{name}"
        );
        let page = send(&app, get(&format!("/alerts/{id}"), Some(&vera))).await;
        assert!(
            page.body.contains(&format!("/ui/alerts/{id}/acknowledge")),
            "{name}"
        );
        assert!(
            !page.body.contains(&format!("/ui/alerts/{id}/resolve")),
            "{name}"
        );
        let page = send(&app, get(&format!("/alerts/{id}"), Some(&carol))).await;
        assert!(
            page.body.contains(&format!("/ui/alerts/{id}/resolve")),
            "{name}"
        );

        // The robot: stopped by the viewer, resumed only by a caregiver.
        let (robot, _) = store.robots().register_robot("rosie").await.expect("robot");
        let robot = robot.0;
        let page = send(&app, get("/robots", Some(&vera))).await;
        assert!(
            page.body.contains(&format!("/ui/robots/{robot}/stop")),
            "{name}"
        );
        assert!(
            !page
                .body
                .contains(&format!("/ui/robots/{robot}/out-of-service")),
            "{name}"
        );
        let r = send(
            &app,
            form(
                &format!("/ui/robots/{robot}/stop"),
                Some(&vera),
                &[("csrf", &vera_csrf), ("back", "/robots")],
            ),
        )
        .await;
        assert_eq!(r.status, StatusCode::SEE_OTHER, "{name}: {}", r.body);
        assert!(
            param(&r.location, "error").is_none(),
            "{name}: {}",
            r.location
        );
        let page = send(&app, get("/robots", Some(&vera))).await;
        assert!(
            page.body.contains("Stopped: a caregiver resumes it."),
            "{name}"
        );
        assert!(
            !page.body.contains(&format!("/ui/robots/{robot}/resume")),
            "{name}"
        );
        let page = send(&app, get("/robots", Some(&carol))).await;
        assert!(
            page.body.contains(&format!("/ui/robots/{robot}/resume")),
            "{name}"
        );
    }
}

/// The open alert of the person on the floor.
async fn fall_alert(store: &Store) -> i64 {
    store
        .alerts()
        .active_alerts()
        .await
        .expect("alerts")
        .into_iter()
        .find(|a| a.family.as_deref() == Some("people"))
        .expect("the fall's alert")
        .id
}

/// Signs `username` in through the form from a browser calling itself `agent`.
async fn sign_in_from(
    app: &axum::Router,
    username: &str,
    password: &str,
    agent: &str,
) -> (String, String) {
    let mut req = form(
        "/ui/auth/login",
        None,
        &[
            ("username", username),
            ("password", password),
            ("back", "/sign-in"),
        ],
    );
    req.headers_mut().insert(
        header::USER_AGENT,
        header::HeaderValue::from_str(agent).expect("agent"),
    );
    let r = send(app, req).await;
    assert_eq!(
        param(&r.location, "notice").as_deref(),
        Some("signed_in"),
        "{}",
        r.location
    );
    let cookie = r.cookie.expect("session cookie");
    let me = send(app, get("/api/v1/auth/me", Some(&cookie))).await;
    let csrf = serde_json::from_str::<Value>(&me.body).expect("json")["csrf_token"]
        .as_str()
        .expect("csrf")
        .to_owned();
    (cookie, csrf)
}

#[tokio::test]
async fn the_account_page_signs_out_another_session_and_changes_the_password_by_plain_forms() {
    for (name, store) in common::stores().await {
        let app = app_with_user(&store).await;
        let (laptop, csrf) = sign_in_from(&app, "carol", PASSWORD, "Laptop browser").await;
        let (tablet, _) = sign_in_from(&app, "carol", PASSWORD, "Tablet browser").await;
        let page = send(&app, get("/account", Some(&laptop))).await;
        assert_eq!(page.status, StatusCode::OK, "{name}");
        for needle in [
            "Laptop browser",
            "(this one)",
            "Tablet browser",
            "This session and one other.",
        ] {
            assert!(
                page.body.contains(needle),
                "{name}: lacks {needle:?}: {}",
                page.body
            );
        }
        let end = page
            .body
            .split(r#"action="/ui/auth/sessions/"#)
            .nth(1)
            .and_then(|rest| rest.split_once(r#"/end""#))
            .map(|(id, _)| id.to_owned())
            .expect("a form ending the other session");
        let r = send(
            &app,
            form(
                &format!("/ui/auth/sessions/{end}/end"),
                Some(&laptop),
                &[("csrf", &csrf), ("back", "/account")],
            ),
        )
        .await;
        assert_eq!(
            param(&r.location, "notice").as_deref(),
            Some("session_ended"),
            "{name}: {}",
            r.location
        );
        assert!(
            r.location.starts_with("/account?"),
            "{name}: {}",
            r.location
        );
        let gone = send(&app, get("/api/v1/auth/me", Some(&tablet))).await;
        assert_eq!(
            gone.status,
            StatusCode::UNAUTHORIZED,
            "{name}: the tablet is signed out"
        );
        // The password: a wrong current one, a short new one, then right.
        for (current, new, code) in [
            (
                "not my password",
                "a new long password",
                "wrong_current_password",
            ),
            (PASSWORD, "short", "bad_password"),
        ] {
            let r = send(
                &app,
                form(
                    "/ui/auth/password",
                    Some(&laptop),
                    &[
                        ("csrf", &csrf),
                        ("back", "/account"),
                        ("current_password", current),
                        ("new_password", new),
                    ],
                ),
            )
            .await;
            assert_eq!(
                param(&r.location, "error").as_deref(),
                Some(code),
                "{name}: {}",
                r.location
            );
        }
        let (other, _) = sign_in_from(&app, "carol", PASSWORD, "Phone browser").await;
        let r = send(
            &app,
            form(
                "/ui/auth/password",
                Some(&laptop),
                &[
                    ("csrf", &csrf),
                    ("back", "/account"),
                    ("current_password", PASSWORD),
                    ("new_password", "a new long password"),
                ],
            ),
        )
        .await;
        assert_eq!(
            param(&r.location, "notice").as_deref(),
            Some("password_changed"),
            "{name}: {}",
            r.location
        );
        assert_eq!(
            send(&app, get("/api/v1/auth/me", Some(&other)))
                .await
                .status,
            StatusCode::UNAUTHORIZED,
            "{name}"
        );
        assert_eq!(
            send(&app, get("/api/v1/auth/me", Some(&laptop)))
                .await
                .status,
            StatusCode::OK,
            "{name}"
        );
        let after = send(&app, get("/account", Some(&laptop))).await;
        assert!(
            after.body.contains("Only this session."),
            "{name}: {}",
            after.body
        );
    }
}

#[tokio::test]
async fn an_invitation_page_chooses_the_password_once_and_people_lists_who_waits() {
    for (name, store) in common::stores().await {
        let app = app_with_user(&store).await;
        let (cookie, csrf) = sign_in(&app).await;
        let invited = send(
            &app,
            Request::post("/api/v1/invitations")
                .header(header::COOKIE, &cookie)
                .header("x-csrf-token", &csrf)
                .header(header::CONTENT_TYPE, "application/json")
                .body(Body::from(
                    json!({ "username": "dana", "roles": ["viewer"] }).to_string(),
                ))
                .expect("request"),
        )
        .await;
        assert_eq!(
            invited.status,
            StatusCode::CREATED,
            "{name}: {}",
            invited.body
        );
        let path = serde_json::from_str::<Value>(&invited.body).expect("json")["path"]
            .as_str()
            .expect("path")
            .to_owned();
        let token = path.strip_prefix("/invite/").expect("link").to_owned();
        let people = send(&app, get("/people", Some(&cookie))).await;
        assert!(
            people
                .body
                .contains("Waiting for its owner to choose a password"),
            "{name}: {}",
            people.body
        );
        assert!(
            !people.body.contains(&token),
            "{name}: the link is shown once, where it was made"
        );
        // The link's page needs no session.
        let page = send(&app, get(&path, None)).await;
        assert_eq!(page.status, StatusCode::OK, "{name}");
        assert!(
            page.body.contains(r#"action="/ui/invitations/accept""#),
            "{name}: {}",
            page.body
        );
        let choose = |password: &'static str| {
            form(
                "/ui/invitations/accept",
                None,
                &[("token", &token), ("password", password), ("back", &path)],
            )
        };
        let r = send(&app, choose("short")).await;
        assert_eq!(
            param(&r.location, "error").as_deref(),
            Some("bad_password"),
            "{name}: {}",
            r.location
        );
        assert!(
            r.location.starts_with(&path),
            "{name}: back to the link: {}",
            r.location
        );
        let r = send(&app, choose("dana's long password")).await;
        assert_eq!(r.location, "/sign-in?notice=password_chosen", "{name}");
        let r = send(&app, choose("dana's other password")).await;
        assert_eq!(
            param(&r.location, "error").as_deref(),
            Some("dead_link"),
            "{name}: {}",
            r.location
        );
        let r = send(
            &app,
            form(
                "/ui/auth/login",
                None,
                &[
                    ("username", "dana"),
                    ("password", "dana's long password"),
                    ("back", "/sign-in"),
                ],
            ),
        )
        .await;
        assert_eq!(
            param(&r.location, "notice").as_deref(),
            Some("signed_in"),
            "{name}: {}",
            r.location
        );
    }
}

#[tokio::test]
async fn the_people_page_sets_roles_with_one_box_each_and_says_what_it_refused() {
    for (name, store) in common::stores().await {
        let app = app_with_user(&store).await;
        let dana = store
            .users()
            .create_user("dana", PASSWORD, &[Role::Viewer], &Actor::from("test"))
            .await
            .expect("dana");
        let (cookie, csrf) = sign_in(&app).await;
        let people = send(&app, get("/people", Some(&cookie))).await;
        let action = format!(r#"action="/ui/users/{}/roles""#, dana.id);
        assert!(people.body.contains(&action), "{name}: {}", people.body);
        let viewer_box = format!(r#"id="roles-{}-viewer""#, dana.id);
        let at = people.body.find(&viewer_box).expect("dana's viewer box");
        let tag = &people.body[people.body[..at].rfind('<').unwrap_or(0)..];
        assert!(
            tag[..tag.find('>').unwrap_or(tag.len())].contains("checked"),
            "{name}: dana's viewer box is ticked: {tag:.200}"
        );
        let path = format!("/ui/users/{}/roles", dana.id);
        let set = |roles: &[&'static str]| {
            let mut fields = vec![("csrf", csrf.as_str()), ("back", "/people")];
            fields.extend(roles.iter().map(|r| ("roles[]", *r)));
            form(&path, Some(&cookie), &fields)
        };
        let r = send(&app, set(&["viewer", "caregiver"])).await;
        assert_eq!(
            param(&r.location, "error").as_deref(),
            Some("bad_roles"),
            "{name}: {}",
            r.location
        );
        let r = send(&app, set(&["caregiver"])).await;
        assert_eq!(r.location, "/people?notice=roles_set", "{name}");
        let held = store.users().accounts().await.expect("accounts");
        let dana_now = held.iter().find(|a| a.id == dana.id).expect("dana");
        assert_eq!(dana_now.roles, vec![Role::Caregiver], "{name}");
        let page = send(&app, get("/people?notice=roles_set", Some(&cookie))).await;
        assert!(
            page.body.contains("Roles set"),
            "{name}: the banner says so: {}",
            page.body
        );
    }
}
