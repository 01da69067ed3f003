//! Photos over time, on SQLite and PostgreSQL, with the sweep's clock set
//! by the test: a photo past the retention setting loses its bytes, the
//! analysis made from it stays readable with its risks and says the photo
//! was removed, asking for the photo answers 410, and the audit says what
//! went and why.

use crate::alerts::{analyse_in, make_room};
use crate::caregiver_api::{Client, PASSWORD, World, fixture, png, worlds};
use axum::http::StatusCode;
use http_body_util::BodyExt;
use mars_server::service::retention::{Retention, sweep};
use serde_json::{Value, json};
use tower::ServiceExt;

const DAY_MS: i64 = 86_400_000;

#[tokio::test]
async fn photos_past_their_days_go_and_the_analyses_stay_readable() {
    for w in worlds().await {
        let name = &w.name;
        let Photographed {
            carol,
            hash,
            analysis,
            site,
        } = photographed(&w).await;
        let report = mars_storage::testing::doorway_report();
        let risks = serde_json::to_value(&report.risks).expect("risks");
        let now = mars_storage::now_ms();
        let thirty = Retention {
            photos_days: Some(30),
            analyses_days: None,
            alerts_days: None,
        };

        let (_, html) = page(&site, &carol, analysis).await;
        assert!(
            html.contains(&format!("/api/v1/photos/{hash}")),
            "{name}: the page shows the photo"
        );

        // Twenty-nine days on, nothing goes.
        let gone = sweep(&w.store, thirty, now + 29 * DAY_MS)
            .await
            .expect("sweep");
        assert!(gone.photos.is_empty(), "{name}: {gone:?}");
        let photo = carol.get(&format!("/api/v1/photos/{hash}")).await;
        assert_eq!(photo.status, StatusCode::OK, "{name}");
        // Kept for ever when the setting says 0 days.
        let kept = sweep(
            &w.store,
            Retention {
                photos_days: None,
                ..thirty
            },
            now + 900 * DAY_MS,
        )
        .await
        .expect("sweep");
        assert!(kept.photos.is_empty(), "{name}");

        // Thirty-one days on, the photo goes; the analysis stays.
        let gone = sweep(&w.store, thirty, now + 31 * DAY_MS)
            .await
            .expect("sweep");
        assert_eq!(
            gone.photos.as_slice(),
            std::slice::from_ref(&hash),
            "{name}"
        );
        let photo = carol.get(&format!("/api/v1/photos/{hash}")).await;
        assert_eq!(photo.status, StatusCode::GONE, "{name}: {}", photo.json);
        assert_eq!(
            photo.json["error"],
            format!(
                "photo {hash} was removed under the retention setting; the analyses that used it keep their scene and risks"
            ),
            "{name}"
        );
        let a = carol.get(&format!("/api/v1/analyses/{analysis}")).await;
        assert_eq!(a.status, StatusCode::OK, "{name}: {}", a.json);
        assert_eq!(a.json["photo_hash"], json!(hash), "{name}");
        assert_eq!(
            a.json["photo_removed_ms"],
            json!(now + 31 * DAY_MS),
            "{name}"
        );
        assert_eq!(a.json["report"]["risks"], risks, "{name}: the risks stay");
        assert!(a.json["plan"]["id"].is_string(), "{name}: the plan stays");
        // Its page says so where the photo was.
        let (status, html) = page(&site, &carol, analysis).await;
        assert_eq!(status, StatusCode::OK, "{name}");
        assert!(
            html.contains("The photo was removed on ")
                && html.contains(
                    "under the retention setting. What MARS saw in it, the risks and the plan stay."
                ),
            "{name}: {html}"
        );
        assert!(html.contains("Ranked risks"), "{name}");
        assert!(
            !html.contains(&format!("/api/v1/photos/{hash}")),
            "{name}: the page still shows the photo"
        );
        // A new analysis of the removed photo is refused the same way.
        let again = carol
            .post("/api/v1/analyses", json!({ "photo": hash }))
            .await;
        assert_eq!(again.status, StatusCode::GONE, "{name}: {}", again.json);

        // The audit says how many went, which and why, by whom.
        let admin = Client::login(&w.app, "admin", PASSWORD).await;
        let audit = admin.get("/api/v1/audit").await;
        let rows: Vec<_> = audit
            .json
            .as_array()
            .expect("entries")
            .iter()
            .filter(|e| e["action"] == "photos_removed")
            .cloned()
            .collect();
        assert_eq!(rows.len(), 1, "{name}: {rows:?}");
        assert_eq!(rows[0]["actor"], "system", "{name}");
        assert_eq!(
            rows[0]["detail"],
            format!(
                "1 photo(s) stored more than 30 days ago, past the retention setting (photos: 30 days): {hash}"
            ),
            "{name}"
        );
    }
}

