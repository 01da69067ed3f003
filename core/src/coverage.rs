//! Coverage (behaviour.md §5): for every hazard family, what an analysis checked,
//! with which signal, what it found, and what it could not check from this
//! input. What was not seen is never reported as safe: an unchecked family
//! that can be High, and a person whose state is unknown, are unresolved
//! items that keep a plan from being accepted until a person answers them.

use crate::hazard::HazardFamily;
use crate::measure::MeasureSource;
use crate::profile::{Mobility, UserProfile};
use crate::risk::finding::{Risk, RiskId, RuleId};
use crate::scene::{Category, Provenance, SceneDescription, SceneObject};
use crate::sensing::{Check, Sensing, Signal, SignalKind};
use serde::{Deserialize, Serialize};

/// What a family can cost a person, and which family a risk's rule belongs
/// to: the coverage's view of the vocabulary.
impl HazardFamily {
    /// Whether a hazard of this family can be High for this person (the
    /// risk table's High column): such a family left unchecked keeps a plan
    /// from being accepted. Medication, chemicals, sockets and hot surfaces
    /// are High for a child (the profile's, or a child seen in the photo:
    /// `child_seen`); for an adult they are at most Medium.
    pub fn can_be_high(self, profile: &UserProfile, child_seen: bool) -> bool {
        let child = child_seen || profile.mobility == Mobility::Child;
        match self {
            HazardFamily::People
            | HazardFamily::Fire
            | HazardFamily::Stairs
            | HazardFamily::Passages
            | HazardFamily::WetFloor
            | HazardFamily::Sharp
            | HazardFamily::OutOfReach => true,
            HazardFamily::Medication | HazardFamily::Electrical | HazardFamily::HotSurfaces => {
                child
            }
            HazardFamily::Clutter | HazardFamily::Cables | HazardFamily::ChildrenPets => false,
        }
    }

    /// The family of a risk, from the rule that found it and what it is on.
    pub fn of_rule(rule: RuleId, objects: &[&SceneObject]) -> Option<HazardFamily> {
        use RuleId::*;
        Some(match rule {
            PersonLying | PersonOnFloor | UnsurePerson => HazardFamily::People,
            Fire => HazardFamily::Fire,
            Stairs => HazardFamily::Stairs,
            NarrowPassage | BlockedPassage | ImpassablePassage | PassageEncroached | NoRoute
            | RouteNeedsClearing | ComplexRoute => HazardFamily::Passages,
            Clutter | TripHazard => {
                if objects
                    .iter()
                    .any(|o| crate::coco::family_of_label(&o.label) == Some(HazardFamily::Cables))
                {
                    HazardFamily::Cables
                } else {
                    HazardFamily::Clutter
                }
            }
            WetFloorOnRoute | WetFloor => HazardFamily::WetFloor,
            SharpNearUser | Sharp => HazardFamily::Sharp,
            Chemical => HazardFamily::Medication,
            HotSurface => HazardFamily::HotSurfaces,
            Electrical => HazardFamily::Electrical,
            OverHeight | Stretch | BelowReach => HazardFamily::OutOfReach,
            OnTrajectory | MovingNearTrajectory | NearTrajectory
                if objects.iter().any(|o| o.category == Category::Pet) =>
            {
                HazardFamily::ChildrenPets
            }
            _ => return None,
        })
    }
}

/// How far a family was checked.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CoverageStatus {
    /// Checked, and nothing was found (at the stated confidence).
    NothingFound,
    /// Checked, and risks were found.
    Found,
    /// Not checkable from this input.
    NotCheckable,
    /// Answered by the caregiver.
    Answered,
}

