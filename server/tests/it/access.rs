//! Who may call what, on SQLite and PostgreSQL: every route of the API with
//! the people it admits, written out here, held against the OpenAPI
//! document (the same routes, each saying who may call it) and against
//! the router itself, as each kind of person and with nobody signed in,
//! under both settings of what viewers may do. Then a viewer's day: they
//! see an analysis and its alert, take the alert on, stop a robot, answer
//! a question where allowed, and are refused a plan's approval, a
//! correction and a resolve, with nothing changed by a refusal.

use crate::alerts::{analyse_in, make_room, people_alerts};
use crate::caregiver_api::{Client, PASSWORD};
use crate::common;
use axum::body::Body;
use axum::http::{Request, StatusCode, header};
use http_body_util::BodyExt;
use mars_server::http::router;
use mars_server::service::access::ViewerRights;
use mars_server::state::{AppState, Settings};
use mars_storage::Store;
use mars_wire::{Actor, Role};
use serde_json::{Value, json};
use std::collections::BTreeSet;
use tower::ServiceExt;

/// Who asks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Who {
    Nobody,
    Viewer,
    Caregiver,
    Admin,
}

const PEOPLE: [Who; 4] = [Who::Nobody, Who::Viewer, Who::Caregiver, Who::Admin];

impl Who {
    fn account(self) -> Option<&'static str> {
        match self {
            Who::Nobody => None,
            Who::Viewer => Some("vera"),
            Who::Caregiver => Some("carol"),
            Who::Admin => Some("ivan"),
        }
    }
}

