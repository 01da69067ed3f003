//! The caregiver's corrections of a perceived scene (behaviour.md §9): confirm,
//! dismiss or relabel a detection, add a hazard MARS missed, set a person's
//! posture, place the person, their goal or the robot on the floor, and
//! answer the questions of unchecked hazard families. Each is a measurement
//! with source `caregiver`, who and when; it outranks the model's. Applying
//! a batch either succeeds as a whole or changes nothing.

use crate::coco;
use crate::geometry::{FloorPoint, PixelBox, PixelPoint, Segment};
use crate::hazard::{self, HazardFamily};
use crate::measure::{MeasureSource, Measured};
use crate::optics::projection::PhotoCamera;
use crate::scene::{
    Attributes, Category, Dismissed, FamilyAnswer, Footprint, Id, Passage, PassageKind, Posture,
    Provenance, RobotState, SceneDescription, SceneError, SceneObject, Source, UserState,
};
use crate::units::{Confidence, Metres};
use serde::{Deserialize, Serialize};

/// What a placement puts on the floor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Placed {
    /// The assisted person.
    Person,
    /// Where the assisted person wants to go.
    Goal,
    /// The robot.
    Robot,
}

/// One correction.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind", deny_unknown_fields)]
pub enum Correction {
    /// The detection is right.
    Confirm {
        /// The object.
        object: Id,
    },
    /// The detection is wrong ("stair spindles, not knives").
    Dismiss {
        /// The object.
        object: Id,
        /// Why, in the caregiver's words.
        reason: String,
    },
    /// The detection is something else.
    Relabel {
        /// The object.
        object: Id,
        /// A label of the hazard vocabulary or the detector's classes.
        label: String,
    },
    /// A hazard MARS missed, drawn on the photo.
    Add {
        /// A label of the hazard vocabulary or the detector's classes.
        label: String,
        /// `[xmin, ymin, xmax, ymax]`, photo pixels.
        box_px: [f64; 4],
    },
    /// A person's posture.
    Posture {
        /// The person object; the assisted person when absent.
        #[serde(default)]
        object: Option<Id>,
        /// Standing, sitting or lying.
        posture: Posture,
    },
    /// Whether a person is a child: the child rules apply to the hazards
    /// around a child whatever the profile.
    Child {
        /// The person object.
        object: Id,
        /// A child (`true`) or not.
        child: bool,
    },
    /// The person MARS looks after, of the people detected: their floor
    /// position, posture and distances to hazards are the assisted person's.
    Assisted {
        /// The person object.
        object: Id,
    },
    /// The person, their goal or the robot, clicked on the floor in the photo.
    Place {
        /// What is placed.
        what: Placed,
        /// `[x, y]`, photo pixels.
        at_px: [f64; 2],
    },
    /// A doorway drawn on the photo with the width the caregiver measured.
    Doorway {
        /// The door opening, `[xmin, ymin, xmax, ymax]`, photo pixels; its bottom edge is on the floor.
        box_px: [f64; 4],
        /// The measured clear width, metres.
        width_m: f64,
    },
    /// The answer to a family's question.
    Answer {
        /// The family.
        family: HazardFamily,
        /// Whether the hazard is there.
        present: bool,
    },
}

impl Correction {
    /// Its `kind` tag, as the API names it.
    pub fn kind(&self) -> &'static str {
        match self {
            Correction::Confirm { .. } => "confirm",
            Correction::Dismiss { .. } => "dismiss",
            Correction::Relabel { .. } => "relabel",
            Correction::Add { .. } => "add",
            Correction::Posture { .. } => "posture",
            Correction::Child { .. } => "child",
            Correction::Assisted { .. } => "assisted",
            Correction::Place { .. } => "place",
            Correction::Doorway { .. } => "doorway",
            Correction::Answer { .. } => "answer",
        }
    }
}

/// Most corrections one batch may hold.
pub const MAX_CORRECTIONS: usize = 100;
/// Longest reason, characters.
pub const MAX_REASON_CHARS: usize = 500;