/// One family's coverage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FamilyCoverage {
    /// The family.
    pub family: HazardFamily,
    /// How far it was checked.
    pub status: CoverageStatus,
    /// The signal behind the status, or why it could not be checked, in words.
    pub detail: String,
    /// For `found`, the highest confidence among the members; for
    /// `nothing_found`, the confidence a detection needed to count.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub confidence: Option<f64>,
    /// The risks of this family.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub risks: Vec<RiskId>,
    /// Whether a hazard of this family can be High for this person.
    pub can_be_high: bool,
    /// The question the dashboard asks when it is not checked.
    pub question: String,
    /// The caregiver's answer: whether the hazard is there, with who and when.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub answer: Option<(bool, Provenance)>,
}

/// Something the plan rests on that nobody has checked.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Unresolved {
    /// The id a check answers: `unchecked:FAMILY` for a family, the risk's
    /// id for an unsure person.
    pub id: RiskId,
    /// Its family.
    pub family: HazardFamily,
    /// What a person should look at, in words.
    pub text: String,
    /// Whether only someone in the room can check it
    /// ([`HazardFamily::needs_room`]): the plan may send it to a robot as
    /// `request_human`. Otherwise it is a question on the page, answered
    /// from the photo (an unsure person's posture, a family the photo shows).
    #[serde(default)]
    pub in_room: bool,
    /// The highest s_sev it could have ([`HazardFamily::worst_severity`]):
    /// how much it weighs in the evaluation.
    #[serde(default = "full_severity")]
    pub severity: f64,
}

fn full_severity() -> f64 {
    1.0
}

/// An analysis's coverage: every family, and what is unresolved.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Coverage {
    /// One entry per family, in [`HazardFamily::ALL`] order.
    pub families: Vec<FamilyCoverage>,
    /// Unchecked families that can be High, and unsure people.
    pub unresolved: Vec<Unresolved>,
}

impl Coverage {
    /// The entry of a family.
    pub fn family(&self, f: HazardFamily) -> Option<&FamilyCoverage> {
        self.families.iter().find(|c| c.family == f)
    }

    /// Families with this status.
    pub fn with_status(&self, s: CoverageStatus) -> impl Iterator<Item = &FamilyCoverage> {
        self.families.iter().filter(move |c| c.status == s)
    }
}

/// The id of the check that answers an unchecked family.
pub fn unchecked_id(f: HazardFamily) -> RiskId {
    RiskId::from_text(format!("unchecked:{}", f.slug()))
}

fn not_checkable_reason(f: HazardFamily) -> &'static str {
    match f {
        HazardFamily::People => "no person detector ran",
        HazardFamily::Fire => "no fire model ran",
        HazardFamily::Stairs => "no model here recognises stairs",
        HazardFamily::Passages => "no depth map: passage widths cannot be measured from one photo",
        HazardFamily::Clutter => {
            "no depth map and no model for small things on the floor (toys, shoes, rugs)"
        }
        HazardFamily::Cables => "no model here recognises cables",
        HazardFamily::WetFloor => "no model here recognises wet floors or spills",
        HazardFamily::Sharp => "no object detector ran",
        HazardFamily::Medication => "no model here recognises medication or cleaning products",
        HazardFamily::HotSurfaces => "no object detector ran",
        HazardFamily::Electrical => "no model here recognises sockets or power strips",
        HazardFamily::OutOfReach => {
            "no depth map: how high shelves and objects are is not measured"
        }
        HazardFamily::ChildrenPets => "no object detector ran",
    }
}

/// The family of a risk, from its strongest finding and its objects.
pub fn family_of(scene: &SceneDescription, r: &Risk) -> Option<HazardFamily> {
    let objects: Vec<&SceneObject> = r
        .location
        .objects
        .iter()
        .filter_map(|id| scene.object(id))
        .collect();
    r.findings
        .iter()
        .find_map(|f| HazardFamily::of_rule(f.rule, &objects))
}

