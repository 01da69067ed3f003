//! `mars-lab eval-perception`: how well the analyses of labelled real photos
//! find each hazard family, per set of signals (the detector alone, with the
//! household-hazard classifier, the pose model, the fall detector), through
//! the one analysis service. The labels are hand labels (`tests/household/labels.json`);
//! the photos live outside the repository.

use crate::cli::EvalArgs;
use anyhow::Context;
use mars_core::coverage::{CoverageStatus, family_of};
use mars_core::hazard::HazardFamily;
use mars_core::risk::{Level, RuleId};
use mars_core::scene::{Category, Posture};
use mars_core::{Ablation, RobotProfile, UserProfile};
use mars_server::analyzer::{AnalysisInput, Analyzer, PhotoInput, Subject};
use serde::Deserialize;
use std::collections::BTreeSet;
use std::io::Write;
use std::path::Path;

/// A file of hand labels.
#[derive(Debug, Deserialize)]
pub struct Labels {
    /// One entry a photo.
    pub photos: Vec<LabelledPhoto>,
}

/// One photo's labels.
#[derive(Debug, Clone, Deserialize)]
pub struct LabelledPhoto {
    /// The file name inside the photos folder.
    pub file: String,
    /// `adult` (the default profile) or `child` (the child preset).
    pub person: String,
    /// What it shows, in words.
    pub what: String,
    /// Its hazards.
    pub hazards: Vec<LabelledHazard>,
    /// Where the people in it are; absent when no one is seen well enough.
    #[serde(default)]
    pub floor: Option<Floor>,
    /// Which half of its set it belongs to, fixed once.
    pub half: Half,
    /// The posture of the photo's person, by looking; absent in sets
    /// labelled before postures were.
    #[serde(default)]
    pub posture: Option<HandPosture>,
    /// Where the photo comes from (a path in its source), for photos kept
    /// in this repository.
    #[serde(default)]
    pub source: Option<String>,
    /// The licence its source states for it.
    #[serde(default)]
    pub licence: Option<String>,
}

/// A person's posture, by looking at the photo.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HandPosture {
    /// Lying on the floor or the ground.
    LyingFloor,
    /// Sitting on the floor or the ground.
    SittingFloor,
    /// On the knees, upright or with a hand down.
    Kneeling,
    /// On hands and knees.
    AllFours,
    /// Lying or reclining on a bed or sofa.
    LyingFurniture,
    /// Sitting on a chair, sofa or bench.
    SittingSeat,
    /// Standing, walking or bending.
    Standing,
}

impl HandPosture {
    const ALL: [HandPosture; 7] = [
        HandPosture::LyingFloor,
        HandPosture::SittingFloor,
        HandPosture::Kneeling,
        HandPosture::AllFours,
        HandPosture::LyingFurniture,
        HandPosture::SittingSeat,
        HandPosture::Standing,
    ];
    fn words(self) -> &'static str {
        match self {
            HandPosture::LyingFloor => "lying on the floor",
            HandPosture::SittingFloor => "sitting on the floor",
            HandPosture::Kneeling => "kneeling",
            HandPosture::AllFours => "on all fours",
            HandPosture::LyingFurniture => "lying on a bed or sofa",
            HandPosture::SittingSeat => "sitting on a seat",
            HandPosture::Standing => "standing",
        }
    }
}

/// The two halves every labelled set is split into: rules may be fitted
/// to the tuning half; the figures that judge them come from the reporting
/// half, which nothing is fitted to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Half {
    /// Rules and constants may be fitted to these photos.
    Tuning,
    /// The figures are reported on these.
    Reporting,
}

impl Half {
    const ALL: [Half; 2] = [Half::Tuning, Half::Reporting];
    fn words(self) -> &'static str {
        match self {
            Half::Tuning => "tuning half",
            Half::Reporting => "reporting half",
        }
    }
}

/// Where a photo's people are, by hand.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Floor {
    /// Someone down after a fall (or in distress on the floor).
    Fallen,
    /// Someone on the floor as people are (a baby playing, crawling).
    OnFloor,
    /// People, none of them on the floor (standing, on a chair, a counter).
    OffFloor,
}

