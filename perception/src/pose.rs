//! Posture of each detected person: BlazePose's full landmark model
//! (Apache-2.0, from the PyPI package `mediapipe` 0.10.21, converted by
//! `./scripts/setup-models.sh`) on a square crop around the detector's
//! person box, upright and turned a quarter each way (the model wants an
//! upright body; a person on the floor lies sideways in the photo), the crop
//! with the highest pose score kept. Its shoulders, hips, knees and ankles
//! go to the posture rule in `mars-core` ([`posture_of`]); a standing
//! person is then known to be standing, and one who looks lying is asked about.

use super::models::{ModelError, require};
use crate::classifier::SeatSeen;
use crate::crop::turned_crop;
use crate::face_age::FaceAgeModel;
use crate::person_detector::PersonFound;
use image::{Rgb, RgbImage, imageops};
use mars_core::geometry::{PixelBox, PixelPoint};
use mars_core::perception::posture::{
    BEDS, Keypoints, PostureEstimate, SEATS, WorldJoints, child_by_face_age, child_by_head_breadth,
    child_by_proportions, child_verdict, low_on_the_floor, lying_on, on_a_hidden_seat, on_floor,
    posture_of, sitting_on, standing_in_3d, upright,
};
use mars_core::scene::{Category, Posture, SceneDescription};
use mars_core::units::Confidence;
use ort::session::Session;
use std::path::Path;

/// The model file inside the models folder.
pub const MODEL: &str = "pose/pose_landmark_full.onnx";
/// The model's name in notes.
pub const NAME: &str = "BlazePose full";
/// Its licence.
pub const LICENCE: &str = "BlazePose by Google (mediapipe 0.10.21), Apache-2.0";
/// A crop's pose counts from this score up.
pub const MIN_POSE_SCORE: f32 = 0.5;
/// A joint counts when the model gives it at least this likelihood of
/// being in the crop (its presence).
pub const MIN_PRESENCE: f64 = 0.5;
/// An upright crop's pose at this score or more, in a box taller than wide,
/// is kept without trying the quarter turns: they could not beat it by more
/// than the difference, and a person upright in the photo is read best
/// upright. (The turns cost two more runs, 2/3 of the pose's time.)
pub const SURE_POSE_SCORE: f32 = 0.95;
/// A person box the detector was less sure of counts this sure when the
/// pose model finds a whole body standing or sitting in it at
/// [`SURE_POSE_SCORE`] or more (two models agree someone is there).
pub const SURE_PERSON: f64 = 0.6;
/// A seat counts under a person's hips from this detector confidence up
/// ("sitting" rules out a fall, so the seat must be surely seen).
pub const MIN_SEAT_CONFIDENCE: f64 = 0.5;
/// A seat seen less surely, from this confidence up, counts only with the
/// feet a seat's height below the hips in 3-D ([`on_a_hidden_seat`]): a
/// person sitting on a chair hides most of it.
pub const MIN_HIDDEN_SEAT_CONFIDENCE: f64 = 0.3;
/// People whose posture is estimated, the largest boxes first.
pub const MAX_PEOPLE: usize = 4;
const INPUT_PX: u32 = 256;
/// The crop is this much larger than the person box's longer side.
const CROP_MARGIN: f64 = 1.25;

/// The pose model.
pub struct PoseEstimator {
    session: Session,
}

/// One run's output: the pose score and the landmarks (see [`PoseEstimator::run`]).
struct Landmarks {
    score: f32,
    screen: Vec<f32>,
    world: Vec<f32>,
}

/// The quarter turns tried, and how a point in the turned crop maps back.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Turn {
    Upright,
    Clockwise,
    Anticlockwise,
}

impl Turn {
    fn apply(self, crop: &RgbImage) -> RgbImage {
        match self {
            Turn::Upright => crop.clone(),
            Turn::Clockwise => imageops::rotate90(crop),
            Turn::Anticlockwise => imageops::rotate270(crop),
        }
    }

    /// The photo's up in the turned crop (and the model's 3-D frame, whose
    /// x and y follow the crop's).
    fn up(self) -> [f64; 3] {
        match self {
            Turn::Upright => [0.0, -1.0, 0.0],
            Turn::Clockwise => [1.0, 0.0, 0.0],
            Turn::Anticlockwise => [-1.0, 0.0, 0.0],
        }
    }

