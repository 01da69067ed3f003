//! The account pages' API on both backends: your sessions, named by the
//! browser they were opened from, each signed out on its own; invitations
//! and resets whose one-time link chooses the password; the list of
//! accounts an administrator manages. Every change is in the audit log,
//! never with a token in it.

use crate::caregiver_api::{Client, PASSWORD, send, worlds};
use axum::body::Body;
use axum::http::{Request, StatusCode, header};
use serde_json::{Value, json};

/// Signs `user` in from a browser calling itself `agent`.
async fn login_from(app: &axum::Router, user: &str, password: &str, agent: &str) -> Client {
    let r = send(
        app,
        Request::post("/api/v1/auth/login")
            .header(header::CONTENT_TYPE, "application/json")
            .header(header::USER_AGENT, agent)
            .body(Body::from(
                json!({ "username": user, "password": password }).to_string(),
            ))
            .expect("request"),
    )
    .await;
    assert_eq!(r.status, StatusCode::OK, "login {user}: {}", r.json);
    let cookie = r
        .headers
        .get(header::SET_COOKIE)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.split(';').next())
        .expect("cookie")
        .to_owned();
    Client::signed_in(app, cookie, r.json["csrf_token"].as_str().unwrap_or(""))
}

/// How many audit lines say `action`, and whether any holds `secret`.
async fn audited(admin: &Client, action: &str, secret: &str) -> (usize, bool) {
    let r = admin.get("/api/v1/audit?limit=500").await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.json);
    let rows = r.json.as_array().cloned().unwrap_or_default();
    let said = rows.iter().filter(|e| e["action"] == action).count();
    let leaked = !secret.is_empty() && r.json.to_string().contains(secret);
    (said, leaked)
}

#[tokio::test]
async fn your_sessions_name_their_browser_and_each_signs_out_alone() {
    for w in worlds().await {
        let laptop = login_from(&w.app, "carol", PASSWORD, "Firefox on the laptop").await;
        let tablet = login_from(&w.app, "carol", PASSWORD, "Safari on the shared tablet").await;
        let other = login_from(&w.app, "admin", PASSWORD, "admin's browser").await;
        let list = laptop.get("/api/v1/auth/sessions").await;
        assert_eq!(list.status, StatusCode::OK, "{}: {}", w.name, list.json);
        let sessions = list.json.as_array().cloned().expect("list");
        assert_eq!(
            sessions.len(),
            2,
            "{}: only carol's own: {sessions:?}",
            w.name
        );
        let of = |device: &str| -> Value {
            sessions
                .iter()
                .find(|s| s["device"] == device)
                .cloned()
                .unwrap_or_else(|| panic!("{}: no session from {device}: {sessions:?}", w.name))
        };
        assert_eq!(of("Firefox on the laptop")["current"], true);
        assert_eq!(of("Safari on the shared tablet")["current"], false);
        assert!(of("Safari on the shared tablet")["created_ms"].as_i64() > Some(0));
        let tablet_id = of("Safari on the shared tablet")["id"]
            .as_str()
            .expect("id")
            .to_owned();
        // Someone else's session is not carol's to end, nor a made-up one.
        let theirs = other.get("/api/v1/auth/sessions").await.json[0]["id"]
            .as_str()
            .expect("id")
            .to_owned();
        for id in [theirs.as_str(), "0123456789abcdef", "not-a-session"] {
            let r = laptop
                .post(&format!("/api/v1/auth/sessions/{id}/end"), json!({}))
                .await;
            assert_eq!(
                r.status,
                StatusCode::NOT_FOUND,
                "{}: {id}: {}",
                w.name,
                r.json
            );
        }
        assert_eq!(other.get("/api/v1/auth/me").await.status, StatusCode::OK);
        // The tablet left signed in is signed out from the laptop.
        let r = laptop
            .post(&format!("/api/v1/auth/sessions/{tablet_id}/end"), json!({}))
            .await;
        assert_eq!(r.status, StatusCode::OK, "{}: {}", w.name, r.json);
        assert_eq!(
            tablet.get("/api/v1/auth/me").await.status,
            StatusCode::UNAUTHORIZED,
            "{}: the tablet's session ended",
            w.name
        );
        assert_eq!(laptop.get("/api/v1/auth/me").await.status, StatusCode::OK);
        let left = laptop.get("/api/v1/auth/sessions").await.json;
        assert_eq!(left.as_array().map(Vec::len), Some(1), "{}: {left}", w.name);
        let (said, leaked) = audited(&other, "end_session", "").await;
        assert_eq!((said, leaked), (1, false), "{}", w.name);
    }
}