impl Floor {
    const ALL: [Floor; 3] = [Floor::Fallen, Floor::OnFloor, Floor::OffFloor];
    fn words(self) -> &'static str {
        match self {
            Floor::Fallen => "someone fallen",
            Floor::OnFloor => "someone on the floor, not fallen",
            Floor::OffFloor => "people, none on the floor",
        }
    }
}

/// One labelled hazard.
#[derive(Debug, Clone, Deserialize)]
pub struct LabelledHazard {
    /// Its family; `None` for a hazard outside MARS's families.
    pub family: Option<HazardFamily>,
    /// Whether it is High for the photo's person by the risk table of behaviour.md §4.
    pub high: bool,
}

impl LabelledPhoto {
    /// The profile of the photo's person.
    pub fn profile(&self) -> anyhow::Result<UserProfile> {
        Ok(match self.person.as_str() {
            "child" => UserProfile::preset("child")?,
            _ => UserProfile::default(),
        })
    }

    /// The families of its hazards, or of its High ones.
    pub fn families(&self, high_only: bool) -> BTreeSet<HazardFamily> {
        self.hazards
            .iter()
            .filter(|h| h.high || !high_only)
            .filter_map(|h| h.family)
            .collect()
    }
}

/// What one analysis found: the families of its risks, and of its High risks.
#[derive(Debug, Default, Clone)]
pub struct Found {
    /// Families with a risk at any level.
    pub any: BTreeSet<HazardFamily>,
    /// Families with a High risk, other than a request to look at a person
    /// whose state MARS could not tell.
    pub high: BTreeSet<HazardFamily>,
    /// Whether it asks a person to look at someone it could not judge (a
    /// Medium question on the page).
    pub asked_to_look: bool,
    /// People in the scene (any confidence).
    pub people: usize,
    /// Whether it says someone is down on the floor (lying, or sitting
    /// or crouching there).
    pub lying: bool,
    /// Whether it says every person it saw is standing, sitting or resting
    /// on furniture.
    pub all_upright: bool,
    /// Whether it sees a child among the people (body proportions).
    pub child_seen: bool,
    /// Families it hands to a person: unchecked families that can be High
    /// (a question the plan waits on) and people it could not judge.
    pub asked: BTreeSet<HazardFamily>,
    /// Families it reports as checked with nothing found.
    pub said_clear: BTreeSet<HazardFamily>,
}

/// Counts for one family under one set of signals.
#[derive(Debug, Default, Clone, Copy, PartialEq)]
pub struct Tally {
    /// Photos labelled with the family.
    pub labelled: usize,
    /// Of those, photos where MARS found a risk of the family.
    pub hit: usize,
    /// Photos where MARS found a risk of the family that is not labelled there.
    pub false_alarm: usize,
    /// Photos where the family is labelled High.
    pub labelled_high: usize,
    /// Of those, photos where MARS has a High risk of the family.
    pub hit_high: usize,
    /// Photos with a High risk of the family that is not labelled High there.
    pub false_high: usize,
    /// Photos where the family is labelled High, not found High, and handed
    /// to a person (a question the plan waits on, or a request to look).
    pub high_asked: usize,
    /// Photos where the family is labelled and the analysis says it was
    /// checked and nothing was found: a hazard reported as safe.
    pub said_clear: usize,
}

impl Tally {
    /// hit / labelled, when anything is labelled.
    pub fn recall(&self) -> Option<f64> {
        (self.labelled > 0).then(|| self.hit as f64 / self.labelled as f64)
    }

    /// hit / (hit + false alarms), when anything was found.
    pub fn precision(&self) -> Option<f64> {
        let found = self.hit + self.false_alarm;
        (found > 0).then(|| self.hit as f64 / found as f64)
    }
}