/// Every route, and who it admits: `anyone` (signed in or not), `people`
/// (every signed-in person), `robot` (a robot token, no person), or the
/// roles by name, `viewer+ack` and `viewer+answer` for a viewer the
/// administrator lets acknowledge or answer.
const ROUTES: &[(&str, &str, &str)] = &[
    ("GET", "/api/v1/status", "anyone"),
    ("GET", "/api/v1/openapi.json", "anyone"),
    ("POST", "/api/v1/auth/login", "anyone"),
    ("POST", "/api/v1/auth/logout", "people"),
    ("GET", "/api/v1/auth/me", "people"),
    ("POST", "/api/v1/auth/password", "people"),
    ("POST", "/api/v1/auth/logout-everywhere", "people"),
    ("GET", "/api/v1/auth/sessions", "people"),
    ("POST", "/api/v1/auth/sessions/{id}/end", "people"),
    ("GET", "/api/v1/events", "people"),
    ("GET", "/api/v1/users", "admin"),
    ("POST", "/api/v1/users", "admin"),
    ("POST", "/api/v1/users/{id}/reset", "admin"),
    ("POST", "/api/v1/users/{id}/roles", "admin"),
    ("POST", "/api/v1/invitations", "admin"),
    ("POST", "/api/v1/invitations/accept", "anyone"),
    ("POST", "/api/v1/users/{id}/disable", "admin"),
    ("POST", "/api/v1/users/{id}/enable", "admin"),
    ("GET", "/api/v1/robots", "people"),
    ("POST", "/api/v1/robots", "admin"),
    ("POST", "/api/v1/robots/{id}/stop", "people"),
    ("POST", "/api/v1/robots/{id}/resume", "caregiver"),
    ("POST", "/api/v1/robots/{id}/out-of-service", "caregiver"),
    ("POST", "/api/v1/robots/{id}/in-service", "caregiver"),
    ("POST", "/api/v1/robots/{id}/token", "admin"),
    ("POST", "/api/v1/robots/{id}/revoke", "admin"),
    ("POST", "/api/v1/robots/{id}/rooms", "admin"),
    ("GET", "/api/v1/plans/{id}", "people"),
    ("POST", "/api/v1/plans/{id}/approve", "caregiver"),
    ("POST", "/api/v1/plans/{id}/reject", "caregiver"),
    ("POST", "/api/v1/plans/{id}/cancel", "caregiver"),
    ("POST", "/api/v1/plans/{id}/retry", "caregiver"),
    ("POST", "/api/v1/plans/{id}/skip", "caregiver"),
    ("GET", "/api/v1/profiles", "people"),
    ("POST", "/api/v1/profiles", "caregiver"),
    ("GET", "/api/v1/profiles/{id}", "people"),
    ("PUT", "/api/v1/profiles/{id}", "caregiver"),
    ("GET", "/api/v1/profile-versions/{id}", "people"),
    ("POST", "/api/v1/photos", "caregiver"),
    ("GET", "/api/v1/photos/{hash}", "people"),
    ("POST", "/api/v1/photos/{hash}/erase", "caregiver"),
    ("GET", "/api/v1/vocabulary", "people"),
    ("GET", "/api/v1/analyses", "people"),
    ("POST", "/api/v1/analyses", "caregiver"),
    ("POST", "/api/v1/analyses/trial", "caregiver"),
    ("GET", "/api/v1/analyses/{id}", "people"),
    ("POST", "/api/v1/analyses/{id}/rerun", "caregiver"),
    (
        "POST",
        "/api/v1/analyses/{id}/corrections",
        "caregiver viewer+answer",
    ),
    ("GET", "/api/v1/analyses/{id}/alerts", "people"),
    ("POST", "/api/v1/analyses/{id}/erase", "caregiver"),
    ("GET", "/api/v1/rooms", "people"),
    ("POST", "/api/v1/rooms", "caregiver"),
    ("GET", "/api/v1/rooms/{id}", "people"),
    ("POST", "/api/v1/rooms/{id}/facts", "caregiver"),
    (
        "POST",
        "/api/v1/rooms/{id}/facts/{fact}/remove",
        "caregiver",
    ),
    ("POST", "/api/v1/rooms/{id}/erase", "caregiver"),
    ("GET", "/api/v1/watches", "people"),
    ("GET", "/api/v1/rooms/{id}/watches", "people"),
    ("POST", "/api/v1/rooms/{id}/watches", "caregiver"),
    ("POST", "/api/v1/watches/{id}/look", "caregiver"),
    ("POST", "/api/v1/watches/{id}/remove", "caregiver"),
    ("GET", "/api/v1/alerts", "people"),
    ("GET", "/api/v1/alerts/{id}", "people"),
    (
        "POST",
        "/api/v1/alerts/{id}/acknowledge",
        "caregiver admin viewer+ack",
    ),
    ("POST", "/api/v1/alerts/{id}/resolve", "caregiver admin"),
    ("GET", "/api/v1/alerts/channels", "admin"),
    ("POST", "/api/v1/alerts/channels", "admin"),
    ("POST", "/api/v1/alerts/channels/{name}/remove", "admin"),
    ("POST", "/api/v1/alerts/channels/{name}/test", "admin"),
    ("GET", "/api/v1/alerts/contacts/me", "people"),
    ("POST", "/api/v1/alerts/contacts/me", "people"),
    ("POST", "/api/v1/alerts/contacts/me/remove", "people"),
    ("POST", "/api/v1/alerts/contacts/{name}/move", "admin"),
    ("GET", "/api/v1/audit", "caregiver admin"),
    ("GET", "/api/v1/export", "admin"),
    ("POST", "/api/v1/robot/state", "robot"),
    ("POST", "/api/v1/robot/lease", "robot"),
    ("POST", "/api/v1/robot/commands/{id}/heartbeat", "robot"),
    ("POST", "/api/v1/robot/commands/{id}/ack", "robot"),
    ("POST", "/api/v1/robot/observations", "robot"),
];

/// Whether `who` is let through to a route admitting `admits`, under `rights`.
fn admitted(admits: &str, who: Who, rights: ViewerRights) -> bool {
    let words: Vec<&str> = admits.split_whitespace().collect();
    let has = |w: &str| words.contains(&w);
    match who {
        Who::Nobody => has("anyone"),
        Who::Viewer => {
            has("anyone")
                || has("people")
                || (has("viewer+ack") && rights.acknowledge)
                || (has("viewer+answer") && rights.answer)
        }
        Who::Caregiver => has("anyone") || has("people") || has("caregiver"),
        Who::Admin => has("anyone") || has("people") || has("admin"),
    }
}

