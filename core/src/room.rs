//! Rooms remember: the caregiver's standing facts about a room (hazards
//! confirmed there, doorway widths, regions whose detections are wrong, the
//! person's usual place, answers to family questions), made from their
//! corrections and applied to later photos of the same room. Each applied
//! fact names itself in the provenance, so a page shows what came from the
//! room; a fact that does not fit a photo is skipped and said, not an error.

use crate::correction::{Correction, apply_as};
use crate::geometry::PixelBox;
use crate::hazard::HazardFamily;
use crate::scene::{Id, Provenance, SceneDescription, Source};
use serde::{Deserialize, Serialize};

/// A detection box overlapping a room region by at least this IoU is the same thing.
pub const SAME_PLACE_IOU: f64 = 0.3;

/// One standing fact of a room. Boxes and points are photo pixels of the
/// room's photos, which are taken from the same place (a fixed camera or
/// the caregiver's usual spot).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind", deny_unknown_fields)]
pub enum Fact {
    /// A hazard confirmed there ("stairs by the door").
    Hazard {
        /// A vocabulary or detector label.
        label: String,
        /// Where it is, `[xmin, ymin, xmax, ymax]`, pixels.
        box_px: [f64; 4],
    },
    /// A doorway and its measured width.
    Doorway {
        /// The opening, pixels.
        box_px: [f64; 4],
        /// Clear width, metres.
        width_m: f64,
    },
    /// Detections of this label here are wrong ("these are stair rails").
    DismissedRegion {
        /// The label the detector gives there.
        label: String,
        /// The region, pixels.
        box_px: [f64; 4],
        /// Why.
        reason: String,
    },
    /// Where the person usually is.
    PersonPlace {
        /// `[x, y]`, pixels.
        at_px: [f64; 2],
    },
    /// A family's answer that holds for the room ("no loose rugs here").
    Answer {
        /// The family.
        family: HazardFamily,
        /// Whether the hazard is there.
        present: bool,
    },
}

/// A stored fact with who made it and when.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RoomFact {
    /// Its id.
    pub id: i64,
    /// The fact.
    pub fact: Fact,
    /// Who made it.
    pub by: String,
    /// When, ms since the epoch.
    pub at_ms: i64,
}

fn boxed(o: &crate::scene::SceneObject) -> Option<[f64; 4]> {
    o.box_px.map(|b| [b.xmin(), b.ymin(), b.xmax(), b.ymax()])
}

/// The standing facts a batch of corrections makes, read against the scene
/// they were made on: confirmed, relabelled and added hazards with a box,
/// dismissals (as regions), doorways, the person's place and the answers.
/// Postures, goals and the robot's place are of the moment and stay out.
pub fn facts_of(scene: &SceneDescription, corrections: &[Correction]) -> Vec<Fact> {
    let object = |id: &Id| scene.objects.iter().find(|o| &o.id == id);
    corrections
        .iter()
        .filter_map(|c| match c {
            Correction::Confirm { object: id } => {
                let o = object(id)?;
                Some(Fact::Hazard {
                    label: o.label.clone(),
                    box_px: boxed(o)?,
                })
            }
            Correction::Relabel { object: id, label } => Some(Fact::Hazard {
                label: label.trim().to_ascii_lowercase(),
                box_px: boxed(object(id)?)?,
            }),
            Correction::Add { label, box_px } => Some(Fact::Hazard {
                label: label.trim().to_ascii_lowercase(),
                box_px: *box_px,
            }),
            Correction::Dismiss { object: id, reason } => {
                let o = object(id)?;
                Some(Fact::DismissedRegion {
                    label: o.label.clone(),
                    box_px: boxed(o)?,
                    reason: reason.trim().to_owned(),
                })
            }
            Correction::Doorway { box_px, width_m } => Some(Fact::Doorway {
                box_px: *box_px,
                width_m: *width_m,
            }),
            Correction::Place {
                what: crate::correction::Placed::Person,
                at_px,
            } => Some(Fact::PersonPlace { at_px: *at_px }),
            Correction::Answer { family, present } => Some(Fact::Answer {
                family: *family,
                present: *present,
            }),
            // Who is in the photo, and how, is of this photo only.
            Correction::Posture { .. }
            | Correction::Place { .. }
            | Correction::Child { .. }
            | Correction::Assisted { .. } => None,
        })
        .collect()
}

