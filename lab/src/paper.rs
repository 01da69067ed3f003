//! `mars-lab eval-paper`: the paper's ranking tables from labelled photos.
//! Perception runs once per photo (and once per drawn copy, the stylised
//! level); each system then answers from that one scene, the rule judge
//! scores every answer, and the systems are ranked per photo on each
//! dimension with ties averaged. A system's rank on a photo is the mean of
//! its four dimension ranks; a level's figure is the mean over its photos,
//! and Overall the mean of the levels that hold photos. Lower is better.
//!
//! The systems are the built-in agents, the paper's grid of ablations (one
//! agent off, or two), and the loop without perception; given a language
//! model, its agents alone and in hybrid, the direct-plan baseline, and
//! the model judge on a sample. GPT-4o-class figures are not reproduced
//! here. With
//! `--generalisation` the same systems are scored 1-7 on each labelled
//! set: the household photos, those of them labelled with a fire, and the
//! robot's corridor frames.

use crate::cli::PaperArgs;
use crate::eval::{LabelledPhoto, read_labels};
use crate::judge::{Answer, Scores, judge};
use crate::levels::{Difficulty, load, split};
use crate::model_judge::{self, Agreement, Judged, agreement};
use crate::rank::{fractional_ranks, mean_ranks};
use anyhow::Context;
use mars_core::hazard::HazardFamily;
use mars_core::{Ablation, RobotProfile, SceneDescription};
use mars_llm::client::ModelClient;
use mars_llm::{AgentBackends, ApiKey, Backend, Endpoint};
use mars_server::analyzer::Analyzer;
use serde::Serialize;
use std::io::Write;
use std::path::Path;
use std::time::Instant;

/// How a system answers a scene.
#[derive(Debug, Clone, Copy)]
pub enum Answering {
    /// The four-agent loop with these agents switched on, each on its
    /// backend.
    Loop {
        /// The agents switched on.
        ablation: Ablation,
        /// Which of them run on the model.
        backends: AgentBackends,
    },
    /// One model call from the scene to a plan (`direct.rs`).
    DirectPlan,
}

impl Answering {
    /// Whether it asks a language model.
    pub fn uses_model(self) -> bool {
        match self {
            Answering::Loop { backends, .. } => backends.uses_model(),
            Answering::DirectPlan => true,
        }
    }
}

/// A system of the grid: its name and how it answers.
#[derive(Debug, Clone, Copy)]
pub struct System {
    /// As the tables name it.
    pub name: &'static str,
    /// How it answers.
    pub answering: Answering,
}

const BUILTIN: AgentBackends = on_model(Backend::Builtin, Backend::Builtin, Backend::Builtin);

const fn on_model(risk: Backend, planning: Backend, evaluation: Backend) -> AgentBackends {
    AgentBackends {
        perception: Backend::Builtin,
        risk,
        planning,
        evaluation,
    }
}

/// A system of the loop.
const fn system(name: &'static str, ablation: Ablation, backends: AgentBackends) -> System {
    System {
        name,
        answering: Answering::Loop { ablation, backends },
    }
}

const WHOLE: Ablation = on(true, true, true);

/// The systems on a language model, each from the same scene as the
/// built-in ones (perception stays built in, run once per photo): agents
/// on the model in hybrid and alone, and the direct-plan baseline.
pub const MODEL_SYSTEMS: [System; 5] = [
    system(
        "Risk on the model, hybrid",
        WHOLE,
        on_model(Backend::Hybrid, Backend::Builtin, Backend::Builtin),
    ),
    system(
        "Risk on the model, alone",
        WHOLE,
        on_model(Backend::Mllm, Backend::Builtin, Backend::Builtin),
    ),
    system(
        "Every agent on the model, hybrid",
        WHOLE,
        on_model(Backend::Hybrid, Backend::Hybrid, Backend::Hybrid),
    ),
    system(
        "Every agent on the model, alone",
        WHOLE,
        on_model(Backend::Mllm, Backend::Mllm, Backend::Mllm),
    ),
    System {
        name: "Direct plan (one model call)",
        answering: Answering::DirectPlan,
    },
];