/// What the analysis of `scene` checked, given its risks (`None` when risk
/// assessment was off, so nothing was checked).
pub fn assess(scene: &SceneDescription, risks: Option<&[Risk]>, profile: &UserProfile) -> Coverage {
    let min_conf = profile.thresholds.min_confidence.get();
    // A child seen in the photo (body proportions, or a caregiver's word)
    // raises the child's families as the child profile does.
    let child_seen = scene
        .seen_child(profile.thresholds.min_confidence_person.get())
        .is_some();
    let child = child_seen || profile.mobility == crate::profile::Mobility::Child;
    let mut families = Vec::new();
    let mut unresolved = Vec::new();
    for f in HazardFamily::ALL {
        let found: Vec<&Risk> = risks
            .unwrap_or_default()
            .iter()
            .filter(|r| family_of(scene, r) == Some(f))
            .collect();
        let member_conf = found
            .iter()
            .flat_map(|r| r.location.objects.iter())
            .filter_map(|id| scene.object(id))
            .map(|o| o.confidence.get())
            .reduce(f64::max);
        let answer = scene.answers.iter().rev().find(|a| a.family == f);
        let (status, detail, confidence) =
            if let Some(a) = answer {
                (
                    CoverageStatus::Answered,
                    format!(
                        "{} by {} ({})",
                        if a.present {
                            "reported present"
                        } else {
                            "reported absent"
                        },
                        a.by.by,
                        a.by.source
                    ),
                    None,
                )
            } else if !found.is_empty() {
                (
                    CoverageStatus::Found,
                    found_detail(scene, &found),
                    member_conf,
                )
            } else if risks.is_none() {
                (
                    CoverageStatus::NotCheckable,
                    "risk assessment was switched off".into(),
                    None,
                )
            } else if f == HazardFamily::Passages
                && scene
                    .passages
                    .iter()
                    .any(|p| p.width_m.source == MeasureSource::Given)
            {
                (
                    CoverageStatus::NothingFound,
                    format!(
                        "{} passage width(s) given or measured by a person: none narrow or blocked",
                        scene
                            .passages
                            .iter()
                            .filter(|p| p.width_m.source == MeasureSource::Given)
                            .count()
                    ),
                    None,
                )
            } else {
                match &scene.sensing {
                None => (
                    CoverageStatus::NothingFound,
                    "the scene description (written by a person or a system that stands for it)"
                        .into(),
                    None,
                ),
                Some(sensing) => {
                    let (status, detail, confidence) =
                        checked_by(sensing, f, min_conf, &seen_people(scene, f));
                    (status, detail + &unsure_seen(scene, f, min_conf), confidence)
                }
            }
            };
        let can_be_high = f.can_be_high(profile, child_seen);
        if status == CoverageStatus::NotCheckable && can_be_high {
            unresolved.push(Unresolved {
                id: unchecked_id(f),
                family: f,
                text: format!(
                    "MARS could not check {f} ({detail}). Please look: {}",
                    f.question()
                ),
                in_room: f.needs_room(),
                severity: f.worst_severity(child),
            });
        }
        for r in &found {
            if r.findings.iter().any(|x| x.rule == RuleId::UnsurePerson) {
                unresolved.push(Unresolved {
                    id: r.id.clone(),
                    family: f,
                    text: r.description.clone(),
                    in_room: false,
                    severity: f.worst_severity(child),
                });
            }
        }
        families.push(FamilyCoverage {
            family: f,
            status,
            detail,
            confidence,
            risks: found.iter().map(|r| r.id.clone()).collect(),
            can_be_high,
            question: f.question().into(),
            answer: answer.map(|a| (a.present, a.by.clone())),
        });
    }
    Coverage {
        families,
        unresolved,
    }
}

