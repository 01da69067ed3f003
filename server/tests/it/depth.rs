//! `mars analyze PHOTO --depth D.png --intrinsics K.txt`: depth files are read,
//! checked against the photo, and give the scene metric geometry. Uses
//! precomputed detections, so it needs no model.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const W: u32 = 160;
const H: u32 = 120;

fn dir() -> PathBuf {
    let d = std::env::temp_dir().join(format!("mars-depth-{}", std::process::id()));
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

/// A camera 1.0 m above a flat floor, pitched 30 degrees down, f = 150 px.
fn write_inputs(d: &Path, depth_w: u32, depth_h: u32) {
    let (fx, cx, cy) = (
        150.0 * f64::from(depth_w) / f64::from(W),
        f64::from(depth_w) / 2.0,
        f64::from(depth_h) / 2.0,
    );
    let depth = crate::common::flat_floor_depth(depth_w, depth_h, fx);
    depth.save(d.join("depth.png")).expect("save depth");
    std::fs::write(
        d.join("K.txt"),
        format!("{fx} 0 {cx}\n0 {fx} {cy}\n0 0 1\n"),
    )
    .expect("K");
    let photo = image::RgbImage::from_fn(W, H, |x, y| {
        image::Rgb([(x % 200) as u8, (y % 200) as u8, 120])
    });
    photo.save(d.join("photo.png")).expect("photo");
    std::fs::write(
        d.join("dets.json"),
        r#"[{"label": "chair", "confidence": 0.9, "box_px": [60, 70, 100, 110]}]"#,
    )
    .expect("dets");
}

fn mars(d: &Path, extra: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mars"))
        .arg("analyze")
        .arg(d.join("photo.png"))
        .arg("--detections")
        .arg(d.join("dets.json"))
        .arg("--depth")
        .arg(d.join("depth.png"))
        .arg("--intrinsics")
        .arg(d.join("K.txt"))
        .args(extra)
        .output()
        .expect("run mars")
}

#[test]
fn depth_gives_the_camera_height_and_metric_objects() {
    let d = dir().join("ok");
    std::fs::create_dir_all(&d).expect("dir");
    write_inputs(&d, W, H);
    let o = mars(&d, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    let notes = v["scene"]["notes"].to_string();
    assert!(
        notes.contains("RANSAC") && notes.contains("1.00 m above it"),
        "{notes}"
    );
    let chair = &v["scene"]["objects"][0];
    assert_eq!(chair["distance_m"]["source"], "depth");
    assert_eq!(
        chair["elevation_m"]["value_m"], 0.0,
        "a patch of floor is on the floor"
    );
}

#[test]
fn a_depth_map_of_another_size_needs_a_scale() {
    let d = dir().join("half");
    std::fs::create_dir_all(&d).expect("dir");
    write_inputs(&d, W / 2, H / 2);
    let o = mars(&d, &[]);
    assert_eq!(o.status.code(), Some(2));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains("depth map is (80, 60)") && e.contains("(160, 120)"),
        "{e}"
    );
    let o = mars(&d, &["--depth-scale", "0.5"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn a_colour_png_is_not_a_depth_map() {
    let d = dir().join("colour");
    std::fs::create_dir_all(&d).expect("dir");
    write_inputs(&d, W, H);
    std::fs::copy(d.join("photo.png"), d.join("depth.png")).expect("copy");
    let o = mars(&d, &[]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("16-bit greyscale PNG"));
    std::fs::write(d.join("K.txt"), "not a matrix").expect("K");
    write_inputs(&d, W, H);
    std::fs::write(d.join("K.txt"), "1 2 3").expect("K");
    let o = mars(&d, &[]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("nine numbers"));
}

#[test]
fn the_overlay_is_saved_at_the_photo_size() {
    let d = dir().join("overlay");
    std::fs::create_dir_all(&d).expect("dir");
    write_inputs(&d, W, H);
    let out = d.join("overlay.png");
    let o = mars(&d, &["--save-overlay", out.to_str().expect("path")]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let img = image::open(&out).expect("overlay is an image");
    assert_eq!((img.width(), img.height()), (W, H));
    // A scene file has no photo to draw on.
    let scene = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/clear-room.json");
    let o = Command::new(env!("CARGO_BIN_EXE_mars"))
        .arg("analyze")
        .arg(scene)
        .args(["--save-overlay", out.to_str().expect("path")])
        .output()
        .expect("run");
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("needs a photo"));
}