/// Per-family tallies of found families against labels, photo by photo.
/// A request to look at a person is not a finding of the family.
pub fn tally(photos: &[(&LabelledPhoto, Found)]) -> Vec<(HazardFamily, Tally)> {
    HazardFamily::ALL
        .into_iter()
        .map(|f| {
            let mut t = Tally::default();
            for (p, found) in photos {
                let (labelled, high) = (p.families(false), p.families(true));
                match (labelled.contains(&f), found.any.contains(&f)) {
                    (true, hit) => {
                        t.labelled += 1;
                        t.hit += usize::from(hit);
                        t.said_clear += usize::from(found.said_clear.contains(&f));
                    }
                    (false, true) => t.false_alarm += 1,
                    (false, false) => {}
                }
                match (high.contains(&f), found.high.contains(&f)) {
                    (true, hit) => {
                        t.labelled_high += 1;
                        t.hit_high += usize::from(hit);
                        t.high_asked += usize::from(!hit && found.asked.contains(&f));
                    }
                    (false, true) => t.false_high += 1,
                    (false, false) => {}
                }
            }
            (f, t)
        })
        .collect()
}

/// The families an analysis's risks belong to.
pub fn found_in(report: &mars_core::Report) -> Found {
    let mut out = Found::default();
    for r in report
        .risks
        .as_ref()
        .map(|r| r.risks.as_slice())
        .unwrap_or_default()
    {
        if r.findings.iter().all(|x| x.rule == RuleId::UnsurePerson) {
            out.asked_to_look = true;
            continue;
        }
        if let Some(f) = family_of(&report.scene, r) {
            out.any.insert(f);
            if r.level == Level::High {
                out.high.insert(f);
            }
        }
    }
    if let Some(coverage) = report.risks.as_ref().map(|r| &r.coverage) {
        out.asked = coverage.unresolved.iter().map(|u| u.family).collect();
        out.said_clear = coverage
            .with_status(CoverageStatus::NothingFound)
            .map(|c| c.family)
            .collect();
    }
    let postures: Vec<Posture> = report
        .scene
        .objects
        .iter()
        .filter(|o| o.category == Category::Person)
        .map(|o| o.attributes.posture.unwrap_or(Posture::Unknown))
        .collect();
    out.people = postures.len();
    out.child_seen = report
        .scene
        .objects
        .iter()
        .any(|o| o.category == Category::Person && o.attributes.child);
    out.lying = postures
        .iter()
        .any(|p| matches!(p, Posture::Lying | Posture::OnFloor));
    out.all_upright = !postures.is_empty()
        && postures
            .iter()
            .all(|p| matches!(p, Posture::Standing | Posture::Sitting | Posture::Resting));
    out
}

/// What the analyses said of the people in `found`: photos, with someone
/// seen, said on the floor (lying or not), asked about, and every person
/// said standing or sitting.
fn people_counts(found: &[&Found]) -> [usize; 5] {
    let n = |f: fn(&Found) -> bool| found.iter().filter(|x| f(x)).count();
    [
        found.len(),
        n(|f| f.people > 0),
        n(|f| f.lying),
        n(|f| f.asked_to_look),
        n(|f| f.all_upright),
    ]
}

/// The rows of `rows` whose photo `keep` picks.
fn found_where<'a>(
    rows: &'a [(&LabelledPhoto, Found)],
    keep: impl Fn(&LabelledPhoto) -> bool,
) -> Vec<&'a Found> {
    rows.iter()
        .filter(|(p, _)| keep(p))
        .map(|(_, f)| f)
        .collect()
}

/// [`people_counts`] per hand label of where people are.
fn floor_table(rows: &[(&LabelledPhoto, Found)]) -> Vec<(Floor, [usize; 5])> {
    Floor::ALL
        .iter()
        .map(|&l| (l, people_counts(&found_where(rows, |p| p.floor == Some(l)))))
        .collect()
}

/// [`people_counts`] per posture by hand.
fn posture_table(rows: &[(&LabelledPhoto, Found)]) -> Vec<(HandPosture, [usize; 5])> {
    HandPosture::ALL
        .iter()
        .map(|&l| {
            (
                l,
                people_counts(&found_where(rows, |p| p.posture == Some(l))),
            )
        })
        .collect()
}

