//! What each ranked risk row shows, in words and not by colour alone. The
//! server renders these rows; in the browser the same code re-ranks live
//! through `mars-core` compiled to wasm.

use mars_core::risk::{Level, Risk, RiskReport};

/// One row of the ranked risk list.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RiskRow {
    /// 1 for the most urgent.
    pub rank: usize,
    /// The risk's id.
    pub id: String,
    /// "High", "Medium" or "Low": always shown as text.
    pub level: String,
    /// A shape that differs by level, for readers who cannot tell the colours apart.
    pub marker: String,
    /// CSS class for the level colour.
    pub class: String,
    /// Category name.
    pub category: String,
    /// Plain-language description.
    pub description: String,
    /// Why: each rule that fired with its numbers, joined.
    pub why: String,
    /// The rules that fired, by id.
    pub rules: Vec<String>,
    /// P_k, two decimals.
    pub priority: String,
}

/// Text, marker and CSS class of a level.
pub fn level_style(level: Level) -> (&'static str, &'static str, &'static str) {
    match level {
        Level::High => ("High", "▲", "risk-high"),
        Level::Medium => ("Medium", "◆", "risk-medium"),
        Level::Low => ("Low", "●", "risk-low"),
    }
}

/// A rule's id as the API and behaviour.md §4 spell it (`narrow_passage`).
pub fn rule_name(rule: mars_core::risk::RuleId) -> String {
    serde_json::to_value(rule)
        .ok()
        .and_then(|v| v.as_str().map(str::to_owned))
        .unwrap_or_else(|| format!("{rule:?}"))
}

fn row(rank: usize, r: &Risk) -> RiskRow {
    let (level, marker, class) = level_style(r.level);
    let mut why: Vec<String> = r.findings.iter().map(|f| f.text.clone()).collect();
    match (r.distance_to_user_m, r.assumed_distance_m) {
        (Some(d), _) => why.push(format!("{d:.1} m from the person")),
        (None, Some(d)) => why.push(format!(
            "distance to the person not measured: {d:.1} m assumed (unknown_distance_m)"
        )),
        (None, None) => {}
    }
    if let Some(f) = &r.level_floor {
        why.push(format!("level raised: {}", f.reason));
    }
    RiskRow {
        rank,
        id: r.id.to_string(),
        level: level.into(),
        marker: marker.into(),
        class: class.into(),
        category: r.category.to_string(),
        description: r.description.clone(),
        why: why.join("; "),
        rules: r.findings.iter().map(|f| rule_name(f.rule)).collect(),
        priority: format!("{:.2}", r.priority),
    }
}

/// The rows of a risk report, in rank order.
pub fn risk_rows(report: &RiskReport) -> Vec<RiskRow> {
    report
        .risks
        .iter()
        .enumerate()
        .map(|(i, r)| row(i + 1, r))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use mars_core::risk::rules::assess;
    use mars_core::{RobotProfile, UserProfile, parse_json};

    #[test]
    fn rows_carry_level_as_text_and_shape_and_say_why() {
        let scene = parse_json(
            r#"{"objects": [{"id": "fire", "category": "fire", "label": "flames", "confidence": 0.8,
                 "footprint": {"centre_m": [1, 1], "width_m": 0.5, "depth_m": 0.5}}],
                 "user": {"position_m": [0, 0]}}"#,
        )
        .unwrap();
        let report = assess(&scene, &UserProfile::default(), &RobotProfile::default());
        let rows = risk_rows(&report);
        assert_eq!(rows.len(), 1);
        assert_eq!(rows[0].rank, 1);
        assert_eq!(
            (rows[0].level.as_str(), rows[0].marker.as_str()),
            ("High", "▲")
        );
        assert_eq!(rows[0].rules, ["fire"]);
        assert!(rows[0].why.contains("confidence 0.80"), "{}", rows[0].why);
        let markers: std::collections::HashSet<_> = [Level::High, Level::Medium, Level::Low]
            .into_iter()
            .map(|l| level_style(l).1)
            .collect();
        assert_eq!(markers.len(), 3, "each level has its own shape");
    }
}
