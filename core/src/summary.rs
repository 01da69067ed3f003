//! A short plain-text summary of a report, for the command line and logs.

use crate::pipeline::{Outcome, Report};
use std::fmt::Write;

/// Renders the ranked risks, the proposed plan and its scores in a few lines.
pub fn summary(r: &Report) -> String {
    let mut s = String::new();
    let room = r.scene.room();
    let _ = writeln!(
        s,
        "MARS analysis: {} objects, {} passages, room {:?} ({:?}), profile {}, robot {}",
        r.scene.objects.len(),
        r.scene.passages.len(),
        room.room_type,
        room.source,
        r.profile.name,
        r.robot.name
    );
    for sk in &r.skipped {
        let _ = writeln!(s, "skipped {}: {}", sk.agent, sk.reason);
    }
    for f in &r.fallbacks {
        let _ = writeln!(s, "fallback: {f}");
    }
    match &r.risks {
        Some(risks) if risks.risks.is_empty() => {
            let _ = writeln!(s, "risks: none found in what MARS could check");
        }
        Some(risks) => {
            let _ = writeln!(s, "risks ({}), highest priority first:", risks.risks.len());
            for (i, k) in risks.risks.iter().enumerate() {
                let _ = writeln!(
                    s,
                    "  {}. [{} P={:.2} S={:.3}] {}: {}",
                    i + 1,
                    k.level,
                    k.priority,
                    k.score,
                    k.category,
                    k.description
                );
                for f in &k.findings {
                    let _ = writeln!(s, "       rule {:?}: {}", f.rule, f.text);
                }
            }
            for n in &risks.notes {
                let _ = writeln!(s, "  note: {n}");
            }
        }
        None => {}
    }
    if let Some(risks) = &r.risks {
        let cov = &risks.coverage;
        let unchecked: Vec<String> = cov
            .with_status(crate::coverage::CoverageStatus::NotCheckable)
            .map(|c| c.family.to_string())
            .collect();
        if !unchecked.is_empty() {
            let _ = writeln!(
                s,
                "could not check ({}): {}",
                unchecked.len(),
                unchecked.join(", ")
            );
        }
        if !cov.unresolved.is_empty() {
            let _ = writeln!(
                s,
                "unresolved ({}): the plan is not accepted until a person answers:",
                cov.unresolved.len()
            );
            for u in &cov.unresolved {
                let _ = writeln!(s, "  - {}", u.text);
            }
        }
    }
    for it in &r.iterations {
        if let Some(e) = &it.evaluation {
            let _ = writeln!(
                s,
                "plan {}: {} actions, scores [{:.1}, {:.1}, {:.1}, {:.1}] mean {:.2}, weakest S{}{}",
                it.plan.iteration,
                it.plan.actions.len(),
                e.scores[0],
                e.scores[1],
                e.scores[2],
                e.scores[3],
                e.mean,
                e.weakest,
                if e.accepted { ", accepted" } else { "" }
            );
        }
    }
    let _ = match &r.outcome {
        Outcome::Accepted { iteration, mean } => {
            writeln!(
                s,
                "proposed: plan {iteration} (accepted, mean {mean:.2}); awaiting caregiver approval"
            )
        }
        Outcome::BestEffort { iteration, mean } => writeln!(
            s,
            "proposed: plan {iteration} (best of the loop, mean {mean:.2}, below the threshold); awaiting caregiver approval"
        ),
        Outcome::Unevaluated { iteration } => {
            writeln!(
                s,
                "proposed: plan {iteration} (not evaluated); awaiting caregiver approval"
            )
        }
        Outcome::NoPlan => writeln!(s, "no plan (planning switched off)"),
    };
    if let Some(it) = r.proposed() {
        for (i, a) in it.plan.actions.iter().enumerate() {
            let answers: Vec<&str> = a.answers.iter().map(|x| x.as_str()).collect();
            let what = match (&a.message, a.audience) {
                (Some(m), Some(who)) => format!("to {who:?}: \"{m}\""),
                _ => a.reason.clone(),
            };
            let _ = writeln!(
                s,
                "  {}. {}{}{} — {} [answers {}]",
                i + 1,
                a.kind,
                a.target
                    .as_ref()
                    .map(|t| format!(" {t}"))
                    .unwrap_or_default(),
                if a.constraints.requires_consent {
                    " (asks first)"
                } else {
                    ""
                },
                what,
                answers.join(", ")
            );
        }
        match (&it.plan.path, &it.plan.path_problem) {
            (Some(p), _) => {
                let _ = writeln!(
                    s,
                    "  path: {:.2} m, {} waypoints, narrowest clearance {:.2} m",
                    p.length_m,
                    p.waypoints.len(),
                    p.min_clearance_m
                );
            }
            (None, Some(why)) => {
                let _ = writeln!(s, "  path: none ({why})");
            }
            _ => {}
        }
    }
    for a in &r.alerts {
        let _ = writeln!(s, "alert [{} -> {:?}]: {}", a.level, a.audience, a.message);
    }
    s
}
