//! A risk as the rules find it: its id, the rule and the numbers behind it,
//! its category, level and score S_k, the priority P_k and the ranking.

use crate::geometry::{FloorPoint, PixelBox};
use crate::profile::UserProfile;
use crate::scene::Id;
use crate::units::Ratio;
use serde::{Deserialize, Serialize};
use std::fmt;

/// A risk's id, `category:subject`, made by the risk agent.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(transparent)]
pub struct RiskId(String);

impl RiskId {
    /// The id of the risk of `category` on `subject`.
    pub fn new(category: RiskCategory, subject: &str) -> Self {
        RiskId(format!("{}:{subject}", category.slug()))
    }

    /// The id text.
    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// An id as written elsewhere (a model's answer); whether such a risk
    /// exists is for the caller to check against its report.
    pub fn from_text(s: String) -> Self {
        RiskId(s)
    }
}

impl fmt::Display for RiskId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

/// The rows of the risk table (behaviour.md §4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RiskCategory {
    /// Something narrows or blocks a passage.
    Obstruction,
    /// The person cannot reach something they need.
    Accessibility,
    /// Something is on or near the robot's trajectory.
    Collision,
    /// Something may hurt the person.
    UserSafety,
    /// The route itself is hard or impossible.
    NavigationFeasibility,
    /// Outside the known scope: a person must look.
    Others,
}

impl RiskCategory {
    /// Whether the risk concerns a passage or route (beta_passage) or a local object (beta_local).
    pub fn scope(self) -> Scope {
        match self {
            RiskCategory::Obstruction | RiskCategory::NavigationFeasibility => Scope::Passage,
            _ => Scope::Local,
        }
    }

    /// Short name used in ids.
    pub fn slug(self) -> &'static str {
        match self {
            RiskCategory::Obstruction => "obstruction",
            RiskCategory::Accessibility => "accessibility",
            RiskCategory::Collision => "collision",
            RiskCategory::UserSafety => "safety",
            RiskCategory::NavigationFeasibility => "navigation",
            RiskCategory::Others => "others",
        }
    }
}

impl fmt::Display for RiskCategory {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            RiskCategory::Obstruction => "Obstruction",
            RiskCategory::Accessibility => "Accessibility",
            RiskCategory::Collision => "Collision",
            RiskCategory::UserSafety => "User safety hazard",
            RiskCategory::NavigationFeasibility => "Navigation feasibility",
            RiskCategory::Others => "Others",
        })
    }
}

/// Which beta applies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Scope {
    /// A passage or route.
    Passage,
    /// A local object.
    Local,
}

/// Risk level L_k.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Level {
    /// S_k < 0.3.
    Low,
    /// 0.3 <= S_k < 0.7.
    Medium,
    /// S_k >= 0.7.
    High,
}

/// Comparisons of S_k with the level bounds tolerate this much rounding.
const LEVEL_EPSILON: f64 = 1e-9;

impl Level {
    /// The level of a score: High from 0.7, Medium from 0.3, else Low.
    pub fn of_score(s: f64) -> Level {
        if s >= 0.7 - LEVEL_EPSILON {
            Level::High
        } else if s >= 0.3 - LEVEL_EPSILON {
            Level::Medium
        } else {
            Level::Low
        }
    }

    /// The quantised level used in P_k: High 3, Medium 2, Low 1.
    pub fn quantised(self) -> u8 {
        match self {
            Level::Low => 1,
            Level::Medium => 2,
            Level::High => 3,
        }
    }
}

impl fmt::Display for Level {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Level::Low => "Low",
            Level::Medium => "Medium",
            Level::High => "High",
        })
    }
}

/// The rule templates of the library. Each fires on a pattern of the scene.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RuleId {
    /// width_c < tau_w.
    NarrowPassage,
    /// r_obs > tau_r.
    BlockedPassage,
    /// The free width is below the person's own width.
    ImpassablePassage,
    /// Objects intrude but neither rule above fires.
    PassageEncroached,
    /// h_i > tau_h for a needed object in the activity region.
    OverHeight,
    /// h_i within the stretch margin below tau_h.
    Stretch,
    /// h_i below the lowest comfortable reach.
    BelowReach,
    /// An object inside the safety buffer of the trajectory.
    OnTrajectory,
    /// A moving obstacle near the trajectory.
    MovingNearTrajectory,
    /// A static object near but outside the trajectory.
    NearTrajectory,
    /// A person lying on the floor.
    PersonLying,
    /// A person down on the floor, not lying (sitting or crouching there),
    /// when not a child: they may have fallen and be unable to get up.
    PersonOnFloor,
    /// Flames or smoke.
    Fire,
    /// Liquid on the floor on the route.
    WetFloorOnRoute,
    /// Liquid on the floor elsewhere.
    WetFloor,
    /// A sharp object near the person.
    SharpNearUser,
    /// A sharp object in the room.
    Sharp,
    /// An unstable object.
    Unstable,
    /// Something open at knee level.
    OpenAtKneeLevel,
    /// Small items on the floor.
    Clutter,
    /// No route exists without intervention.
    NoRoute,
    /// The route exists only after clearing.
    RouteNeedsClearing,
    /// The route is tight or long.
    ComplexRoute,
    /// An object outside the known categories.
    UnknownObject,
    /// A person seen too unsurely, or whose posture is not determined: a
    /// question for a person, Medium at most (behaviour.md §5).
    UnsurePerson,
    /// Stairs or steps, judged by how the person moves.
    Stairs,
    /// A cable or loose rug on the floor.
    TripHazard,
    /// Medication or chemicals within reach.
    Chemical,
    /// A stove, heater, iron or candle.
    HotSurface,
    /// A socket or power strip.
    Electrical,
    /// A hazard a language model judged from the photo and the scene
    /// (hybrid or model risk agent); the finding names the model.
    ModelJudgement,
}

