//! `mars-lab eval-paper`: the paper's ranking tables from labelled photos.
//! Perception runs once per photo (and once per drawn copy, the stylised
//! level); each system then answers from that one scene, the rule judge
//! scores every answer, and the systems are ranked per photo on each
//! dimension with ties averaged. A system's rank on a photo is the mean of
//! its four dimension ranks; a level's figure is the mean over its photos,
//! and Overall the mean of the levels that hold photos. Lower is better.
//!
//! The systems are the built-in agents and the paper's grid of ablations
//! (one agent off, or two). Language-model agents and GPT-4o-class figures
//! are not reproduced here.

use crate::cli::PaperArgs;
use crate::eval::{LabelledPhoto, read_labels};
use crate::judge::{Answer, Scores, judge};
use crate::levels::{Difficulty, load, split};
use crate::rank::{fractional_ranks, mean_ranks};
use anyhow::Context;
use mars_core::{Ablation, RobotProfile, SceneDescription};
use mars_server::analyzer::Analyzer;
use serde::Serialize;
use std::io::Write;
use std::time::Instant;

/// A system of the grid: its name and the agents it runs.
#[derive(Debug, Clone, Copy)]
pub struct System {
    /// As the tables name it.
    pub name: &'static str,
    /// The agents switched on.
    pub ablation: Ablation,
}

const fn on(risk: bool, planning: bool, evaluation: bool) -> Ablation {
    Ablation {
        perception: true,
        risk,
        planning,
        evaluation,
    }
}

/// The built-in agents and every ablation of one or two of them.
pub const SYSTEMS: [System; 7] = [
    System {
        name: "MARS (built-in)",
        ablation: on(true, true, true),
    },
    System {
        name: "No risk",
        ablation: on(false, true, true),
    },
    System {
        name: "No planning",
        ablation: on(true, false, true),
    },
    System {
        name: "No evaluation",
        ablation: on(true, true, false),
    },
    System {
        name: "No risk, no planning",
        ablation: on(false, false, true),
    },
    System {
        name: "No risk, no evaluation",
        ablation: on(false, true, false),
    },
    System {
        name: "No planning, no evaluation",
        ablation: on(true, false, false),
    },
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
    /// Could-not-check answers handed to a person.
    pub asked: usize,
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

/// Runs `mars-lab eval-paper`, writing its tables to `out`.
pub fn run(a: &PaperArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    if !a.photos.is_dir() {
        anyhow::bail!(
            "no photos at {} (the labelled photos are not in the repository)",
            a.photos.display()
        );
    }
    let labels = read_labels(&a.labels)?;
    let photos: Vec<&LabelledPhoto> = labels.photos.iter().take(a.limit).collect();
    let systems: Vec<System> = SYSTEMS.iter().copied().take(a.systems.max(1)).collect();
    let settings = a
        .perception
        .over(mars_server::analyzer::PerceptionSettings::default());
    let analyzer = Analyzer::with_perception(settings.clone(), settings.load()?, None);
    // Perception once per photo and per drawn copy.
    let mut scenes = Vec::new();
    for p in &photos {
        let path = a.photos.join(&p.file);
        let bytes = std::fs::read(&path).with_context(|| format!("reading {}", path.display()))?;
        let cartoon = drawn(&bytes, a.seed).with_context(|| format!("drawing {}", p.file))?;
        scenes.push((
            scene_of(&analyzer, bytes, p)?,
            scene_of(&analyzer, cartoon, p)?,
        ));
    }
    let loads: Vec<usize> = photos
        .iter()
        .zip(&scenes)
        .map(|(p, (s, _))| load(p.hazards.len(), s.objects.len()))
        .collect();
    let levels = split(&loads);
    let mut cases = Vec::new();
    let mut extras: Vec<(usize, usize, usize, usize, usize, Vec<f64>)> =
        vec![(0, 0, 0, 0, 0, Vec::new()); systems.len()];
    for ((p, (scene, cartoon)), level) in photos.iter().zip(&scenes).zip(&levels) {
        let profile = p.profile()?;
        for (scene, level) in [(scene, *level), (cartoon, Difficulty::L3)] {
            let mut scores = Vec::new();
            for (i, s) in systems.iter().enumerate() {
                let started = Instant::now();
                let report =
                    mars_core::analyze(scene, &profile, &RobotProfile::default(), s.ablation);
                let ms = started.elapsed().as_secs_f64() * 1000.0;
                let answer = Answer::of(&report);
                let high = p.families(true);
                let e = &mut extras[i];
                e.0 += high.intersection(&answer.handled).count();
                e.1 += high.len();
                if high.is_empty() {
                    e.2 += 1;
                    e.3 += usize::from(!answer.high.is_empty());
                }
                e.4 += report
                    .risks
                    .as_ref()
                    .map_or(0, |r| r.coverage.unresolved.len());
                e.5.push(ms);
                scores.push(judge(p, &answer));
            }
            cases.push(Case {
                photo: p.file.clone(),
                level,
                scores,
            });
        }
    }
    let names: Vec<&str> = systems.iter().map(|s| s.name).collect();
    let t = tables(&cases, systems.len()).context("no photos to rank")?;
    let extras: Vec<Extras> = extras
        .into_iter()
        .map(|(handled, high, plain, alarms, asked, ms)| Extras {
            high_handled: if high == 0 {
                1.0
            } else {
                handled as f64 / high as f64
            },
            false_alarms: if plain == 0 {
                0.0
            } else {
                alarms as f64 / plain as f64
            },
            asked,
            plan_ms: median(ms),
        })
        .collect();
    writeln!(
        out,
        "# MARS against its ablations: {} photos of {}, seed {}, the rule judge\n",
        photos.len(),
        a.labels.display(),
        a.seed
    )?;
    writeln!(
        out,
        "Mean rank per photo (lower is better; ties averaged).\n"
    )?;
    write!(out, "{}", markdown(&t, &names))?;
    writeln!(
        out,
        "\n| System | High handled | False alarms | Could not check | Scene to plan, median ms |\n|---|---:|---:|---:|---:|"
    )?;
    for (name, e) in names.iter().zip(&extras) {
        writeln!(
            out,
            "| {name} | {:.2} | {:.2} | {} | {:.2} |",
            e.high_handled, e.false_alarms, e.asked, e.plan_ms
        )?;
    }
    if let Some(path) = &a.json {
        let json = serde_json::json!({
            "photos": photos.len(),
            "seed": a.seed,
            "labels": a.labels.display().to_string(),
            "systems": names,
            "tables": t,
            "extras": extras,
            "cases": cases,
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
}
