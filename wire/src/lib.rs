//! The types that cross the wire, in one place: the caregiver API's and the
//! robot API's bodies and the words they share (where a plan and a command
//! are in their lives, how urgent an alert is, what a user may do). Each
//! status, level, role and kind is an enum with its wire name
//! (`snake_case`), the name storage keeps, and a parser of that name, so no
//! page or query compares strings. The server serves these, storage reads
//! its rows into them, the dashboard and the simulated robot read them.
//!
//! Serde only, so it builds for wasm32. With the `openapi` feature (the
//! server's) every body also derives its OpenAPI schema, so the document
//! at `/api/v1/openapi.json` is generated from these very types.

mod actor;
pub mod alert;
pub mod caregiver;
mod names;
pub mod robot;
mod subject;
pub mod watch;

pub use actor::Actor;
pub use alert::*;
pub use caregiver::*;
pub use names::*;
pub use robot::*;
pub use subject::Subject;
pub use watch::*;

use serde::{Deserialize, Serialize};

/// The backend of each agent.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(default, deny_unknown_fields)]
pub struct AgentBackends {
    /// Perception: objects from the photo.
    pub perception: Backend,
    /// Risk assessment.
    pub risk: Backend,
    /// Planning (the model reviews the built-in plan).
    pub planning: Backend,
    /// Evaluation.
    pub evaluation: Backend,
}

impl AgentBackends {
    /// Whether any agent needs the model.
    pub fn uses_model(&self) -> bool {
        [self.perception, self.risk, self.planning, self.evaluation]
            .iter()
            .any(|b| *b != Backend::Builtin)
    }
}