/// The family's objects seen below `min_conf` (the rules leave them out),
/// in words for the caregiver to confirm or dismiss; empty when none.
fn unsure_seen(scene: &SceneDescription, f: HazardFamily, min_conf: f64) -> String {
    let seen: Vec<String> = scene
        .objects
        .iter()
        .filter(|o| {
            o.confidence.get() < min_conf && crate::coco::family_of_label(&o.label) == Some(f)
        })
        .map(|o| format!("{} at {:.2}", o.id, o.confidence.get()))
        .collect();
    if seen.is_empty() {
        return String::new();
    }
    format!(
        "; below that it saw {}: confirm or dismiss {}",
        seen.join(", "),
        if seen.len() == 1 { "it" } else { "them" }
    )
}

fn found_detail(scene: &SceneDescription, found: &[&Risk]) -> String {
    let by_caregiver = found.iter().any(|r| {
        r.location
            .objects
            .iter()
            .filter_map(|id| scene.object(id))
            .any(|o| o.caregiver.is_some())
    });
    let n = found.len();
    format!(
        "{n} risk{} found{}",
        if n == 1 { "" } else { "s" },
        if by_caregiver {
            ", marked by the caregiver"
        } else {
            ""
        }
    )
}

/// For people and falls: the people seen in a posture that may raise no
/// risk (on the floor raises none for a child), e.g. `person-1 standing and
/// no one lying`; `none` otherwise.
fn seen_people(scene: &SceneDescription, f: HazardFamily) -> String {
    let user = scene.user.as_ref().and_then(|u| u.object.as_ref());
    let seen: Vec<String> = scene
        .objects
        .iter()
        .filter(|o| f == HazardFamily::People && o.category == crate::scene::Category::Person)
        .filter_map(|o| {
            let posture = if Some(&o.id) == user {
                scene.user_posture()
            } else {
                o.attributes.posture.unwrap_or_default()
            };
            match posture {
                crate::scene::Posture::Standing => Some(format!("{} standing", o.id)),
                crate::scene::Posture::Sitting => Some(format!("{} sitting", o.id)),
                crate::scene::Posture::Resting => {
                    Some(format!("{} resting on a bed or sofa", o.id))
                }
                // Raises no risk only for a child (the rules' word).
                crate::scene::Posture::OnFloor => Some(format!("{} on the floor", o.id)),
                _ => None,
            }
        })
        .collect();
    if seen.is_empty() {
        "none".into()
    } else {
        format!("{} and no one lying", seen.join(", "))
    }
}

fn checked_by(
    sensing: &Sensing,
    f: HazardFamily,
    min_conf: f64,
    seen: &str,
) -> (CoverageStatus, String, Option<f64>) {
    let looked: Vec<(&Signal, Check)> = sensing
        .signals
        .iter()
        .filter_map(|s| Some((s, *s.kind.checks().iter().find(|c| c.family == f)?)))
        .collect();
    if looked.is_empty() {
        return (
            CoverageStatus::NotCheckable,
            not_checkable_reason(f).into(),
            None,
        );
    }
    let named = |only: &[(&Signal, Check)]| {
        only.iter()
            .map(|(s, c)| match c.scope {
                Some(scope) => format!("{} ({scope})", s.name),
                None => s.name.clone(),
            })
            .collect::<Vec<_>>()
            .join(" and ")
    };
    let camera_only = looked.iter().all(|(s, _)| s.kind != SignalKind::Depth);
    if camera_only && let Some(limit) = sensing.limits.first() {
        return (CoverageStatus::NotCheckable, limit.text(), None);
    }
    let sure: Vec<(&Signal, Check)> = looked
        .iter()
        .copied()
        .filter(|(_, c)| c.conclusive)
        .collect();
    if sure.is_empty() {
        return (
            CoverageStatus::NotCheckable,
            format!(
                "{} saw {seen} at confidence {min_conf:.2} or more, but can miss them: not confirmed",
                named(&looked)
            ),
            Some(min_conf),
        );
    }
    (
        CoverageStatus::NothingFound,
        format!(
            "nothing found by {} at confidence {min_conf:.2} or more",
            named(&sure)
        ),
        Some(min_conf),
    )
}
