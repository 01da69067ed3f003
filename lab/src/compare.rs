//! `mars-lab compare`: the same photos or scenes through the builtin, mllm and
//! hybrid risk agents (planning and evaluation built in, so only the risk
//! agent differs), printed as a table of the risks each found, with the
//! model's calls, repairs and fallbacks.

use crate::cli::CompareArgs;
use anyhow::Context;
use mars_core::risk::Level;
use mars_core::semantic::CallOutcome;
use mars_llm::Backend;
use mars_server::analyzer::{AnalysisInput, Analyzer, Subject};
use mars_server::cmd::analyze::{analyzer, profile, subject_of};
use std::collections::BTreeSet;
use std::io::Write;

/// One row of the table.
struct Row {
    agent: Backend,
    risks: BTreeSet<String>,
    levels: [usize; 3],
    calls: usize,
    repairs: usize,
    fallbacks: usize,
    latency_ms: f64,
}

/// The analysis service for one column: only the risk agent (and, with
/// `--model-perception`, perception) differs.
fn analyzer_for(c: &CompareArgs, agent: Backend) -> anyhow::Result<Analyzer> {
    let mut l = c.llm.clone();
    l.risk_agent = agent;
    l.planning_agent = Backend::Builtin;
    l.evaluation_agent = Backend::Builtin;
    l.perception_agent = if c.model_perception {
        agent
    } else {
        Backend::Builtin
    };
    analyzer(&c.perception, &l)
}

fn row(
    analyzer: &Analyzer,
    agent: Backend,
    subject: Subject,
    profile: &mars_core::UserProfile,
) -> anyhow::Result<Row> {
    let report = analyzer
        .analyze(AnalysisInput {
            subject,
            profile: profile.clone(),
            robot: mars_core::RobotProfile::default(),
            ablation: mars_core::Ablation::default(),
            room: None,
        })?
        .report;
    let risks = report
        .risks
        .as_ref()
        .map(|r| r.risks.as_slice())
        .unwrap_or_default();
    let mut levels = [0; 3];
    for r in risks {
        levels[match r.level {
            Level::High => 0,
            Level::Medium => 1,
            Level::Low => 2,
        }] += 1;
    }
    Ok(Row {
        agent,
        risks: risks.iter().map(|r| r.id.to_string()).collect(),
        levels,
        calls: report.model_calls.len(),
        repairs: report
            .model_calls
            .iter()
            .filter(|m| matches!(m.outcome, CallOutcome::Repair(_)))
            .count(),
        fallbacks: report.fallbacks.len(),
        latency_ms: report.model_calls.iter().fold(0.0, |t, m| t + m.latency_ms),
    })
}

/// Runs the command.
pub fn run(c: &CompareArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    writeln!(
        out,
        "| input | risk agent | risks (High/Medium/Low) | only this agent found | model calls | repairs | fallbacks | model time (s) |"
    )?;
    writeln!(out, "|---|---|---|---|---|---|---|---|")?;
    let profile = profile(&c.profile)?;
    let columns = [Backend::Builtin, Backend::Mllm, Backend::Hybrid]
        .into_iter()
        .map(|agent| Ok((agent, analyzer_for(c, agent)?)))
        .collect::<anyhow::Result<Vec<_>>>()?;
    for input in &c.inputs {
        let subject = subject_of(input)?;
        let rows: Vec<Row> = columns
            .iter()
            .map(|(agent, a)| row(a, *agent, subject.clone(), &profile))
            .collect::<anyhow::Result<_>>()
            .with_context(|| format!("comparing on {}", input.display()))?;
        for r in &rows {
            let others: BTreeSet<&String> = rows
                .iter()
                .filter(|o| o.agent != r.agent)
                .flat_map(|o| &o.risks)
                .collect();
            let only: Vec<&str> = r
                .risks
                .iter()
                .filter(|id| !others.contains(id))
                .map(String::as_str)
                .collect();
            writeln!(
                out,
                "| {} | {} | {} ({}/{}/{}) | {} | {} | {} | {} | {:.1} |",
                input.file_name().map_or_else(
                    || input.display().to_string(),
                    |n| n.to_string_lossy().into_owned()
                ),
                r.agent,
                r.risks.len(),
                r.levels[0],
                r.levels[1],
                r.levels[2],
                if only.is_empty() {
                    "-".into()
                } else {
                    only.join(", ")
                },
                r.calls,
                r.repairs,
                r.fallbacks,
                r.latency_ms / 1000.0
            )?;
        }
    }
    Ok(())
}