    /// A point of the turned crop in the upright crop, both `n` pixels square.
    fn back(self, x: f64, y: f64, n: f64) -> (f64, f64) {
        match self {
            Turn::Upright => (x, y),
            // rotate90 sends (x, y) to (n - y, x).
            Turn::Clockwise => (y, n - x),
            // rotate270 sends (x, y) to (y, n - x).
            Turn::Anticlockwise => (n - y, x),
        }
    }
}

/// One person's estimate: the posture, the pose score and the reason.
#[derive(Debug, Clone, PartialEq)]
pub struct PersonPose {
    /// The rule's posture and reason.
    pub estimate: PostureEstimate,
    /// The model's pose score for the crop used, 0..1.
    pub score: f64,
    /// For a standing person: whether they have a small child's
    /// proportions, and the numbers ([`child_by_proportions`]).
    pub child: Option<(bool, String)>,
    /// The box around the joints the model saw, a tenth of its size wider
    /// each way, pixels (clipped to the photo).
    pub extent: Option<PixelBox>,
    /// The joints in the photo, pixels.
    pub joints: Keypoints,
    /// The face in the photo, pixels, in BlazePose's order: the nose, the
    /// left eye's inner corner, centre and outer corner, the right eye's,
    /// the left and right ear, the mouth's left and right corner.
    pub face: [Option<PixelPoint>; 11],
    /// The joints in 3-D, metres ([`on_floor`]).
    pub world: WorldJoints,
}

fn sigmoid(v: f32) -> f64 {
    1.0 / (1.0 + (-f64::from(v)).exp())
}

impl PoseEstimator {
    /// Loads the model (prepared by `./scripts/setup-models.sh`).
    pub fn load(dir: &Path) -> Result<Self, ModelError> {
        let model = require(dir, MODEL)?;
        Ok(PoseEstimator {
            session: super::models::session(dir, &model)?,
        })
    }

    /// The pose score, the 39 landmarks in the crop (x, y, z, visibility,
    /// presence; pixels of the model's input) and in 3-D (x, y, z, metres
    /// about the hips).
    fn run(&mut self, crop: &RgbImage) -> Result<Landmarks, ModelError> {
        let err = |reason: String| ModelError::Run {
            model: NAME.into(),
            reason,
        };
        // Identity_2 and Identity_3 are the person mask and the heatmap.
        let [screen, score, world] = super::models::run_nhwc(
            &mut self.session,
            crop,
            1.0 / 255.0,
            0.0,
            NAME,
            ["Identity", "Identity_1", "Identity_4"],
        )?;
        if screen.len() != 39 * 5 || score.is_empty() || world.len() != 39 * 3 {
            return Err(err(format!(
                "{} landmark values, {} scores and {} 3-D values, expected 195, 1 and 117",
                screen.len(),
                score.len(),
                world.len()
            )));
        }
        Ok(Landmarks {
            score: score[0],
            screen,
            world,
        })
    }

    /// The posture of the person in `b`, or `None` when no crop shows a pose.
    pub fn estimate(
        &mut self,
        image: &RgbImage,
        b: PixelBox,
    ) -> Result<Option<PersonPose>, ModelError> {
        let side = (b.xmax() - b.xmin()).max(b.ymax() - b.ymin()) * CROP_MARGIN;
        if !(side.is_finite() && side >= 8.0) {
            return Ok(None);
        }
        let (cx, cy) = ((b.xmin() + b.xmax()) / 2.0, (b.ymin() + b.ymax()) / 2.0);
        let (x0, y0) = (cx - side / 2.0, cy - side / 2.0);
        let crop = square_crop(image, x0, y0, side);
        let tall = b.ymax() - b.ymin() >= b.xmax() - b.xmin();
        let mut best: Option<(Turn, Landmarks)> = None;
        for turn in [Turn::Upright, Turn::Clockwise, Turn::Anticlockwise] {
            let lm = self.run(&turn.apply(&crop))?;
            let score = lm.score;
            if best.as_ref().is_none_or(|(_, b)| score > b.score) {
                best = Some((turn, lm));
            }
            if turn == Turn::Upright && tall && score >= SURE_POSE_SCORE {
                break;
            }
        }
        let Some((turn, lm)) = best.filter(|(_, b)| b.score >= MIN_POSE_SCORE) else {
            return Ok(None);
        };
        let n = f64::from(INPUT_PX);
        Ok(Some(pose_of_landmarks(&lm, image, turn.up(), |x, y| {
            let (x, y) = turn.back(x, y, n);
            (x0 + x * side / n, y0 + y * side / n)
        })))
    }

