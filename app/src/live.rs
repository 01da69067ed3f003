//! Live re-ranking on the profiles page: every threshold as a slider, and
//! the risks of a stored scene judged again by `mars-core` with the edited
//! profile — in the browser (wasm) as the slider moves, on the server for
//! the first render. Same code, same numbers.

use crate::rows::{RiskRow, risk_rows};
use mars_core::risk::rules;
use mars_core::robot::RobotProfile;
use mars_core::scene::SceneDescription;
use mars_core::{UserProfile, parse_json};
use serde_json::Value;

/// One threshold's slider.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Slider {
    /// The field of `thresholds`, as the API names it.
    pub key: &'static str,
    /// What it means, in words.
    pub label: &'static str,
    /// m, 1/m or empty for ratios.
    pub unit: &'static str,
    /// Smallest value offered.
    pub min: f64,
    /// Largest value offered.
    pub max: f64,
    /// Step.
    pub step: f64,
}

const fn s(
    key: &'static str,
    label: &'static str,
    unit: &'static str,
    min: f64,
    max: f64,
    step: f64,
) -> Slider {
    Slider {
        key,
        label,
        unit,
        min,
        max,
        step,
    }
}

/// Every threshold of a person profile (behaviour.md §2).
pub const THRESHOLDS: [Slider; 14] = [
    s(
        "passage_width_m",
        "A passage narrower than this is narrow",
        "m",
        0.4,
        1.6,
        0.01,
    ),
    s(
        "obstruction_ratio",
        "A passage more covered than this is blocked",
        "",
        0.05,
        1.0,
        0.01,
    ),
    s(
        "reach_height_m",
        "Higher than this is out of reach",
        "m",
        0.8,
        2.5,
        0.01,
    ),
    s(
        "reach_floor_m",
        "Lower than this is hard to reach",
        "m",
        0.0,
        1.0,
        0.01,
    ),
    s(
        "stretch_margin_m",
        "Within this below the reach height needs stretching",
        "m",
        0.0,
        0.6,
        0.01,
    ),
    s(
        "activity_radius_m",
        "The person's activity region",
        "m",
        0.5,
        10.0,
        0.1,
    ),
    s(
        "safety_buffer_m",
        "The robot keeps this far from things on its path",
        "m",
        0.0,
        1.5,
        0.01,
    ),
    s("near_m", "Near the path or the person", "m", 0.0, 3.0, 0.05),
    s(
        "alpha_per_m",
        "Urgency falls off per metre from the person",
        "1/m",
        0.0,
        3.0,
        0.05,
    ),
    s(
        "min_confidence",
        "Detections less sure than this are ignored",
        "",
        0.05,
        0.99,
        0.01,
    ),
    s(
        "people_radius_m",
        "People within this of a risk are affected",
        "m",
        0.0,
        10.0,
        0.1,
    ),
    s(
        "unknown_distance_m",
        "Distance assumed when MARS cannot measure it",
        "m",
        0.0,
        10.0,
        0.1,
    ),
    s(
        "min_confidence_person",
        "A person seen less surely than this is checked by a person",
        "",
        0.05,
        0.99,
        0.01,
    ),
    s(
        "long_lie_s",
        "In a watched room, still or unseen posture this long is critical",
        "s",
        30.0,
        3600.0,
        30.0,
    ),
];

/// The threshold `key` of a profile body, if set.
pub fn threshold(body: &Value, key: &str) -> Option<f64> {
    body.get("thresholds")?.get(key)?.as_f64()
}

/// The body with threshold `key` set to `value`.
pub fn with_threshold(body: &Value, key: &str, value: f64) -> Value {
    let mut b = body.clone();
    if let Some(obj) = b.as_object_mut() {
        let t = obj
            .entry("thresholds")
            .or_insert_with(|| Value::Object(Default::default()));
        if let Some(t) = t.as_object_mut() {
            t.insert(key.into(), serde_json::json!(value));
        }
    }
    b
}

/// The scene's risks judged with `body`, ranked; the profile's own error
/// (naming the field) when the body is not a valid profile.
pub fn rerank(
    scene: &SceneDescription,
    body: &Value,
    robot: &RobotProfile,
) -> Result<Vec<RiskRow>, String> {
    let profile: UserProfile = parse_json(&body.to_string()).map_err(|e| e.to_string())?;
    Ok(risk_rows(&rules::assess(scene, &profile, robot)))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scene() -> SceneDescription {
        parse_json(
            r#"{"image": {"width_px": 640, "height_px": 480},
                "objects": [
                 {"id": "car-1", "category": "unknown", "label": "car", "confidence": 0.70, "box_px": [10, 10, 100, 100]},
                 {"id": "truck-1", "category": "unknown", "label": "truck", "confidence": 0.42, "box_px": [200, 10, 300, 100]}]}"#,
        )
        .unwrap()
    }

    #[test]
    fn raising_min_confidence_drops_the_less_sure_detection_from_the_ranking() {
        let body = serde_json::to_value(UserProfile::default()).unwrap();
        let robot = RobotProfile::default();
        let before = rerank(&scene(), &body, &robot).unwrap();
        assert_eq!(before.len(), 2, "{before:?}");
        let raised = with_threshold(&body, "min_confidence", 0.5);
        assert_eq!(threshold(&raised, "min_confidence"), Some(0.5));
        let after = rerank(&scene(), &raised, &robot).unwrap();
        let ids: Vec<_> = after.iter().map(|r| r.id.as_str()).collect();
        assert_eq!(ids, ["others:car-1"]);
    }

    #[test]
    fn an_out_of_range_threshold_is_refused_with_its_field() {
        let body = serde_json::to_value(UserProfile::default()).unwrap();
        let bad = with_threshold(&body, "min_confidence", 1.5);
        let e = rerank(&scene(), &bad, &RobotProfile::default()).unwrap_err();
        assert!(e.contains("thresholds.min_confidence"), "{e}");
    }

    #[test]
    fn every_default_threshold_lies_within_its_slider() {
        let body = serde_json::to_value(UserProfile::default()).unwrap();
        for s in THRESHOLDS {
            let v = threshold(&body, s.key).unwrap_or_else(|| panic!("{} missing", s.key));
            assert!((s.min..=s.max).contains(&v), "{} = {v}", s.key);
        }
    }
}
