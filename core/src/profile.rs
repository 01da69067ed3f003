//! Assisted-person profiles: the thresholds and weights of every rule, with
//! named presets. Weights that do not sum to one are an error, not a silent fix.

use crate::units::{Confidence, Factor, Metres, PerMetre, Ratio, Score, Seconds};
use serde::{Deserialize, Serialize};

/// How the person moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mobility {
    /// Uses a wheelchair.
    Wheelchair,
    /// Uses a walker or rollator.
    Walker,
    /// Walks without an aid.
    Standing,
    /// A child.
    Child,
}

/// The space the person needs to move, metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UserFootprint {
    /// Side-to-side width, metres.
    pub width_m: Metres,
    /// Front-to-back length, metres.
    pub length_m: Metres,
}

impl UserFootprint {
    /// Half the width: how far obstacles are inflated for the person's route, metres.
    pub fn radius_m(&self) -> f64 {
        self.width_m.get() / 2.0
    }
}

/// Rule thresholds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Thresholds {
    /// tau_w: a passage narrower than this is narrow, metres.
    pub passage_width_m: Metres,
    /// tau_r: a passage whose obstacles cover more than this share of it is blocked.
    pub obstruction_ratio: Ratio,
    /// tau_h: a needed object higher than this is out of reach, metres above the floor.
    pub reach_height_m: Metres,
    /// A needed object lower than this is hard to reach, metres above the floor.
    pub reach_floor_m: Metres,
    /// Within this below tau_h a needed object needs stretching, metres.
    pub stretch_margin_m: Metres,
    /// The user's activity region: objects within this distance of them, metres.
    pub activity_radius_m: Metres,
    /// Keep this far from anything on the robot's trajectory, metres.
    pub safety_buffer_m: Metres,
    /// "Near": within this of the trajectory or the user, metres.
    pub near_m: Metres,
    /// alpha: urgency decay per metre of distance to the user.
    pub alpha_per_m: PerMetre,
    /// Objects detected with less confidence are not used.
    pub min_confidence: Confidence,
    /// People within this of a risk count as affected (N_k), metres.
    pub people_radius_m: Metres,
    /// d_uk assumed when the distance from the person to a risk cannot be
    /// measured (behaviour.md §5): urgency is exp(-alpha * this), never 1 by default, metres.
    pub unknown_distance_m: Metres,
    /// A person detected with less confidence, or whose posture is not
    /// determined, is an unsure person: a finding that asks someone to look.
    pub min_confidence_person: Confidence,
    /// In a watched room, a person whose posture stays unknown, or who has
    /// not moved, across frames spanning this long is a long lie: critical
    /// (behaviour.md §8), seconds.
    pub long_lie_s: Seconds,
}

impl Default for Thresholds {
    fn default() -> Self {
        Thresholds {
            passage_width_m: Metres::of(0.8),
            obstruction_ratio: Ratio::of(0.3),
            reach_height_m: Metres::of(1.8),
            reach_floor_m: Metres::of(0.3),
            stretch_margin_m: Metres::of(0.15),
            activity_radius_m: Metres::of(3.0),
            safety_buffer_m: Metres::of(0.3),
            near_m: Metres::of(0.5),
            alpha_per_m: PerMetre::of(0.5),
            min_confidence: Confidence::of(0.35),
            people_radius_m: Metres::of(2.0),
            unknown_distance_m: Metres::of(2.0),
            min_confidence_person: Confidence::of(0.5),
            long_lie_s: Seconds::of(300.0),
        }
    }
}

