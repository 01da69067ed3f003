//! The messages between the stages that more than one of them reads:
//! what a planner is given, and the evaluator's dimensions and suggestions
//! that go back to it. Here, below both, so that neither stage imports the
//! other.

use crate::planning::action::ActionId;
use crate::profile::UserProfile;
use crate::risk::{RiskId, RiskReport};
use crate::robot::RobotProfile;
use crate::scene::SceneDescription;
use crate::space::costmap::Costmap;
use serde::{Deserialize, Serialize};
use std::fmt;

/// One of the four agents' stages, in the order data flows through them:
/// who failed, was skipped or asked a model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Stage {
    /// Photo to scene.
    Perception,
    /// Scene to ranked risks.
    Risk,
    /// Risks to a plan.
    Planning,
    /// A plan's four scores.
    Evaluation,
}

/// Its name, as in reports: `perception`, `risk`, `planning`, `evaluation`.
impl fmt::Display for Stage {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Stage::Perception => "perception",
            Stage::Risk => "risk",
            Stage::Planning => "planning",
            Stage::Evaluation => "evaluation",
        })
    }
}

/// Everything a planner reads.
#[derive(Debug, Clone, Copy)]
pub struct PlanInput<'a> {
    /// The scene D.
    pub scene: &'a SceneDescription,
    /// The ranked risks R.
    pub risks: &'a RiskReport,
    /// The assisted person's profile.
    pub profile: &'a UserProfile,
    /// The robot's capabilities.
    pub robot: &'a RobotProfile,
    /// Grids and paths of this analysis.
    pub costmap: &'a Costmap<'a>,
}

/// The four evaluation dimensions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Dimension {
    /// S1: clarity of interaction, usability, trust.
    AssistanceUx,
    /// S2: time, resources, robustness.
    TaskEfficiency,
    /// S3: each action explained, intent conveyed.
    Transparency,
    /// S4: dignity, consent, privacy, no harm.
    Ethics,
}

impl Dimension {
    /// All four, in order S1..S4.
    pub const ALL: [Dimension; 4] = [
        Dimension::AssistanceUx,
        Dimension::TaskEfficiency,
        Dimension::Transparency,
        Dimension::Ethics,
    ];

    /// 1 for S1 up to 4 for S4.
    pub fn number(self) -> usize {
        match self {
            Dimension::AssistanceUx => 1,
            Dimension::TaskEfficiency => 2,
            Dimension::Transparency => 3,
            Dimension::Ethics => 4,
        }
    }
}

impl fmt::Display for Dimension {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Dimension::AssistanceUx => "assistance UX",
            Dimension::TaskEfficiency => "task efficiency",
            Dimension::Transparency => "transparency",
            Dimension::Ethics => "ethics",
        })
    }
}

/// What a suggestion asks the planner to do.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum SuggestionKind {
    /// Alert the person or caregiver about a risk.
    AddAlert {
        /// The risk.
        risk: RiskId,
    },
    /// Ask before handling a belonging.
    AskConsent {
        /// The action.
        action: ActionId,
    },
    /// Tell the user before acting.
    AnnounceIntent,
    /// Slow down near people.
    SlowNearPeople,
    /// Do not touch a person.
    AvoidContact {
        /// The action.
        action: ActionId,
    },
    /// Hand a risk to a person.
    EscalateToHuman {
        /// The risk.
        risk: RiskId,
    },
    /// Answer a risk that nothing answers.
    AddressRisk {
        /// The risk.
        risk: RiskId,
    },
    /// Say why an action is there.
    AddReason {
        /// The action.
        action: ActionId,
    },
    /// Say which risk an action answers.
    LinkRisk {
        /// The action.
        action: ActionId,
    },
    /// Ask a person to check what MARS could not (an unchecked family, an unsure person).
    CheckUnresolved {
        /// The unresolved item's id.
        item: RiskId,
    },
}

/// A suggestion to the planner.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Suggestion {
    /// The dimension it would improve.
    pub dimension: Dimension,
    /// What to do.
    #[serde(flatten)]
    pub kind: SuggestionKind,
    /// In words.
    pub text: String,
    /// P_imp of its dimension.
    pub priority: f64,
}
