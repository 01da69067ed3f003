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
