//! Stage 2, risk assessment: the risk report R (categories, levels, the
//! score S_k, the priority P_k and the ranking); the rules that find risks
//! live in [`rules`], the agent trait beside the others in
//! [`crate::pipeline::RiskAgent`].

pub mod finding;
pub mod rules;

use crate::scene::Id;
pub use finding::*;
use serde::{Deserialize, Serialize};
use std::cmp::Ordering;

/// The risk report R.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RiskReport {
    /// Ranked by P_k, highest first.
    pub risks: Vec<Risk>,
    /// Objects left out for low confidence.
    pub ignored_objects: Vec<Id>,
    /// Rules that could not run and why.
    pub notes: Vec<String>,
    /// What was checked per hazard family and what was not (behaviour.md §5); the
    /// loop fills it in for every risk agent.
    #[serde(default)]
    pub coverage: crate::coverage::Coverage,
}

impl RiskReport {
    /// The risk with this id.
    pub fn get(&self, id: &RiskId) -> Option<&Risk> {
        self.risks.iter().find(|r| &r.id == id)
    }

    /// How many risks have this level.
    pub fn count(&self, level: Level) -> usize {
        self.risks.iter().filter(|r| r.level == level).count()
    }

    /// The largest P_k, or 0 for an empty report.
    pub fn max_priority(&self) -> f64 {
        self.risks
            .iter()
            .map(|r| r.priority)
            .max_by(|a, b| a.partial_cmp(b).unwrap_or(Ordering::Equal))
            .unwrap_or(0.0)
    }
}