/// A correction that cannot be applied; the scene is left as it was.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CorrectionError {
    /// No object has this id.
    #[error("correction {index}: there is no object {id:?} in this analysis")]
    UnknownObject {
        /// Which correction, from 0.
        index: usize,
        /// The id.
        id: String,
    },
    /// A label outside the vocabulary and the detector's classes.
    #[error(
        "correction {index}: {label:?} is not a known label; use one of the hazard vocabulary ({known})",
        known = hazard::VOCABULARY.iter().map(|t| t.label).collect::<Vec<_>>().join(", ")
    )]
    UnknownLabel {
        /// Which correction.
        index: usize,
        /// The label.
        label: String,
    },
    /// A box or point outside the photo.
    #[error("correction {index}: {what} {value:?} lies outside the {width}x{height} photo")]
    OutsidePhoto {
        /// Which correction.
        index: usize,
        /// `box_px` or `at_px`.
        what: &'static str,
        /// The numbers given.
        value: Vec<f64>,
        /// Photo width, pixels.
        width: u32,
        /// Photo height, pixels.
        height: u32,
    },
    /// A point at or above the horizon: not on the floor.
    #[error(
        "correction {index}: pixel ({x:.0}, {y:.0}) is not on the floor as the photo's camera sees it (at or above the horizon); click where the floor is"
    )]
    OffTheFloor {
        /// Which correction.
        index: usize,
        /// Pixel x.
        x: f64,
        /// Pixel y.
        y: f64,
    },
    /// The analysis has no photo to draw or click on.
    #[error(
        "correction {index}: this analysis has no photo, so nothing can be drawn or placed on it"
    )]
    NoPhoto {
        /// Which correction.
        index: usize,
    },
    /// A posture for something that is not a person, or no person at all.
    #[error("correction {index}: {what}")]
    NotAPerson {
        /// Which correction.
        index: usize,
        /// What is wrong.
        what: String,
    },
    /// A posture of `unknown`: nothing to set.
    #[error(
        "correction {index}: a posture must be standing, sitting, resting, upright, lying or on_floor"
    )]
    UnknownPosture {
        /// Which correction.
        index: usize,
    },
    /// A goal before the person.
    #[error("correction {index}: place the person before their goal")]
    GoalWithoutPerson {
        /// Which correction.
        index: usize,
    },
    /// "Yes" for a family that needs a place or a measurement.
    #[error("correction {index}: \"yes\" for {family} needs more than a yes: {how}")]
    NeedsMore {
        /// Which correction.
        index: usize,
        /// The family.
        family: HazardFamily,
        /// What to do instead.
        how: &'static str,
    },
    /// A dismissal without a reason, or a reason too long.
    #[error("correction {index}: a dismissal needs a reason of 1 to {MAX_REASON_CHARS} characters")]
    Reason {
        /// Which correction.
        index: usize,
    },
    /// A doorway width that is not a width.
    #[error("correction {index}: a doorway width must be between 0.2 and 5 m, got {width_m}")]
    Width {
        /// Which correction.
        index: usize,
        /// The width given, metres.
        width_m: f64,
    },
    /// Nothing to apply, or too much.
    #[error("between 1 and {MAX_CORRECTIONS} corrections are accepted, got {0}")]
    Count(usize),
    /// The corrected scene contradicts itself.
    #[error("the corrected scene is not valid: {0}")]
    Scene(#[from] SceneError),
}

/// A corrected scene and what changed, in words.
#[derive(Debug, Clone, PartialEq)]
pub struct Applied {
    /// The new scene.
    pub scene: SceneDescription,
    /// One line per correction.
    pub changes: Vec<String>,
}

/// The category, needed flag and floor standing of a label, if known.
fn known_label(label: &str) -> Option<(String, Category, bool, bool)> {
    let l = label.trim().to_ascii_lowercase();
    if let Some(t) = hazard::term_of(&l) {
        return Some((t.label.to_owned(), t.category, t.needed, t.on_floor));
    }
    let (category, needed) = coco::category_of(&l);
    (category != Category::Unknown)
        .then(|| (l.clone(), category, needed, coco::stands_on_floor(&l)))
}