/// Weights of a risk score: w_sev + w_urg = 1.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "RiskWeightsWire")]
pub struct RiskWeights {
    severity: Ratio,
    urgency: Ratio,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RiskWeightsWire {
    severity: Ratio,
    urgency: Ratio,
}

/// Weights of an action's priority: w_p + w_c = 1.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "ActionWeightsWire")]
pub struct ActionWeights {
    priority: Ratio,
    cost: Ratio,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ActionWeightsWire {
    priority: Ratio,
    cost: Ratio,
}

/// A profile that breaks a rule across fields.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ProfileError {
    /// A pair of weights whose sum is not 1.
    #[error("{which} weights must sum to 1, got {a} + {b} = {sum}")]
    WeightsDoNotSumToOne {
        /// Which pair.
        which: &'static str,
        /// First weight.
        a: f64,
        /// Second weight.
        b: f64,
        /// Their sum.
        sum: f64,
    },
    /// A loop bound outside 1..=20.
    #[error("max_iterations must be between 1 and 20, got {0}")]
    Iterations(u32),
    /// No preset has this name.
    #[error("unknown profile {0:?}; presets are {presets}", presets = PRESETS.join(", "))]
    UnknownPreset(String),
}

const SUM_TOLERANCE: f64 = 1e-6;

fn check_pair(which: &'static str, a: Ratio, b: Ratio) -> Result<(), ProfileError> {
    let sum = a.get() + b.get();
    if (sum - 1.0).abs() > SUM_TOLERANCE {
        return Err(ProfileError::WeightsDoNotSumToOne {
            which,
            a: a.get(),
            b: b.get(),
            sum,
        });
    }
    Ok(())
}

impl TryFrom<RiskWeightsWire> for RiskWeights {
    type Error = ProfileError;
    fn try_from(w: RiskWeightsWire) -> Result<Self, ProfileError> {
        RiskWeights::new(w.severity, w.urgency)
    }
}

impl TryFrom<ActionWeightsWire> for ActionWeights {
    type Error = ProfileError;
    fn try_from(w: ActionWeightsWire) -> Result<Self, ProfileError> {
        ActionWeights::new(w.priority, w.cost)
    }
}

impl RiskWeights {
    /// w_sev and w_urg; they must sum to 1.
    pub fn new(severity: Ratio, urgency: Ratio) -> Result<Self, ProfileError> {
        check_pair("risk (severity + urgency)", severity, urgency)?;
        Ok(RiskWeights { severity, urgency })
    }
    /// w_sev.
    pub fn severity(&self) -> f64 {
        self.severity.get()
    }
    /// w_urg.
    pub fn urgency(&self) -> f64 {
        self.urgency.get()
    }
}

impl Default for RiskWeights {
    fn default() -> Self {
        RiskWeights {
            severity: Ratio::of(0.6),
            urgency: Ratio::of(0.4),
        }
    }
}

impl ActionWeights {
    /// w_p and w_c; they must sum to 1.
    pub fn new(priority: Ratio, cost: Ratio) -> Result<Self, ProfileError> {
        check_pair("action (priority + cost)", priority, cost)?;
        Ok(ActionWeights { priority, cost })
    }
    /// w_p.
    pub fn priority(&self) -> f64 {
        self.priority.get()
    }
    /// w_c.
    pub fn cost(&self) -> f64 {
        self.cost.get()
    }
}

impl Default for ActionWeights {
    fn default() -> Self {
        ActionWeights {
            priority: Ratio::of(0.8),
            cost: Ratio::of(0.2),
        }
    }
}

/// beta: priority multipliers by risk scope.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Beta {
    /// For passage risks (obstruction, navigation).
    pub passage: Factor,
    /// For local object risks.
    pub local: Factor,
}

impl Default for Beta {
    fn default() -> Self {
        Beta {
            passage: Factor::of(1.2),
            local: Factor::of(0.8),
        }
    }
}

/// The bound on the closed loop, 1 to 20 iterations.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "u32", into = "u32")]
pub struct Iterations(u32);

impl Iterations {
    /// Parses a bound in 1..=20.
    pub fn new(n: u32) -> Result<Self, ProfileError> {
        if (1..=20).contains(&n) {
            Ok(Iterations(n))
        } else {
            Err(ProfileError::Iterations(n))
        }
    }
    /// The bound.
    pub fn get(self) -> u32 {
        self.0
    }
}

impl TryFrom<u32> for Iterations {
    type Error = ProfileError;
    fn try_from(n: u32) -> Result<Self, ProfileError> {
        Iterations::new(n)
    }
}

impl From<Iterations> for u32 {
    fn from(i: Iterations) -> u32 {
        i.0
    }
}

/// The plan-evaluate loop's settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LoopSettings {
    /// A plan whose mean score reaches this is accepted.
    pub acceptance: Score,
    /// At most this many plans are made.
    pub max_iterations: Iterations,
}

impl Default for LoopSettings {
    fn default() -> Self {
        LoopSettings {
            acceptance: Score::of(9.5),
            max_iterations: Iterations(4),
        }
    }
}

/// An assisted person's profile. Every field not given in a file takes the
/// default of behaviour.md §2.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct UserProfile {
    /// Display name of the profile.
    pub name: String,
    /// How the person moves.
    pub mobility: Mobility,
    /// Space the person needs.
    pub footprint: UserFootprint,
    /// Rule thresholds.
    pub thresholds: Thresholds,
    /// w_sev, w_urg.
    pub risk_weights: RiskWeights,
    /// beta by scope.
    pub beta: Beta,
    /// w_p, w_c.
    pub action_weights: ActionWeights,
    /// Loop bound and acceptance.
    #[serde(rename = "loop")]
    pub loop_settings: LoopSettings,
}

