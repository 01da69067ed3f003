//! What a report says when a language model could not do a step: which
//! step, why, and what MARS did instead. Stored and served as one sentence
//! each (the form older reports have too), read back into its parts.

use crate::messages::Stage;
use serde::{Deserialize, Serialize};
use std::fmt;

/// A step a language model could not do, and what was done instead. `why`
/// is the agent's reason, in words.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Fallback {
    /// The built-in detector perceived the photo.
    Detector {
        /// Why the perception model could not.
        why: String,
    },
    /// The built-in risk agent assessed the scene.
    Risk {
        /// Why the risk model could not.
        why: String,
    },
    /// The built-in planner made plan `plan` (its iteration, from 1).
    Planner {
        /// The plan's iteration.
        plan: u32,
        /// Why the planning model could not.
        why: String,
    },
    /// The built-in evaluator scored plan `plan`.
    Evaluator {
        /// The plan's iteration.
        plan: u32,
        /// Why the evaluation model could not.
        why: String,
    },
    /// The photo stayed on this machine: the people in it could not be
    /// pixelated, so the risk model read the scene alone.
    PhotoKept {
        /// Why the people could not be found.
        why: String,
    },
    /// A fallback an earlier version of MARS recorded in words only.
    Noted(String),
}

const PHOTO_KEPT: (&str, &str) = (
    "the photo was not sent to the risk model: ",
    ", so the people in it could not be pixelated",
);

impl Fallback {
    /// The step whose model could not do it (`None` for words only).
    pub fn stage(&self) -> Option<Stage> {
        match self {
            Fallback::Detector { .. } => Some(Stage::Perception),
            Fallback::Risk { .. } | Fallback::PhotoKept { .. } => Some(Stage::Risk),
            Fallback::Planner { .. } => Some(Stage::Planning),
            Fallback::Evaluator { .. } => Some(Stage::Evaluation),
            Fallback::Noted(_) => None,
        }
    }
}

impl fmt::Display for Fallback {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Fallback::Detector { why } => write!(
                f,
                "{} agent failed: {why}; the built-in detector was used",
                Stage::Perception
            ),
            Fallback::Risk { why } => write!(
                f,
                "{} agent failed: {why}; the built-in risk agent was used",
                Stage::Risk
            ),
            Fallback::Planner { plan, why } => write!(
                f,
                "{} agent failed: {why}; the built-in planner made plan {plan}",
                Stage::Planning
            ),
            Fallback::Evaluator { plan, why } => write!(
                f,
                "{} agent failed: {why}; the built-in evaluator scored plan {plan}",
                Stage::Evaluation
            ),
            Fallback::PhotoKept { why } => write!(f, "{}{why}{}", PHOTO_KEPT.0, PHOTO_KEPT.1),
            Fallback::Noted(text) => f.write_str(text),
        }
    }
}

impl From<&str> for Fallback {
    /// Reads a fallback back from its sentence; one in other words is
    /// kept as it is ([`Fallback::Noted`]).
    fn from(text: &str) -> Self {
        let failed = |stage: Stage| format!("{stage} agent failed: ");
        let plan_of = |rest: &str, stage: Stage, words: &str| -> Option<(u32, String)> {
            let rest = rest.strip_prefix(&failed(stage))?;
            let (why, n) = rest.rsplit_once(words)?;
            Some((n.parse().ok()?, why.to_owned()))
        };
        if let Some(why) = text
            .strip_prefix(&failed(Stage::Perception))
            .and_then(|r| r.strip_suffix("; the built-in detector was used"))
        {
            return Fallback::Detector { why: why.into() };
        }
        if let Some(why) = text
            .strip_prefix(&failed(Stage::Risk))
            .and_then(|r| r.strip_suffix("; the built-in risk agent was used"))
        {
            return Fallback::Risk { why: why.into() };
        }
        if let Some((plan, why)) =
            plan_of(text, Stage::Planning, "; the built-in planner made plan ")
        {
            return Fallback::Planner { plan, why };
        }
        if let Some((plan, why)) = plan_of(
            text,
            Stage::Evaluation,
            "; the built-in evaluator scored plan ",
        ) {
            return Fallback::Evaluator { plan, why };
        }
        if let Some(why) = text
            .strip_prefix(PHOTO_KEPT.0)
            .and_then(|r| r.strip_suffix(PHOTO_KEPT.1))
        {
            return Fallback::PhotoKept { why: why.into() };
        }
        Fallback::Noted(text.to_owned())
    }
}

impl Serialize for Fallback {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for Fallback {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        Ok(Fallback::from(String::deserialize(d)?.as_str()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each fallback is its sentence and back; a sentence in other words
    /// is kept whole.
    #[test]
    fn a_fallback_is_its_sentence_and_back() {
        let cases = [
            (
                Fallback::Detector {
                    why: "no answer within 30 s".into(),
                },
                "perception agent failed: no answer within 30 s; the built-in detector was used",
            ),
            (
                Fallback::Risk {
                    why: "cannot reach http://127.0.0.1:9/v1; refused".into(),
                },
                "risk agent failed: cannot reach http://127.0.0.1:9/v1; refused; the built-in risk agent was used",
            ),
            (
                Fallback::Planner {
                    plan: 2,
                    why: "no acceptable answer".into(),
                },
                "planning agent failed: no acceptable answer; the built-in planner made plan 2",
            ),
            (
                Fallback::Evaluator {
                    plan: 1,
                    why: "HTTP 500".into(),
                },
                "evaluation agent failed: HTTP 500; the built-in evaluator scored plan 1",
            ),
            (
                Fallback::PhotoKept {
                    why: "no detector".into(),
                },
                "the photo was not sent to the risk model: no detector, so the people in it could not be pixelated",
            ),
            (
                Fallback::Noted("the model was asleep".into()),
                "the model was asleep",
            ),
        ];
        for (fallback, sentence) in cases {
            assert_eq!(fallback.to_string(), sentence);
            assert_eq!(Fallback::from(sentence), fallback, "{sentence}");
            let json = serde_json::to_string(&fallback).expect("json");
            assert_eq!(json, format!("{sentence:?}"));
            assert_eq!(
                serde_json::from_str::<Fallback>(&json).expect("back"),
                fallback
            );
        }
        assert_eq!(
            Fallback::Planner {
                plan: 3,
                why: String::new()
            }
            .stage(),
            Some(Stage::Planning)
        );
    }
}