/// A store with the three accounts: vera (viewer), carol (caregiver), ivan
/// (administrator only).
async fn accounts(store: &Store) {
    for (name, role) in [
        ("vera", Role::Viewer),
        ("carol", Role::Caregiver),
        ("ivan", Role::Admin),
    ] {
        store
            .users()
            .create_user(name, PASSWORD, &[role], &Actor::from("test"))
            .await
            .expect("account");
    }
}

fn app(store: &Store, viewers: ViewerRights) -> axum::Router {
    router(AppState::new(
        store.clone(),
        Settings {
            viewers,
            ..Settings::default()
        },
    ))
}

/// One request as `session` (cookie and CSRF token) would send it, with
/// `{}` as the body of a POST or PUT: the status, and the error's text
/// when refused. An answer's body is read only when it is an error (the
/// event stream's never ends).
async fn ask(
    app: &axum::Router,
    method: &str,
    uri: &str,
    session: Option<&(String, String)>,
) -> (StatusCode, String) {
    let mut req = Request::builder().method(method).uri(uri);
    if let Some((cookie, csrf)) = session {
        req = req
            .header(header::COOKIE, cookie)
            .header("x-csrf-token", csrf);
    }
    let body = if method == "GET" {
        Body::empty()
    } else {
        req = req.header(header::CONTENT_TYPE, "application/json");
        Body::from("{}")
    };
    let res = app
        .clone()
        .oneshot(req.body(body).expect("request"))
        .await
        .expect("response");
    let status = res.status();
    if status.is_success() {
        return (status, String::new());
    }
    let bytes = res.into_body().collect().await.expect("body").to_bytes();
    let json: Value = serde_json::from_slice(&bytes).unwrap_or(Value::Null);
    (status, json["error"].as_str().unwrap_or("").to_owned())
}

/// The route with its placeholders filled by ids nothing has.
fn concrete(path: &str) -> String {
    path.replace("{id}", "999999")
        .replace("{fact}", "999999")
        .replace("{name}", "nosuch")
        .replace("{hash}", &"0".repeat(64))
}

#[tokio::test]
async fn every_route_admits_exactly_the_roles_its_row_names_and_the_document_says_so() {
    let expected: BTreeSet<(String, String)> = ROUTES
        .iter()
        .map(|(m, p, _)| (m.to_string(), p.to_string()))
        .collect();
    assert_eq!(expected.len(), ROUTES.len(), "a route listed twice");
    let doc = mars_server::http::routes::spec();
    let mut documented = BTreeSet::new();
    for (path, ops) in doc["paths"].as_object().expect("paths") {
        for (method, op) in ops.as_object().expect("operations") {
            let key = (method.to_ascii_uppercase(), path.clone());
            let admits = ROUTES
                .iter()
                .find(|(m, p, _)| (m.to_string(), p.to_string()) == key)
                .map(|r| r.2);
            let said = op["x-access"].as_str().unwrap_or("");
            if let Some(admits) = admits {
                // The document names exactly the roles the row names.
                for role in ["caregiver", "admin", "viewer"] {
                    assert_eq!(
                        said.contains(role),
                        admits.contains(role),
                        "{key:?}: the document says {said:?}, the table {admits:?}"
                    );
                }
            }
            documented.insert(key);
        }
    }
    assert_eq!(
        documented.difference(&expected).collect::<Vec<_>>(),
        Vec::<&(String, String)>::new(),
        "routes in the document that the table does not list"
    );
    assert_eq!(
        expected.difference(&documented).collect::<Vec<_>>(),
        Vec::<&(String, String)>::new(),
        "routes in the table that the document does not have"
    );

    let granted = ViewerRights {
        acknowledge: true,
        answer: true,
    };
    let withheld = ViewerRights {
        acknowledge: false,
        answer: false,
    };
    for (backend, store) in common::stores().await {
        accounts(&store).await;
        for rights in [granted, withheld] {
            let app = app(&store, rights);
            for who in PEOPLE {
                let mut session = match who.account() {
                    Some(name) => Some(common::sign_in(&app, name, PASSWORD).await),
                    None => None,
                };
                for (method, path, admits) in ROUTES {
                    let uri = concrete(path);
                    let (status, error) = ask(&app, method, &uri, session.as_ref()).await;
                    let case =
                        format!("{backend} {rights:?} {who:?} {method} {uri}: {status} {error:?}");
                    if admits.split_whitespace().any(|w| w == "robot") {
                        assert_eq!(status, StatusCode::UNAUTHORIZED, "{case}");
                        assert!(error.contains("token"), "{case}");
                    } else if admitted(admits, who, rights) {
                        assert!(
                            status != StatusCode::UNAUTHORIZED
                                && status != StatusCode::FORBIDDEN
                                && !status.is_server_error(),
                            "{case}: should be let through"
                        );
                    } else if who == Who::Nobody {
                        assert_eq!(status, StatusCode::UNAUTHORIZED, "{case}");
                    } else {
                        assert_eq!(status, StatusCode::FORBIDDEN, "{case}");
                        assert!(error.contains("role, which"), "{case}");
                    }
                    // Signing out ends this session: the next route gets a new one.
                    if path.starts_with("/api/v1/auth/logout") && status.is_success() {
                        session = Some(
                            common::sign_in(&app, who.account().expect("signed in"), PASSWORD)
                                .await,
                        );
                    }
                }
            }
        }
    }
}