fn new_id(scene: &SceneDescription, label: &str) -> Option<Id> {
    let slug: String = label
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '-' })
        .collect();
    (1..=crate::scene::MAX_OBJECTS + 1)
        .map(|n| format!("{slug}-c{n}"))
        .find(|id| !scene.objects.iter().any(|o| o.id.as_str() == id))
        .and_then(|id| Id::new(id).ok())
}

fn inside(
    scene: &SceneDescription,
    index: usize,
    what: &'static str,
    v: &[f64],
) -> Result<(), CorrectionError> {
    let image = scene.image.ok_or(CorrectionError::NoPhoto { index })?;
    let (w, h) = (f64::from(image.width_px), f64::from(image.height_px));
    let ok = v.iter().all(|x| x.is_finite())
        && v.chunks(2)
            .all(|p| p[0] >= 0.0 && p[0] <= w && p.get(1).is_none_or(|y| *y >= 0.0 && *y <= h));
    let ordered = v.len() != 4 || (v[0] < v[2] && v[1] < v[3]);
    if ok && ordered {
        Ok(())
    } else {
        Err(CorrectionError::OutsidePhoto {
            index,
            what,
            value: v.to_vec(),
            width: image.width_px,
            height: image.height_px,
        })
    }
}

fn measured(v: f64, rel: f64) -> Option<Measured> {
    Some(Measured {
        value_m: Metres::new(v.abs()).ok()?,
        source: MeasureSource::CameraModel,
        uncertainty_m: Metres::new((v * rel).abs()).ok()?,
    })
}

/// The floor footprint of a box standing on the floor, through the photo's camera.
fn footprint(camera: &PhotoCamera, b: PixelBox) -> Option<Footprint> {
    let rel = camera.relative_uncertainty();
    let c = camera.floor_point((b.xmin() + b.xmax()) / 2.0, b.ymax())?;
    let l = camera.floor_point(b.xmin(), b.ymax())?;
    let r = camera.floor_point(b.xmax(), b.ymax())?;
    let width = l.distance(r).max(0.05);
    Some(Footprint {
        centre_m: c,
        width_m: measured(width, rel)?,
        depth_m: Measured {
            source: MeasureSource::ClassPrior,
            ..measured(width, 0.5)?
        },
    })
}

fn caregiver_object(
    id: Id,
    label: String,
    category: Category,
    needed: bool,
    box_px: Option<PixelBox>,
    footprint: Option<Footprint>,
    by: Provenance,
) -> SceneObject {
    SceneObject {
        id,
        category,
        label,
        confidence: Confidence::of(1.0),
        box_px,
        centroid_px: box_px.map(|b| b.centre()),
        mask_pixels: None,
        footprint,
        height_m: None,
        elevation_m: footprint.map(|_| Measured {
            value_m: Metres::ZERO,
            source: MeasureSource::CameraModel,
            uncertainty_m: Metres::ZERO,
        }),
        distance_m: None,
        mass_kg: None,
        attributes: Attributes {
            needed,
            posture: (category == Category::Person).then_some(Posture::Unknown),
            ..Attributes::default()
        },
        caregiver: Some(by),
        evidence: None,
    }
}

/// Applies a batch of corrections by `by` at `at_ms` (milliseconds since the
/// epoch) to a scene. All or nothing: the first bad correction is the error.
pub fn apply(
    scene: &SceneDescription,
    corrections: &[Correction],
    by: &str,
    at_ms: i64,
) -> Result<Applied, CorrectionError> {
    let base = Provenance {
        source: Source::Caregiver,
        by: by.to_owned(),
        at_ms,
        reason: None,
        room_fact: None,
    };
    apply_as(scene, corrections, &base)
}