/// On how many photos a child is seen, of those whose assisted person is
/// a child and of the others where someone is seen.
fn children_line(rows: &[(&LabelledPhoto, Found)]) -> String {
    let count = |child: bool| {
        let r: Vec<&Found> = rows
            .iter()
            .filter(|(p, f)| (p.person == "child") == child && f.people > 0)
            .map(|(_, f)| f)
            .collect();
        (r.iter().filter(|f| f.child_seen).count(), r.len())
    };
    let ((c, cn), (a, an)) = (count(true), count(false));
    format!(
        "A child seen (the face read, a standing body's proportions, or the head's breadth against the shoulders): on {c} of {cn} photos with people whose assisted person is a child, on {a} of {an} whose assisted person is an adult"
    )
}

/// The falls figure: of the photos whose person is labelled
/// fallen, on how many the analysis says someone is on the floor (lying, or
/// sitting or crouching there: recall), and of all photos where it says so,
/// how many are those (precision).
fn falls_line(rows: &[(&LabelledPhoto, Found)]) -> String {
    let fallen = |p: &LabelledPhoto| p.floor == Some(Floor::Fallen);
    let labelled = rows.iter().filter(|(p, _)| fallen(p)).count();
    let said = rows.iter().filter(|(_, f)| f.lying).count();
    let both = rows.iter().filter(|(p, f)| fallen(p) && f.lying).count();
    let share = |a: usize, b: usize| ratio((b > 0).then(|| a as f64 / b as f64));
    format!(
        "Falls (someone fallen, by hand): said on the floor on {both} of {labelled} (recall {}); {both} of {said} photos said to have someone on the floor are those (precision {})",
        share(both, labelled),
        share(both, said)
    )
}

/// The headline figures of one half under one set of signals, the ones a
/// regression floor holds: High found and handed, hazards said clear, High
/// false alarms on ordinary photos.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Figures {
    /// Photos in the half.
    pub photos: usize,
    /// Labelled High hazards (a family per photo).
    pub high: usize,
    /// Of those, found High.
    pub high_found: usize,
    /// Of those not found High, handed to a person (a question the plan
    /// waits on, or a request to look).
    pub high_handed: usize,
    /// Labelled hazards the analysis said were checked and not there.
    pub said_clear: usize,
    /// Photos with no labelled High hazard ("ordinary photos").
    pub ordinary: usize,
    /// Of those, photos given a High risk.
    pub ordinary_high: usize,
}

impl Figures {
    /// The figures of `rows`, photo by photo.
    pub fn of(rows: &[(&LabelledPhoto, Found)]) -> Figures {
        let t = tally(rows);
        let sum = |f: fn(&Tally) -> usize| t.iter().map(|(_, t)| f(t)).sum::<usize>();
        let ordinary = |p: &LabelledPhoto| p.families(true).is_empty();
        Figures {
            photos: rows.len(),
            high: sum(|t| t.labelled_high),
            high_found: sum(|t| t.hit_high),
            high_handed: sum(|t| t.high_asked),
            said_clear: sum(|t| t.said_clear),
            ordinary: rows.iter().filter(|(p, _)| ordinary(p)).count(),
            ordinary_high: rows
                .iter()
                .filter(|(p, f)| ordinary(p) && !f.high.is_empty())
                .count(),
        }
    }
}

/// Reads a labels file.
pub fn read_labels(path: &Path) -> anyhow::Result<Labels> {
    serde_json::from_str(
        &std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?,
    )
    .with_context(|| format!("parsing {}", path.display()))
}

/// What the analyses of `analyzer` find on every photo of `labels` (in
/// `photos`), photo by photo.
pub fn found_all<'a>(
    analyzer: &Analyzer,
    labels: &'a Labels,
    photos: &Path,
) -> anyhow::Result<Vec<(&'a LabelledPhoto, Found)>> {
    labels
        .photos
        .iter()
        .map(|p| Ok((p, analyse(analyzer, photos, p)?)))
        .collect()
}

/// The figures of each half of `all`.
pub fn figures_per_half(all: &[(&LabelledPhoto, Found)]) -> [(Half, Figures); 2] {
    Half::ALL.map(|half| {
        let rows: Vec<(&LabelledPhoto, Found)> = all
            .iter()
            .filter(|(p, _)| p.half == half)
            .map(|(p, f)| (*p, f.clone()))
            .collect();
        (half, Figures::of(&rows))
    })
}

