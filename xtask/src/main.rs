//! The project's build tasks, so that building the dashboard needs nothing
//! beyond cargo and npm's binaryen:
//!
//! - `cargo xtask site`: `mars-app` compiled to wasm (profile
//!   `wasm-release`), its JavaScript glue made by wasm-bindgen's own library
//!   at exactly the version in Cargo.lock, the wasm optimised by binaryen's
//!   `wasm-opt`, the CSS and the static assets: all into `target/site`, as
//!   `cargo leptos build --release` lays them out.
//! - `cargo xtask release`: the site and the release `mars` (with the
//!   simulated robot, `mars-sim`) built at once
//!   (the browser code and the server use different profiles, so cargo runs
//!   both builds side by side), then the site attached to the binary (`mars
//!   attach-site`), so that the binary and a models folder are all a machine
//!   needs.

use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};
use wasm_bindgen_cli_support::Bindgen;

/// The name leptos gives the dashboard's files (`pkg/mars.js`, `pkg/mars.wasm`).
const OUTPUT_NAME: &str = "mars";
/// The oldest binaryen whose `wasm-opt` keeps wasm-bindgen's externref
/// table working (older ones give a page that fails to hydrate).
const MIN_BINARYEN: u32 = 132;

fn main() -> ExitCode {
    let task = std::env::args().nth(1);
    let root = match workspace_root() {
        Ok(r) => r,
        Err(e) => return fail(&e),
    };
    let done = match task.as_deref() {
        Some("site") => site(&root).map(|_| ()),
        Some("release") => release(&root),
        _ => {
            eprintln!(
                "usage: cargo xtask site | release\n  site     the dashboard's browser files into target/site\n  release  the site and target/release/mars (and mars-sim), built at once, then the site attached to mars"
            );
            return ExitCode::from(2);
        }
    };
    match done {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => fail(&e),
    }
}

fn fail(e: &anyhow::Error) -> ExitCode {
    eprintln!("xtask: error: {e:#}");
    ExitCode::FAILURE
}

fn workspace_root() -> Result<PathBuf> {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(Path::to_path_buf)
        .context("the xtask crate has no parent folder")
}

fn target_dir(root: &Path) -> PathBuf {
    std::env::var_os("CARGO_TARGET_DIR")
        .filter(|v| !v.is_empty())
        .map_or_else(|| root.join("target"), PathBuf::from)
}

fn cargo() -> Command {
    Command::new(std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into()))
}

fn run(what: &str, cmd: &mut Command) -> Result<()> {
    eprintln!("xtask: {what}");
    let status = cmd.status().with_context(|| format!("starting {what}"))?;
    if !status.success() {
        bail!("{what} failed ({status})");
    }
    Ok(())
}

/// Builds the site into `target/site` and returns that folder.
fn site(root: &Path) -> Result<PathBuf> {
    let bindgen = locked_version(root, "wasm-bindgen")?;
    let support = locked_version(root, "wasm-bindgen-cli-support")?;
    if bindgen != support {
        bail!(
            "Cargo.lock has wasm-bindgen {bindgen} but wasm-bindgen-cli-support {support}: set xtask/Cargo.toml's pin to ={bindgen}"
        );
    }
    let wasm_opt = wasm_opt()?;
    let features = wasm_opt_features(root)?;
    let target = target_dir(root);
    run(
        "building mars-app for wasm32 (profile wasm-release)",
        cargo().current_dir(root).args([
            "build",
            "--locked",
            "--package",
            "mars-app",
            "--lib",
            "--target",
            "wasm32-unknown-unknown",
            "--no-default-features",
            "--features",
            "hydrate",
            "--profile",
            "wasm-release",
        ]),
    )?;
    let input = target.join("wasm32-unknown-unknown/wasm-release/mars_app.wasm");
    let glue = target.join("xtask/bindgen");
    let _ = std::fs::remove_dir_all(&glue);
    std::fs::create_dir_all(&glue).with_context(|| format!("creating {}", glue.display()))?;
    eprintln!(
        "xtask: wasm-bindgen {bindgen} (its library) on {}",
        input.display()
    );
    Bindgen::new()
        .input_path(&input)
        .out_name(OUTPUT_NAME)
        .web(true)
        .context("wasm-bindgen's web target")?
        .generate(&glue)
        .context("wasm-bindgen")?;
    let site = target.join("site");
    let pkg = site.join("pkg");
    std::fs::create_dir_all(&pkg).with_context(|| format!("creating {}", pkg.display()))?;
    run(
        &format!("optimising the wasm ({})", wasm_opt.display()),
        Command::new(&wasm_opt)
            .args(&features)
            .arg(glue.join(format!("{OUTPUT_NAME}_bg.wasm")))
            .arg("-o")
            .arg(pkg.join(format!("{OUTPUT_NAME}.wasm"))),
    )?;
    copy(
        &glue.join(format!("{OUTPUT_NAME}.js")),
        &pkg.join(format!("{OUTPUT_NAME}.js")),
    )?;
    copy(
        &root.join("style/main.css"),
        &pkg.join(format!("{OUTPUT_NAME}.css")),
    )?;
    let assets = root.join("assets");
    for entry in
        std::fs::read_dir(&assets).with_context(|| format!("reading {}", assets.display()))?
    {
        let entry = entry?;
        if entry.file_type()?.is_file() {
            copy(&entry.path(), &site.join(entry.file_name()))?;
        }
    }
    for f in ["js", "wasm", "css"] {
        let p = pkg.join(format!("{OUTPUT_NAME}.{f}"));
        let size = std::fs::metadata(&p)
            .with_context(|| format!("reading {}", p.display()))?
            .len();
        eprintln!("xtask: {}: {size} bytes", p.display());
    }
    Ok(site)
}