/// [`apply`] with every measurement attributed to `base` (a room's standing
/// fact names itself there); a dismissal's reason replaces `base.reason`.
pub fn apply_as(
    scene: &SceneDescription,
    corrections: &[Correction],
    base: &Provenance,
) -> Result<Applied, CorrectionError> {
    if corrections.is_empty() || corrections.len() > MAX_CORRECTIONS {
        return Err(CorrectionError::Count(corrections.len()));
    }
    let mut s = scene.clone();
    let mut changes = Vec::new();
    for (index, c) in corrections.iter().enumerate() {
        let step = Step {
            index,
            base,
            batch: corrections.len(),
        };
        match c {
            Correction::Confirm { object } => confirm(&mut s, &step, &mut changes, object)?,
            Correction::Dismiss { object, reason } => {
                dismiss(&mut s, &step, &mut changes, object, reason)?
            }
            Correction::Relabel { object, label } => {
                relabel(&mut s, &step, &mut changes, object, label)?
            }
            Correction::Add { label, box_px } => add(&mut s, &step, &mut changes, label, box_px)?,
            Correction::Posture { object, posture } => {
                set_posture(&mut s, &step, &mut changes, object.as_ref(), posture)?
            }
            Correction::Child { object, child } => {
                set_child(&mut s, &step, &mut changes, object, child)?
            }
            Correction::Assisted { object } => set_assisted(&mut s, &step, &mut changes, object)?,
            Correction::Place { what, at_px } => place(&mut s, &step, &mut changes, what, at_px)?,
            Correction::Doorway { box_px, width_m } => {
                add_doorway(&mut s, &step, &mut changes, box_px, width_m)?
            }
            Correction::Answer { family, present } => {
                answer(&mut s, &step, &mut changes, family, present)?
            }
        }
    }
    s.check()?;
    Ok(Applied { scene: s, changes })
}

/// Where one correction of a batch stands: its place in the batch and who
/// the batch's measurements are attributed to.
struct Step<'a> {
    /// Its index in the batch, for errors.
    index: usize,
    /// Who, when and why, for every measurement.
    base: &'a Provenance,
    /// How many corrections the batch holds.
    batch: usize,
}

impl Step<'_> {
    /// The provenance of a change, with `reason` when given, else the base's.
    fn prov(&self, reason: Option<String>) -> Provenance {
        Provenance {
            reason: reason.or_else(|| self.base.reason.clone()),
            ..self.base.clone()
        }
    }

    /// The position of object `id` in the scene.
    fn find(&self, s: &SceneDescription, id: &Id) -> Result<usize, CorrectionError> {
        s.objects
            .iter()
            .position(|o| &o.id == id)
            .ok_or_else(|| CorrectionError::UnknownObject {
                index: self.index,
                id: id.to_string(),
            })
    }
}

/// The detection is right: full confidence, and who said so.
fn confirm(
    s: &mut SceneDescription,
    c: &Step<'_>,
    changes: &mut Vec<String>,
    object: &Id,
) -> Result<(), CorrectionError> {
    let i = c.find(s, object)?;
    let o = &mut s.objects[i];
    changes.push(format!(
        "{} ({}) confirmed; its confidence {:.2} is now 1.00",
        o.id,
        o.label,
        o.confidence.get()
    ));
    o.confidence = Confidence::of(1.0);
    o.caregiver = Some(c.prov(None));
    Ok(())
}

/// The detection is wrong: the object leaves the scene (and its passages and the person) and is kept among the dismissed with the reason.
fn dismiss(
    s: &mut SceneDescription,
    c: &Step<'_>,
    changes: &mut Vec<String>,
    object: &Id,
    reason: &str,
) -> Result<(), CorrectionError> {
    let index = c.index;
    let reason = reason.trim();
    if reason.is_empty() || reason.chars().count() > MAX_REASON_CHARS {
        return Err(CorrectionError::Reason { index });
    }
    let i = c.find(s, object)?;
    let o = s.objects.remove(i);
    for p in &mut s.passages {
        p.obstacles.retain(|x| x != &o.id);
    }
    if let Some(u) = s.user.as_mut()
        && u.object.as_ref() == Some(&o.id)
    {
        u.object = None;
        if u.position_m.is_none() {
            u.position_px = None;
        }
    }
    changes.push(format!("{} ({}) dismissed: {reason}", o.id, o.label));
    s.dismissed.push(Dismissed {
        object: o,
        by: c.prov(Some(reason.to_owned())),
    });
    Ok(())
}