/// The analysis page `id` as `who` sees it: the status and the HTML.
async fn page(site: &axum::Router, who: &Client, id: i64) -> (StatusCode, String) {
    page_at(site, who, &format!("/analyses/{id}")).await
}

/// The page at `path` as `who` reads it: status and HTML.
async fn page_at(site: &axum::Router, who: &Client, path: &str) -> (StatusCode, String) {
    let res = site
        .clone()
        .oneshot(
            axum::http::Request::get(path)
                .header(
                    axum::http::header::COOKIE,
                    who.cookie.clone().expect("cookie"),
                )
                .header(axum::http::header::ACCEPT, "text/html")
                .body(axum::body::Body::empty())
                .expect("request"),
        )
        .await
        .expect("page");
    let status = res.status();
    let html = res.into_body().collect().await.expect("body").to_bytes();
    (status, String::from_utf8_lossy(&html).into_owned())
}

#[tokio::test]
async fn a_caregiver_erases_a_photo_from_the_analysis_page_and_the_analysis_stays() {
    for w in worlds().await {
        let name = &w.name;
        let Photographed {
            carol,
            hash,
            analysis,
            site,
        } = photographed(&w).await;
        // The page spells out what erasing takes along before it is done.
        let (_, html) = page(&site, &carol, analysis).await;
        let action = format!("/ui/photos/{hash}/erase");
        assert!(html.contains(&action), "{name}: no erase form");
        assert!(
            html.contains("What MARS saw in it, the risks, the plan and the audit log stay"),
            "{name}"
        );

        // Erased through the page's form, as a keyboard user submits it.
        let to = confirm(&site, &carol, &action, &format!("/analyses/{analysis}")).await;
        assert_eq!(
            to,
            format!("/analyses/{analysis}?notice=photo_erased"),
            "{name}"
        );
        let photo = carol.get(&format!("/api/v1/photos/{hash}")).await;
        assert_eq!(photo.status, StatusCode::GONE, "{name}");
        let a = carol.get(&format!("/api/v1/analyses/{analysis}")).await;
        assert_eq!(a.status, StatusCode::OK, "{name}");
        assert!(a.json["photo_removed_ms"].is_i64(), "{name}: {}", a.json);
        let (_, html) = page(&site, &carol, analysis).await;
        assert!(html.contains("The photo was removed on "), "{name}");
        assert!(!html.contains(&action), "{name}: nothing left to erase");
        // Erasing again says it is gone.
        let again = carol
            .post(&format!("/api/v1/photos/{hash}/erase"), json!({}))
            .await;
        assert_eq!(again.status, StatusCode::GONE, "{name}: {}", again.json);
        let unknown = carol
            .post(
                &format!("/api/v1/photos/{}/erase", "0".repeat(64)),
                json!({}),
            )
            .await;
        assert_eq!(unknown.status, StatusCode::NOT_FOUND, "{name}");

        let audit = w.store.audit_log().await.expect("audit");
        let rows: Vec<_> = audit
            .iter()
            .filter(|e| e.action == "photo_erased")
            .collect();
        assert_eq!(rows.len(), 1, "{name}: {rows:?}");
        assert_eq!(rows[0].actor.to_string(), "user:carol", "{name}");
        assert_eq!(
            rows[0].subject.to_string(),
            format!("photo:{hash}"),
            "{name}"
        );
        assert_eq!(
            rows[0].detail, "erased by hand; 1 analysis(es) keep their scene, risks and plan",
            "{name}"
        );
    }
}