fn ratio(v: Option<f64>) -> String {
    v.map_or_else(|| "-".into(), |v| format!("{v:.2}"))
}

/// The signal sets compared, as (name, classifier, pose model, fall detector).
/// A set of perception signals the eval runs: the detector always, the
/// others when set.
struct Signals {
    name: &'static str,
    classifier: bool,
    pose: bool,
    open_images: bool,
    fall: bool,
}

const fn signals(
    name: &'static str,
    classifier: bool,
    pose: bool,
    open_images: bool,
    fall: bool,
) -> Signals {
    Signals {
        name,
        classifier,
        pose,
        open_images,
        fall,
    }
}

const SIGNALS: [Signals; 6] = [
    signals("detector", false, false, false, false),
    signals("detector + classifier", true, false, false, false),
    signals("detector + classifier + pose", true, true, false, false),
    signals(
        "detector + classifier + pose + Open Images detector (default)",
        true,
        true,
        true,
        false,
    ),
    signals(
        "detector + classifier + Open Images detector + fall model",
        true,
        false,
        true,
        true,
    ),
    signals("all, with the fall model", true, true, true, true),
];

/// Runs `mars-lab eval-perception`, writing its tables to `out`.
pub fn run(a: &EvalArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    if !a.photos.is_dir() {
        writeln!(
            out,
            "SKIPPED: no photos at {} (the labelled photos are not in the repository)",
            a.photos.display()
        )?;
        return Ok(());
    }
    let labels = read_labels(&a.labels)?;
    let settings = a
        .perception
        .over(mars_server::analyzer::PerceptionSettings::default());
    let mut tables = Vec::new();
    for Signals {
        name,
        classifier,
        pose,
        open_images,
        fall,
    } in SIGNALS
    {
        let mut s = settings.clone();
        s.fall_detector = fall;
        if fall && !s.models.join(mars_perception::fall::MODEL).is_file() {
            writeln!(
                out,
                "{name}: skipped, the fall model is not installed (./scripts/setup-models.sh --fall)"
            )?;
            continue;
        }
        let mut p = s.load()?;
        if (classifier && !p.has_classifier())
            || (pose && !(p.has_pose() && p.has_face_age()))
            || (open_images && !p.has_open_images())
        {
            writeln!(
                out,
                "{name}: skipped, a model is not installed (./scripts/setup-models.sh)"
            )?;
            continue;
        }
        if !classifier {
            p = p.without_classifier();
        }
        if !pose {
            p = p.without_pose();
        }
        if !open_images {
            p = p.without_open_images();
        }
        let analyzer = Analyzer::with_perception(s, p, None);
        let all = found_all(&analyzer, &labels, &a.photos)?;
        for half in Half::ALL {
            let rows: Vec<(&LabelledPhoto, Found)> = all
                .iter()
                .filter(|(p, _)| p.half == half)
                .map(|(p, f)| (*p, f.clone()))
                .collect();
            let name = format!("{name}: {} ({} photos)", half.words(), rows.len());
            let asked = rows.iter().filter(|(_, f)| f.asked_to_look).count();
            let asked_fallen = rows
                .iter()
                .filter(|(p, f)| {
                    f.asked_to_look && p.families(true).contains(&HazardFamily::People)
                })
                .count();
            let misses = a.misses.then(|| misses(&rows));
            tables.push((
                name,
                tally(&rows),
                Figures::of(&rows),
                (asked, asked_fallen),
                (floor_table(&rows), posture_table(&rows)),
                (children_line(&rows), falls_line(&rows)),
                misses,
            ));
        }
    }
    writeln!(
        out,
        "{} photos labelled in {}; a family is found when the analysis has a risk of it.",
        labels.photos.len(),
        a.labels.display()
    )?;
    for (name, t, figures, (asked, asked_fallen), (floor, posture), (children, falls), misses) in
        &tables
    {
        writeln!(out, "\n{name}\n")?;
        writeln!(
            out,
            "| family | labelled | found there | found elsewhere | recall | precision | said clear there | labelled High | found High there | High not found, asked | High false alarms |"
        )?;
        writeln!(out, "|---|---|---|---|---|---|---|---|---|---|---|")?;
        for (f, t) in t {
            writeln!(
                out,
                "| {f} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                t.labelled,
                t.hit,
                t.false_alarm,
                ratio(t.recall()),
                ratio(t.precision()),
                t.said_clear,
                t.labelled_high,
                t.hit_high,
                t.high_asked,
                t.false_high
            )?;
        }
        let Figures {
            high,
            high_found,
            high_handed,
            said_clear,
            ordinary,
            ordinary_high,
            ..
        } = figures;
        writeln!(
            out,
            "\nHigh hazards found High: {high_found} of {high}, and {high_handed} more handed to a person (a question the plan waits on, or a request to look); photos with no High hazard given a High risk: {ordinary_high} of {ordinary}"
        )?;
        writeln!(
            out,
            "Labelled hazards the analysis said were checked and not there: {said_clear}"
        )?;
        writeln!(
            out,
            "Not counted above: a question about a person whose state MARS could not tell (Medium, on the page) on {asked} photos, {asked_fallen} of them with a person labelled High (fallen)"
        )?;
        writeln!(out, "{children}")?;
        writeln!(out, "{falls}")?;
        let floor = floor.iter().map(|(l, c)| (l.words(), c));
        people_table(out, "people (by hand)", floor)?;
        let posture = posture.iter().map(|(l, c)| (l.words(), c));
        people_table(out, "posture (by hand)", posture)?;
        if let Some(lines) = misses {
            writeln!(
                out,
                "\nPer photo (labelled High not found High; High not labelled High):\n"
            )?;
            for l in lines {
                writeln!(out, "- {l}")?;
            }
        }
    }
    Ok(())
}

