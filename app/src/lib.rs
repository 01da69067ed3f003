//! The caregiver dashboard's view logic, independent of any UI framework:
//! what each ranked risk row shows, in words and not by colour alone. The
//! leptos pages (dashboard issue) render these rows; in the browser the
//! same code re-ranks live through `mars-core` compiled to wasm.

use mars_core::risk::{Level, Risk, RiskReport};

/// One row of the ranked risk list.
#[derive(Debug, Clone, PartialEq)]
pub struct RiskRow {
    /// 1 for the most urgent.
    pub rank: usize,
    /// The risk's id.
    pub id: String,
    /// "High", "Medium" or "Low": always shown as text.
    pub level: &'static str,
    /// A shape that differs by level, for readers who cannot tell the colours apart.
    pub marker: &'static str,
    /// CSS class for the level colour.
    pub class: &'static str,
    /// Category name.
    pub category: String,
    /// Plain-language description.
    pub description: String,
    /// Why: each rule that fired with its numbers, joined.
    pub why: String,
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

fn row(rank: usize, r: &Risk) -> RiskRow {
    let (level, marker, class) = level_style(r.level);
    let mut why: Vec<String> = r.findings.iter().map(|f| f.text.clone()).collect();
    if let Some(f) = &r.level_floor {
        why.push(format!("level raised: {}", f.reason));
    }
    RiskRow {
        rank,
        id: r.id.to_string(),
        level,
        marker,
        class,
        category: r.category.to_string(),
        description: r.description.clone(),
        why: why.join("; "),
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
    use mars_core::{RobotProfile, UserProfile, parse_json, rules::assess};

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
        assert_eq!((rows[0].level, rows[0].marker), ("High", "▲"));
        assert!(rows[0].why.contains("confidence 0.80"), "{}", rows[0].why);
        let markers: std::collections::HashSet<_> = [Level::High, Level::Medium, Level::Low]
            .into_iter()
            .map(|l| level_style(l).1)
            .collect();
        assert_eq!(markers.len(), 3, "each level has its own shape");
    }
}