/// A photo carol uploaded and an analysis of it, with the site to see its page.
struct Photographed {
    carol: Client,
    hash: String,
    analysis: i64,
    site: axum::Router,
}

async fn photographed(w: &World) -> Photographed {
    let carol = Client::login(&w.app, "carol", PASSWORD).await;
    let up = carol
        .raw(
            "POST",
            "/api/v1/photos",
            Some("image/png"),
            png(64, 48),
            true,
        )
        .await;
    assert_eq!(up.status, StatusCode::CREATED, "{}: {}", w.name, up.json);
    let hash = up.json["hash"].as_str().expect("hash").to_owned();
    let analysis = mars_storage::testing::stored_analysis(
        &w.store,
        &mars_storage::testing::doorway_report(),
        Some(&hash),
        None,
    )
    .await
    .id;
    let site = mars_server::http::site(
        mars_server::state::AppState::new(w.store.clone(), Default::default()),
        &std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../target/site"),
    );
    Photographed {
        carol,
        hash,
        analysis,
        site,
    }
}

/// Submits the confirmed form at `action` as `who`, returning to `back`,
/// as a keyboard user does: where the answer sends the browser.
async fn confirm(site: &axum::Router, who: &Client, action: &str, back: &str) -> String {
    let form = serde_urlencoded::to_string([
        ("csrf", who.csrf().as_str()),
        ("back", back),
        ("confirm", "on"),
    ])
    .expect("form");
    let res = site
        .clone()
        .oneshot(
            axum::http::Request::post(action)
                .header(
                    axum::http::header::COOKIE,
                    who.cookie.clone().expect("cookie"),
                )
                .header(
                    axum::http::header::CONTENT_TYPE,
                    "application/x-www-form-urlencoded",
                )
                .body(axum::body::Body::from(form))
                .expect("request"),
        )
        .await
        .expect("answer");
    assert_eq!(res.status(), StatusCode::SEE_OTHER);
    res.headers()[axum::http::header::LOCATION]
        .to_str()
        .expect("location")
        .to_owned()
}