#[tokio::test]
async fn a_viewer_sees_takes_an_alert_on_stops_a_robot_and_answers_only_where_allowed() {
    for (backend, store) in common::stores().await {
        accounts(&store).await;
        let default = app(&store, ViewerRights::default());
        let answering = app(
            &store,
            ViewerRights {
                acknowledge: false,
                answer: true,
            },
        );
        let carol = Client::login(&default, "carol", PASSWORD).await;
        let ivan = Client::login(&default, "ivan", PASSWORD).await;
        let vera = Client::login(&default, "vera", PASSWORD).await;
        let vera_answering = Client::login(&answering, "vera", PASSWORD).await;

        let me = vera.get("/api/v1/auth/me").await;
        assert_eq!(me.json["roles"], json!(["viewer"]), "{backend}");
        // The session tells the pages which controls to show.
        assert_eq!(
            (&me.json["may_acknowledge"], &me.json["may_answer"]),
            (&json!(true), &json!(false)),
            "{backend}"
        );
        let me = vera_answering.get("/api/v1/auth/me").await;
        assert_eq!(me.json["may_answer"], json!(true), "{backend}");
        let me = ivan.get("/api/v1/auth/me").await;
        assert_eq!(
            (&me.json["may_acknowledge"], &me.json["may_answer"]),
            (&json!(true), &json!(false)),
            "{backend}: an administrator acknowledges but corrects nothing"
        );
        // A viewer is only a viewer: a caregiver already sees all they see.
        let both = ivan
            .post(
                "/api/v1/users",
                json!({ "username": "vic", "password": PASSWORD, "roles": ["viewer", "caregiver"] }),
            )
            .await;
        assert_eq!(
            both.status,
            StatusCode::UNPROCESSABLE_ENTITY,
            "{backend}: {}",
            both.json
        );
        assert!(
            both.json["error"]
                .as_str()
                .unwrap_or("")
                .contains("a viewer holds no other role"),
            "{backend}: {}",
            both.json
        );
        let robot = ivan.post("/api/v1/robots", json!({ "name": "r1" })).await;
        assert_eq!(robot.status, StatusCode::CREATED, "{}", robot.json);
        let robot = robot.json["id"].as_i64().expect("robot");
        let hall = make_room(&carol, "hall").await;
        let analysis = analyse_in(&carol, "person-lying-on-floor", hall).await;

        // Sees the analysis, its plan and its alert.
        let seen = vera.get(&format!("/api/v1/analyses/{analysis}")).await;
        assert_eq!(seen.status, StatusCode::OK, "{backend}: {}", seen.json);
        let plan = seen.json["plan"]["id"].as_str().expect("plan").to_owned();
        let alerts = people_alerts(&vera.get("/api/v1/alerts?active=true").await.json, hall);
        assert_eq!(alerts.len(), 1, "{backend}: {alerts:?}");
        let alert = alerts[0]["id"].as_i64().expect("alert");

        // Refused what a caregiver decides, with nothing changed.
        let before = store.row_counts().await.expect("counts");
        let r = vera
            .post(
                &format!("/api/v1/plans/{plan}/approve"),
                json!({ "robot_id": robot }),
            )
            .await;
        assert_eq!(r.status, StatusCode::FORBIDDEN, "{backend}");
        assert_eq!(
            r.json["error"],
            "approving a plan needs the caregiver role, which vera does not have"
        );
        let r = vera
            .post(&format!("/api/v1/alerts/{alert}/resolve"), json!({}))
            .await;
        assert_eq!(r.status, StatusCode::FORBIDDEN, "{backend}: {}", r.json);
        let r = vera
            .post(
                &format!("/api/v1/analyses/{analysis}/corrections"),
                json!({ "corrections": [{ "kind": "answer", "family": "stairs", "present": false }] }),
            )
            .await;
        assert_eq!(r.status, StatusCode::FORBIDDEN, "{backend}: {}", r.json);
        assert!(
            r.json["error"]
                .as_str()
                .expect("why")
                .ends_with("viewers.answer does not let viewers"),
            "{}",
            r.json
        );
        let r = vera_answering
            .post(
                &format!("/api/v1/analyses/{analysis}/corrections"),
                json!({ "corrections": [
                    { "kind": "answer", "family": "stairs", "present": false },
                    { "kind": "posture", "posture": "standing" }
                ] }),
            )
            .await;
        assert_eq!(r.status, StatusCode::FORBIDDEN, "{backend}: {}", r.json);
        assert!(
            r.json["error"]
                .as_str()
                .expect("why")
                .contains("\"posture\""),
            "{}",
            r.json
        );
        let r = vera_answering
            .post(&format!("/api/v1/alerts/{alert}/acknowledge"), json!({}))
            .await;
        assert_eq!(r.status, StatusCode::FORBIDDEN, "{backend}: {}", r.json);
        assert_eq!(
            store.row_counts().await.expect("counts"),
            before,
            "{backend}: a refusal changes nothing"
        );

        // Takes the alert on, where allowed: in the audit log by name.
        let r = vera
            .post(
                &format!("/api/v1/alerts/{alert}/acknowledge"),
                json!({ "note": "calling her now" }),
            )
            .await;
        assert_eq!(r.status, StatusCode::OK, "{backend}: {}", r.json);
        assert_eq!(r.json["acknowledged"]["by"], "user:vera");

        // Answers a question, where allowed: a new version, kept for this analysis only.
        let r = vera_answering
            .post(
                &format!("/api/v1/analyses/{analysis}/corrections"),
                json!({ "corrections": [{ "kind": "answer", "family": "stairs", "present": false }] }),
            )
            .await;
        assert_eq!(r.status, StatusCode::CREATED, "{backend}: {}", r.json);
        let r = vera_answering
            .post(
                &format!(
                    "/api/v1/analyses/{}/corrections",
                    r.json["analysis"]["id"].as_i64().expect("new version")
                ),
                json!({ "corrections": [{ "kind": "answer", "family": "stairs", "present": true }], "remember": true }),
            )
            .await;
        assert_eq!(r.status, StatusCode::FORBIDDEN, "{backend}: {}", r.json);

        // The emergency stop is everyone's.
        let r = vera
            .post(&format!("/api/v1/robots/{robot}/stop"), json!({}))
            .await;
        assert_eq!(r.status, StatusCode::OK, "{backend}: {}", r.json);
        let r = vera
            .post(&format!("/api/v1/robots/{robot}/resume"), json!({}))
            .await;
        assert_eq!(r.status, StatusCode::FORBIDDEN, "{backend}: {}", r.json);

        let audit = store.audit_log().await.expect("audit");
        let by_vera: Vec<&str> = audit
            .iter()
            .filter(|e| e.actor.to_string() == "user:vera")
            .map(|e| e.action.as_str())
            .collect();
        for action in ["alert_acknowledged", "correct", "emergency_stop"] {
            assert!(
                by_vera.contains(&action),
                "{backend}: {action} in {by_vera:?}"
            );
        }
    }
}