impl RuleId {
    /// Whether a finding of this rule is a question for a person rather
    /// than evidence: its risk is Medium at most (behaviour.md §5).
    pub fn is_question(self) -> bool {
        self == RuleId::UnsurePerson
    }
}

/// A named number with its unit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Quantity {
    /// What it is, e.g. `width_c`.
    pub name: String,
    /// The value.
    pub value: f64,
    /// The unit, e.g. `m`, or empty for ratios.
    pub unit: String,
}

impl Quantity {
    /// A quantity.
    pub fn new(name: impl Into<String>, value: f64, unit: impl Into<String>) -> Self {
        Quantity {
            name: name.into(),
            value,
            unit: unit.into(),
        }
    }
}

impl fmt::Display for Quantity {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.unit.is_empty() {
            write!(f, "{} {:.2}", self.name, self.value)
        } else {
            write!(f, "{} {:.2} {}", self.name, self.value, self.unit)
        }
    }
}

/// One rule that fired, with the numbers it compared.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Finding {
    /// The rule.
    pub rule: RuleId,
    /// What was measured.
    pub measured: Quantity,
    /// How it was compared, e.g. `<`.
    pub comparison: String,
    /// The threshold it was compared with, when the rule has one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub threshold: Option<Quantity>,
    /// The comparison in words.
    pub text: String,
    /// Who found it: absent for the rule library, `mllm:MODEL` for a language model.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub source: Option<String>,
}

/// Where a risk is.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Location {
    /// On the floor, metres.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub floor_m: Option<FloorPoint>,
    /// In the image, pixels.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub image_px: Option<PixelBox>,
    /// The passage concerned.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub passage: Option<Id>,
    /// The objects concerned.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub objects: Vec<Id>,
}

/// A level raised above what the score gives, and why.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LevelFloor {
    /// The lowest level the risk may have.
    pub level: Level,
    /// Why.
    pub reason: String,
}

/// One ranked risk r_k.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Risk {
    /// Stable id, `category:subject`.
    pub id: RiskId,
    /// Type t_k.
    pub category: RiskCategory,
    /// Passage or local.
    pub scope: Scope,
    /// Every rule that fired, strongest first.
    pub findings: Vec<Finding>,
    /// s_sev from the risk table.
    pub severity: Ratio,
    /// The table row that gave s_sev.
    pub severity_reason: String,
    /// d_uk, metres; `None` when the user's or the risk's position is unknown.
    pub distance_to_user_m: Option<f64>,
    /// The d_uk assumed because it could not be measured (the profile's
    /// `unknown_distance_m`), metres; `None` when it was measured.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub assumed_distance_m: Option<f64>,
    /// s_urg = exp(-alpha d_uk), with the assumed d_uk when it is unknown.
    pub urgency: f64,
    /// S_k = w_sev s_sev + w_urg s_urg.
    pub score: f64,
    /// L_k.
    pub level: Level,
    /// Set when a rule raises the level above the score's.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub level_floor: Option<LevelFloor>,
    /// N_k.
    pub people_affected: u32,
    /// beta for the scope.
    pub beta: f64,
    /// P_k = L_k beta N_k.
    pub priority: f64,
    /// loc_k.
    pub location: Location,
    /// desc_k, in plain language.
    pub description: String,
}

/// The numbers behind a score, computed by [`score`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scored {
    /// s_urg.
    pub urgency: f64,
    /// S_k.
    pub score: f64,
    /// L_k after any floor.
    pub level: Level,
    /// P_k.
    pub priority: f64,
    /// The d_uk used when none was measured, metres.
    pub assumed_distance_m: Option<f64>,
}

