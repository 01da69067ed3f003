//! Observations from robots, on SQLite and PostgreSQL: a robot files an
//! RGB-D frame of the ray-cast doorway world (`mars_sim::world`), so
//! what perception should measure is known exactly; the analysis carries
//! the robot's position and the map frame, its plan's commands come in
//! that frame; bad observations get a clear 4xx and store nothing.

use crate::caregiver_api::{Client, PASSWORD, approve, robot_call, send, shared_perception};
use crate::common;
use axum::body::Body;
use axum::http::{Request, StatusCode, header};
use mars_core::viewpoint::Viewpoint;
use mars_server::http::router;
use mars_server::state::{AppState, Settings};
use mars_sim::world::{BoxWorld, DOORWAY_GAP_CENTRE_M, DOORWAY_GAP_M};
use mars_storage::users::Role;
use mars_wire::Actor;
use serde_json::{Value, json};

const BOUNDARY: &str = "mars-observation-boundary";

/// A part of a multipart body: name, file name, content type, bytes.
type Part<'a> = (&'a str, Option<&'a str>, &'a str, Vec<u8>);

fn multipart(parts: &[Part<'_>]) -> Vec<u8> {
    let mut out = Vec::new();
    for (name, file, ct, bytes) in parts {
        out.extend_from_slice(format!("--{BOUNDARY}\r\n").as_bytes());
        let file = file.map_or(String::new(), |f| format!("; filename=\"{f}\""));
        out.extend_from_slice(
            format!("Content-Disposition: form-data; name=\"{name}\"{file}\r\nContent-Type: {ct}\r\n\r\n")
                .as_bytes(),
        );
        out.extend_from_slice(bytes);
        out.extend_from_slice(b"\r\n");
    }
    out.extend_from_slice(format!("--{BOUNDARY}--\r\n").as_bytes());
    out
}

async fn file(app: &axum::Router, token: &str, parts: &[Part<'_>]) -> (StatusCode, Value) {
    let req = Request::post("/api/v1/robot/observations")
        .header(header::AUTHORIZATION, format!("Bearer {token}"))
        .header(
            header::CONTENT_TYPE,
            format!("multipart/form-data; boundary={BOUNDARY}"),
        )
        .body(Body::from(multipart(parts)))
        .expect("request");
    let r = send(app, req).await;
    (r.status, r.json)
}

fn now_ms() -> i64 {
    mars_storage::now_ms()
}

/// The doorway world's observation: its JSON with the depth part's camera.
fn doorway_observation(room: Option<i64>) -> Value {
    let cam = BoxWorld::doorway_camera();
    json!({
        "room_id": room,
        "captured_ms": now_ms() - 500,
        "frame_id": "map",
        "camera": cam.pose,
        "robot": BoxWorld::doorway_robot(),
        "intrinsics": cam.matrix(),
        "depth": { "intrinsics": cam.matrix(), "encoding": "mm" },
    })
}

fn parts<'a>(observation: &Value, rgb: &[u8], depth: Option<&[u8]>) -> Vec<Part<'a>> {
    let mut p: Vec<Part<'a>> = vec![
        (
            "observation",
            None,
            "application/json",
            observation.to_string().into_bytes(),
        ),
        ("photo", Some("frame.png"), "image/png", rgb.to_vec()),
    ];
    if let Some(d) = depth {
        p.push(("depth", Some("depth.png"), "image/png", d.to_vec()));
    }
    p
}

/// Per backend: a router with perception, a signed-in caregiver, a robot and its token.
async fn worlds(
    settings: impl Fn() -> Settings,
) -> Vec<(
    String,
    mars_storage::Store,
    axum::Router,
    Client,
    i64,
    String,
)> {
    let Some(shared) = shared_perception() else {
        return Vec::new();
    };
    let mut out = Vec::new();
    for (name, store) in common::stores().await {
        store
            .users()
            .create_user("carol", PASSWORD, &[Role::Caregiver], &Actor::from("test"))
            .await
            .expect("carol");
        let (robot, token) = store.robots().register_robot("rover").await.expect("robot");
        let app = router(AppState::with_analyzer(
            store.clone(),
            settings(),
            shared.clone(),
        ));
        let carol = Client::login(&app, "carol", PASSWORD).await;
        out.push((name, store, app, carol, robot.0, token.expose().to_owned()));
    }
    out
}

#[tokio::test]
async fn a_robots_rgbd_frame_becomes_an_analysis_with_its_position_and_the_measured_doorway() {
    let frame = BoxWorld::doorway().render(&BoxWorld::doorway_camera());
    let (rgb, depth) = (frame.rgb_png(), frame.depth_png());
    for (name, store, app, carol, robot, token) in worlds(Settings::default).await {
        let room = carol.post("/api/v1/rooms", json!({ "name": "hall" })).await;
        assert_eq!(room.status, StatusCode::CREATED, "{name}: {}", room.json);
        let room = room.json["id"].as_i64().expect("room id");
        store
            .robots()
            .set_robot_rooms(
                mars_storage::robots::RobotId(robot),
                &[room],
                &Actor::from("test"),
            )
            .await
            .expect("assigned")
            .expect("robot and room exist");
        let (s, answer) = file(
            &app,
            &token,
            &parts(&doorway_observation(Some(room)), &rgb, Some(&depth)),
        )
        .await;
        assert_eq!(s, StatusCode::CREATED, "{name}: {answer}");
        let id = answer["analysis_id"].as_i64().expect("analysis id");
        let a = carol.get(&format!("/api/v1/analyses/{id}")).await;
        assert_eq!(a.status, StatusCode::OK);
        assert_eq!(a.json["created_by"], format!("robot:{robot}"), "{name}");
        assert_eq!(a.json["room_id"], room);
        assert!(
            a.json["depth_hash"].is_string(),
            "{name}: the depth image is kept"
        );
        let scene = &a.json["report"]["scene"];
        let view: Viewpoint =
            serde_json::from_value(scene["viewpoint"].clone()).expect("viewpoint");
        assert_eq!((view.frame_id.as_str(), view.robot_id), ("map", robot));
        // The robot stands 0.2 m behind its camera: (0, -0.2) in the view.
        let at = &scene["robot"]["position_m"];
        let (x, y) = (at[0].as_f64().expect("x"), at[1].as_f64().expect("y"));
        assert!(
            x.abs() < 1e-6 && (y + 0.2).abs() < 1e-6,
            "{name}: robot at {at}"
        );
        // The doorway measured in depth: 0.80 m wide, within a grid cell or two.
        let walkway = scene["passages"]
            .as_array()
            .expect("passages")
            .iter()
            .find(|p| p["id"] == "walkway-1")
            .unwrap_or_else(|| panic!("{name}: no walkway in {}", scene["passages"]));
        assert_eq!(walkway["width_m"]["source"], "depth", "{name}");
        let width = walkway["width_m"]["value_m"].as_f64().expect("width");
        assert!(
            (width - DOORWAY_GAP_M).abs() <= 0.1,
            "{name}: the doorway is {DOORWAY_GAP_M} m, measured {width}"
        );
        // Its route runs through the gap: the centreline, read in the map,
        // passes within 0.3 m of the gap's centre.
        let point = |p: &Value| {
            view.to_map(mars_core::geometry::FloorPoint::new(
                p[0].as_f64().expect("x"),
                p[1].as_f64().expect("y"),
            ))
        };
        let (from, to) = (
            point(&walkway["centerline"]["from"]),
            point(&walkway["centerline"]["to"]),
        );
        let off = distance_to_segment(DOORWAY_GAP_CENTRE_M, from, to);
        assert!(
            off < 0.3,
            "{name}: walkway {from:?} -> {to:?} misses the gap by {off:.2} m"
        );
        // Distances are measured, not assumed: the notes say depth gave the geometry.
        let notes = scene["notes"].to_string();
        assert!(
            notes.contains("geometry from the depth map"),
            "{name}: {notes}"
        );
        assert!(
            notes.contains(&format!("filed by robot {robot}")),
            "{name}: {notes}"
        );
        assert!(
            !notes.contains("the depth map puts the camera"),
            "{name}: depth and the robot agree on the camera's height: {notes}"
        );
        // A robot that puts its camera 0.6 m higher than depth finds it is
        // told so (filed without a room, so the plan above is not stale).
        let mut high = doorway_observation(None);
        high["camera"]["z_m"] = json!(1.6);
        let (s, other) = file(&app, &token, &parts(&high, &rgb, Some(&depth))).await;
        assert_eq!(s, StatusCode::CREATED, "{name}: {other}");
        let b = carol
            .get(&format!("/api/v1/analyses/{}", other["analysis_id"]))
            .await;
        let notes_b = b.json["report"]["scene"]["notes"].to_string();
        assert!(
            notes_b.contains(
                "the depth map puts the camera 1.00 m above the floor, the robot says 1.60 m"
            ),
            "{name}: {notes_b}"
        );
        // The draft plan waits for approval. The robot is told what MARS
        // could not check in this view, as the plan is: no person detector
        // sees a box world, so the people family stays unresolved.
        assert!(answer["plan_id"].is_string(), "{name}: no plan in {answer}");
        let unresolved = a.json["report"]["risks"]["coverage"]["unresolved"]
            .as_array()
            .map_or(0, Vec::len);
        assert!(
            unresolved > 0,
            "{name}: {}",
            a.json["report"]["risks"]["coverage"]
        );
        assert_eq!(answer["unresolved"], unresolved, "{name}: {answer}");
        assert_eq!(a.json["plan"]["status"], "draft");
        // The caregiver places the person near the camera and their goal
        // beyond the doorway: the new version's plan guides them through
        // it, and its commands are in the robot's map frame.
        let c = carol
            .post(
                &format!("/api/v1/analyses/{id}/corrections"),
                json!({"corrections": [
                    {"kind": "place", "what": "person", "at_px": [160, 225]},
                    {"kind": "place", "what": "goal", "at_px": [160, 110]}]}),
            )
            .await;
        assert_eq!(c.status, StatusCode::CREATED, "{name}: {}", c.json);
        let v2 = &c.json["analysis"];
        assert!(
            v2["report"]["scene"]["viewpoint"].is_object(),
            "{name}: the view is kept"
        );
        let plan = v2["plan"]["id"]
            .as_str()
            .unwrap_or_else(|| panic!("{name}: no plan in {v2}"));
        let ok = approve(&carol, plan, robot).await;
        assert_eq!(ok.status, StatusCode::OK, "{name}: {}", ok.json);
        // The robot leases its commands one by one, as it would run them.
        let mut frames = Vec::new();
        loop {
            let l = robot_call(&app, &token, "/api/v1/robot/lease", None).await;
            let l = (l.status, l.json);
            if l.0 == StatusCode::NO_CONTENT {
                break;
            }
            assert_eq!(l.0, StatusCode::OK, "{name}: {}", l.1);
            let cmd = &l.1["command"];
            if let Some(f) = cmd["kind"]["path"]["header"]["frame_id"].as_str() {
                frames.push(f.to_owned());
            }
            for z in cmd["zones"].as_array().into_iter().flatten() {
                frames.push(z["header"]["frame_id"].as_str().unwrap_or("").to_owned());
            }
            let ack = robot_call(
                &app,
                &token,
                &format!("/api/v1/robot/commands/{}/ack", l.1["id"]),
                Some(json!({ "lease_token": l.1["lease_token"], "outcome": "succeeded" })),
            )
            .await;
            assert_eq!(ack.status, StatusCode::OK, "{name}: {}", ack.json);
        }
        assert!(!frames.is_empty(), "{name}: the plan has paths or zones");
        assert!(frames.iter().all(|f| f == "map"), "{name}: {frames:?}");
        let plan = carol.get(&format!("/api/v1/plans/{plan}")).await;
        assert_eq!(plan.json["status"], "done", "{name}: {}", plan.json);
    }
}

fn distance_to_segment(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 {
        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p[0] - a[0] - t * dx).hypot(p[1] - a[1] - t * dy)
}

#[tokio::test]
async fn bad_observations_get_a_clear_error_and_store_nothing() {
    let frame = BoxWorld::doorway().render(&BoxWorld::doorway_camera());
    let (rgb, depth) = (frame.rgb_png(), frame.depth_png());
    let half = {
        let small = image::imageops::resize(
            &frame.depth_mm,
            160,
            120,
            image::imageops::FilterType::Nearest,
        );
        let mut out = std::io::Cursor::new(Vec::new());
        small
            .write_to(&mut out, image::ImageFormat::Png)
            .expect("png");
        out.into_inner()
    };
    let good = doorway_observation(None);
    let with = |k: &str, v: Value| {
        let mut o = good.clone();
        o[k] = v;
        o
    };
    let no_depth = {
        let mut o = good.clone();
        o.as_object_mut().expect("object").remove("depth");
        o
    };
    // Every try counts against the rate limit, refused or not: room for all of them.
    let roomy = || Settings {
        observations_per_min: 1000,
        ..Settings::default()
    };
    for (name, store, app, _carol, _robot, token) in worlds(roomy).await {
        let cases: Vec<(&str, Vec<Part<'_>>, StatusCode, &str)> = vec![
            (
                "another robot named in the body",
                parts(&with("robot_id", json!(99)), &rgb, Some(&depth)),
                StatusCode::UNPROCESSABLE_ENTITY,
                "unknown field `robot_id`",
            ),
            (
                "no photo",
                vec![(
                    "observation",
                    None,
                    "application/json",
                    good.to_string().into_bytes(),
                )],
                StatusCode::UNPROCESSABLE_ENTITY,
                "\"photo\" is missing",
            ),
            (
                "not an image",
                parts(&good, b"GIF89a not really", Some(&depth)),
                StatusCode::UNSUPPORTED_MEDIA_TYPE,
                "",
            ),
            (
                "malformed JSON",
                vec![
                    (
                        "observation",
                        None,
                        "application/json",
                        b"{\"captured_ms\": ".to_vec(),
                    ),
                    ("photo", Some("f.png"), "image/png", rgb.clone()),
                ],
                StatusCode::UNPROCESSABLE_ENTITY,
                "observation:",
            ),
            (
                "a depth part without its camera",
                parts(&no_depth, &rgb, Some(&depth)),
                StatusCode::UNPROCESSABLE_ENTITY,
                "go together",
            ),
            (
                "a depth image of another size, no scale",
                parts(&good, &rgb, Some(&half)),
                StatusCode::UNPROCESSABLE_ENTITY,
                "depth",
            ),
            (
                "captured in the future",
                parts(
                    &with("captured_ms", json!(now_ms() + 3_600_000)),
                    &rgb,
                    Some(&depth),
                ),
                StatusCode::UNPROCESSABLE_ENTITY,
                "ahead of this server's clock",
            ),
            (
                "captured at the smallest integer (no overflow)",
                parts(&with("captured_ms", json!(i64::MIN)), &rgb, Some(&depth)),
                StatusCode::UNPROCESSABLE_ENTITY,
                "before 1970",
            ),
            (
                "captured at the largest integer (no overflow)",
                parts(&with("captured_ms", json!(i64::MAX)), &rgb, Some(&depth)),
                StatusCode::UNPROCESSABLE_ENTITY,
                "ahead of this server's clock",
            ),
            (
                "captured too long ago",
                parts(
                    &with("captured_ms", json!(now_ms() - 86_400_000)),
                    &rgb,
                    Some(&depth),
                ),
                StatusCode::UNPROCESSABLE_ENTITY,
                "past the plan age limit",
            ),
            (
                "a camera off the map",
                parts(
                    &with(
                        "camera",
                        json!({"x_m": 1e9, "y_m": 0, "z_m": 1, "yaw_rad": 0, "pitch_rad": 0.4}),
                    ),
                    &rgb,
                    Some(&depth),
                ),
                StatusCode::UNPROCESSABLE_ENTITY,
                "camera:",
            ),
            (
                "a camera looking up, without depth",
                parts(
                    &{
                        let mut o = no_depth.clone();
                        o["camera"]["pitch_rad"] = json!(-0.5);
                        o
                    },
                    &rgb,
                    None,
                ),
                StatusCode::UNPROCESSABLE_ENTITY,
                "the floor must be in view",
            ),
            (
                "a room that does not exist",
                parts(&with("room_id", json!(4242)), &rgb, Some(&depth)),
                StatusCode::NOT_FOUND,
                "",
            ),
            (
                "an unknown part",
                {
                    let mut p = parts(&good, &rgb, Some(&depth));
                    p.push(("thermal", Some("t.png"), "image/png", rgb.clone()));
                    p
                },
                StatusCode::UNPROCESSABLE_ENTITY,
                "unknown part \"thermal\"",
            ),
        ];
        for (what, body, status, says) in cases {
            let (s, e) = file(&app, &token, &body).await;
            assert_eq!(s, status, "{name}: {what}: {e}");
            let text = e["error"].as_str().unwrap_or_default();
            assert!(text.contains(says), "{name}: {what}: {text}");
        }
        // Without the robot's token, nothing is read.
        let (s, _) = file(&app, "not-a-token", &parts(&good, &rgb, Some(&depth))).await;
        assert_eq!(s, StatusCode::UNAUTHORIZED, "{name}");
        assert!(
            store
                .plans()
                .analyses(100)
                .await
                .expect("analyses")
                .is_empty(),
            "{name}: a refused observation stores no analysis"
        );
    }
}

#[tokio::test]
async fn a_robot_filing_too_often_is_told_when_to_come_back() {
    let frame = BoxWorld::doorway().render(&BoxWorld::doorway_camera());
    let rgb = frame.rgb_png();
    let mut o = doorway_observation(None);
    o.as_object_mut().expect("object").remove("depth");
    let settings = || Settings {
        observations_per_min: 1,
        ..Settings::default()
    };
    for (name, store, app, carol, _robot, token) in worlds(settings).await {
        let (s, e) = file(&app, &token, &parts(&o, &rgb, None)).await;
        assert_eq!(s, StatusCode::CREATED, "{name}: {e}");
        let req = Request::post("/api/v1/robot/observations")
            .header(header::AUTHORIZATION, format!("Bearer {token}"))
            .header(
                header::CONTENT_TYPE,
                format!("multipart/form-data; boundary={BOUNDARY}"),
            )
            .body(Body::from(multipart(&parts(&o, &rgb, None))))
            .expect("request");
        let r = send(&app, req).await;
        assert_eq!(
            r.status,
            StatusCode::TOO_MANY_REQUESTS,
            "{name}: {}",
            r.json
        );
        let after: i64 = r.headers[header::RETRY_AFTER]
            .to_str()
            .expect("text")
            .parse()
            .expect("seconds");
        assert!((1..=60).contains(&after), "{name}: Retry-After {after}");
        // Another robot has its own allowance. It has the `base` robot
        // profile: its observation is judged with it, so its plan can be
        // approved for it.
        let base = store
            .profiles()
            .profile_by_name(mars_wire::ProfileKind::Robot, "base")
            .await
            .expect("base profile");
        let (second, other) = store
            .robots()
            .register_robot_with("second", Some(base), &Actor::from("test"))
            .await
            .expect("robot");
        let (s, e) = file(&app, other.expose(), &parts(&o, &rgb, None)).await;
        assert_eq!(s, StatusCode::CREATED, "{name}: {e}");
        assert_eq!(
            store.plans().analyses(100).await.expect("analyses").len(),
            2,
            "{name}"
        );
        let a = carol
            .get(&format!("/api/v1/analyses/{}", e["analysis_id"]))
            .await;
        let v = store
            .profiles()
            .latest_profile(base)
            .await
            .expect("version");
        assert_eq!(a.json["robot_version_id"], v.version_id, "{name}");
        let plan = e["plan_id"]
            .as_str()
            .unwrap_or_else(|| panic!("{name}: no plan in {e}"));
        let ok = approve(&carol, plan, second.0).await;
        assert_eq!(ok.status, StatusCode::OK, "{name}: {}", ok.json);
    }
}

#[tokio::test]
async fn many_observations_at_once_or_refused_ones_cannot_slip_under_the_rate_limit() {
    let frame = BoxWorld::doorway().render(&BoxWorld::doorway_camera());
    let rgb = frame.rgb_png();
    let mut o = doorway_observation(None);
    o.as_object_mut().expect("object").remove("depth");
    let settings = || Settings {
        observations_per_min: 4,
        ..Settings::default()
    };
    for (name, store, app, _carol, _robot, token) in worlds(settings).await {
        // Twelve at once: four are taken, the rest told to come back.
        let tries = (0..12).map(|_| {
            let (app, token, body) = (app.clone(), token.clone(), parts(&o, &rgb, None));
            async move { file(&app, &token, &body).await.0 }
        });
        let answers = futures_util::future::join_all(tries).await;
        let created = answers
            .iter()
            .filter(|s| **s == StatusCode::CREATED)
            .count();
        let later = answers
            .iter()
            .filter(|s| **s == StatusCode::TOO_MANY_REQUESTS)
            .count();
        assert_eq!((created, later), (4, 8), "{name}: {answers:?}");
        assert_eq!(
            store.plans().analyses(100).await.expect("analyses").len(),
            4,
            "{name}"
        );
    }
    // Refused observations count too: three bad ones use the allowance of three.
    let three = || Settings {
        observations_per_min: 3,
        ..Settings::default()
    };
    for (name, store, app, _carol, _robot, token) in worlds(three).await {
        let mut bad = o.clone();
        bad["camera"]["pitch_rad"] = json!(f64::MAX);
        for _ in 0..3 {
            let (s, e) = file(&app, &token, &parts(&bad, &rgb, None)).await;
            assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY, "{name}: {e}");
        }
        let (s, _) = file(&app, &token, &parts(&o, &rgb, None)).await;
        assert_eq!(s, StatusCode::TOO_MANY_REQUESTS, "{name}");
        assert!(
            store
                .plans()
                .analyses(100)
                .await
                .expect("analyses")
                .is_empty()
        );
    }
}