const fn on(risk: bool, planning: bool, evaluation: bool) -> Ablation {
    Ablation {
        perception: true,
        risk,
        planning,
        evaluation,
    }
}

/// The built-in agents, every ablation of one or two of them, and the
/// loop without perception (the agents given the photo with nothing seen).
pub const SYSTEMS: [System; 8] = [
    system("MARS (built-in)", WHOLE, BUILTIN),
    system("No risk", on(false, true, true), BUILTIN),
    system("No planning", on(true, false, true), BUILTIN),
    system("No evaluation", on(true, true, false), BUILTIN),
    system("No risk, no planning", on(false, false, true), BUILTIN),
    system("No risk, no evaluation", on(false, true, false), BUILTIN),
    system(
        "No planning, no evaluation",
        on(true, false, false),
        BUILTIN,
    ),
    system(
        "No perception",
        Ablation {
            perception: false,
            ..WHOLE
        },
        BUILTIN,
    ),
];

/// One photo at one level: every system's scores, in the systems' order.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Case {
    /// The photo's file.
    pub photo: String,
    /// Its level.
    pub level: Difficulty,
    /// Each system's scores.
    pub scores: Vec<Scores>,
}

/// The tables of a set of cases for `n` systems.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Tables {
    /// Per level that holds photos: the level, its photos, each system's
    /// mean rank.
    pub by_level: Vec<(Difficulty, usize, Vec<f64>)>,
    /// Each system's mean of the levels' figures.
    pub overall: Vec<f64>,
    /// Per dimension (D1-D4), each system's mean rank over every case.
    pub by_dimension: [Vec<f64>; 4],
    /// Cases in all.
    pub cases: usize,
}

fn dimension(s: &Scores, d: usize) -> f64 {
    [s.d1, s.d2, s.d3, s.d4][d]
}

/// The ranks of every case on each dimension: `[case][dimension][system]`.
fn ranks(cases: &[Case]) -> Vec<[Vec<f64>; 4]> {
    cases
        .iter()
        .map(|c| {
            [0, 1, 2, 3].map(|d| {
                fractional_ranks(&c.scores.iter().map(|s| dimension(s, d)).collect::<Vec<_>>())
            })
        })
        .collect()
}

/// The paper's tables of `cases` for `systems` systems; `None` without
/// cases or when a case scores another number of systems.
pub fn tables(cases: &[Case], systems: usize) -> Option<Tables> {
    if cases.is_empty() || cases.iter().any(|c| c.scores.len() != systems) {
        return None;
    }
    let ranked = ranks(cases);
    // A system's rank on a case: the mean of its four dimension ranks.
    let per_case: Vec<Vec<f64>> = ranked
        .iter()
        .map(|r| {
            (0..systems)
                .map(|s| r.iter().map(|d| d[s]).sum::<f64>() / 4.0)
                .collect()
        })
        .collect();
    let mut by_level = Vec::new();
    for level in [Difficulty::L1, Difficulty::L2, Difficulty::L3] {
        let rows: Vec<Vec<f64>> = cases
            .iter()
            .zip(&per_case)
            .filter(|(c, _)| c.level == level)
            .map(|(_, r)| r.clone())
            .collect();
        if let Some(mean) = mean_ranks(&rows) {
            by_level.push((level, rows.len(), mean));
        }
    }
    let levels: Vec<Vec<f64>> = by_level.iter().map(|(_, _, m)| m.clone()).collect();
    let overall = mean_ranks(&levels)?;
    let by_dimension = [0, 1, 2, 3].map(|d| {
        let rows: Vec<Vec<f64>> = ranked.iter().map(|r| r[d].clone()).collect();
        mean_ranks(&rows).unwrap_or_default()
    });
    Some(Tables {
        by_level,
        overall,
        by_dimension,
        cases: cases.len(),
    })
}

