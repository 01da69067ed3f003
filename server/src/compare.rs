//! `mars compare`: the same photos or scenes through the builtin, mllm and
//! hybrid risk agents (planning and evaluation built in, so only the risk
//! agent differs), printed as a table of the risks each found, with the
//! model's calls, repairs and fallbacks.

use crate::analyze::{Input, backends, image_for_model, model_client, profile, scene};
use crate::cli::{AnalyzeArgs, CompareArgs};
use crate::llm::Backend;
use anyhow::Context;
use clap::Parser;
use mars_core::risk::Level;
use std::collections::BTreeSet;
use std::process::ExitCode;

#[derive(Parser)]
struct Wrap {
    #[command(flatten)]
    a: AnalyzeArgs,
}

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

fn args_for(
    c: &CompareArgs,
    input: &std::path::Path,
    agent: Backend,
) -> anyhow::Result<AnalyzeArgs> {
    let mut a = Wrap::try_parse_from([
        "mars".as_ref(),
        input.as_os_str(),
        "--profile".as_ref(),
        c.profile.as_ref(),
    ])
    .context("building the analysis arguments")?
    .a;
    a.models = c.models.clone();
    a.llm = c.llm.clone();
    a.llm.risk_agent = agent;
    a.llm.planning_agent = Backend::Builtin;
    a.llm.evaluation_agent = Backend::Builtin;
    a.llm.perception_agent = if c.model_perception {
        agent
    } else {
        Backend::Builtin
    };
    Ok(a)
}

fn row(c: &CompareArgs, input: &std::path::Path, agent: Backend) -> anyhow::Result<Row> {
    let a = args_for(c, input, agent)?;
    let b = backends(&a.llm);
    let client = model_client(&a.llm, b)?;
    let inp: Input = scene(&a, client.as_ref())?;
    let image = client.as_ref().and_then(|cl| image_for_model(&inp, cl));
    let report = crate::llm::analyze(
        &inp.scene,
        &profile(&c.profile)?,
        &mars_core::RobotProfile::default(),
        mars_core::Ablation::default(),
        b,
        client.as_ref(),
        image,
    );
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
            .filter(|m| m.outcome.starts_with("repair"))
            .count(),
        fallbacks: report.fallbacks.len() + inp.fallbacks.len(),
        latency_ms: report.model_calls.iter().fold(0.0, |t, m| t + m.latency_ms),
    })
}

/// Runs the command.
pub fn run(c: &CompareArgs) -> anyhow::Result<ExitCode> {
    println!(
        "| input | risk agent | risks (High/Medium/Low) | only this agent found | model calls | repairs | fallbacks | model time (s) |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for input in &c.inputs {
        let rows: Vec<Row> = [Backend::Builtin, Backend::Mllm, Backend::Hybrid]
            .into_iter()
            .map(|agent| row(c, input, agent))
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
            println!(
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
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}