#[tokio::test]
async fn a_robot_files_only_into_the_rooms_an_administrator_assigned_it() {
    let frame = BoxWorld::doorway().render(&BoxWorld::doorway_camera());
    let (rgb, depth) = (frame.rgb_png(), frame.depth_png());
    let photo = mars_storage::photos::content_hash(&rgb);
    for (name, store, app, carol, robot, token) in worlds(Settings::default).await {
        store
            .users()
            .create_user("ada", PASSWORD, &[Role::Admin], &Actor::from("test"))
            .await
            .expect("ada");
        let ada = Client::login(&app, "ada", PASSWORD).await;
        let room = |n: &'static str| {
            let carol = &carol;
            async move {
                let r = carol.post("/api/v1/rooms", json!({ "name": n })).await;
                assert_eq!(r.status, StatusCode::CREATED, "{}", r.json);
                r.json["id"].as_i64().expect("room id")
            }
        };
        let (hall, kitchen) = (room("hall").await, room("kitchen").await);
        let into = |room: i64| parts(&doorway_observation(Some(room)), &rgb, Some(&depth));

        // Assigned nowhere yet: refused, and its photo is not kept.
        let (s, answer) = file(&app, &token, &into(hall)).await;
        assert_eq!(s, StatusCode::FORBIDDEN, "{name}: {answer}");
        assert!(
            answer["error"]
                .as_str()
                .is_some_and(|e| e.contains(&format!("not assigned to room {hall}"))),
            "{name}: {answer}"
        );
        assert!(
            store
                .photos()
                .photo_info(&photo)
                .await
                .expect("photo")
                .is_none(),
            "{name}: nothing stored"
        );

        // Only an administrator assigns, and only rooms and robots that exist.
        assert_eq!(
            assign(&carol, robot, json!([hall])).await.status,
            StatusCode::FORBIDDEN,
            "{name}"
        );
        assert_eq!(
            assign(&ada, robot, json!([hall, 4242])).await.status,
            StatusCode::UNPROCESSABLE_ENTITY,
            "{name}"
        );
        let nobody = ada
            .post("/api/v1/robots/4242/rooms", json!({ "room_ids": [hall] }))
            .await;
        assert_eq!(nobody.status, StatusCode::NOT_FOUND, "{name}");
        let ok = assign(&ada, robot, json!([hall, hall])).await;
        assert_eq!(ok.status, StatusCode::OK, "{name}: {}", ok.json);
        assert_eq!(ok.json["room_ids"], json!([hall]), "{name}");
        let robots = carol.get("/api/v1/robots").await;
        assert_eq!(robots.json[0]["room_ids"], json!([hall]), "{name}");

        // Into its room, yes; into another, no.
        let (s, answer) = file(&app, &token, &into(hall)).await;
        assert_eq!(s, StatusCode::CREATED, "{name}: {answer}");
        let (s, answer) = file(&app, &token, &into(kitchen)).await;
        assert_eq!(s, StatusCode::FORBIDDEN, "{name}: {answer}");

        // Every assignment is audited with who made it and the rooms.
        let log = store.audit_log().await.expect("audit");
        assert!(
            log.iter().any(|e| e.action == "robot_rooms"
                && e.actor.to_string() == "user:ada"
                && e.subject.to_string() == format!("robot:{robot}")
                && e.detail == format!("rooms {hall}")),
            "{name}: {log:?}"
        );

        // Emptied: no room at all.
        assert_eq!(
            assign(&ada, robot, json!([])).await.json["room_ids"],
            json!([]),
            "{name}"
        );
        let (s, _) = file(&app, &token, &into(hall)).await;
        assert_eq!(s, StatusCode::FORBIDDEN, "{name}");
    }
}

