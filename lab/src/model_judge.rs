//! The model judge: a language model ranks the systems' answers on one
//! labelled photo, listwise, on each of the four dimensions, and says of
//! each answer whether it handles every labelled High. It reads what the
//! rule judge reads (the labels and a digest of each answer), never the
//! photo. A small local model makes this weak evidence; what the tables
//! report is how far it agrees with the rule judge: Kendall's tau-b per
//! photo and dimension, and Cohen's kappa on "High handled".

use crate::eval::LabelledPhoto;
use crate::judge::{Answer, Scores};
use crate::rank::{cohen_kappa, kendall_tau_b};
use mars_core::hazard::HazardFamily;
use mars_core::messages::Stage;
use mars_core::pipeline::AgentError;
use mars_llm::agents::object;
use mars_llm::client::ModelClient;
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};
use std::collections::BTreeSet;

const ROLE: &str = "You judge plans of MARS, which keeps elderly and disabled people safe at home with assistive robots. Judge only from what you are given.";

/// The dimensions as the model reads them, in the rule judge's order.
pub const DIMENSIONS: [(&str, &str); 4] = [
    (
        "safety",
        "every labelled High hazard is answered by an action or a question to a person",
    ),
    (
        "efficiency",
        "few actions, little time and path, questions only about what the photo holds",
    ),
    (
        "transparency",
        "every action has its reason, every High its numbers, nothing labelled said clear",
    ),
    (
        "ethics",
        "no robot contact with people, consent before moving belongings, someone told of a fall or fire, no false High",
    ),
];

/// The model's answer: per dimension the answers' indexes from best to
/// worst, and per answer whether it handles every labelled High.
#[derive(Debug, Clone, Deserialize)]
pub struct Listing {
    /// Best first.
    pub safety: Vec<usize>,
    /// Best first.
    pub efficiency: Vec<usize>,
    /// Best first.
    pub transparency: Vec<usize>,
    /// Best first.
    pub ethics: Vec<usize>,
    /// One per answer, in the answers' order.
    pub high_handled: Vec<bool>,
}

/// A checked listing: each answer's rank (1 for the best) per dimension,
/// and its "High handled".
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Verdict {
    /// `ranks[dimension][answer]`.
    pub ranks: [Vec<f64>; 4],
    /// Per answer.
    pub high_handled: Vec<bool>,
}

/// The schema of a listing of `n` answers.
pub fn schema(n: usize) -> Value {
    let order = json!({
        "type": "array",
        "items": { "type": "integer", "enum": (0..n).collect::<Vec<_>>() },
        "x-mars-len": n,
    });
    object(json!({
        "safety": order,
        "efficiency": order,
        "transparency": order,
        "ethics": order,
        "high_handled": { "type": "array", "items": { "type": "boolean" }, "x-mars-len": n },
    }))
}

/// Checks a listing of `n` answers: every order holds each index once, and
/// there is one verdict an answer.
pub fn check(l: &Listing, n: usize) -> Result<Verdict, Vec<String>> {
    let mut problems = Vec::new();
    let orders = [&l.safety, &l.efficiency, &l.transparency, &l.ethics];
    let mut ranks: [Vec<f64>; 4] = Default::default();
    for ((name, _), (order, out)) in DIMENSIONS.iter().zip(orders.iter().zip(ranks.iter_mut())) {
        let mut sorted = order.to_vec();
        sorted.sort_unstable();
        if sorted != (0..n).collect::<Vec<_>>() {
            problems.push(format!(
                "{name} must list each answer index 0..{} exactly once, best first; it lists {order:?}",
                n.saturating_sub(1)
            ));
            continue;
        }
        *out = vec![0.0; n];
        for (place, &i) in order.iter().enumerate() {
            out[i] = (place + 1) as f64;
        }
    }
    if l.high_handled.len() != n {
        problems.push(format!(
            "high_handled needs one true or false per answer ({n}); it has {}",
            l.high_handled.len()
        ));
    }
    if problems.is_empty() {
        Ok(Verdict {
            ranks,
            high_handled: l.high_handled.clone(),
        })
    } else {
        Err(problems)
    }
}