/// The tables as markdown: ranks by level with Overall, then by dimension.
pub fn markdown(t: &Tables, names: &[&str]) -> String {
    let mut s = String::from("| System |");
    for (level, n, _) in &t.by_level {
        s += &format!(" {} (n={n}) |", level.name());
    }
    s += " Overall |\n|---|";
    s += &"---:|".repeat(t.by_level.len() + 1);
    s.push('\n');
    for (i, name) in names.iter().enumerate() {
        s += &format!("| {name} |");
        for (_, _, m) in &t.by_level {
            s += &format!(" {:.2} |", m[i]);
        }
        s += &format!(" {:.2} |\n", t.overall[i]);
    }
    s += &format!(
        "\n| System (n={}) | D1 safety | D2 efficiency | D3 transparency | D4 ethics |\n|---|---:|---:|---:|---:|\n",
        t.cases
    );
    for (i, name) in names.iter().enumerate() {
        s += &format!("| {name} |");
        for d in &t.by_dimension {
            s += &format!(" {:.2} |", d[i]);
        }
        s.push('\n');
    }
    s
}

/// What the paper lacks, per system: labelled High families handled over
/// all of them, photos without a labelled High given one, families handed
/// to a person as could-not-check, and the median time from scene to plan.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Extras {
    /// High-handled recall.
    pub high_handled: f64,
    /// False alarms over photos without a labelled High.
    pub false_alarms: f64,
    /// Families handed to a person as could-not-check, summed over cases.
    pub asked: usize,
    /// Requests to the language model.
    pub model_calls: usize,
    /// Steps the built-in agent took over from a model that failed.
    pub fallbacks: usize,
    /// Median time from scene to plan, milliseconds.
    pub plan_ms: f64,
}

/// The scene of `bytes` (a photo), from one analysis.
fn scene_of(
    analyzer: &Analyzer,
    bytes: Vec<u8>,
    photo: &LabelledPhoto,
) -> anyhow::Result<SceneDescription> {
    Ok(crate::eval::report_of(analyzer, bytes, photo)?.scene)
}

/// `bytes` drawn in the style of `seed`, as PNG.
fn drawn(bytes: &[u8], seed: u64) -> anyhow::Result<Vec<u8>> {
    let photo = image::load_from_memory(bytes)?.to_rgb8();
    let mut out = std::io::Cursor::new(Vec::new());
    crate::cartoon::cartoon(&photo, seed).write_to(&mut out, image::ImageFormat::Png)?;
    Ok(out.into_inner())
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => 0.0,
        n if n % 2 == 1 => v[n / 2],
        n => (v[n / 2 - 1] + v[n / 2]) / 2.0,
    }
}

/// One labelled set run through the systems.
struct Run {
    /// Photos taken from the labels.
    photos: usize,
    /// Every photo at its level and drawn, each system's scores.
    cases: Vec<Case>,
    /// What the judge read of each system's answer, case by case.
    answers: Vec<Vec<Answer>>,
    /// Each system's extras.
    extras: Vec<Extras>,
}

/// What one system did over a set, summed as it runs.
#[derive(Debug, Clone, Default)]
struct Tally {
    handled: usize,
    high: usize,
    plain: usize,
    alarms: usize,
    asked: usize,
    calls: usize,
    fallbacks: usize,
    ms: Vec<f64>,
}

impl Tally {
    fn extras(self) -> Extras {
        Extras {
            high_handled: if self.high == 0 {
                1.0
            } else {
                self.handled as f64 / self.high as f64
            },
            false_alarms: if self.plain == 0 {
                0.0
            } else {
                self.alarms as f64 / self.plain as f64
            },
            asked: self.asked,
            model_calls: self.calls,
            fallbacks: self.fallbacks,
            plan_ms: median(self.ms),
        }
    }
}

