//! Test helpers of the server's suites: fresh stores per backend (from
//! `mars_storage::testing`) and the models folder.

#![allow(dead_code)]

pub use mars_storage::testing::stores;

/// The simulated robot's command line (`mars-sim`'s flags).
#[derive(clap::Parser)]
struct Sim {
    #[command(flatten)]
    robot: mars_sim::robot::RobotArgs,
}

/// Runs the simulated robot in-process with `mars-sim`'s flags `args`
/// until it stops: what it logged, or why it failed with the log so far.
pub fn sim(args: &[&str]) -> Result<String, String> {
    use clap::Parser;
    let cli = Sim::try_parse_from(std::iter::once("mars-sim").chain(args.iter().copied()))
        .map_err(|e| e.to_string())?;
    let mut log = Vec::new();
    let done = mars_sim::robot::run(&cli.robot, &mut log);
    let log = String::from_utf8_lossy(&log).into_owned();
    match done {
        Ok(()) => Ok(log),
        Err(e) => Err(format!("{e:#}\n{log}")),
    }
}

/// The models folder: `MARS_MODELS_DIR`, else the workspace's `models/`.
pub fn models_dir() -> std::path::PathBuf {
    std::env::var_os("MARS_MODELS_DIR")
        .filter(|v| !v.is_empty())
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../models"))
}

/// A flat floor seen from 1.0 m up, pitched 30 degrees down, by a camera of
/// focal length `f_px` with its principal point at the centre: depth along
/// the optical axis per pixel, 16-bit millimetres (0 at and above the horizon).
pub fn flat_floor_depth(
    w: u32,
    h: u32,
    f_px: f64,
) -> image::ImageBuffer<image::Luma<u16>, Vec<u16>> {
    let (s, c) = 30f64.to_radians().sin_cos();
    let cy = f64::from(h) / 2.0;
    image::ImageBuffer::from_fn(w, h, |_u, v| {
        let down = (f64::from(v) - cy) / f_px * c + s;
        let mm = if down > 1e-3 {
            (1000.0 / down).min(10_000.0)
        } else {
            0.0
        };
        image::Luma([mm as u16])
    })
}

/// Signs `user` in through `app`'s API: the session cookie (`name=value`)
/// and the CSRF token.
pub async fn sign_in(app: &axum::Router, user: &str, password: &str) -> (String, String) {
    use http_body_util::BodyExt;
    use tower::ServiceExt;
    let login = axum::http::Request::post("/api/v1/auth/login")
        .header(axum::http::header::CONTENT_TYPE, "application/json")
        .body(axum::body::Body::from(
            serde_json::json!({ "username": user, "password": password }).to_string(),
        ))
        .expect("request");
    let res = app.clone().oneshot(login).await.expect("response");
    assert_eq!(res.status(), axum::http::StatusCode::OK, "sign in {user}");
    let cookie = res.headers()[axum::http::header::SET_COOKIE]
        .to_str()
        .expect("cookie")
        .split(';')
        .next()
        .expect("pair")
        .to_owned();
    let bytes = res.into_body().collect().await.expect("body").to_bytes();
    let me: serde_json::Value = serde_json::from_slice(&bytes).expect("session");
    (cookie, me["csrf_token"].as_str().expect("csrf").to_owned())
}