fn iou(a: [f64; 4], b: PixelBox) -> f64 {
    let (bx0, by0, bx1, by1) = (b.xmin(), b.ymin(), b.xmax(), b.ymax());
    let w = (a[2].min(bx1) - a[0].max(bx0)).max(0.0);
    let h = (a[3].min(by1) - a[1].max(by0)).max(0.0);
    let inter = w * h;
    let union = (a[2] - a[0]) * (a[3] - a[1]) + (bx1 - bx0) * (by1 - by0) - inter;
    if union > 0.0 { inter / union } else { 0.0 }
}

fn inside(a: [f64; 4], b: PixelBox) -> bool {
    let c = b.centre();
    c.x_px >= a[0] && c.x_px <= a[2] && c.y_px >= a[1] && c.y_px <= a[3]
}

/// The corrections a fact makes on this scene (none when it already holds).
fn corrections_for(scene: &SceneDescription, fact: &Fact) -> Vec<Correction> {
    fn same_label<'a>(
        scene: &'a SceneDescription,
        label: &'a str,
    ) -> impl Iterator<Item = &'a crate::scene::SceneObject> {
        scene
            .objects
            .iter()
            .filter(move |o| o.label.eq_ignore_ascii_case(label))
    }
    match fact {
        Fact::Hazard { label, box_px } => {
            match same_label(scene, label)
                .find(|o| o.box_px.is_some_and(|b| iou(*box_px, b) >= SAME_PLACE_IOU))
            {
                Some(o) if o.caregiver.is_some() => Vec::new(),
                Some(o) => vec![Correction::Confirm {
                    object: o.id.clone(),
                }],
                None => vec![Correction::Add {
                    label: label.clone(),
                    box_px: *box_px,
                }],
            }
        }
        Fact::DismissedRegion {
            label,
            box_px,
            reason,
        } => same_label(scene, label)
            .filter(|o| o.caregiver.is_none())
            .filter(|o| {
                o.box_px
                    .is_some_and(|b| iou(*box_px, b) >= SAME_PLACE_IOU || inside(*box_px, b))
            })
            .map(|o| Correction::Dismiss {
                object: o.id.clone(),
                reason: reason.clone(),
            })
            .collect(),
        Fact::Doorway { box_px, width_m } => {
            let known = scene.passages.iter().any(|p| {
                p.region_px
                    .is_some_and(|b| iou(*box_px, b) >= SAME_PLACE_IOU)
            });
            if known {
                Vec::new()
            } else {
                vec![Correction::Doorway {
                    box_px: *box_px,
                    width_m: *width_m,
                }]
            }
        }
        Fact::PersonPlace { at_px } => {
            if scene.user_position().is_some() {
                Vec::new()
            } else {
                vec![Correction::Place {
                    what: crate::correction::Placed::Person,
                    at_px: *at_px,
                }]
            }
        }
        Fact::Answer { family, present } => {
            if scene.answers.iter().any(|a| a.family == *family) {
                Vec::new()
            } else {
                vec![Correction::Answer {
                    family: *family,
                    present: *present,
                }]
            }
        }
    }
}

/// A scene with a room's facts applied.
#[derive(Debug, Clone, PartialEq)]
pub struct WithFacts {
    /// The scene.
    pub scene: SceneDescription,
    /// What each applied fact changed, naming the room and the fact.
    pub changes: Vec<String>,
    /// Facts that did not fit this photo, and why.
    pub skipped: Vec<String>,
}

/// Applies a room's facts to a freshly perceived scene, one at a time.
pub fn apply_facts(scene: &SceneDescription, room: &str, facts: &[RoomFact]) -> WithFacts {
    let mut s = scene.clone();
    let mut changes = Vec::new();
    let mut skipped = Vec::new();
    for f in facts {
        let cs = corrections_for(&s, &f.fact);
        if cs.is_empty() {
            continue;
        }
        let base = Provenance {
            source: Source::Caregiver,
            by: f.by.clone(),
            at_ms: f.at_ms,
            reason: Some(format!("from room {room:?}, fact {}", f.id)),
            room_fact: Some(f.id),
        };
        match apply_as(&s, &cs, &base) {
            Ok(a) => {
                s = a.scene;
                changes.extend(
                    a.changes
                        .into_iter()
                        .map(|c| format!("from room {room:?} (fact {}): {c}", f.id)),
                );
            }
            Err(e) => skipped.push(format!("room {room:?} fact {} skipped: {e}", f.id)),
        }
    }
    WithFacts {
        scene: s,
        changes,
        skipped,
    }
}