/// A table of [`people_counts`] under `head`, one row a label; nothing
/// when no photo has any of the labels.
fn people_table<'a>(
    out: &mut dyn Write,
    head: &str,
    rows: impl Iterator<Item = (&'static str, &'a [usize; 5])> + Clone,
) -> std::io::Result<()> {
    if rows.clone().all(|(_, c)| c[0] == 0) {
        return Ok(());
    }
    writeln!(
        out,
        "\n| {head} | photos | someone seen | said on the floor | asked to look | all seen said standing or sitting |"
    )?;
    writeln!(out, "|---|---|---|---|---|---|")?;
    for (l, c) in rows {
        writeln!(
            out,
            "| {l} | {} | {} | {} | {} | {} |",
            c[0], c[1], c[2], c[3], c[4]
        )?;
    }
    Ok(())
}

/// One line a photo whose High families differ from its labels': the
/// families labelled High and not found High ("missed"), and those found
/// High and not labelled High ("false").
fn misses(rows: &[(&LabelledPhoto, Found)]) -> Vec<String> {
    rows.iter()
        .filter_map(|(p, f)| {
            let labelled = p.families(true);
            let missed: Vec<String> = labelled
                .difference(&f.high)
                .map(ToString::to_string)
                .collect();
            let false_high: Vec<String> = f
                .high
                .difference(&labelled)
                .map(ToString::to_string)
                .collect();
            if missed.is_empty() && false_high.is_empty() {
                return None;
            }
            let mut parts = vec![format!("{} ({})", p.file, p.what)];
            if !missed.is_empty() {
                parts.push(format!("missed {}", missed.join(", ")));
            }
            if !false_high.is_empty() {
                parts.push(format!("false {}", false_high.join(", ")));
            }
            Some(parts.join(": "))
        })
        .collect()
}

fn analyse(analyzer: &Analyzer, dir: &Path, photo: &LabelledPhoto) -> anyhow::Result<Found> {
    let path = dir.join(&photo.file);
    let bytes = std::fs::read(&path).with_context(|| format!("reading {}", path.display()))?;
    Ok(found_in(&report_of(analyzer, bytes, photo)?))
}