    /// The posture of a person whose body is in the square of `side`
    /// pixels centred on `centre`, turned `up_deg` clockwise from upright
    /// (the person detector's alignment): the crop is turned upright
    /// before the model sees it, as MediaPipe does. `None` when the model
    /// finds no pose there.
    pub fn estimate_turned(
        &mut self,
        image: &RgbImage,
        centre: PixelPoint,
        side: f64,
        up_deg: f64,
    ) -> Result<Option<PersonPose>, ModelError> {
        if !(side.is_finite() && side >= 8.0 && up_deg.is_finite()) {
            return Ok(None);
        }
        let (cx, cy) = (centre.x_px, centre.y_px);
        let n = f64::from(INPUT_PX);
        let (sin, cos) = up_deg.to_radians().sin_cos();
        let k = side / n;
        // A crop pixel's offset from the centre (du, dv), turned: the
        // crop's right is the body's right (cos, sin), its down the body's
        // down (-sin, cos).
        let back = move |u: f64, v: f64| {
            let (du, dv) = ((u - n / 2.0) * k, (v - n / 2.0) * k);
            (cx + du * cos - dv * sin, cy + du * sin + dv * cos)
        };
        let lm = self.run(&turned_crop(image, INPUT_PX, back))?;
        // One crop, as MediaPipe runs a still photo. More tries (the
        // region the landmarks give, the other quarter turns) found no
        // more fallen people in the labelled photos and posed a laundry
        // basket at 0.97.
        if lm.score < MIN_POSE_SCORE {
            return Ok(None);
        }
        // The photo's up, (0, -1), in the crop: (-sin, -cos).
        Ok(Some(pose_of_landmarks(&lm, image, [-sin, -cos, 0.0], back)))
    }
}

/// The pose from the landmark model's output for a crop whose points map
/// to photo pixels by `back`.
fn pose_of_landmarks(
    lm: &Landmarks,
    image: &RgbImage,
    up: [f64; 3],
    back: impl Fn(f64, f64) -> (f64, f64),
) -> PersonPose {
    let present = |i: usize| {
        lm.screen
            .get(i * 5 + 4)
            .is_some_and(|&p| sigmoid(p) >= MIN_PRESENCE)
    };
    let joint = |i: usize| -> Option<PixelPoint> {
        let v = lm.screen.get(i * 5..i * 5 + 5)?;
        if !present(i) {
            return None;
        }
        let (x, y) = back(f64::from(v[0]), f64::from(v[1]));
        PixelPoint::try_from([x, y]).ok()
    };
    // 3-D joints need no mapping back: only their lengths and angles count.
    let joint3 = |i: usize| -> Option<[f64; 3]> {
        let v = lm.world.get(i * 3..i * 3 + 3)?;
        present(i).then(|| [f64::from(v[0]), f64::from(v[1]), f64::from(v[2])])
    };
    let world = WorldJoints {
        shoulders: [joint3(11), joint3(12)],
        hips: [joint3(23), joint3(24)],
        knees: [joint3(25), joint3(26)],
        ankles: [joint3(27), joint3(28)],
        up,
    };
    let seen: Vec<PixelPoint> = (0..33).filter_map(joint).collect();
    let extent = extent_of(&seen, image.width(), image.height());
    // BlazePose's points: 11/12 shoulders, 23/24 hips, 25/26 knees, 27/28 ankles.
    let k = Keypoints {
        nose: joint(0),
        shoulders: [joint(11), joint(12)],
        hips: [joint(23), joint(24)],
        knees: [joint(25), joint(26)],
        ankles: [joint(27), joint(28)],
    };
    let estimate = standing_in_3d(posture_of(&k), &world);
    PersonPose {
        child: child_by_proportions(&k, &estimate),
        estimate,
        score: f64::from(lm.score),
        extent,
        joints: k,
        face: std::array::from_fn(joint),
        world,
    }
}