#[tokio::test]
async fn a_caregiver_erases_an_analysis_with_its_versions_plans_and_unshared_photo() {
    for w in worlds().await {
        let name = &w.name;
        let Photographed {
            carol,
            hash,
            analysis,
            site,
        } = photographed(&w).await;
        // A version of it, and another analysis of the same photo that a robot works on.
        let version = corrected_once(&carol, analysis).await;
        let other = mars_storage::testing::stored_analysis(
            &w.store,
            &mars_storage::testing::doorway_report(),
            Some(&hash),
            None,
        )
        .await
        .id;
        let admin = Client::login(&w.app, "admin", PASSWORD).await;
        let robot = register(&admin).await;
        let approved = carol
            .post(
                &format!("/api/v1/plans/plan-{other}/approve"),
                json!({ "robot_id": robot }),
            )
            .await;
        assert_eq!(approved.status, StatusCode::OK, "{name}: {}", approved.json);
        let refused = carol
            .post(&format!("/api/v1/analyses/{other}/erase"), json!({}))
            .await;
        conflict(&refused, "cancel the plan first", name);
        let none = carol.post("/api/v1/analyses/999999/erase", json!({})).await;
        assert_eq!(none.status, StatusCode::NOT_FOUND, "{name}");

        // The page spells out what goes; its form erases both versions.
        let (_, html) = page(&site, &carol, version).await;
        let action = format!("/ui/analyses/{version}/erase");
        assert!(html.contains(&action), "{name}: no erase form");
        assert!(html.contains("with every version of it"), "{name}");
        let to = confirm(&site, &carol, &action, &format!("/analyses/{version}")).await;
        assert_eq!(to, "/?notice=analysis_erased", "{name}");
        for id in [analysis, version] {
            let a = carol.get(&format!("/api/v1/analyses/{id}")).await;
            assert_eq!(a.status, StatusCode::NOT_FOUND, "{name}: {id}");
        }
        assert_eq!(
            carol
                .get(&format!("/api/v1/plans/plan-{analysis}"))
                .await
                .status,
            StatusCode::NOT_FOUND,
            "{name}: its plans went with it"
        );
        // The photo stays while the other analysis uses it.
        let photo = carol.get(&format!("/api/v1/photos/{hash}")).await;
        assert_eq!(photo.status, StatusCode::OK, "{name}");

        // Cancelled, the other goes too, and the photo with it.
        let r = carol
            .post(&format!("/api/v1/plans/plan-{other}/cancel"), json!({}))
            .await;
        assert_eq!(r.status, StatusCode::OK, "{name}: {}", r.json);
        let erased = carol
            .post(&format!("/api/v1/analyses/{other}/erase"), json!({}))
            .await;
        assert_eq!(erased.status, StatusCode::OK, "{name}: {}", erased.json);
        assert_eq!(erased.json["analyses"], json!([other]), "{name}");
        assert_eq!(erased.json["photos"], 1, "{name}");
        assert!(
            erased.json["commands"].as_u64() > Some(0),
            "{name}: {}",
            erased.json
        );
        let photo = carol.get(&format!("/api/v1/photos/{hash}")).await;
        assert_eq!(photo.status, StatusCode::GONE, "{name}");
        let audit = admin.get("/api/v1/audit?limit=20").await.json;
        let lines: Vec<&Value> = audit
            .as_array()
            .map(|a| {
                a.iter()
                    .filter(|e| e["action"] == "erase_analysis")
                    .collect()
            })
            .unwrap_or_default();
        assert_eq!(lines.len(), 2, "{name}: {audit}");
        assert!(
            lines.iter().any(|e| e["detail"]
                .as_str()
                .is_some_and(|d| d.starts_with(&format!("2 version(s) ({analysis}, {version})")))),
            "{name}: {lines:?}"
        );
        assert!(
            lines.iter().all(|e| !e.to_string().contains("chair")),
            "{name}: what MARS saw is not in the audit log: {lines:?}"
        );
    }
}

/// Asserts `reply` is a 409 whose error says `says`.
fn conflict(reply: &crate::caregiver_api::Reply, says: &str, name: &str) {
    assert_eq!(reply.status, StatusCode::CONFLICT, "{name}: {}", reply.json);
    assert!(
        reply.json["error"]
            .as_str()
            .is_some_and(|e| e.contains(says)),
        "{name}: {}",
        reply.json
    );
}

/// A new version of analysis `id` by one correction (an answer) as `who`: its id.
async fn corrected_once(who: &Client, id: i64) -> i64 {
    let corrected = who
        .post(
            &format!("/api/v1/analyses/{id}/corrections"),
            json!({ "corrections": [{ "kind": "answer", "family": "stairs", "present": false }] }),
        )
        .await;
    assert_eq!(corrected.status, StatusCode::CREATED, "{}", corrected.json);
    corrected.json["analysis"]["id"].as_i64().expect("version")
}

/// A robot registered by the administrator `admin`: its id.
async fn register(admin: &Client) -> i64 {
    admin
        .post("/api/v1/robots", json!({ "name": "robo" }))
        .await
        .json["id"]
        .as_i64()
        .expect("robot")
}

/// `id`'s analysis as carol reads it: the status.
async fn status_of(c: &Client, id: i64) -> StatusCode {
    c.get(&format!("/api/v1/analyses/{id}")).await.status
}