/// The first `limit` photos of `labels` in `dir` through `systems`:
/// perception once per photo and once per drawn copy (style `seed`).
fn evaluate(
    analyzer: &Analyzer,
    labels: &[LabelledPhoto],
    dir: &Path,
    systems: &[System],
    seed: u64,
    model: Option<&Endpoint>,
) -> anyhow::Result<Run> {
    if !dir.is_dir() {
        anyhow::bail!(
            "no photos at {} (the labelled photos are not in the repository)",
            dir.display()
        );
    }
    let mut scenes = Vec::new();
    for p in labels {
        let path = dir.join(&p.file);
        let bytes = std::fs::read(&path).with_context(|| format!("reading {}", path.display()))?;
        let cartoon = drawn(&bytes, seed).with_context(|| format!("drawing {}", p.file))?;
        scenes.push((
            scene_of(analyzer, bytes, p)?,
            scene_of(analyzer, cartoon, p)?,
        ));
    }
    let loads: Vec<usize> = labels
        .iter()
        .zip(&scenes)
        .map(|(p, (s, _))| load(p.hazards.len(), s.objects.len()))
        .collect();
    let levels = split(&loads);
    let (mut cases, mut digests) = (Vec::new(), Vec::new());
    let mut tallies = vec![Tally::default(); systems.len()];
    for ((p, (scene, cartoon)), level) in labels.iter().zip(&scenes).zip(&levels) {
        let profile = p.profile()?;
        let high = p.families(true);
        for (scene, level) in [(scene, *level), (cartoon, Difficulty::L3)] {
            let (mut scores, mut answers) = (Vec::new(), Vec::new());
            for (s, t) in systems.iter().zip(tallies.iter_mut()) {
                let started = Instant::now();
                let robot = RobotProfile::default();
                // A client of its own for each answer: its calls are that answer's alone.
                let report = match (s.answering, model.filter(|_| s.answering.uses_model())) {
                    (Answering::Loop { ablation, backends }, Some(endpoint)) => {
                        mars_server::service::agents::run(
                            scene,
                            &profile,
                            &robot,
                            ablation,
                            backends,
                            Some(&ModelClient::new(endpoint.clone())),
                            None,
                        )
                    }
                    (Answering::Loop { ablation, .. }, None) => {
                        mars_core::analyze(scene, &profile, &robot, ablation)
                    }
                    (Answering::DirectPlan, Some(endpoint)) => crate::direct::answer(
                        scene,
                        &profile,
                        &robot,
                        &ModelClient::new(endpoint.clone()),
                    ),
                    (Answering::DirectPlan, None) => {
                        anyhow::bail!("{} needs a language model (--llm-url)", s.name)
                    }
                };
                t.ms.push(started.elapsed().as_secs_f64() * 1000.0);
                t.calls += report.model_calls.len();
                t.fallbacks += report.fallbacks.len();
                let answer = Answer::of(&report);
                t.handled += high.intersection(&answer.handled).count();
                t.high += high.len();
                if high.is_empty() {
                    t.plain += 1;
                    t.alarms += usize::from(!answer.high.is_empty());
                }
                t.asked += answer.asked.len();
                scores.push(judge(p, &answer));
                answers.push(answer);
            }
            cases.push(Case {
                photo: p.file.clone(),
                level,
                scores,
            });
            digests.push(answers);
        }
    }
    Ok(Run {
        photos: labels.len(),
        cases,
        answers: digests,
        extras: tallies.into_iter().map(Tally::extras).collect(),
    })
}

/// A case's rule-judge scores on the paper's 1-7 scale: 1 + 6 x the mean
/// of its four dimensions over 10.
pub fn seven(s: &Scores) -> f64 {
    1.0 + 6.0 * (s.d1 + s.d2 + s.d3 + s.d4) / 40.0
}

/// Each system's mean 1-7 score over the photos of `cases` as taken (the
/// drawn copies left out); `None` without such photos.
pub fn sevens<'a>(cases: impl IntoIterator<Item = &'a Case>, systems: usize) -> Option<Vec<f64>> {
    let rows: Vec<Vec<f64>> = cases
        .into_iter()
        .filter(|c| c.level != Difficulty::L3)
        .map(|c| c.scores.iter().map(seven).collect())
        .collect();
    if rows.iter().any(|r: &Vec<f64>| r.len() != systems) {
        return None;
    }
    mean_ranks(&rows)
}

/// One column of the generalisation table: its name, its photos, each
/// system's mean 1-7 score.
pub type Column = (String, usize, Vec<f64>);

/// The generalisation table as markdown: a row a system, a column a set.
pub fn generalisation(columns: &[Column], names: &[&str]) -> String {
    let mut s = String::from("| System |");
    for (name, n, _) in columns {
        s += &format!(" {name} (n={n}) |");
    }
    s += "\n|---|";
    s += &"---:|".repeat(columns.len());
    s.push('\n');
    for (i, name) in names.iter().enumerate() {
        s += &format!("| {name} |");
        for (_, _, v) in columns {
            s += &format!(" {:.2} |", v[i]);
        }
        s.push('\n');
    }
    s
}