/// The box around `points`, a tenth of its size wider each way, clipped to
/// a `w` x `h` photo.
fn extent_of(points: &[PixelPoint], w: u32, h: u32) -> Option<PixelBox> {
    let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for p in points {
        x0 = x0.min(p.x_px);
        y0 = y0.min(p.y_px);
        x1 = x1.max(p.x_px);
        y1 = y1.max(p.y_px);
    }
    if points.len() < 2 {
        return None;
    }
    let (mx, my) = ((x1 - x0) * 0.1, (y1 - y0) * 0.1);
    PixelBox::new(
        (x0 - mx).max(0.0),
        (y0 - my).max(0.0),
        (x1 + mx).min(f64::from(w)),
        (y1 + my).min(f64::from(h)),
    )
    .ok()
    .filter(|b| b.area() >= 64.0)
}

/// A person the detector missed whom BlazePose's person detector found and
/// the landmark model confirmed, with the pose already estimated.
#[derive(Debug, Clone)]
pub struct MissedPerson {
    /// The person detector's finding.
    pub found: PersonFound,
    /// The pose in the body's square, with its box (`extent`).
    pub pose: PersonPose,
    /// The person's box: around the joints seen.
    pub box_px: PixelBox,
}

/// What BlazePose's person detector found in a photo, posed
/// ([`missed_people`]).
#[derive(Debug, Clone, Default)]
pub struct PeopleFound {
    /// People the object detector missed.
    pub missed: Vec<MissedPerson>,
    /// Every body the person detector found.
    pub found: Vec<PersonFound>,
    /// Confirmed bodies whose joints span a person box of the object
    /// detector's, with that box: that person, posed in the body's own crop.
    pub seen: Vec<(PixelBox, PersonPose)>,
}

/// A person found by the person detector alone must be posed at least this
/// surely by the landmark model. The person detector finds faces: on the
/// household photos without people it also fired at 0.50-0.72 on faces in
/// pictures, patterns and toys; the landmark model's pose score is its
/// second opinion, as in MediaPipe's own pipeline.
pub const CONFIRM_POSE_SCORE: f32 = SURE_POSE_SCORE;

/// People whom `found` (the person detector's) holds and the detector's
/// person boxes (`people`, pixels) do not: each found person's hips outside
/// every box, and the joints' box sharing no more than half of a person
/// box either way. Each is kept only when the landmark model poses the
/// body at [`CONFIRM_POSE_SCORE`] or more; at most [`MAX_PEOPLE`] are tried.
///
/// A confirmed body whose joints do span a person box is that person: its
/// pose comes back in `seen` with the box, for [`apply_poses`] to weigh
/// against the box's own crop.
pub fn missed_people(
    image: &RgbImage,
    people: &[PixelBox],
    found: Vec<PersonFound>,
    estimator: &mut PoseEstimator,
) -> Result<PeopleFound, ModelError> {
    let mut out: Vec<MissedPerson> = Vec::new();
    let mut seen = Vec::new();
    for f in found.iter().take(MAX_PEOPLE) {
        let inside = |b: &PixelBox| b.contains(f.hips);
        if people.iter().any(inside) || out.iter().any(|m| inside(&m.box_px)) {
            continue;
        }
        // MediaPipe's region: the body's circle, a quarter larger.
        let side = 2.0 * f.radius_px * CROP_MARGIN;
        let Some(pose) = estimator.estimate_turned(image, f.hips, side, f.up_deg)? else {
            tracing::debug!(
                "{}'s person at {:.2} not confirmed: no pose",
                crate::person_detector::NAME,
                f.score
            );
            continue;
        };
        if pose.score < f64::from(CONFIRM_POSE_SCORE) {
            tracing::debug!(
                "{}'s person at {:.2} not confirmed: pose score {:.2}",
                crate::person_detector::NAME,
                f.score,
                pose.score
            );
            continue;
        }
        tracing::debug!(
            "{}'s person at {:.2} confirmed: pose score {:.2}",
            crate::person_detector::NAME,
            f.score,
            pose.score
        );
        let Some(box_px) = pose.extent else {
            continue;
        };
        // The joints may span a person the detector did see (its box
        // half inside theirs, or theirs half inside its box): that person
        // is not missed, and two side by side are not one.
        let shared = |b: &PixelBox| {
            let i = b.intersection_area(&box_px);
            i >= 0.5 * b.area() || i >= 0.5 * box_px.area()
        };
        if let Some(b) = people.iter().find(|b| shared(b)) {
            tracing::debug!(
                "{}'s person at {:.2} is one the detector saw",
                crate::person_detector::NAME,
                f.score
            );
            seen.push((*b, pose));
            continue;
        }
        if out.iter().any(|m| shared(&m.box_px)) {
            continue;
        }
        out.push(MissedPerson {
            found: *f,
            pose,
            box_px,
        });
    }
    Ok(PeopleFound {
        missed: out,
        found,
        seen,
    })
}