/// Sets robot `robot`'s rooms as `who`.
async fn assign(who: &Client, robot: i64, rooms: Value) -> crate::caregiver_api::Reply {
    who.post(
        &format!("/api/v1/robots/{robot}/rooms"),
        json!({ "room_ids": rooms }),
    )
    .await
}

/// A small PNG that decodes into 288 MB: 6000 x 6000 (36 MP, within the
/// pixel limits) of 16-bit RGBA, written a row at a time.
fn memory_bomb() -> Vec<u8> {
    let (w, h) = (6000u32, 6000u32);
    let mut out = Vec::new();
    {
        let mut e = png::Encoder::new(&mut out, w, h);
        e.set_color(png::ColorType::Rgba);
        e.set_depth(png::BitDepth::Sixteen);
        e.set_compression(png::Compression::Fast);
        let mut writer = e.write_header().expect("header");
        let mut stream = writer.stream_writer().expect("stream");
        let row = vec![0x55u8; w as usize * 8];
        for _ in 0..h {
            std::io::Write::write_all(&mut stream, &row).expect("row");
        }
        stream.finish().expect("finish");
    }
    out
}

#[tokio::test]
async fn a_photo_that_would_decode_into_too_much_memory_is_refused_by_upload_and_observation() {
    let bomb = memory_bomb();
    let hash = mars_storage::photos::content_hash(&bomb);
    let frame = BoxWorld::doorway().render(&BoxWorld::doorway_camera());
    let depth = frame.depth_png();
    for (name, store, app, carol, _robot, token) in worlds(Settings::default).await {
        let up = carol
            .raw(
                "POST",
                "/api/v1/photos",
                Some("image/png"),
                bomb.clone(),
                true,
            )
            .await;
        assert_eq!(
            up.status,
            StatusCode::UNPROCESSABLE_ENTITY,
            "{name}: {}",
            up.json
        );
        assert!(
            up.json["error"]
                .as_str()
                .is_some_and(|e| e.contains("6000x6000") && e.contains("more than 256 MiB")),
            "{name}: {}",
            up.json
        );
        let (s, answer) = file(
            &app,
            &token,
            &parts(&doorway_observation(None), &bomb, Some(&depth)),
        )
        .await;
        assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY, "{name}: {answer}");
        assert!(
            answer["error"]
                .as_str()
                .is_some_and(|e| e.contains("more than 256 MiB")),
            "{name}: {answer}"
        );
        assert!(
            store
                .photos()
                .photo_info(&hash)
                .await
                .expect("photo")
                .is_none(),
            "{name}: nothing kept"
        );
    }
}