#[tokio::test]
async fn an_invitation_link_chooses_the_password_once_and_the_account_waits_for_it() {
    for w in worlds().await {
        let admin = Client::login(&w.app, "admin", PASSWORD).await;
        let r = admin
            .post(
                "/api/v1/invitations",
                json!({ "username": "vera", "roles": ["viewer"] }),
            )
            .await;
        assert_eq!(r.status, StatusCode::CREATED, "{}: {}", w.name, r.json);
        let path = r.json["path"].as_str().expect("path").to_owned();
        let token = path.strip_prefix("/invite/").expect("a link").to_owned();
        assert_eq!(token.len(), 64, "256 random bits");
        assert_eq!(r.json["user"]["roles"], json!(["viewer"]));
        // The name is taken now, invited or not.
        let again = admin
            .post(
                "/api/v1/invitations",
                json!({ "username": "vera", "roles": ["caregiver"] }),
            )
            .await;
        assert_eq!(again.status, StatusCode::CONFLICT, "{}", w.name);
        // A viewer holds no other role.
        let both = admin
            .post(
                "/api/v1/invitations",
                json!({ "username": "wendy", "roles": ["viewer", "caregiver"] }),
            )
            .await;
        assert_eq!(both.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", w.name);
        // The list says the account waits for its owner.
        let list = admin.get("/api/v1/users").await;
        assert_eq!(list.status, StatusCode::OK, "{}", w.name);
        let vera = list
            .json
            .as_array()
            .and_then(|a| a.iter().find(|u| u["username"] == "vera").cloned())
            .expect("vera listed");
        assert!(vera["invited_until_ms"].as_i64() > Some(0), "{vera}");
        assert_eq!(vera["seen_ms"], Value::Null);
        // Nothing signs in as vera before she chooses her password.
        let anon = Client::anonymous(&w.app);
        for guess in ["", PASSWORD] {
            let r = anon
                .post(
                    "/api/v1/auth/login",
                    json!({ "username": "vera", "password": guess }),
                )
                .await;
            assert_ne!(r.status, StatusCode::OK, "{}: {guess:?}", w.name);
        }
        // A short password is refused and the link still works.
        let short = anon
            .post(
                "/api/v1/invitations/accept",
                json!({ "token": token, "password": "short" }),
            )
            .await;
        assert_eq!(short.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", w.name);
        let ok = anon
            .post(
                "/api/v1/invitations/accept",
                json!({ "token": token, "password": "vera's own long password" }),
            )
            .await;
        assert_eq!(ok.status, StatusCode::OK, "{}: {}", w.name, ok.json);
        assert_eq!(ok.json["username"], "vera");
        // Once only.
        let twice = anon
            .post(
                "/api/v1/invitations/accept",
                json!({ "token": token, "password": "someone else's password" }),
            )
            .await;
        assert_eq!(twice.status, StatusCode::NOT_FOUND, "{}", w.name);
        let vera = Client::login(&w.app, "vera", "vera's own long password").await;
        let me = vera.get("/api/v1/auth/me").await;
        assert_eq!(me.json["roles"], json!(["viewer"]), "{}", w.name);
        let waiting = admin.get("/api/v1/users").await.json;
        let row = waiting
            .as_array()
            .and_then(|a| a.iter().find(|u| u["username"] == "vera").cloned())
            .expect("vera");
        assert_eq!(row["invited_until_ms"], Value::Null, "{row}");
        assert!(row["seen_ms"].as_i64() > Some(0), "{row}");
        for action in ["invite_user", "accept_invitation"] {
            let (said, leaked) = audited(&admin, action, &token).await;
            assert_eq!((said, leaked), (1, false), "{}: {action}", w.name);
        }
    }
}

#[tokio::test]
async fn a_reset_ends_the_old_password_and_sessions_and_its_link_runs_out() {
    for w in worlds().await {
        let admin = Client::login(&w.app, "admin", PASSWORD).await;
        let carol = Client::login(&w.app, "carol", PASSWORD).await;
        let carol_id = carol.get("/api/v1/auth/me").await;
        assert_eq!(carol_id.status, StatusCode::OK);
        let list = admin.get("/api/v1/users").await.json;
        let id = list
            .as_array()
            .and_then(|a| a.iter().find(|u| u["username"] == "carol"))
            .and_then(|u| u["id"].as_i64())
            .expect("carol's id");
        // An administrator changes their own password with the one they have.
        let me = list
            .as_array()
            .and_then(|a| a.iter().find(|u| u["username"] == "admin"))
            .and_then(|u| u["id"].as_i64())
            .expect("admin's id");
        let own = admin
            .post(&format!("/api/v1/users/{me}/reset"), json!({}))
            .await;
        assert_eq!(own.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", w.name);
        let none = admin.post("/api/v1/users/999999/reset", json!({})).await;
        assert_eq!(none.status, StatusCode::NOT_FOUND, "{}", w.name);
        let first = admin
            .post(&format!("/api/v1/users/{id}/reset"), json!({}))
            .await;
        assert_eq!(first.status, StatusCode::OK, "{}: {}", w.name, first.json);
        assert_eq!(
            carol.get("/api/v1/auth/me").await.status,
            StatusCode::UNAUTHORIZED,
            "{}: her sessions ended",
            w.name
        );
        let anon = Client::anonymous(&w.app);
        let old = anon
            .post(
                "/api/v1/auth/login",
                json!({ "username": "carol", "password": PASSWORD }),
            )
            .await;
        assert_eq!(
            old.status,
            StatusCode::UNAUTHORIZED,
            "{}: the old password",
            w.name
        );
        // A second reset withdraws the first link.
        let second = admin
            .post(&format!("/api/v1/users/{id}/reset"), json!({}))
            .await;
        let token_of = |r: &Value| {
            r["path"]
                .as_str()
                .and_then(|p| p.strip_prefix("/invite/"))
                .expect("link")
                .to_owned()
        };
        let (withdrawn, token) = (token_of(&first.json), token_of(&second.json));
        let r = anon
            .post(
                "/api/v1/invitations/accept",
                json!({ "token": withdrawn, "password": "carol's new password" }),
            )
            .await;
        assert_eq!(r.status, StatusCode::NOT_FOUND, "{}: withdrawn", w.name);
        // A link past its end works no more.
        sqlx::query("UPDATE users SET invite_expires_ms = 1 WHERE id = $1")
            .bind(id)
            .execute(w.store.pool())
            .await
            .expect("age the link");
        let r = anon
            .post(
                "/api/v1/invitations/accept",
                json!({ "token": token, "password": "carol's new password" }),
            )
            .await;
        assert_eq!(r.status, StatusCode::NOT_FOUND, "{}: run out", w.name);
        let third = admin
            .post(&format!("/api/v1/users/{id}/reset"), json!({}))
            .await;
        let token = token_of(&third.json);
        let r = anon
            .post(
                "/api/v1/invitations/accept",
                json!({ "token": token, "password": "carol's new password" }),
            )
            .await;
        assert_eq!(r.status, StatusCode::OK, "{}: {}", w.name, r.json);
        Client::login(&w.app, "carol", "carol's new password").await;
        let (said, leaked) = audited(&admin, "reset_password", &token).await;
        assert_eq!((said, leaked), (3, false), "{}", w.name);
    }
}