/// The pose of the person in the detector's box `b`: the box's own crop's
/// ([`PoseEstimator::estimate`]), unless it is unsure (under
/// [`SURE_POSE_SCORE`]) or missing and a crop the person detector aligned
/// to a body whose hips are in the box, or whose joints span it (both in
/// `people_found`, from [`missed_people`]), poses it more surely: a
/// box cut short by the photo's edge or around part of a lying body misses
/// the joints that body's own circle holds. `true` with a pose from such a
/// crop.
fn pose_in_box(
    estimator: &mut PoseEstimator,
    image: &RgbImage,
    b: PixelBox,
    people_found: &PeopleFound,
) -> Result<(Option<PersonPose>, bool), ModelError> {
    let boxed = estimator.estimate(image, b)?;
    if boxed
        .as_ref()
        .is_some_and(|p| p.score >= f64::from(SURE_POSE_SCORE))
    {
        return Ok((boxed, false));
    }
    let mut best = (boxed, false);
    for (_, q) in people_found.seen.iter().filter(|(s, _)| *s == b) {
        if best.0.as_ref().is_none_or(|p| q.score > p.score) {
            best = (Some(q.clone()), true);
        }
    }
    for f in people_found
        .found
        .iter()
        .filter(|f| b.contains(f.hips))
        .take(MAX_PEOPLE)
    {
        let side = 2.0 * f.radius_px * CROP_MARGIN;
        if let Some(q) = estimator.estimate_turned(image, f.hips, side, f.up_deg)?
            && best.0.as_ref().is_none_or(|p| q.score > p.score)
        {
            best = (Some(q), true);
        }
    }
    Ok(best)
}

/// "On the floor" (`e`) unless the classifier saw a sofa or bed (one of
/// `seats`, [`SEAT_CLASSES`](crate::classifier::SEAT_CLASSES)) in a quarter
/// holding the hips: then unknown, with the class, its score and the
/// quarter in the reason.
fn maybe_on_a_seat(e: PostureEstimate, seats: &[SeatSeen]) -> PostureEstimate {
    let Some(h) = e.bent_legs_hips else {
        return e;
    };
    let holds = |b: &PixelBox| {
        h.x_px >= b.xmin() && h.x_px < b.xmax() && h.y_px >= b.ymin() && h.y_px < b.ymax()
    };
    let Some(seat) = seats
        .iter()
        .filter(|s| holds(&s.box_px))
        .max_by(|a, b| a.score.total_cmp(&b.score))
    else {
        return e;
    };
    PostureEstimate {
        posture: Posture::Unknown,
        reason: format!(
            "{}; but {} sees \"{}\" ({:.2}) in {}, which holds the hips: maybe on it, not on the floor",
            e.reason,
            crate::classifier::NAME,
            seat.class,
            seat.score,
            seat.region
        ),
        ..e
    }
}

/// The square `[x0, x0 + side) x [y0, y0 + side)` of the photo (black
/// outside it), resized to the model's input.
fn square_crop(image: &RgbImage, x0: f64, y0: f64, side: f64) -> RgbImage {
    let (w, h) = (f64::from(image.width()), f64::from(image.height()));
    let mut out = RgbImage::from_pixel(INPUT_PX, INPUT_PX, Rgb([0, 0, 0]));
    let (ix0, iy0) = (x0.max(0.0), y0.max(0.0));
    let (ix1, iy1) = ((x0 + side).min(w), (y0 + side).min(h));
    if ix1 - ix0 < 1.0 || iy1 - iy0 < 1.0 {
        return out;
    }
    let k = f64::from(INPUT_PX) / side;
    let (pw, ph) = (
        (((ix1 - ix0) * k).round() as u32).clamp(1, INPUT_PX),
        (((iy1 - iy0) * k).round() as u32).clamp(1, INPUT_PX),
    );
    let part = crate::resize::resize_region(
        image,
        (
            ix0 as u32,
            iy0 as u32,
            (ix1 - ix0) as u32,
            (iy1 - iy0) as u32,
        ),
        pw,
        ph,
        crate::resize::FilterType::Triangle,
    );
    imageops::overlay(
        &mut out,
        &part,
        ((ix0 - x0) * k).round() as i64,
        ((iy0 - y0) * k).round() as i64,
    );
    out
}