#[tokio::test]
async fn analyses_and_alerts_past_their_days_go_with_what_hangs_on_them() {
    for w in worlds().await {
        let name = &w.name;
        let carol = Client::login(&w.app, "carol", PASSWORD).await;
        let admin = Client::login(&w.app, "admin", PASSWORD).await;
        let robot = register(&admin).await;
        // A fall in the hall (an alert names it), a doorway corrected once
        // (two versions, a draft plan), and a doorway a robot is working on.
        let room = make_room(&carol, "hall").await;
        let fall = analyse_in(&carol, "person-lying-on-floor", room).await;
        let doorway = carol
            .post(
                "/api/v1/analyses",
                json!({ "scene": fixture("doorway-blocked-by-chair") }),
            )
            .await
            .json["id"]
            .as_i64()
            .expect("analysis");
        let version = corrected_once(&carol, doorway).await;
        let running = carol
            .post(
                "/api/v1/analyses",
                json!({ "scene": fixture("doorway-blocked-by-chair") }),
            )
            .await
            .json;
        let plan = running["plan"]["id"].as_str().expect("plan").to_owned();
        let approved = carol
            .post(
                &format!("/api/v1/plans/{plan}/approve"),
                json!({ "robot_id": robot }),
            )
            .await;
        assert_eq!(approved.status, StatusCode::OK, "{name}: {}", approved.json);
        let running = running["id"].as_i64().expect("analysis");
        // Each doorway raised a warning; the two are resolved, the fall's is not.
        let alerts = carol.get("/api/v1/alerts").await.json;
        let alert_of = |analysis: i64| {
            alerts
                .as_array()
                .and_then(|a| {
                    a.iter()
                        .find(|x| x["first_analysis_id"] == analysis)
                        .and_then(|x| x["id"].as_i64())
                })
                .unwrap_or_else(|| panic!("{name}: no alert of analysis {analysis}: {alerts}"))
        };
        let (doorway_alert, running_alert, fall_alert) =
            (alert_of(doorway), alert_of(running), alert_of(fall));
        let resolve = async |alert: i64| {
            let r = carol
                .post(
                    &format!("/api/v1/alerts/{alert}/resolve"),
                    json!({ "reason": "seen to" }),
                )
                .await;
            assert_eq!(r.status, StatusCode::OK, "{name}: {}", r.json);
        };
        resolve(doorway_alert).await;
        resolve(running_alert).await;
        let now = mars_storage::now_ms();
        let year = Retention {
            photos_days: None,
            analyses_days: Some(365),
            alerts_days: Some(365),
        };

        // 364 days on, nothing goes. 366 days on, the resolved alerts go,
        // then the corrected doorway, whole; the robot works on the other
        // doorway, and the fall's alert, open, keeps its evidence.
        let kept = sweep(&w.store, year, now + 364 * DAY_MS)
            .await
            .expect("sweep");
        assert!(kept.is_empty(), "{name}: {kept:?}");
        let swept = sweep(&w.store, year, now + 366 * DAY_MS)
            .await
            .expect("sweep");
        assert_eq!(swept.alerts, vec![doorway_alert, running_alert], "{name}");
        assert_eq!(swept.analyses, vec![doorway, version], "{name}");
        for (id, status) in [
            (doorway, StatusCode::NOT_FOUND),
            (version, StatusCode::NOT_FOUND),
            (fall, StatusCode::OK),
            (running, StatusCode::OK),
        ] {
            assert_eq!(status_of(&carol, id).await, status, "{name}: analysis {id}");
        }
        let gone_plan = carol.get(&format!("/api/v1/plans/plan-{doorway}")).await;
        assert_eq!(gone_plan.status, StatusCode::NOT_FOUND, "{name}");
        assert_eq!(
            carol
                .get(&format!("/api/v1/alerts/{doorway_alert}"))
                .await
                .status,
            StatusCode::NOT_FOUND,
            "{name}"
        );
        // Resolved now, the fall's alert is kept its days, and its evidence with it.
        resolve(fall_alert).await;
        let swept = sweep(&w.store, year, now + 364 * DAY_MS)
            .await
            .expect("sweep");
        assert!(swept.is_empty(), "{name}: {swept:?}");
        let swept = sweep(&w.store, year, now + 366 * DAY_MS)
            .await
            .expect("sweep");
        assert_eq!(swept.alerts, vec![fall_alert], "{name}");
        assert_eq!(swept.analyses, vec![fall], "{name}");
        assert_eq!(
            status_of(&carol, running).await,
            StatusCode::OK,
            "{name}: the robot's work stays"
        );
        // The audit log says what went, by id, and is itself kept.
        let audit = admin.get("/api/v1/audit?limit=50").await.json;
        let said = |action: &str| {
            audit
                .as_array()
                .map(|a| {
                    a.iter()
                        .filter(|e| e["action"] == action)
                        .filter_map(|e| e["detail"].as_str().map(str::to_owned))
                        .collect::<Vec<_>>()
                })
                .unwrap_or_default()
        };
        let analyses = said("analyses_removed");
        assert_eq!(analyses.len(), 2, "{name}: {analyses:?}");
        assert!(
            analyses
                .iter()
                .any(|d| d.ends_with(&format!(": {doorway}, {version}"))
                    && d.contains("with 2 plan(s)")),
            "{name}: {analyses:?}"
        );
        assert_eq!(said("alerts_removed").len(), 2, "{name}");
    }
}