/// The site and the release `mars` and `mars-sim`, built side by side,
/// then the site attached to `mars`.
fn release(root: &Path) -> Result<()> {
    let server = std::thread::spawn({
        let root = root.to_path_buf();
        move || {
            run(
                "building the release mars and mars-sim",
                cargo().current_dir(&root).args([
                    "build",
                    "--locked",
                    "--release",
                    "--package",
                    "mars-server",
                    "--package",
                    "mars-sim",
                    "--bin",
                    "mars",
                    "--bin",
                    "mars-sim",
                ]),
            )
        }
    });
    let site = site(root);
    let built = server
        .join()
        .map_err(|_| anyhow::anyhow!("the release build's thread panicked"))?;
    let site = site?;
    built?;
    let bin = target_dir(root).join("release/mars");
    run(
        "attaching the site to the release mars",
        Command::new(&bin)
            .arg("attach-site")
            .arg(&site)
            .arg("--out")
            .arg(&bin),
    )?;
    eprintln!("xtask: {} serves the dashboard on its own", bin.display());
    Ok(())
}

fn copy(from: &Path, to: &Path) -> Result<()> {
    std::fs::copy(from, to)
        .map(|_| ())
        .with_context(|| format!("copying {} to {}", from.display(), to.display()))
}

/// A package's version in Cargo.lock.
fn locked_version(root: &Path, package: &str) -> Result<String> {
    let lock = std::fs::read_to_string(root.join("Cargo.lock")).context("reading Cargo.lock")?;
    let name = format!("name = \"{package}\"");
    let mut lines = lock.lines();
    while let Some(line) = lines.next() {
        if line == name
            && let Some(v) = lines
                .next()
                .and_then(|l| l.strip_prefix("version = \""))
                .and_then(|l| l.strip_suffix('"'))
        {
            return Ok(v.to_string());
        }
    }
    bail!("Cargo.lock has no {package}")
}

/// The wasm-opt flags of the workspace's leptos metadata (`wasm-opt-features`),
/// so that `cargo leptos build` and this task optimise alike.
fn wasm_opt_features(root: &Path) -> Result<Vec<String>> {
    let manifest =
        std::fs::read_to_string(root.join("Cargo.toml")).context("reading Cargo.toml")?;
    let line = manifest
        .lines()
        .find_map(|l| l.strip_prefix("wasm-opt-features = "))
        .context("Cargo.toml has no wasm-opt-features")?;
    let flags: Vec<String> = line
        .trim()
        .trim_start_matches('[')
        .trim_end_matches(']')
        .split(',')
        .map(|f| f.trim().trim_matches('"').to_string())
        .filter(|f| !f.is_empty())
        .collect();
    if flags.is_empty() {
        bail!("Cargo.toml's wasm-opt-features is empty");
    }
    Ok(flags)
}

/// binaryen's `wasm-opt`: `MARS_WASM_OPT`, else the one
/// `./scripts/setup-dashboard.sh` installs from npm, else the PATH's; at
/// least version [`MIN_BINARYEN`].
fn wasm_opt() -> Result<PathBuf> {
    let candidates: Vec<PathBuf> = [
        std::env::var_os("MARS_WASM_OPT").map(PathBuf::from),
        std::env::var_os("HOME")
            .map(|h| PathBuf::from(h).join(".cache/mars/binaryen/node_modules/.bin/wasm-opt")),
        Some(PathBuf::from("wasm-opt")),
    ]
    .into_iter()
    .flatten()
    .collect();
    let mut seen = Vec::new();
    for c in candidates {
        let Ok(out) = Command::new(&c).arg("--version").output() else {
            continue;
        };
        let text = String::from_utf8_lossy(&out.stdout).to_string();
        let version = text
            .split_whitespace()
            .nth(2)
            .and_then(|v| v.parse::<u32>().ok());
        match version {
            Some(v) if v >= MIN_BINARYEN => return Ok(c),
            _ => seen.push(format!("{} ({})", c.display(), text.trim())),
        }
    }
    bail!(
        "no wasm-opt of binaryen {MIN_BINARYEN} or newer{}; run ./scripts/setup-dashboard.sh",
        if seen.is_empty() {
            String::new()
        } else {
            format!(" (found {})", seen.join(", "))
        }
    )
}