/// Marks the scene's people that `missed` added: the person detector's
/// evidence on each, and a note saying that `detector` did not see them.
pub fn note_missed_people(scene: &mut SceneDescription, missed: &[MissedPerson], detector: &str) {
    for m in missed {
        let Some(o) = scene
            .objects
            .iter_mut()
            .find(|o| o.category == Category::Person && o.box_px == Some(m.box_px))
        else {
            continue;
        };
        let Ok(score) = Confidence::new(f64::from(m.found.score)) else {
            continue;
        };
        let region = format!(
            "the whole photo, a body {:.0} deg from upright",
            m.found.up_deg.abs()
        );
        o.evidence = Some(mars_core::scene::Evidence {
            model: crate::person_detector::NAME.into(),
            class: "person".into(),
            score,
            region,
        });
        scene.notes.push(format!(
            "{}: found by {} (score {:.2}, the body {:.0} deg from upright) where {detector} saw no one, confirmed by {NAME} (pose score {:.2})",
            o.id,
            crate::person_detector::NAME,
            m.found.score,
            m.found.up_deg.abs(),
            m.pose.score
        ));
    }
}

/// Classifier classes of a small child's furniture: where one is seen, a
/// small child lives here.
pub const CHILD_FURNITURE: &[&str] = &["bassinet", "cradle", "crib"];
/// The least classifier score a child's furniture counts at: a banister's
/// spindles score as a cot's bars too, weakly.
pub const MIN_CHILD_FURNITURE_SCORE: f64 = 0.5;