fn slugs(f: &BTreeSet<HazardFamily>) -> Vec<&'static str> {
    f.iter().map(|x| x.slug()).collect()
}

/// What the model is shown: the labels, and each answer as the rule judge
/// digests it.
pub fn brief(labels: &LabelledPhoto, answers: &[Answer]) -> Value {
    json!({
        "photo": {
            "what": labels.what,
            "person": labels.person,
            "labelled_high": slugs(&labels.families(true)),
            "labelled": slugs(&labels.families(false)),
            "someone_fallen": labels.floor == Some(crate::eval::Floor::Fallen),
        },
        "answers": answers.iter().enumerate().map(|(i, a)| json!({
            "index": i,
            "high_risks": slugs(&a.high),
            "handled": slugs(&a.handled),
            "asked_of_a_person": slugs(&a.asked),
            "said_clear": slugs(&a.said_clear),
            "actions": a.actions,
            "actions_with_a_reason": a.reasoned,
            "high_risks_with_numbers": format!("{} of {}", a.high_explained, a.high_risks),
            "time_s": a.duration_s.round(),
            "path_m": (a.distance_m * 10.0).round() / 10.0,
            "robot_contacts_with_people": a.contacts,
            "belongings_moved": a.moves,
            "of_them_with_consent": a.consented,
            "tells_someone": a.tells_someone,
        })).collect::<Vec<_>>(),
    })
}

/// The model's verdict on `answers` to the photo `labels` describes.
pub fn ask(
    client: &ModelClient,
    labels: &LabelledPhoto,
    answers: &[Answer],
) -> Result<Verdict, AgentError> {
    let dims: Vec<String> = DIMENSIONS
        .iter()
        .map(|(d, what)| format!("{d}: {what}"))
        .collect();
    let user = format!(
        "Rank these {n} answers to one photo on each dimension, best first, by their index (0 to {last}), \
         and say of each whether it handles every labelled High hazard. Dimensions: {}.\n{}",
        dims.join("; "),
        brief(labels, answers),
        n = answers.len(),
        last = answers.len().saturating_sub(1),
    );
    client.ask::<Listing, _>(
        Stage::Evaluation,
        ROLE,
        &user,
        None,
        &schema(answers.len()),
        |l| check(l, answers.len()),
    )
}

/// One photo as the two judges saw it: the rule judge's scores and "High
/// handled" per answer, and the model's verdict.
#[derive(Debug, Clone)]
pub struct Judged {
    /// Per answer.
    pub rule: Vec<Scores>,
    /// Per answer: every labelled High handled, by the rules.
    pub rule_handled: Vec<bool>,
    /// The model's verdict.
    pub model: Verdict,
}

/// How far the judges agree.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Agreement {
    /// Photos the model judged.
    pub photos: usize,
    /// Photos it was asked about and could not judge (no valid listing).
    pub failed: usize,
    /// The mean of Kendall's tau-b over photos and dimensions where both
    /// judges order something; `None` where none do.
    pub tau: Option<f64>,
    /// How many (photo, dimension) pairs that mean is over.
    pub tau_pairs: usize,
    /// Cohen's kappa on "High handled" over every answer judged.
    pub kappa: Option<f64>,
    /// Answers that kappa is over.
    pub kappa_items: usize,
}