/// The detection is something else: its label, category and needs from the vocabulary.
fn relabel(
    s: &mut SceneDescription,
    c: &Step<'_>,
    changes: &mut Vec<String>,
    object: &Id,
    label: &str,
) -> Result<(), CorrectionError> {
    let index = c.index;
    let (label, category, needed, _) =
        known_label(label).ok_or_else(|| CorrectionError::UnknownLabel {
            index,
            label: label.to_owned(),
        })?;
    let i = c.find(s, object)?;
    let o = &mut s.objects[i];
    changes.push(format!("{} relabelled from {} to {label}", o.id, o.label));
    o.label = label;
    o.category = category;
    o.attributes.needed = needed;
    o.confidence = Confidence::of(1.0);
    o.caregiver = Some(c.prov(None));
    // The model's class no longer stands behind the label.
    o.evidence = None;
    Ok(())
}

/// A hazard MARS missed, drawn on the photo: on the floor where the camera puts its box's bottom, when it stands there.
fn add(
    s: &mut SceneDescription,
    c: &Step<'_>,
    changes: &mut Vec<String>,
    label: &str,
    box_px: &[f64; 4],
) -> Result<(), CorrectionError> {
    let index = c.index;
    let (label, category, needed, on_floor) =
        known_label(label).ok_or_else(|| CorrectionError::UnknownLabel {
            index,
            label: label.to_owned(),
        })?;
    inside(s, index, "box_px", box_px)?;
    let b = PixelBox::new(box_px[0], box_px[1], box_px[2], box_px[3]).map_err(|_| {
        CorrectionError::OutsidePhoto {
            index,
            what: "box_px",
            value: box_px.to_vec(),
            width: s.image.map_or(0, |i| i.width_px),
            height: s.image.map_or(0, |i| i.height_px),
        }
    })?;
    let camera = PhotoCamera::of_scene(s).ok_or(CorrectionError::NoPhoto { index })?;
    let fp = if on_floor {
        footprint(&camera, b)
    } else {
        None
    };
    let id = new_id(s, &label).ok_or(CorrectionError::Scene(SceneError::TooMany {
        what: "objects",
        count: s.objects.len() + 1,
        max: crate::scene::MAX_OBJECTS,
    }))?;
    changes.push(match fp {
        Some(f) => format!(
            "{id} ({label}) added at ({:.2}, {:.2}) m on the floor, ±{:.0}%",
            f.centre_m.x_m,
            f.centre_m.y_m,
            camera.relative_uncertainty() * 100.0
        ),
        None => format!("{id} ({label}) added; its floor position is not known"),
    });
    s.objects.push(caregiver_object(
        id,
        label,
        category,
        needed,
        Some(b),
        fp,
        c.prov(None),
    ));
    Ok(())
}

/// A person's posture (the assisted person's when no object is named).
fn set_posture(
    s: &mut SceneDescription,
    c: &Step<'_>,
    changes: &mut Vec<String>,
    object: Option<&Id>,
    posture: &Posture,
) -> Result<(), CorrectionError> {
    let index = c.index;
    if *posture == Posture::Unknown {
        return Err(CorrectionError::UnknownPosture { index });
    }
    let target = match object {
        Some(id) => Some(c.find(s, id)?),
        None => s
            .user
            .as_ref()
            .and_then(|u| u.object.as_ref())
            .and_then(|id| s.objects.iter().position(|o| &o.id == id)),
    };
    let user_obj = s.user.as_ref().and_then(|u| u.object.clone());
    match target {
        Some(i) => {
            let o = &mut s.objects[i];
            person(o, index)?;
            o.attributes.posture = Some(*posture);
            o.attributes.posture_basis = Some("the caregiver said so".into());
            o.caregiver = Some(c.prov(None));
            changes.push(format!("{} is {}", o.id, posture_word(*posture)));
            if Some(&o.id) == user_obj.as_ref()
                && let Some(u) = s.user.as_mut()
            {
                u.posture = *posture;
            }
        }
        None => match s.user.as_mut() {
            Some(u) => {
                u.posture = *posture;
                changes.push(format!("the person is {}", posture_word(*posture)));
            }
            None => {
                return Err(CorrectionError::NotAPerson {
                    index,
                    what: "there is no person in this analysis: place them first".into(),
                });
            }
        },
    }
    Ok(())
}

