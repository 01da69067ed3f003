//! With `MARS_EMBED_SITE=DIR` (set by `cargo xtask release`), every file of
//! the dashboard's built site in DIR is compiled into `mars`, so the binary
//! serves the dashboard on its own; without it nothing is embedded and the
//! site is read from disk (`--site`).

use std::path::{Path, PathBuf};

fn main() {
    println!("cargo:rerun-if-env-changed=MARS_EMBED_SITE");
    let out = PathBuf::from(std::env::var_os("OUT_DIR").expect("cargo sets OUT_DIR"));
    let mut files = Vec::new();
    if let Some(dir) = std::env::var_os("MARS_EMBED_SITE").filter(|v| !v.is_empty()) {
        let dir = PathBuf::from(dir);
        collect(&dir, &dir, &mut files);
        assert!(
            files.iter().any(|(rel, _)| rel == "pkg/mars.wasm"),
            "MARS_EMBED_SITE={} holds no pkg/mars.wasm: build the site first (cargo xtask site)",
            dir.display()
        );
    }
    let mut code = String::from("&[\n");
    for (rel, abs) in &files {
        println!("cargo:rerun-if-changed={}", abs.display());
        code.push_str(&format!(
            "    ({rel:?}, include_bytes!({:?}) as &[u8]),\n",
            abs.display().to_string()
        ));
    }
    code.push_str("]\n");
    std::fs::write(out.join("embedded_site.rs"), code).expect("writing embedded_site.rs");
}

/// Every file under `dir`, with its path relative to `root` in `/` form.
fn collect(root: &Path, dir: &Path, files: &mut Vec<(String, PathBuf)>) {
    let entries = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("MARS_EMBED_SITE: reading {}: {e}", dir.display()));
    let mut paths: Vec<PathBuf> = entries.filter_map(|e| e.ok().map(|e| e.path())).collect();
    paths.sort();
    for p in paths {
        if p.is_dir() {
            collect(root, &p, files);
        } else if p.is_file() {
            let rel = p
                .strip_prefix(root)
                .expect("inside the site")
                .components()
                .map(|c| c.as_os_str().to_string_lossy().into_owned())
                .collect::<Vec<_>>()
                .join("/");
            let abs = std::fs::canonicalize(&p).unwrap_or(p);
            files.push((rel, abs));
        }
    }
}