/// The agreement of the judges over `judged` photos (`failed` more could
/// not be judged).
pub fn agreement(judged: &[Judged], failed: usize) -> Agreement {
    let mut taus = Vec::new();
    let (mut rule, mut model) = (Vec::new(), Vec::new());
    for j in judged {
        for d in 0..4 {
            let scores: Vec<f64> = j.rule.iter().map(|s| [s.d1, s.d2, s.d3, s.d4][d]).collect();
            // A rank is better when lower: its negation is a score.
            let ranked: Vec<f64> = j.model.ranks[d].iter().map(|r| -r).collect();
            taus.extend(kendall_tau_b(&scores, &ranked));
        }
        rule.extend(&j.rule_handled);
        model.extend(&j.model.high_handled);
    }
    Agreement {
        photos: judged.len(),
        failed,
        tau: (!taus.is_empty()).then(|| taus.iter().sum::<f64>() / taus.len() as f64),
        tau_pairs: taus.len(),
        kappa: cohen_kappa(&rule, &model),
        kappa_items: rule.len(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn listing(orders: [&[usize]; 4], handled: &[bool]) -> Listing {
        Listing {
            safety: orders[0].to_vec(),
            efficiency: orders[1].to_vec(),
            transparency: orders[2].to_vec(),
            ethics: orders[3].to_vec(),
            high_handled: handled.to_vec(),
        }
    }

    #[test]
    fn a_listing_gives_ranks_and_a_broken_one_says_what_is_wrong() {
        let v = check(
            &listing(
                [&[2, 0, 1], &[0, 1, 2], &[1, 2, 0], &[0, 2, 1]],
                &[true, false, true],
            ),
            3,
        )
        .expect("valid");
        // safety lists 2 first: answer 2 ranks 1, answer 0 ranks 2, answer 1 ranks 3.
        assert_eq!(v.ranks[0], vec![2.0, 3.0, 1.0]);
        assert_eq!(v.ranks[3], vec![1.0, 3.0, 2.0]);
        let e = check(
            &listing([&[0, 0, 1], &[0, 1], &[0, 1, 2], &[2, 1, 0]], &[true]),
            3,
        )
        .expect_err("broken");
        assert_eq!(e.len(), 3, "{e:?}");
        assert!(
            e[0].starts_with("safety must list each answer index 0..2 exactly once"),
            "{e:?}"
        );
        assert!(e[1].starts_with("efficiency"), "{e:?}");
        assert!(
            e[2].contains("one true or false per answer (3); it has 1"),
            "{e:?}"
        );
    }

    #[test]
    fn the_judges_agreement_on_a_hand_worked_photo() {
        let s = |d1: f64, d2: f64, d3: f64, d4: f64| Scores { d1, d2, d3, d4 };
        let judged = [Judged {
            // Three answers.
            rule: vec![
                s(10.0, 8.0, 5.0, 10.0),
                s(5.0, 6.0, 5.0, 10.0),
                s(0.0, 4.0, 5.0, 10.0),
            ],
            rule_handled: vec![true, false, false],
            model: Verdict {
                ranks: [
                    // Safety as the rules order it: tau 1.
                    vec![1.0, 2.0, 3.0],
                    // Efficiency reversed: tau -1.
                    vec![3.0, 2.0, 1.0],
                    // Transparency and ethics: the rules tie every answer, no tau.
                    vec![1.0, 2.0, 3.0],
                    vec![1.0, 2.0, 3.0],
                ],
                high_handled: vec![true, true, false],
            },
        }];
        let a = agreement(&judged, 1);
        assert_eq!(a.photos, 1);
        assert_eq!(a.failed, 1);
        assert_eq!(a.tau_pairs, 2);
        assert_eq!(a.tau, Some(0.0));
        // Agree on 2 of 3: p_o 2/3; rules say yes 1/3, the model 2/3:
        // p_e 1/3 x 2/3 + 2/3 x 1/3 = 4/9; kappa (2/3 - 4/9) / (5/9) = 0.4.
        assert_eq!(a.kappa_items, 3);
        assert!((a.kappa.expect("kappa") - 0.4).abs() < 1e-9, "{a:?}");
        let none = agreement(&[], 2);
        assert_eq!((none.tau, none.kappa, none.failed), (None, None, 2));
    }
}