/// Scores a risk: s_urg, S_k, L_k (raised to `floor` if given) and P_k.
/// An unknown distance is the profile's `unknown_distance_m` (behaviour.md §5).
pub fn score(
    profile: &UserProfile,
    severity: f64,
    distance_m: Option<f64>,
    scope: Scope,
    people: u32,
    floor: Option<Level>,
) -> Scored {
    let alpha = profile.thresholds.alpha_per_m.get();
    let assumed = distance_m
        .is_none()
        .then(|| profile.thresholds.unknown_distance_m.get());
    let d = distance_m.or(assumed).unwrap_or_default();
    let urgency = (-alpha * d).exp();
    let w = profile.risk_weights;
    let s = w.severity() * severity + w.urgency() * urgency;
    let level = Level::of_score(s).max(floor.unwrap_or(Level::Low));
    let beta = match scope {
        Scope::Passage => profile.beta.passage.get(),
        Scope::Local => profile.beta.local.get(),
    };
    Scored {
        urgency,
        score: s,
        level,
        priority: f64::from(level.quantised()) * beta * f64::from(people),
        assumed_distance_m: assumed,
    }
}

/// Orders risks by P_k descending, then S_k descending, then id.
pub fn rank(risks: &mut [Risk]) {
    risks.sort_by(|a, b| {
        b.priority
            .total_cmp(&a.priority)
            .then_with(|| b.score.total_cmp(&a.score))
            .then_with(|| a.id.cmp(&b.id))
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-9
    }

    #[test]
    fn hand_computed_scores() {
        let p = UserProfile::default();
        // Full blockage 0.9 at 1 m: S = 0.6*0.9 + 0.4*e^-0.5 = 0.54 + 0.242612 = 0.782612.
        let s = score(&p, 0.9, Some(1.0), Scope::Passage, 1, None);
        assert!(close(s.urgency, (-0.5f64).exp()));
        assert!(close(s.score, 0.54 + 0.4 * (-0.5f64).exp()));
        assert_eq!(s.level, Level::High);
        assert!(close(s.priority, 3.0 * 1.2));
        // Minor narrowing 0.3 at 4 m: S = 0.18 + 0.4*e^-2 = 0.234134 -> Low, P = 1*0.8 for a local risk.
        let s = score(&p, 0.3, Some(4.0), Scope::Local, 1, None);
        assert!(close(s.score, 0.18 + 0.4 * (-2.0f64).exp()));
        assert_eq!(s.level, Level::Low);
        assert!(close(s.priority, 0.8));
        // Severity 0.5 at 2 m with two people: S = 0.3 + 0.4*e^-1 = 0.447152 -> Medium, P = 2*1.2*2 = 4.8.
        let s = score(&p, 0.5, Some(2.0), Scope::Passage, 2, None);
        assert_eq!(s.level, Level::Medium);
        assert!(close(s.priority, 4.8));
        // Unknown distance is the assumed 2 m: urgency e^-1.
        let s = score(&p, 0.0, None, Scope::Local, 1, None);
        assert!(close(s.urgency, (-1.0f64).exp()) && close(s.score, 0.4 * (-1.0f64).exp()));
        assert_eq!(s.assumed_distance_m, Some(2.0));
        assert_eq!(
            score(&p, 0.0, Some(1.0), Scope::Local, 1, None).assumed_distance_m,
            None
        );
        // A floor raises the level, and so P_k.
        let s = score(&p, 1.0, Some(10.0), Scope::Local, 1, Some(Level::High));
        assert!(s.score < 0.7);
        assert_eq!(s.level, Level::High);
        assert!(close(s.priority, 2.4));
    }

    #[test]
    fn unknown_distance_follows_the_spec_examples() {
        // behaviour.md §5: fire, s_sev 1.0, distance unknown (2.0 m assumed):
        // S = 0.6 + 0.4 * e^-1 = 0.6 + 0.147152 = 0.747152, High.
        let p = UserProfile::default();
        let fire = score(&p, 1.0, None, Scope::Local, 1, None);
        assert!(close(fire.score, 0.6 + 0.4 * (-1.0f64).exp()));
        assert!((fire.score - 0.7472).abs() < 1e-4);
        assert_eq!(fire.level, Level::High);
        // A sharp object somewhere in the room, s_sev 0.5: S = 0.3 + 0.147152 = 0.447152, Medium.
        let sharp = score(&p, 0.5, None, Scope::Local, 1, None);
        assert!((sharp.score - 0.4472).abs() < 1e-4);
        assert_eq!(sharp.level, Level::Medium);
        // The assumption is a threshold of the profile: 0 m is "assume close" again.
        let mut close_by = UserProfile::default();
        close_by.thresholds.unknown_distance_m = crate::units::Metres::of(0.0);
        let s = score(&close_by, 0.5, None, Scope::Local, 1, None);
        assert!(close(s.score, 0.7) && s.level == Level::High);
    }

    #[test]
    fn level_boundaries() {
        assert_eq!(Level::of_score(0.7), Level::High);
        assert_eq!(Level::of_score(0.6999), Level::Medium);
        assert_eq!(Level::of_score(0.3), Level::Medium);
        assert_eq!(Level::of_score(0.2999), Level::Low);
        // 0.6 * 0.5 + 0.4 * 1.0 rounds to 0.7000000000000001 or 0.6999999999999998; both are High.
        let p = UserProfile::default();
        assert_eq!(
            score(&p, 0.5, Some(0.0), Scope::Local, 1, None).level,
            Level::High
        );
    }
}