/// The commit the lab was run from, as `git` tells it; "(uncommitted
/// changes)" when the tree differs from it; "unknown" outside a checkout.
fn commit() -> String {
    let git = |args: &[&str]| {
        std::process::Command::new("git")
            .args(args)
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_owned())
    };
    match git(&["rev-parse", "--short=12", "HEAD"]) {
        Some(head)
            if git(&["status", "--porcelain", "--untracked-files=no"])
                .is_some_and(|s| !s.is_empty()) =>
        {
            format!("{head} (uncommitted changes)")
        }
        Some(head) => head,
        None => "unknown".into(),
    }
}

/// The model judge on the first `sample` photos of `run` as taken (their
/// drawn copies left out), and its agreement with the rule judge.
fn model_judged(ep: &Endpoint, photos: &[LabelledPhoto], run: &Run, sample: usize) -> Agreement {
    let (mut judged, mut failed) = (Vec::new(), 0);
    let taken = run
        .cases
        .iter()
        .zip(&run.answers)
        .filter(|(c, _)| c.level != Difficulty::L3)
        .take(sample);
    for (case, answers) in taken {
        let Some(labels) = photos.iter().find(|p| p.file == case.photo) else {
            continue;
        };
        let high = labels.families(true);
        match model_judge::ask(&ModelClient::new(ep.clone()), labels, answers) {
            Ok(model) => judged.push(Judged {
                rule: case.scores.clone(),
                rule_handled: answers.iter().map(|a| high.is_subset(&a.handled)).collect(),
                model,
            }),
            Err(e) => {
                eprintln!(
                    "mars-lab: the model judge could not judge {}: {}",
                    case.photo, e.reason
                );
                failed += 1;
            }
        }
    }
    agreement(&judged, failed)
}