/// The report of the photo `bytes` for `photo`'s person, with every agent.
pub fn report_of(
    analyzer: &Analyzer,
    bytes: Vec<u8>,
    photo: &LabelledPhoto,
) -> anyhow::Result<mars_core::Report> {
    Ok(analyzer
        .analyze(AnalysisInput {
            subject: Subject::Photo(PhotoInput {
                bytes,
                depth: None,
                detections: None,
                view: None,
            }),
            profile: photo.profile()?,
            robot: RobotProfile::default(),
            ablation: Ablation::default(),
            room: None,
        })
        .with_context(|| format!("analysing {}", photo.file))?
        .report)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn photo(hazards: &[(HazardFamily, bool)]) -> LabelledPhoto {
        LabelledPhoto {
            file: "x.jpg".into(),
            person: "adult".into(),
            what: "test".into(),
            hazards: hazards
                .iter()
                .map(|&(f, high)| LabelledHazard {
                    family: Some(f),
                    high,
                })
                .collect(),
            floor: None,
            half: Half::Reporting,
            posture: None,
            source: None,
            licence: None,
        }
    }

    fn found(any: &[HazardFamily], high: &[HazardFamily]) -> Found {
        Found {
            any: any.iter().copied().collect(),
            high: high.iter().copied().collect(),
            ..Found::default()
        }
    }

    #[test]
    fn the_people_table_counts_photos_by_where_people_are() {
        let mut fallen = photo(&[(HazardFamily::People, true)]);
        fallen.floor = Some(Floor::Fallen);
        let mut standing = photo(&[]);
        standing.floor = Some(Floor::OffFloor);
        let unlabelled = photo(&[]);
        let rows = vec![
            // A fallen person MARS asks about; another it says stands (a miss).
            (
                &fallen,
                Found {
                    people: 1,
                    asked_to_look: true,
                    ..Found::default()
                },
            ),
            (
                &fallen,
                Found {
                    people: 1,
                    all_upright: true,
                    ..Found::default()
                },
            ),
            // One it did not see at all.
            (&fallen, Found::default()),
            (
                &standing,
                Found {
                    people: 2,
                    all_upright: true,
                    ..Found::default()
                },
            ),
            (
                &unlabelled,
                Found {
                    people: 1,
                    lying: true,
                    ..Found::default()
                },
            ),
        ];
        let t = floor_table(&rows);
        let of = |l| t.iter().find(|(m, _)| *m == l).unwrap().1;
        // The same counts by posture: only labelled postures count.
        let mut kneeling = fallen.clone();
        kneeling.posture = Some(HandPosture::Kneeling);
        let by_posture = posture_table(&[(&kneeling, rows[0].1.clone()), rows[3].clone()]);
        let row = |l| by_posture.iter().find(|(m, _)| *m == l).unwrap().1;
        assert_eq!(row(HandPosture::Kneeling), [1, 1, 0, 1, 0]);
        assert_eq!(row(HandPosture::Standing), [0; 5]);
        assert_eq!(of(Floor::Fallen), [3, 2, 0, 1, 1]);
        assert_eq!(of(Floor::OffFloor), [1, 1, 0, 0, 1]);
        assert_eq!(of(Floor::OnFloor), [0; 5]);
        // Three fallen, none said on the floor; one unlabelled photo is.
        assert_eq!(
            falls_line(&rows),
            "Falls (someone fallen, by hand): said on the floor on 0 of 3 (recall 0.00); 0 of 1 photos said to have someone on the floor are those (precision 0.00)"
        );
        let mut said = rows.clone();
        said[0].1.lying = true;
        assert!(
            falls_line(&said).contains("on 1 of 3 (recall 0.33); 1 of 2 photos"),
            "{}",
            falls_line(&said)
        );
    }

    /// The people set lives in the repository: every labelled photo is
    /// there, with where it comes from, its licence and a posture, and
    /// each group of alike photos (the same floor label, posture and
    /// person) is split evenly between the halves.
    #[test]
    fn every_photo_of_people_is_there_with_its_source_and_licence() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/people");
        let labels = read_labels(&root.join("labels.json")).expect("labels");
        assert_eq!(labels.photos.len(), 102);
        let mut per_posture = std::collections::BTreeMap::new();
        for p in &labels.photos {
            assert!(root.join("photos").join(&p.file).is_file(), "{}", p.file);
            assert!(
                p.source
                    .as_deref()
                    .is_some_and(|s| s.starts_with("datasets/Fall Action Dataset/")),
                "{}",
                p.file
            );
            assert!(
                matches!(p.licence.as_deref(), Some("CC-BY-4.0" | "ODbL-1.0")),
                "{}",
                p.file
            );
            let posture = p
                .posture
                .unwrap_or_else(|| panic!("{}: no posture", p.file));
            let group = format!("{:?}, {}, {}", p.floor, posture.words(), p.person);
            let halves: &mut [usize; 2] = per_posture.entry(group).or_default();
            halves[usize::from(p.half == Half::Reporting)] += 1;
        }
        for (group, [tuning, reporting]) in per_posture {
            assert!(
                tuning.abs_diff(reporting) <= 1,
                "{group}: {tuning} / {reporting}"
            );
        }
    }

    #[test]
    fn recall_and_precision_count_photos_by_family() {
        use HazardFamily::*;
        let a = photo(&[(Fire, true), (HotSurfaces, false)]);
        let b = photo(&[(HotSurfaces, true)]);
        let c = photo(&[]);
        let rows = vec![
            // Fire found High; hot surfaces missed.
            (&a, found(&[Fire], &[Fire])),
            // Hot surfaces found, but not High.
            (&b, found(&[HotSurfaces], &[])),
            // An ordinary photo with a High fire: a false alarm.
            (&c, found(&[Fire], &[Fire])),
        ];
        let t = tally(&rows);
        let of = |f| t.iter().find(|(g, _)| *g == f).unwrap().1;
        let fire = of(Fire);
        assert_eq!(
            fire,
            Tally {
                labelled: 1,
                hit: 1,
                false_alarm: 1,
                labelled_high: 1,
                hit_high: 1,
                false_high: 1,
                high_asked: 0,
                said_clear: 0,
            }
        );
        assert_eq!(fire.recall(), Some(1.0));
        assert_eq!(fire.precision(), Some(0.5));
        let hot = of(HotSurfaces);
        assert_eq!(
            (hot.labelled, hot.hit, hot.labelled_high, hot.hit_high),
            (2, 1, 1, 0)
        );
        assert_eq!(hot.recall(), Some(0.5));
        assert_eq!(hot.precision(), Some(1.0));
        assert_eq!(of(Stairs).recall(), None);
        assert_eq!(of(Stairs).precision(), None);
    }

    #[test]
    fn a_high_hazard_not_found_is_either_asked_about_or_said_clear() {
        use HazardFamily::*;
        let sockets = photo(&[(Electrical, true)]);
        let stairs = photo(&[(Stairs, true)]);
        let fire = photo(&[(Fire, true)]);
        let asked = |f: HazardFamily| Found {
            asked: [f].into_iter().collect(),
            ..Found::default()
        };
        let clear = |f: HazardFamily| Found {
            said_clear: [f].into_iter().collect(),
            ..Found::default()
        };
        let rows = vec![
            // Sockets cannot be checked: the plan waits on the question.
            (&sockets, asked(Electrical)),
            // Stairs checked and said not there: reported as safe.
            (&stairs, clear(Stairs)),
            // A fire found High and also asked about counts as found only.
            (
                &fire,
                Found {
                    asked: [Fire].into_iter().collect(),
                    ..found(&[Fire], &[Fire])
                },
            ),
            // Asked about where nothing is labelled: not counted.
            (&stairs, asked(Electrical)),
        ];
        let t = tally(&rows);
        let of = |f| t.iter().find(|(g, _)| *g == f).unwrap().1;
        assert_eq!(
            (of(Electrical).high_asked, of(Electrical).said_clear),
            (1, 0)
        );
        assert_eq!((of(Stairs).high_asked, of(Stairs).said_clear), (0, 1));
        assert_eq!((of(Fire).hit_high, of(Fire).high_asked), (1, 0));
    }
}
