//! Test helpers of the server's suites: fresh stores per backend (from
//! `mars_storage::testing`) and the models folder.

#![allow(dead_code)]

pub use mars_storage::testing::stores;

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