/// Whether a person is a child.
fn set_child(
    s: &mut SceneDescription,
    c: &Step<'_>,
    changes: &mut Vec<String>,
    object: &Id,
    child: &bool,
) -> Result<(), CorrectionError> {
    let index = c.index;
    let i = c.find(s, object)?;
    let o = &mut s.objects[i];
    person(o, index)?;
    o.attributes.child = *child;
    o.caregiver = Some(c.prov(None));
    changes.push(format!(
        "{} is {}",
        o.id,
        if *child { "a child" } else { "not a child" }
    ));
    Ok(())
}

/// The person MARS looks after, of the people detected.
fn set_assisted(
    s: &mut SceneDescription,
    c: &Step<'_>,
    changes: &mut Vec<String>,
    object: &Id,
) -> Result<(), CorrectionError> {
    let index = c.index;
    let i = c.find(s, object)?;
    let o = &s.objects[i];
    person(o, index)?;
    let (id, position_m, position_px) = (o.id.clone(), o.position(), o.centroid());
    let posture = o.attributes.posture.unwrap_or_default();
    let was = s.user.as_ref().and_then(|u| u.object.clone());
    let u = s.user.get_or_insert_with(UserState::unknown);
    // What was known of the other person is not this one's.
    if was.as_ref() != Some(&id) {
        u.mobility_aid = None;
    }
    u.object = Some(id.clone());
    u.position_m = position_m;
    u.position_px = position_px;
    u.posture = posture;
    changes.push(match (was, position_m) {
        (Some(w), _) if w == id => format!("{id} stays the assisted person"),
        (w, p) => format!(
            "{id} is the assisted person{}{}",
            w.map(|w| format!(", not {w}")).unwrap_or_default(),
            p.map(|p| format!("; at {}", at(p)))
                .unwrap_or_else(|| "; where on the floor is not known".into())
        ),
    });
    Ok(())
}

/// The person, their goal or the robot placed on the floor where the photo was clicked.
fn place(
    s: &mut SceneDescription,
    c: &Step<'_>,
    changes: &mut Vec<String>,
    what: &Placed,
    at_px: &[f64; 2],
) -> Result<(), CorrectionError> {
    let index = c.index;
    inside(s, index, "at_px", at_px)?;
    let camera = PhotoCamera::of_scene(s).ok_or(CorrectionError::NoPhoto { index })?;
    let p = camera
        .floor_point(at_px[0], at_px[1])
        .ok_or(CorrectionError::OffTheFloor {
            index,
            x: at_px[0],
            y: at_px[1],
        })?;
    let px = PixelPoint::try_from(*at_px).ok();
    let rel = camera.relative_uncertainty() * 100.0;
    match what {
        Placed::Person => {
            let u = s.user.get_or_insert_with(UserState::unknown);
            u.position_m = Some(p);
            u.position_px = px;
            changes.push(format!("the person placed at {} ±{rel:.0}%", at(p)));
        }
        Placed::Goal => {
            let u = s
                .user
                .as_mut()
                .ok_or(CorrectionError::GoalWithoutPerson { index })?;
            u.goal_m = Some(p);
            changes.push(format!("the person's goal placed at {} ±{rel:.0}%", at(p)));
        }
        Placed::Robot => {
            s.robot = Some(RobotState { position_m: p });
            changes.push(format!("the robot placed at {} ±{rel:.0}%", at(p)));
        }
    }
    Ok(())
}

