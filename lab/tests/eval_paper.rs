//! `mars-lab eval-paper` as a researcher runs it, on six labelled photos
//! of `../shared/data/household` and the first two systems: the tables
//! come out in the paper's layout, with the photos in every cell, and the
//! JSON holds the same figures. The ranking arithmetic itself is checked on
//! a hand-worked example in `src/paper.rs`. Needs the perception models
//! (`MARS_MODELS_DIR`) and the shared photos; without them it says so and
//! skips, which under CI is a failure.

#[path = "../../tests/support/skip.rs"]
mod skip;

use std::path::PathBuf;
use std::process::Command;

#[test]
fn six_photos_and_two_systems_make_the_papers_tables() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let photos = root.join("../shared/data/household");
    let models = std::env::var_os("MARS_MODELS_DIR")
        .filter(|v| !v.is_empty())
        .map(PathBuf::from)
        .unwrap_or_else(|| root.join("models"));
    if !photos.is_dir() || !models.join("yolov3-tiny.onnx").is_file() {
        skip::skip_unless_required(
            "MARS_REQUIRE_MODELS",
            &format!(
                "the labelled photos ({}) or the models ({}) are missing",
                photos.display(),
                models.display()
            ),
        );
        return;
    }
    let json = std::env::temp_dir().join(format!("mars-eval-paper-{}.json", std::process::id()));
    let o = Command::new(env!("CARGO_BIN_EXE_mars-lab"))
        .args([
            "eval-paper",
            "--limit",
            "6",
            "--systems",
            "2",
            "--seed",
            "3",
        ])
        .arg("--labels")
        .arg(root.join("tests/household/labels.json"))
        .arg("--photos")
        .arg(&photos)
        .arg("--models")
        .arg(&models)
        .arg("--json")
        .arg(&json)
        .output()
        .expect("mars-lab runs");
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{}\n{text}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(text.contains("6 photos"), "{text}");
    assert!(text.contains("seed 3"), "{text}");
    assert!(
        text.contains("GPT-4o-class figures are not reproduced"),
        "{text}"
    );
    // Six photos split at their median load, and each drawn once.
    let v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&json).expect("the JSON")).expect("json");
    let _ = std::fs::remove_file(&json);
    assert_eq!(
        v["systems"],
        serde_json::json!(["MARS (built-in)", "No risk"])
    );
    // The commit the figures came from, as the text says it too.
    let commit = v["commit"].as_str().expect("commit");
    assert!(
        commit.len() >= 12 && commit != "unknown" && text.contains(&format!("commit {commit}")),
        "{commit}: {text}"
    );
    let levels = v["tables"]["by_level"].as_array().expect("levels");
    let counted: u64 = levels
        .iter()
        .filter(|l| l[0] != "L3")
        .filter_map(|l| l[1].as_u64())
        .sum();
    assert_eq!(counted, 6, "{levels:?}");
    assert!(
        levels.iter().any(|l| l[0] == "L3" && l[1] == 6),
        "{levels:?}"
    );
    assert_eq!(v["cases"].as_array().map(Vec::len), Some(12));
    for level in levels {
        let name = match level[0].as_str() {
            Some("L1") => "L1 simple",
            Some("L2") => "L2 complex",
            _ => "L3 stylised",
        };
        assert!(
            text.contains(&format!("{name} (n={})", level[1])),
            "{name}: {text}"
        );
    }
    // With two systems the mean ranks of a photo add up to 1 + 2 = 3.
    let overall = v["tables"]["overall"].as_array().expect("overall");
    let sum: f64 = overall.iter().filter_map(serde_json::Value::as_f64).sum();
    assert!((sum - 3.0).abs() < 1e-9, "{overall:?}");
    // Without its risk agent nothing is found, so the plan puts every
    // family that can be High to a person: at least as many as MARS asks.
    let asked = |i: usize| v["extras"][i]["asked"].as_u64().expect("asked");
    assert!(asked(1) >= asked(0) && asked(0) > 0, "{}", v["extras"]);
    assert_eq!(v["extras"][1]["false_alarms"], 0.0, "{}", v["extras"]);
    // No model was given, so none was asked.
    assert_eq!(v["extras"][0]["model_calls"], 0, "{}", v["extras"]);
    assert!(text.contains("| System | High handled | False alarms | Could not check |"));
}