/// Sets the posture of the scene's people whose posture nothing else
/// determined (the fall detector's "lying" stands), the largest
/// [`MAX_PEOPLE`] boxes, and notes each estimate with its reason. Only
/// "standing" is set from the joints; a person who looks lying stays
/// unknown (see the note in the body), so the risk agent asks a person.
pub fn apply_poses(
    scene: &mut SceneDescription,
    image: &RgbImage,
    estimator: &mut PoseEstimator,
    people_found: &PeopleFound,
    soft_seats: &[SeatSeen],
    mut faces: Option<&mut FaceAgeModel>,
) -> Result<(), ModelError> {
    let mut people: Vec<(f64, usize)> = scene
        .objects
        .iter()
        .enumerate()
        .filter(|(_, o)| o.category == Category::Person)
        .filter(|(_, o)| o.attributes.posture.is_none_or(|p| p == Posture::Unknown))
        .filter_map(|(i, o)| o.box_px.map(|b| (b.area(), i)))
        .collect();
    people.sort_by(|a, b| b.0.total_cmp(&a.0));
    let user = scene.user.as_ref().and_then(|u| u.object.clone());
    let seat_objects: Vec<(String, String, PixelBox, bool)> = scene
        .objects
        .iter()
        .filter(|o| SEATS.contains(&o.label.to_ascii_lowercase().as_str()))
        .filter(|o| o.confidence.get() >= MIN_HIDDEN_SEAT_CONFIDENCE)
        .filter_map(|o| {
            o.box_px.map(|b| {
                let sure = o.confidence.get() >= MIN_SEAT_CONFIDENCE;
                (o.id.to_string(), o.label.to_ascii_lowercase(), b, sure)
            })
        })
        .collect();
    let seats_where = |sure: bool| -> Vec<(&str, PixelBox)> {
        seat_objects
            .iter()
            .filter(|(.., s)| *s == sure)
            .map(|(i, _, b, _)| (i.as_str(), *b))
            .collect()
    };
    let (seats, hidden_seats) = (seats_where(true), seats_where(false));
    let beds: Vec<(&str, PixelBox)> = seat_objects
        .iter()
        .filter(|(_, label, _, sure)| *sure && BEDS.contains(&label.as_str()))
        .map(|(i, _, b, _)| (i.as_str(), *b))
        .collect();
    // What says a small child lives here: a cot, cradle or bassinet the
    // classifier saw, or a teddy bear a detector saw.
    let context: Option<String> = soft_seats
        .iter()
        .filter(|s| CHILD_FURNITURE.contains(&s.class) && s.score >= MIN_CHILD_FURNITURE_SCORE)
        .max_by(|a, b| a.score.total_cmp(&b.score))
        .map(|s| format!("{} (classifier {:.2}, {})", s.class, s.score, s.region))
        .or_else(|| {
            scene
                .objects
                .iter()
                .find(|o| o.label == "teddy bear")
                .map(|o| format!("{} ({:.2})", o.id, o.confidence.get()))
        });
    for &(_, i) in people.iter().take(MAX_PEOPLE) {
        let Some(b) = scene.objects[i].box_px else {
            continue;
        };
        let id = scene.objects[i].id.clone();
        let (pose, aligned_crop) = match people_found.missed.iter().find(|m| m.box_px == b) {
            Some(m) => (Some(m.pose.clone()), false),
            None => pose_in_box(estimator, image, b, people_found)?,
        };
        let aligned_note = if aligned_crop {
            format!(
                "; posed in the crop {} aligned to the body (the box's own crop posed it less surely)",
                crate::person_detector::NAME
            )
        } else {
            String::new()
        };
        let note = match pose {
            None => format!("{id}: {NAME} found no pose (posture unknown)"),
            Some(p) => {
                // "Lying" from the joints is claimed only when the model
                // is sure of the pose (a score of SURE_POSE_SCORE or more):
                // a horizontal torso over legs that do not stand. On the
                // labelled photos it fired on two babies on the floor from
                // unsure crops; less sure, the person stays unknown and a person
                // is asked to look.
                // Lying with the torso on a bed or sofa the detector surely
                // saw is lying on it, not on the floor: resting.
                let sure = p.score >= f64::from(SURE_POSE_SCORE);
                let on_bed = lying_on(&p.estimate, &beds);
                let looks_lying = p.estimate.posture == Posture::Lying && on_bed.is_none();
                let sure_lying = looks_lying && sure;
                // Bent legs over a seat the detector surely saw: sitting on
                // it; over one seen unsurely, surely posed, the feet a
                // seat's height below the hips in 3-D: sitting on it too.
                // Bent legs on no seat, the feet at the hips' height in
                // 3-D, surely posed: on the floor. Else, surely posed, the
                // 3-D torso horizontal over shins along the floor: low on
                // the floor (on hands and knees, or curled). Neither where
                // the classifier sees a sofa or bed in the quarter holding
                // the hips: maybe on it (unknown, asked).
                let seated = sitting_on(&p.estimate, &seats)
                    .or_else(|| {
                        sitting_on(&p.estimate, &hidden_seats)
                            .filter(|_| sure)
                            .and_then(|s| on_a_hidden_seat(s, &p.world))
                    })
                    .or(on_bed)
                    .or_else(|| {
                        on_floor(&p.estimate, &p.joints, &p.world)
                            .filter(|_| sure)
                            .map(|e| maybe_on_a_seat(e, soft_seats))
                    })
                    .or_else(|| {
                        low_on_the_floor(&p.estimate, &p.world)
                            .filter(|_| sure)
                            .map(|e| maybe_on_a_seat(e, soft_seats))
                    });
                let mut reason = seated
                    .as_ref()
                    .map_or(&p.estimate.reason, |s| &s.reason)
                    .clone();
                let mut posture = if sure_lying {
                    Posture::Lying
                } else if looks_lying {
                    Posture::Unknown
                } else if let Some(s) = &seated {
                    s.posture
                } else {
                    p.estimate.posture
                };
                // Still unknown, the torso upright over bent or unseen legs
                // in the photo and in 3-D, surely posed: upright, on a seat
                // or the floor, not lying.
                if posture == Posture::Unknown
                    && !looks_lying
                    && sure
                    && let Some(u) = upright(seated.as_ref().unwrap_or(&p.estimate), &p.world)
                {
                    posture = u.posture;
                    reason = u.reason;
                }
                let mut lifted = String::new();
                if posture != Posture::Unknown {
                    scene.objects[i].attributes.posture = Some(posture);
                    let found = match &scene.objects[i].evidence {
                        Some(e) if e.model == crate::person_detector::NAME => {
                            format!("; found by {} at {:.2}", e.model, e.score.get())
                        }
                        _ => String::new(),
                    };
                    scene.objects[i].attributes.posture_basis = Some(format!(
                        "{NAME}, pose score {:.2}: {reason}{found}",
                        p.score
                    ));
                    if user.as_ref() == Some(&id)
                        && let Some(u) = scene.user.as_mut()
                        && u.posture == Posture::Unknown
                    {
                        u.posture = posture;
                    }
                    // A whole body standing or sitting in the box, surely
                    // posed: a second model saw the person the detector
                    // was unsure of.
                    let seen = scene.objects[i].confidence.get();
                    if sure
                        && seen < SURE_PERSON
                        && let Ok(c) = Confidence::new(SURE_PERSON)
                    {
                        scene.objects[i].confidence = c;
                        lifted = format!(
                            "; confidence {seen:.2} -> {SURE_PERSON:.2}: the body in its box is whole and posed"
                        );
                    }
                }
                // A child's proportions (a standing body's, or a head's
                // breadth in any posture), surely posed: the child rules apply.
                let by_head = child_by_head_breadth(
                    [p.face[7], p.face[8]],
                    p.joints.shoulders,
                    context.as_deref(),
                );
                // The face is read only on a sure pose: an unsure one's
                // face points may be anywhere.
                let by_face = match faces.as_deref_mut().filter(|_| sure) {
                    Some(m) => m.age(image, &p.face)?.map(child_by_face_age),
                    None => None,
                };
                let verdict = child_verdict(by_face, p.child.clone(), by_head);
                let mut child = String::new();
                if let Some((is_child, why)) = &verdict {
                    if *is_child && sure {
                        scene.objects[i].attributes.child = true;
                        child = format!("; a child: {why}");
                    } else if *is_child {
                        child = format!(
                            "; {why}, not claimed at pose score {:.2} (< {SURE_POSE_SCORE:.2})",
                            p.score
                        );
                    } else {
                        child = format!("; {why}");
                    }
                }
                format!(
                    "{id}: {} by {NAME} (pose score {:.2}): {}{aligned_note}{lifted}{child}",
                    match posture {
                        Posture::Standing => "standing",
                        Posture::Sitting => "sitting",
                        Posture::Lying => "lying",
                        Posture::OnFloor => "on the floor",
                        Posture::Resting => "resting on a bed or sofa",
                        Posture::Upright => "upright, on a seat or the floor",
                        Posture::Unknown if looks_lying => {
                            "looks lying, not claimed at a pose score under 0.95 (a person must look)"
                        }
                        Posture::Unknown => "posture unknown",
                    },
                    p.score,
                    reason
                )
            }
        };
        scene.notes.push(note);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_point_of_a_turned_crop_maps_back_where_it_was() {
        // A marked pixel in an 8 x 8 crop, turned each way and found again.
        let mut crop = RgbImage::new(8, 8);
        crop.put_pixel(1, 2, Rgb([255, 0, 0]));
        for turn in [Turn::Upright, Turn::Clockwise, Turn::Anticlockwise] {
            let t = turn.apply(&crop);
            let (x, y) = t
                .enumerate_pixels()
                .find(|(_, _, p)| p.0[0] == 255)
                .map(|(x, y, _)| (f64::from(x) + 0.5, f64::from(y) + 0.5))
                .expect("the marked pixel");
            let (bx, by) = turn.back(x, y, 8.0);
            assert!(
                (bx - 1.5).abs() < 1e-9 && (by - 2.5).abs() < 1e-9,
                "{turn:?}: {bx},{by}"
            );
        }
    }

    #[test]
    fn a_crop_past_the_photo_edge_is_black_there() {
        let image = RgbImage::from_pixel(100, 100, Rgb([200, 200, 200]));
        let c = square_crop(&image, -100.0, 0.0, 200.0);
        assert_eq!(c.get_pixel(10, 10).0, [0, 0, 0]);
        assert_eq!(c.get_pixel(200, 50).0, [200, 200, 200]);
    }
}