/// A doorway drawn on the photo with the width the caregiver measured.
fn add_doorway(
    s: &mut SceneDescription,
    c: &Step<'_>,
    changes: &mut Vec<String>,
    box_px: &[f64; 4],
    width_m: &f64,
) -> Result<(), CorrectionError> {
    let index = c.index;
    if !(0.2..=5.0).contains(width_m) {
        return Err(CorrectionError::Width {
            index,
            width_m: *width_m,
        });
    }
    inside(s, index, "box_px", box_px)?;
    let camera = PhotoCamera::of_scene(s).ok_or(CorrectionError::NoPhoto { index })?;
    let mid = (box_px[0] + box_px[2]) / 2.0;
    let at = camera
        .floor_point(mid, box_px[3])
        .ok_or(CorrectionError::OffTheFloor {
            index,
            x: mid,
            y: box_px[3],
        })?;
    // Through the opening, away from the camera: half a metre each side.
    let dir = {
        let n = (at.x_m * at.x_m + at.y_m * at.y_m).sqrt().max(1e-9);
        (at.x_m / n, at.y_m / n)
    };
    let end = |k: f64| FloorPoint::new(at.x_m + k * dir.0, at.y_m + k * dir.1);
    let n = (1..)
        .find(|n| {
            !s.passages
                .iter()
                .any(|p| p.id.as_str() == format!("doorway-c{n}"))
        })
        .unwrap_or(1);
    let id = Id::new(format!("doorway-c{n}")).map_err(|_| CorrectionError::Count(0))?;
    let width = Metres::new(*width_m).map_err(|_| CorrectionError::Width {
        index,
        width_m: *width_m,
    })?;
    changes.push(format!(
        "{id}: a doorway {width_m:.2} m wide (measured by the caregiver) at {}",
        self::at(at)
    ));
    s.passages.push(Passage {
        id,
        kind: PassageKind::Doorway,
        centerline: Segment {
            from: end(-0.5),
            to: end(0.5),
        },
        nominal_width_m: width,
        width_m: Measured {
            value_m: width,
            source: MeasureSource::Given,
            uncertainty_m: Metres::ZERO,
        },
        obstacles: Vec::new(),
        main: true,
        alternative_route: false,
        region_px: PixelBox::new(box_px[0], box_px[1], box_px[2], box_px[3]).ok(),
    });
    Ok(())
}

/// The answer to a family's question; a hazard said present is added to the scene unless one of its family is there.
fn answer(
    s: &mut SceneDescription,
    c: &Step<'_>,
    changes: &mut Vec<String>,
    family: &HazardFamily,
    present: &bool,
) -> Result<(), CorrectionError> {
    let index = c.index;
    if *present {
        let label = family.canonical_label().ok_or(CorrectionError::NeedsMore {
            index,
            family: *family,
            how: match family {
                HazardFamily::People => "set the person's posture",
                HazardFamily::Passages => "draw what blocks the passage",
                _ => "draw the object that is out of reach",
            },
        })?;
        let already = s
            .objects
            .iter()
            .any(|o| coco::family_of_label(&o.label) == Some(*family));
        if !already {
            let (label, category, needed, _) =
                known_label(label).ok_or(CorrectionError::UnknownLabel {
                    index,
                    label: label.into(),
                })?;
            let id = new_id(s, &label).ok_or(CorrectionError::Count(c.batch))?;
            changes.push(format!(
                "{id} ({label}) reported in the room; where is not known"
            ));
            s.objects.push(caregiver_object(
                id,
                label,
                category,
                needed,
                None,
                None,
                c.prov(None),
            ));
        }
    }
    changes.push(format!(
        "{family}: {}",
        if *present {
            "yes, present"
        } else {
            "no, not here"
        }
    ));
    s.answers.retain(|a| a.family != *family);
    s.answers.push(FamilyAnswer {
        family: *family,
        present: *present,
        by: c.prov(None),
    });
    Ok(())
}

/// `NotAPerson` unless `o` is a person (correction `index`).
fn person(o: &SceneObject, index: usize) -> Result<(), CorrectionError> {
    if o.category == Category::Person {
        return Ok(());
    }
    Err(CorrectionError::NotAPerson {
        index,
        what: format!("{} is a {}, not a person", o.id, o.label),
    })
}

fn posture_word(p: Posture) -> &'static str {
    match p {
        Posture::Standing => "standing",
        Posture::Sitting => "sitting",
        Posture::Lying => "lying on the floor",
        Posture::OnFloor => "sitting or crouching on the floor",
        Posture::Resting => "resting on a bed or sofa",
        Posture::Upright => "upright, on a seat or the floor",
        Posture::Unknown => "of unknown posture",
    }
}

fn at(p: FloorPoint) -> String {
    format!("({:.2}, {:.2}) m", p.x_m, p.y_m)
}