impl Default for UserProfile {
    fn default() -> Self {
        UserProfile {
            name: "default".into(),
            mobility: Mobility::Standing,
            footprint: UserFootprint {
                width_m: Metres::of(0.6),
                length_m: Metres::of(0.5),
            },
            thresholds: Thresholds::default(),
            risk_weights: RiskWeights::default(),
            beta: Beta::default(),
            action_weights: ActionWeights::default(),
            loop_settings: LoopSettings::default(),
        }
    }
}

/// Names of the built-in presets.
pub const PRESETS: &[&str] = &["default", "wheelchair", "walker", "standing", "child"];

impl UserProfile {
    /// A built-in preset by name: `default` holds the defaults of behaviour.md §2; the others
    /// adapt reach, width and footprint to the person.
    pub fn preset(name: &str) -> Result<Self, ProfileError> {
        let base = UserProfile::default();
        let t = base.thresholds;
        let p = match name {
            "default" => base,
            "wheelchair" => UserProfile {
                name: name.into(),
                mobility: Mobility::Wheelchair,
                footprint: UserFootprint {
                    width_m: Metres::of(0.7),
                    length_m: Metres::of(1.1),
                },
                thresholds: Thresholds {
                    passage_width_m: Metres::of(0.8),
                    reach_height_m: Metres::of(1.2),
                    reach_floor_m: Metres::of(0.4),
                    ..t
                },
                ..base
            },
            "walker" => UserProfile {
                name: name.into(),
                mobility: Mobility::Walker,
                footprint: UserFootprint {
                    width_m: Metres::of(0.65),
                    length_m: Metres::of(0.6),
                },
                thresholds: Thresholds {
                    passage_width_m: Metres::of(0.75),
                    reach_height_m: Metres::of(1.6),
                    reach_floor_m: Metres::of(0.4),
                    ..t
                },
                ..base
            },
            "standing" => UserProfile {
                name: name.into(),
                thresholds: Thresholds {
                    passage_width_m: Metres::of(0.6),
                    ..t
                },
                ..base
            },
            "child" => UserProfile {
                name: name.into(),
                mobility: Mobility::Child,
                footprint: UserFootprint {
                    width_m: Metres::of(0.4),
                    length_m: Metres::of(0.3),
                },
                thresholds: Thresholds {
                    passage_width_m: Metres::of(0.5),
                    reach_height_m: Metres::of(1.1),
                    reach_floor_m: Metres::of(0.0),
                    ..t
                },
                ..base
            },
            other => return Err(ProfileError::UnknownPreset(other.into())),
        };
        Ok(p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_parse_and_defaults_are_the_spec() {
        for name in PRESETS {
            let p = UserProfile::preset(name).unwrap();
            assert_eq!(&p.name, name);
        }
        let d = UserProfile::default();
        assert_eq!(d.thresholds.passage_width_m.get(), 0.8);
        assert_eq!(d.thresholds.obstruction_ratio.get(), 0.3);
        assert_eq!(d.thresholds.reach_height_m.get(), 1.8);
        assert_eq!(d.thresholds.alpha_per_m.get(), 0.5);
        assert_eq!(d.risk_weights.severity(), 0.6);
        assert_eq!(d.beta.passage.get(), 1.2);
        assert_eq!(d.beta.local.get(), 0.8);
        assert!(UserProfile::preset("astronaut").is_err());
    }

    #[test]
    fn weights_that_do_not_sum_to_one_are_an_error() {
        let err = serde_json::from_str::<UserProfile>(
            r#"{"risk_weights": {"severity": 0.7, "urgency": 0.4}}"#,
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains("must sum to 1"), "{err}");
        assert!(serde_json::from_str::<UserProfile>(r#"{"loop": {"max_iterations": 0}}"#).is_err());
        let ok: UserProfile =
            serde_json::from_str(r#"{"name": "gran", "thresholds": {"passage_width_m": 0.9}}"#)
                .unwrap();
        assert_eq!(ok.thresholds.passage_width_m.get(), 0.9);
        assert_eq!(ok.thresholds.obstruction_ratio.get(), 0.3);
    }

    #[test]
    fn profile_round_trips() {
        let p = UserProfile::preset("wheelchair").unwrap();
        let back: UserProfile = serde_json::from_str(&serde_json::to_string(&p).unwrap()).unwrap();
        assert_eq!(p, back);
    }
}
