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

/// The id of account `name`, as the administrator's list gives it.
async fn account_id(admin: &Client, name: &str) -> i64 {
    let r = admin.get("/api/v1/users").await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.json);
    r.json
        .as_array()
        .and_then(|a| a.iter().find(|u| u["username"] == name))
        .and_then(|u| u["id"].as_i64())
        .unwrap_or_else(|| panic!("no account {name}: {}", r.json))
}

#[tokio::test]
async fn an_administrator_sets_the_roles_of_an_account_in_force_at_its_next_request() {
    for w in worlds().await {
        let admin = Client::login(&w.app, "admin", PASSWORD).await;
        let carol = Client::login(&w.app, "carol", PASSWORD).await;
        let carol_id = account_id(&admin, "carol").await;
        let roles = format!("/api/v1/users/{carol_id}/roles");
        let made = carol.post("/api/v1/rooms", json!({ "name": "Hall" })).await;
        assert_eq!(
            made.status,
            StatusCode::CREATED,
            "{}: {}",
            w.name,
            made.json
        );

        // carol becomes a viewer: her open session sees, and makes nothing.
        let r = admin.post(&roles, json!({ "roles": ["viewer"] })).await;
        assert_eq!(r.status, StatusCode::OK, "{}: {}", w.name, r.json);
        assert_eq!(r.json["roles"], json!(["viewer"]), "{}", w.name);
        assert_eq!(
            carol.get("/api/v1/auth/me").await.json["roles"],
            json!(["viewer"])
        );
        let refused = carol
            .post("/api/v1/rooms", json!({ "name": "Study" }))
            .await;
        assert_eq!(
            refused.status,
            StatusCode::FORBIDDEN,
            "{}: {}",
            w.name,
            refused.json
        );
        assert_eq!(carol.get("/api/v1/rooms").await.status, StatusCode::OK);

        // Roles an account cannot hold, an unknown account, your own.
        for (path, body, status) in [
            (
                roles.as_str(),
                json!({ "roles": ["viewer", "caregiver"] }),
                StatusCode::UNPROCESSABLE_ENTITY,
            ),
            (
                roles.as_str(),
                json!({ "roles": [] }),
                StatusCode::UNPROCESSABLE_ENTITY,
            ),
            (
                roles.as_str(),
                json!({ "roles": ["owner"] }),
                StatusCode::UNPROCESSABLE_ENTITY,
            ),
            (
                "/api/v1/users/999999/roles",
                json!({ "roles": ["viewer"] }),
                StatusCode::NOT_FOUND,
            ),
        ] {
            let r = admin.post(path, body.clone()).await;
            assert_eq!(r.status, status, "{}: {path} {body}: {}", w.name, r.json);
        }
        let own = format!("/api/v1/users/{}/roles", account_id(&admin, "admin").await);
        let r = admin.post(&own, json!({ "roles": ["caregiver"] })).await;
        assert_eq!(
            r.status,
            StatusCode::UNPROCESSABLE_ENTITY,
            "{}: {}",
            w.name,
            r.json
        );
        assert_eq!(
            carol.get("/api/v1/auth/me").await.json["roles"],
            json!(["viewer"]),
            "{}: refused changes change nothing",
            w.name
        );

        // Back to caregiver: the same session makes rooms again. Two
        // changes, two audit lines, each saying before and after; setting
        // the roles she holds already is no change.
        let r = admin.post(&roles, json!({ "roles": ["caregiver"] })).await;
        assert_eq!(r.status, StatusCode::OK, "{}: {}", w.name, r.json);
        let r = admin.post(&roles, json!({ "roles": ["caregiver"] })).await;
        assert_eq!(r.status, StatusCode::OK, "{}: {}", w.name, r.json);
        let made = carol
            .post("/api/v1/rooms", json!({ "name": "Study" }))
            .await;
        assert_eq!(
            made.status,
            StatusCode::CREATED,
            "{}: {}",
            w.name,
            made.json
        );
        let log = admin.get("/api/v1/audit?limit=500").await.json;
        let said: Vec<&str> = log
            .as_array()
            .into_iter()
            .flatten()
            .filter(|e| e["action"] == "set_roles")
            .filter_map(|e| e["detail"].as_str())
            .collect();
        assert_eq!(said.len(), 2, "{}: {said:?}", w.name);
        assert!(
            said.contains(&"caregiver -> viewer") && said.contains(&"viewer -> caregiver"),
            "{}: {said:?}",
            w.name
        );
    }
}

#[tokio::test]
async fn two_administrators_taking_the_role_from_each_other_at_once_leave_one() {
    for w in worlds().await {
        let admin = Client::login(&w.app, "admin", PASSWORD).await;
        let ivan = Client::login(&w.app, "ivan", PASSWORD).await;
        let (admin_id, ivan_id) = (
            account_id(&admin, "admin").await,
            account_id(&admin, "ivan").await,
        );
        let (to_ivan, to_admin) = (
            format!("/api/v1/users/{ivan_id}/roles"),
            format!("/api/v1/users/{admin_id}/roles"),
        );
        let demote = json!({ "roles": ["caregiver"] });
        let (a, b) = tokio::join!(
            admin.post(&to_ivan, demote.clone()),
            ivan.post(&to_admin, demote.clone()),
        );
        // One goes through; the other is refused as the last
        // administrator's, or at the door once its sender is no longer one.
        let refused = if a.status == StatusCode::OK { &b } else { &a };
        assert!(
            [a.status, b.status].contains(&StatusCode::OK)
                && (refused.status == StatusCode::CONFLICT
                    && refused.json["error"]
                        .as_str()
                        .is_some_and(|e| e.contains("last enabled administrator"))
                    || refused.status == StatusCode::FORBIDDEN),
            "{}: {} {} / {} {}",
            w.name,
            a.status,
            a.json,
            b.status,
            b.json
        );
        let admins: Vec<String> = w
            .store
            .users()
            .accounts()
            .await
            .expect("accounts")
            .into_iter()
            .filter(|u| u.roles.contains(&mars_wire::Role::Admin))
            .map(|u| u.username)
            .collect();
        assert_eq!(admins.len(), 1, "{}: {admins:?}", w.name);
    }
}