#[tokio::test]
async fn a_caregiver_erases_a_room_with_everything_kept_of_it_once_its_alerts_are_resolved() {
    for w in worlds().await {
        let name = &w.name;
        let Photographed { carol, site, .. } = photographed(&w).await;
        let admin = Client::login(&w.app, "admin", PASSWORD).await;
        let robot = register(&admin).await;
        // The hall: a fall (a critical alert), a doorway corrected once (a
        // warning, two versions), a fact, a watch, a robot that files there.
        // The kitchen, which nothing here touches.
        let hall = make_room(&carol, "hall").await;
        let kitchen = make_room(&carol, "kitchen").await;
        let fall = analyse_in(&carol, "person-lying-on-floor", hall).await;
        let doorway = analyse_in(&carol, "doorway-blocked-by-chair", hall).await;
        let version = corrected_once(&carol, doorway).await;
        let kept = analyse_in(&carol, "doorway-blocked-by-chair", kitchen).await;
        let fact = carol
            .post(
                &format!("/api/v1/rooms/{hall}/facts"),
                json!({ "facts": [{ "kind": "hazard", "label": "stairs", "box_px": [10, 10, 40, 40] }] }),
            )
            .await;
        assert_eq!(fact.status, StatusCode::CREATED, "{name}: {}", fact.json);
        let watch = carol
            .post(
                &format!("/api/v1/rooms/{hall}/watches"),
                json!({ "kind": "camera", "url": "http://cam/x.jpg", "every_s": 60 }),
            )
            .await;
        assert_eq!(watch.status, StatusCode::CREATED, "{name}: {}", watch.json);
        let assigned = admin
            .post(
                &format!("/api/v1/robots/{robot}/rooms"),
                json!({ "room_ids": [hall, kitchen] }),
            )
            .await;
        assert_eq!(assigned.status, StatusCode::OK, "{name}: {}", assigned.json);
        let approved = carol
            .post(
                &format!("/api/v1/plans/plan-{version}/approve"),
                json!({ "robot_id": robot }),
            )
            .await;
        assert_eq!(approved.status, StatusCode::OK, "{name}: {}", approved.json);
        // An alert's id, and whether it is still open or taken on.
        let alerts_of = async |room: i64| -> Vec<(i64, bool)> {
            let list = carol.get("/api/v1/alerts").await.json;
            list.as_array()
                .into_iter()
                .flatten()
                .filter(|a| a["room_id"] == room)
                .filter_map(|a| Some((a["id"].as_i64()?, a["state"] != "resolved")))
                .collect()
        };
        let hall_alerts = alerts_of(hall).await;
        let kitchen_alerts = alerts_of(kitchen).await;
        assert!(
            hall_alerts.len() >= 2
                && hall_alerts.iter().any(|(_, open)| *open)
                && !kitchen_alerts.is_empty(),
            "{name}: {hall_alerts:?} {kitchen_alerts:?}"
        );

        // The home page says what erasing the hall takes along.
        let (_, html) = page_at(&site, &carol, "/").await;
        let action = format!("/ui/rooms/{hall}/erase");
        assert!(html.contains(&action), "{name}: no erase form");
        for words in [
            "2 analyses (every version",
            &format!("{} alerts with their timelines", hall_alerts.len()),
            "1 watch,",
            "1 standing fact,",
            "1 robot assignment",
            "not resolved",
        ] {
            assert!(html.contains(words), "{name}: the form says {words:?}");
        }

        // Refused while an alert about it is open, then while the robot works.
        let erase = format!("/api/v1/rooms/{hall}/erase");
        let refused = carol.post(&erase, json!({})).await;
        conflict(&refused, "resolve it first", name);
        for (alert, _) in hall_alerts.iter().filter(|(_, open)| *open) {
            let r = carol
                .post(
                    &format!("/api/v1/alerts/{alert}/resolve"),
                    json!({ "reason": "seen to" }),
                )
                .await;
            assert_eq!(r.status, StatusCode::OK, "{name}: {}", r.json);
        }
        let refused = carol.post(&erase, json!({})).await;
        conflict(&refused, "cancel the plan first", name);
        let none = carol.post("/api/v1/rooms/999999/erase", json!({})).await;
        assert_eq!(none.status, StatusCode::NOT_FOUND, "{name}");
        let r = carol
            .post(&format!("/api/v1/plans/plan-{version}/cancel"), json!({}))
            .await;
        assert_eq!(r.status, StatusCode::OK, "{name}: {}", r.json);

        // The form erases it, and everything kept of it goes.
        let to = confirm(&site, &carol, &action, "/").await;
        assert_eq!(to, "/?notice=room_erased", "{name}");
        assert_eq!(
            carol.get(&format!("/api/v1/rooms/{hall}")).await.status,
            StatusCode::NOT_FOUND,
            "{name}"
        );
        for id in [fall, doorway, version] {
            assert_eq!(
                status_of(&carol, id).await,
                StatusCode::NOT_FOUND,
                "{name}: {id}"
            );
        }
        for (alert, _) in &hall_alerts {
            let a = carol.get(&format!("/api/v1/alerts/{alert}")).await;
            assert_eq!(a.status, StatusCode::NOT_FOUND, "{name}: alert {alert}");
        }
        let watches = carol.get("/api/v1/watches").await.json;
        assert_eq!(
            watches.as_array().map(Vec::len),
            Some(0),
            "{name}: {watches}"
        );
        let robots = admin.get("/api/v1/robots").await.json;
        let theirs = robots
            .as_array()
            .and_then(|r| r.iter().find(|x| x["id"] == robot))
            .map(|r| r["room_ids"].clone());
        assert_eq!(theirs, Some(json!([kitchen])), "{name}: {robots}");
        // The kitchen keeps its analysis and alert.
        assert_eq!(status_of(&carol, kept).await, StatusCode::OK, "{name}");
        assert_eq!(
            alerts_of(kitchen).await.len(),
            kitchen_alerts.len(),
            "{name}"
        );
        // The audit log says what went, by number, never the room's name.
        let audit = admin.get("/api/v1/audit?limit=50").await.json;
        let lines: Vec<&Value> = audit
            .as_array()
            .map(|a| a.iter().filter(|e| e["action"] == "erase_room").collect())
            .unwrap_or_default();
        assert_eq!(lines.len(), 1, "{name}: {audit}");
        let detail = lines[0]["detail"].as_str().unwrap_or("");
        assert!(
            detail.starts_with(&format!(
                "3 analysis version(s) ({fall}, {doorway}, {version})"
            )) && detail.contains("1 watch(es), 1 fact(s), 1 robot assignment(s)")
                && !detail.contains("hall"),
            "{name}: {detail}"
        );
    }
}