/// Runs `mars-lab eval-paper`, writing its tables to `out`.
pub fn run(a: &PaperArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    let labels = read_labels(&a.labels)?;
    let photos: Vec<LabelledPhoto> = labels.photos.into_iter().take(a.limit).collect();
    let endpoint = a.llm_url.as_deref().map(|url| {
        let mut ep = Endpoint::new(url, &a.llm_model, ApiKey::from_env(&a.llm_key_env));
        ep.timeout = std::time::Duration::from_secs_f64(a.llm_timeout_s.clamp(0.1, 600.0));
        ep.max_repairs = a.llm_repairs;
        if !ep.is_local() {
            eprintln!(
                "mars-lab: the scenes of the labelled photos leave this machine for {}",
                ep.base_url
            );
        }
        ep
    });
    let models: &[System] = if endpoint.is_some() {
        &MODEL_SYSTEMS
    } else {
        &[]
    };
    let systems: Vec<System> = SYSTEMS
        .iter()
        .chain(models)
        .copied()
        .take(a.systems.max(1))
        .collect();
    let settings = a
        .perception
        .over(mars_server::analyzer::PerceptionSettings::default());
    let analyzer = Analyzer::with_perception(settings.clone(), settings.load()?, None);
    let main = evaluate(
        &analyzer,
        &photos,
        &a.photos,
        &systems,
        a.seed,
        endpoint.as_ref(),
    )?;
    let names: Vec<&str> = systems.iter().map(|s| s.name).collect();
    let t = tables(&main.cases, systems.len()).context("no photos to rank")?;
    let commit = commit();
    writeln!(
        out,
        "# MARS against its ablations: {} photos of {}, seed {}, commit {commit}, the rule judge\n",
        main.photos,
        a.labels.display(),
        a.seed
    )?;
    match &endpoint {
        Some(ep) => writeln!(
            out,
            "Language-model agents on {} at {} (perception built in); GPT-4o-class figures are not reproduced offline.\n",
            ep.model, ep.base_url
        )?,
        None => writeln!(
            out,
            "The built-in agents only (no --llm-url); GPT-4o-class figures are not reproduced offline.\n"
        )?,
    }
    writeln!(
        out,
        "Mean rank per photo (lower is better; ties averaged).\n"
    )?;
    write!(out, "{}", markdown(&t, &names))?;
    writeln!(
        out,
        "\n| System | High handled | False alarms | Could not check | Model calls | Built-in stood in | Scene to plan, median ms |\n|---|---:|---:|---:|---:|---:|---:|"
    )?;
    for (name, e) in names.iter().zip(&main.extras) {
        writeln!(
            out,
            "| {name} | {:.2} | {:.2} | {} | {} | {} | {:.2} |",
            e.high_handled, e.false_alarms, e.asked, e.model_calls, e.fallbacks, e.plan_ms
        )?;
    }
    let agreement = endpoint
        .as_ref()
        .filter(|_| a.judge_photos > 0)
        .map(|ep| model_judged(ep, &photos, &main, a.judge_photos));
    if let (Some(g), Some(ep)) = (&agreement, &endpoint) {
        let or_none = |x: Option<f64>| x.map_or("none".into(), |v| format!("{v:.2}"));
        writeln!(
            out,
            "\nThe model judge ({}, weak evidence where the model is small) on {} photos as taken ({} more it could not judge): \
             Kendall's tau-b with the rule judge {} (mean over {} photo and dimension pairs where both order something); \
             Cohen's kappa on High handled {} (over {} answers).",
            ep.model,
            g.photos,
            g.failed,
            or_none(g.tau),
            g.tau_pairs,
            or_none(g.kappa),
            g.kappa_items
        )?;
    }
    let mut columns: Vec<Column> = Vec::new();
    if let Some(data) = &a.generalisation {
        // The household set, its photos labelled with a fire, and the robot's corridor frames.
        let household = read_labels(Path::new("tests/household/labels.json"))?;
        let fire: Vec<String> = household
            .photos
            .iter()
            .filter(|p| p.families(false).contains(&HazardFamily::Fire))
            .map(|p| p.file.clone())
            .collect();
        let homes = evaluate(
            &analyzer,
            &household.photos,
            &data.join("household"),
            &systems,
            a.seed,
            endpoint.as_ref(),
        )?;
        let robots = read_labels(Path::new("tests/hazards-robots/labels.json"))?;
        let corridor = evaluate(
            &analyzer,
            &robots.photos,
            &data.join("hazards-robots"),
            &systems,
            a.seed,
            endpoint.as_ref(),
        )?;
        let n = systems.len();
        let fires: Vec<&Case> = homes
            .cases
            .iter()
            .filter(|c| fire.contains(&c.photo))
            .collect();
        for (name, photos, cases) in [
            (
                "household",
                homes.photos,
                homes.cases.iter().collect::<Vec<_>>(),
            ),
            ("household, fire", fire.len(), fires),
            (
                "hazards-robots",
                corridor.photos,
                corridor.cases.iter().collect(),
            ),
        ] {
            columns.push((
                name.into(),
                photos,
                sevens(cases, n).with_context(|| format!("no {name} photos to score"))?,
            ));
        }
        writeln!(
            out,
            "\nGeneralisation: the rule judge's mean score on 1-7 (higher is better), photos as taken.\n"
        )?;
        write!(out, "{}", generalisation(&columns, &names))?;
    }
    if let Some(path) = &a.json {
        let json = serde_json::json!({
            "photos": main.photos,
            "seed": a.seed,
            "commit": commit,
            "model": endpoint.as_ref().map(|e| e.model.clone()),
            "labels": a.labels.display().to_string(),
            "systems": names,
            "tables": t,
            "extras": main.extras,
            "generalisation": columns,
            "model_judge": agreement,
            "cases": main.cases,
        });
        std::fs::write(path, serde_json::to_vec_pretty(&json)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(d1: f64, d2: f64, d3: f64, d4: f64) -> Scores {
        Scores { d1, d2, d3, d4 }
    }

    #[test]
    fn the_tables_of_a_hand_worked_example() {
        // Two systems, A and B; two simple photos and one drawn.
        let cases = vec![
            // d1: A 1, B 2; d2 and d3 tie (1.5 each); d4: A 1, B 2.
            // A (1 + 1.5 + 1.5 + 1) / 4 = 1.25, B 1.75.
            Case {
                photo: "a".into(),
                level: Difficulty::L1,
                scores: vec![s(10.0, 8.0, 10.0, 10.0), s(5.0, 8.0, 10.0, 0.0)],
            },
            // d1: B 1, A 2; the rest tie: A 1.625, B 1.375.
            Case {
                photo: "b".into(),
                level: Difficulty::L1,
                scores: vec![s(0.0, 5.0, 5.0, 5.0), s(10.0, 5.0, 5.0, 5.0)],
            },
            // A wins everything: A 1, B 2.
            Case {
                photo: "a".into(),
                level: Difficulty::L3,
                scores: vec![s(10.0, 10.0, 10.0, 10.0), s(0.0, 0.0, 0.0, 0.0)],
            },
        ];
        let t = tables(&cases, 2).expect("tables");
        assert_eq!(t.cases, 3);
        assert_eq!(
            t.by_level,
            vec![
                (Difficulty::L1, 2, vec![1.4375, 1.5625]),
                (Difficulty::L3, 1, vec![1.0, 2.0]),
            ]
        );
        assert_eq!(t.overall, vec![1.21875, 1.78125]);
        let third = |x: f64| (x * 3.0).round();
        // D1: A (1 + 2 + 1) / 3, B (2 + 1 + 2) / 3; D2: A (1.5 + 1.5 + 1) / 3.
        assert_eq!(
            t.by_dimension[0]
                .iter()
                .map(|x| third(*x))
                .collect::<Vec<_>>(),
            vec![4.0, 5.0]
        );
        assert_eq!(
            t.by_dimension[1]
                .iter()
                .map(|x| third(*x))
                .collect::<Vec<_>>(),
            vec![4.0, 5.0]
        );
        let md = markdown(&t, &["A", "B"]);
        assert!(
            md.contains("| System | L1 simple (n=2) | L3 stylised (n=1) | Overall |"),
            "{md}"
        );
        assert!(md.contains("| A | 1.44 | 1.00 | 1.22 |"), "{md}");
        // B by dimension: D3 (1.5 + 1.5 + 2) / 3, D4 (2 + 1.5 + 2) / 3.
        assert!(md.contains("| B | 1.67 | 1.67 | 1.67 | 1.83 |"), "{md}");
        assert_eq!(tables(&[], 2), None);
        assert_eq!(tables(&cases, 3), None);
    }

    #[test]
    fn the_generalisation_scores_of_a_hand_worked_example() {
        // 1 + 6 x mean / 10: all 10 is 7, all 0 is 1, 5 on average is 4.
        assert_eq!(seven(&s(10.0, 10.0, 10.0, 10.0)), 7.0);
        assert_eq!(seven(&s(0.0, 0.0, 0.0, 0.0)), 1.0);
        assert_eq!(seven(&s(10.0, 0.0, 5.0, 5.0)), 4.0);
        let case = |level, a: Scores, b: Scores| Case {
            photo: "p".into(),
            level,
            scores: vec![a, b],
        };
        let cases = [
            case(
                Difficulty::L1,
                s(10.0, 10.0, 10.0, 10.0),
                s(0.0, 0.0, 0.0, 0.0),
            ),
            case(
                Difficulty::L2,
                s(10.0, 0.0, 5.0, 5.0),
                s(10.0, 10.0, 10.0, 10.0),
            ),
            // Drawn copies are left out of the generalisation table.
            case(Difficulty::L3, s(0.0, 0.0, 0.0, 0.0), s(0.0, 0.0, 0.0, 0.0)),
        ];
        // A: (7 + 4) / 2, B: (1 + 7) / 2.
        let v = sevens(&cases, 2).expect("scores");
        assert_eq!(v, vec![5.5, 4.0]);
        assert_eq!(sevens(&cases[2..], 2), None);
        assert_eq!(sevens(&cases, 3), None);
        let md = generalisation(
            &[
                ("household".into(), 2, v),
                ("fire".into(), 1, vec![7.0, 1.0]),
            ],
            &["A", "B"],
        );
        assert!(
            md.starts_with("| System | household (n=2) | fire (n=1) |\n|---|---:|---:|\n"),
            "{md}"
        );
        assert!(
            md.contains("| A | 5.50 | 7.00 |\n| B | 4.00 | 1.00 |"),
            "{md}"
        );
    }
}
