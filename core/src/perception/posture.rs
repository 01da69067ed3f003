//! A person's posture from body keypoints in the photo (a pose model's
//! shoulders, hips, knees and ankles), by a rule that says which numbers
//! decided it. Conservative where a mistake hides a fall: it says
//! "standing" only for an upright torso over straight, upright legs, and
//! "lying" only for a horizontal torso whose legs are not upright below it;
//! everything else (kneeling, bent over, too little seen) stays unknown,
//! so a person is asked to look. "Sitting" needs a seat the detector saw
//! under the hips ([`sitting_on`]): an upright torso over bent legs is as
//! likely on the floor as on a chair in the photo; the pose model's 3-D
//! joints tell them apart when the feet are at the hips' height
//! ([`on_floor`]).

use crate::geometry::{PixelBox, PixelPoint};
use crate::scene::Posture;

/// A torso within this angle of the photo's vertical is upright, degrees.
pub const UPRIGHT_DEG: f64 = 30.0;
/// A torso beyond this angle of the photo's vertical is horizontal, degrees.
pub const HORIZONTAL_DEG: f64 = 60.0;
/// A thigh or shin within this angle of the vertical is upright, degrees.
pub const LEG_UPRIGHT_DEG: f64 = 30.0;
/// A thigh beyond this angle of the vertical is not standing on it, degrees.
pub const LEG_NOT_UPRIGHT_DEG: f64 = 45.0;
/// Straight legs are at least this long against the torso (hip to ankle
/// over shoulder to hip, in the photo).
pub const LEG_OVER_TORSO: f64 = 1.2;

/// The joints that decide a posture, in photo pixels; `None` where the
/// pose model did not see the joint.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Keypoints {
    /// The nose.
    pub nose: Option<PixelPoint>,
    /// Left and right shoulder.
    pub shoulders: [Option<PixelPoint>; 2],
    /// Left and right hip.
    pub hips: [Option<PixelPoint>; 2],
    /// Left and right knee.
    pub knees: [Option<PixelPoint>; 2],
    /// Left and right ankle.
    pub ankles: [Option<PixelPoint>; 2],
}

/// A standing person whose head (nose to the shoulders' midpoint) is at
/// least this share of the body below it (shoulders to ankles) has a
/// toddler's proportions. By body proportions the share is about 0.12-0.15
/// for adults (the nose at 0.91-0.93 of the stature, the shoulders at 0.82,
/// the ankles at 0.04) and 0.20-0.22 for children of one to three (a head
/// of a fifth of the stature); 0.19 leaves a margin on the adults' side, as
/// a child raises the risks of every reachable hazard.
pub const CHILD_HEAD_SHARE: f64 = 0.19;

/// Whether a standing person (`estimate`, from [`posture_of`] on `k`) has a
/// small child's proportions, with the numbers; `None` when not standing or
/// the nose, shoulders or ankles are not seen.
pub fn child_by_proportions(k: &Keypoints, estimate: &PostureEstimate) -> Option<(bool, String)> {
    if estimate.posture != Posture::Standing {
        return None;
    }
    let nose = k.nose?;
    let s = mid(k.shoulders)?;
    // One ankle seen is enough: the feet are side by side when standing.
    let a = mid(k.ankles).or_else(|| {
        let a = k.ankles[0].or(k.ankles[1])?;
        Some((a.x_px, a.y_px))
    })?;
    let head = (nose.x_px - s.0).hypot(nose.y_px - s.1);
    let body = (a.0 - s.0).hypot(a.1 - s.1);
    if body < 1.0 {
        return None;
    }
    let share = head / body;
    let child = share >= CHILD_HEAD_SHARE;
    Some((
        child,
        format!(
            "nose to shoulders {share:.2} of shoulders to ankles ({} {CHILD_HEAD_SHARE:.2}: {})",
            if child { ">=" } else { "<" },
            if child {
                "a small child's proportions"
            } else {
                "not a small child's"
            }
        ),
    ))
}

/// A head at least this wide against the shoulders (ear to ear over
/// shoulder joint to shoulder joint, in the photo) is a small child's. By
/// body proportions an adult's ears are about 14 cm apart over shoulder
/// joints 31-35 cm apart (0.40-0.45); a child of one to three's about
/// 11.5 cm over 20 cm (0.55-0.6). 0.55 leaves a margin for an adult whose
/// head is nearer the camera than their shoulders.
pub const CHILD_HEAD_BREADTH: f64 = 0.55;
/// The same where the photo shows that a small child lives here (a cot, a
/// cradle, a bassinet, a teddy bear): the adults' upper end.
pub const CHILD_HEAD_BREADTH_IN_CONTEXT: f64 = 0.45;
/// Shoulders closer than this in the photo are too few pixels (or too
/// turned) to measure a head against, pixels.
pub const MIN_SHOULDER_SPAN_PX: f64 = 12.0;

/// Whether a person in any posture has a small child's head for their
/// shoulders (`ears` and `shoulders`, pixels), with the numbers; `context`
/// names what in the photo says a small child lives here, if anything.
/// `None` when an ear or shoulder is not seen or the shoulders are too
/// close to measure.
pub fn child_by_head_breadth(
    ears: [Option<PixelPoint>; 2],
    shoulders: [Option<PixelPoint>; 2],
    context: Option<&str>,
) -> Option<(bool, String)> {
    let span = |p: [Option<PixelPoint>; 2]| {
        let (a, b) = (p[0]?, p[1]?);
        Some((a.x_px - b.x_px).hypot(a.y_px - b.y_px))
    };
    let (head, body) = (span(ears)?, span(shoulders)?);
    if body < MIN_SHOULDER_SPAN_PX {
        return None;
    }
    let share = head / body;
    let (limit, with) = match context {
        Some(c) => (CHILD_HEAD_BREADTH_IN_CONTEXT, format!(", {c} in the photo")),
        None => (CHILD_HEAD_BREADTH, String::new()),
    };
    let child = share >= limit;
    Some((
        child,
        format!(
            "ear to ear {share:.2} of shoulder to shoulder ({} {limit:.2}{with}: {})",
            if child { ">=" } else { "<" },
            if child {
                "a small child's head"
            } else {
                "not a small child's"
            }
        ),
    ))
}

/// A face the age model reads as younger than this is a child's, years.
/// The model's readings are one-sided: on the labelled photos no adult's
/// face read under 20 (people lying, turned and far off among them), while
/// many children's read as a young adult's (its readings gather there when
/// a face is small or blurred). So a young reading is evidence of a child
/// and an older one is weak evidence of an adult.
pub const CHILD_FACE_AGE_YEARS: f64 = 13.0;
/// A face read at this age or more is an adult's, years: it sets a
/// child's head-to-shoulders ratio aside ([`child_verdict`]). Between
/// [`CHILD_FACE_AGE_YEARS`] and this the face says neither.
pub const ADULT_FACE_AGE_YEARS: f64 = 18.0;
/// A face spanning fewer pixels than this (ear to ear, or twice the eyes'
/// span) is too small to read, pixels.
pub const MIN_FACE_SPAN_PX: f64 = 12.0;

/// A face age model's reading of one face.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaceAge {
    /// The age, years: the mean of the two likeliest one-year classes,
    /// weighted by their probabilities (as the model's authors read it).
    pub years: f64,
    /// The face's span, pixels.
    pub span_px: f64,
}

impl FaceAge {
    /// The reading from the model's probabilities of the ages 1, 2, 3, ...
    /// years; `None` when fewer than two are given or they are not finite
    /// and positive.
    pub fn from_classes(probabilities: &[f32], span_px: f64) -> Option<FaceAge> {
        let mut order: Vec<(usize, f64)> = probabilities
            .iter()
            .map(|&p| f64::from(p))
            .enumerate()
            .collect();
        if order.len() < 2 || order.iter().any(|(_, p)| !p.is_finite() || *p < 0.0) {
            return None;
        }
        order.sort_by(|a, b| b.1.total_cmp(&a.1));
        let (top, weight) = order[..2].iter().fold((0.0, 0.0), |(s, w), &(i, p)| {
            (s + (i + 1) as f64 * p, w + p)
        });
        (weight > 0.0).then(|| FaceAge {
            years: top / weight,
            span_px,
        })
    }
}

/// What a face the age model read says of its person.
#[derive(Debug, Clone, PartialEq)]
pub struct FaceReading {
    /// Under [`CHILD_FACE_AGE_YEARS`]: a child's face.
    pub child: bool,
    /// At [`ADULT_FACE_AGE_YEARS`] or more: an adult's face.
    pub adult: bool,
    /// The numbers, in words.
    pub words: String,
}

/// What a face the age model read (`age`) says, with the numbers.
pub fn child_by_face_age(age: FaceAge) -> FaceReading {
    let child = age.years < CHILD_FACE_AGE_YEARS;
    let adult = age.years >= ADULT_FACE_AGE_YEARS;
    let words = format!(
        "the face ({:.0} px across) read at {:.1} years ({})",
        age.span_px,
        age.years,
        if child {
            format!("< {CHILD_FACE_AGE_YEARS:.0}: a child's face")
        } else if adult {
            format!(">= {ADULT_FACE_AGE_YEARS:.0}: an adult's face")
        } else {
            format!(
                "{CHILD_FACE_AGE_YEARS:.0}-{ADULT_FACE_AGE_YEARS:.0}: neither a child's nor an adult's"
            )
        }
    );
    FaceReading {
        child,
        adult,
        words,
    }
}

/// Whether a person is a child, from every rule that could read them: a
/// face read as a child's (`face`), a standing body's proportions
/// (`proportions`), the head's breadth against the shoulders (`head`).
/// A face read as an adult's sets the head's breadth aside: a turned or
/// foreshortened body distorts that ratio (adults lying or seen side-on
/// reach a child's), while the face is read as it is. A standing body's
/// proportions still count against it: the face model reads many
/// children's faces as older. The words give the deciding reading, or
/// every reading when none says child; `None` when no rule could read them.
pub fn child_verdict(
    face: Option<FaceReading>,
    proportions: Option<(bool, String)>,
    head: Option<(bool, String)>,
) -> Option<(bool, String)> {
    let (face, head) = match (head, face) {
        // The set-aside words quote the face.
        (Some((true, why)), Some(f)) if f.adult => (
            None,
            Some((false, format!("{why}, set aside: {}", f.words))),
        ),
        (h, f) => (f.map(|f| (f.child, f.words)), h),
    };
    let readings = [face, proportions, head];
    if let Some(child) = readings.iter().flatten().find(|(c, _)| *c) {
        return Some(child.clone());
    }
    let words: Vec<String> = readings.into_iter().flatten().map(|(_, w)| w).collect();
    (!words.is_empty()).then(|| (false, words.join("; ")))
}

/// Labels of the detector's seats: what a person can sit on off the floor.
pub const SEATS: &[&str] = &["chair", "couch", "sofa", "bed", "bench", "toilet"];
/// Hips in this lowest share of a seat's box are on the floor in front of
/// it, not on it (the box reaches the floor; a seat is higher).
pub const SEAT_FLOOR_SHARE: f64 = 0.25;

/// A posture with the numbers behind it.
#[derive(Debug, Clone, PartialEq)]
pub struct PostureEstimate {
    /// The posture; `Unknown` when the rule cannot tell.
    pub posture: Posture,
    /// In words: which angles and lengths decided it.
    pub reason: String,
    /// The hips' midpoint, pixels, when an upright torso stands on no
    /// straight leg (sitting, kneeling or crouching): where a seat would be.
    pub bent_legs_hips: Option<PixelPoint>,
    /// The torso's centre, pixels, when lying: where a bed or sofa under
    /// it would be ([`lying_on`]).
    pub torso_px: Option<PixelPoint>,
}

/// "Sitting" for a person whose upright torso is over bent legs
/// (`estimate.bent_legs_hips`) with the hips on one of `seats` (id and
/// box, pixels): inside its box, above its lowest [`SEAT_FLOOR_SHARE`].
/// `None` otherwise: without a seat under them they may be on the floor.
pub fn sitting_on(
    estimate: &PostureEstimate,
    seats: &[(&str, PixelBox)],
) -> Option<PostureEstimate> {
    let hips = estimate.bent_legs_hips?;
    let (id, _) = seats.iter().find(|(_, b)| {
        let floor_line = b.ymax() - SEAT_FLOOR_SHARE * (b.ymax() - b.ymin());
        hips.x_px >= b.xmin()
            && hips.x_px <= b.xmax()
            && hips.y_px >= b.ymin()
            && hips.y_px <= floor_line
    })?;
    Some(PostureEstimate {
        posture: Posture::Sitting,
        reason: format!(
            "{}; the hips on {id} (above the lowest {:.0}% of its box)",
            estimate.reason,
            SEAT_FLOOR_SHARE * 100.0
        ),
        bent_legs_hips: estimate.bent_legs_hips,
        torso_px: None,
    })
}

/// Labels of what a person lies on off the floor.
pub const BEDS: &[&str] = &["bed", "couch", "sofa", "bench"];

/// A lying person (`estimate.torso_px`) whose torso is on one of `beds`
/// (id and box, pixels: inside its box, above its lowest
/// [`SEAT_FLOOR_SHARE`]) lies on it, not on the floor: resting, with the
/// reason. `None` when not lying or on none of them.
pub fn lying_on(estimate: &PostureEstimate, beds: &[(&str, PixelBox)]) -> Option<PostureEstimate> {
    if estimate.posture != Posture::Lying {
        return None;
    }
    let t = estimate.torso_px?;
    let (id, _) = beds.iter().find(|(_, b)| {
        let floor_line = b.ymax() - SEAT_FLOOR_SHARE * (b.ymax() - b.ymin());
        t.x_px >= b.xmin() && t.x_px <= b.xmax() && t.y_px >= b.ymin() && t.y_px <= floor_line
    })?;
    Some(PostureEstimate {
        posture: Posture::Resting,
        reason: format!(
            "{}; the torso on {id} (above the lowest {:.0}% of its box): lying on it, not on the floor",
            estimate.reason,
            SEAT_FLOOR_SHARE * 100.0
        ),
        bent_legs_hips: None,
        torso_px: estimate.torso_px,
    })
}

/// The pose model's 3-D joints for [`on_floor`], metres, in any frame the
/// model chooses (only lengths and angles between them are used); `None`
/// where the joint was not seen.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct WorldJoints {
    /// Left and right shoulder.
    pub shoulders: [Option<[f64; 3]>; 2],
    /// Left and right hip.
    pub hips: [Option<[f64; 3]>; 2],
    /// Left and right knee.
    pub knees: [Option<[f64; 3]>; 2],
    /// Left and right ankle.
    pub ankles: [Option<[f64; 3]>; 2],
    /// The photo's up in the same frame, a unit vector (zero: not known).
    pub up: [f64; 3],
}

/// A person "standing" in the photo whose torso in the pose model's 3-D
/// joints is more than [`UPRIGHT_DEG`] from the photo's up (`world.up`)
/// lies along the line of sight, towards or away from the camera: upright
/// in the photo, not on their feet. The posture is then unknown (a person is
/// asked), with the angle in the reason; any other estimate, or one whose
/// 3-D torso or up is not known, is returned as it is.
pub fn standing_in_3d(estimate: PostureEstimate, world: &WorldJoints) -> PostureEstimate {
    if estimate.posture != Posture::Standing {
        return estimate;
    }
    let Some(angle) = torso_from(world, world.up) else {
        return estimate;
    };
    if angle <= UPRIGHT_DEG {
        return estimate;
    }
    PostureEstimate {
        posture: Posture::Unknown,
        reason: format!(
            "{}, but in 3-D the torso is {angle:.0} deg from vertical (> {UPRIGHT_DEG:.0}): along the line of sight, perhaps lying towards or away from the camera",
            estimate.reason
        ),
        bent_legs_hips: None,
        torso_px: None,
    }
}

/// "Upright" for a person whose torso is upright over bent or unseen legs
/// in the photo (`estimate.bent_legs_hips`, on no seat and not found on
/// the floor) when the pose model's 3-D torso is upright too (within
/// [`UPRIGHT_DEG`] of the photo's up): sitting, kneeling or crouching, not
/// lying. `None` otherwise; a torso upright only in the photo lies along
/// the line of sight, and one whose 3-D torso or up is not known is not
/// claimed.
pub fn upright(estimate: &PostureEstimate, world: &WorldJoints) -> Option<PostureEstimate> {
    estimate.bent_legs_hips?;
    let angle = torso_from(world, world.up)?;
    (angle <= UPRIGHT_DEG).then(|| PostureEstimate {
        posture: Posture::Upright,
        reason: format!(
            "{}; in 3-D the torso is {angle:.0} deg from vertical (<= {UPRIGHT_DEG:.0}): upright, not lying",
            estimate.reason
        ),
        bent_legs_hips: estimate.bent_legs_hips,
        torso_px: None,
    })
}

impl WorldJoints {
    /// The hips' midpoint and the torso (hips to shoulders' midpoint) with
    /// its length, metres; `None` when a shoulder or hip is not seen or the
    /// torso has no length.
    fn torso(&self) -> Option<([f64; 3], [f64; 3], f64)> {
        let mid3 = |a: [Option<[f64; 3]>; 2]| -> Option<[f64; 3]> {
            let (p, q) = (a[0]?, a[1]?);
            Some([0, 1, 2].map(|i| (p[i] + q[i]) / 2.0))
        };
        let (s, h) = (mid3(self.shoulders)?, mid3(self.hips)?);
        let t = [0, 1, 2].map(|i| s[i] - h[i]);
        let len = t.iter().map(|v| v * v).sum::<f64>().sqrt();
        (len.is_finite() && len > 1e-3).then_some((h, t, len))
    }
}

/// The angle between the 3-D torso (hips to shoulders) and `dir`, degrees;
/// `None` when a shoulder or hip is not seen or `dir` is not a direction.
fn torso_from(world: &WorldJoints, dir: [f64; 3]) -> Option<f64> {
    let (_, t, _) = world.torso()?;
    let nd = norm3(dir);
    if nd.is_nan() || nd <= 0.5 {
        return None;
    }
    angle3(t, dir)
}

/// Sitting on the floor puts the feet at the hips' height; a seat puts
/// them a seat's height below. An ankle at most this many torso lengths
/// below the hips, along the torso, is at the hips' height: half the
/// lowest seat (0.40 m, about 0.9 of an adult's 0.45 m shoulders-to-hips;
/// a toddler's 0.25 m chair against a 0.30 m torso is more), leaving the
/// other half for the model's depth error.
pub const FLOOR_DROP_TORSO: f64 = 0.45;

/// In the photo, feet on the floor are not above the hips of a person
/// sitting upright by more than this share of the torso's length (the
/// camera looks down on the floor; legs drawn up or guessed by the model
/// where the photo shows none can be).
pub const FEET_ABOVE_HIPS_TORSO: f64 = 0.25;

/// "On the floor" for a person whose upright torso is over bent legs
/// (`estimate.bent_legs_hips`, not found on a seat by [`sitting_on`]) when
/// both ankles are at the hips' height in the pose model's 3-D joints
/// (at most [`FLOOR_DROP_TORSO`] torso lengths below the hips, measured
/// along the torso) and, in the photo (`k`), not above the hips by more
/// than [`FEET_ABOVE_HIPS_TORSO`] of the torso: sitting or crouching on
/// the floor. `None` otherwise (a seat the detector missed, kneeling up,
/// legs raised, or joints not seen).
pub fn on_floor(
    estimate: &PostureEstimate,
    k: &Keypoints,
    world: &WorldJoints,
) -> Option<PostureEstimate> {
    let hips = estimate.bent_legs_hips?;
    let s2 = mid(k.shoulders)?;
    let torso_px = (s2.0 - hips.x_px).hypot(s2.1 - hips.y_px);
    let raised = |a: Option<PixelPoint>| {
        a.is_none_or(|a| a.y_px < hips.y_px - FEET_ABOVE_HIPS_TORSO * torso_px)
    };
    if raised(k.ankles[0]) || raised(k.ankles[1]) {
        return None;
    }
    let drops = world.ankle_drops()?;
    if drops
        .iter()
        .any(|d| !d.is_finite() || *d > FLOOR_DROP_TORSO)
    {
        return None;
    }
    Some(PostureEstimate {
        posture: Posture::OnFloor,
        reason: format!(
            "{}; in 3-D the ankles are {:.2} and {:.2} torso lengths below the hips (<= {FLOOR_DROP_TORSO:.2}: at the hips' height, no seat under them), and not above the hips in the photo: on the floor",
            estimate.reason, drops[0], drops[1]
        ),
        bent_legs_hips: estimate.bent_legs_hips,
        torso_px: None,
    })
}

/// A thigh or shin is "down" when nearer the downward vertical than the
/// horizontal: at most this many degrees from down.
pub const DOWN_DEG: f64 = 45.0;

/// One leg seen whole in 3-D: its thigh's and shin's angles from down,
/// degrees.
#[derive(Debug, Clone, Copy)]
struct Leg3d {
    thigh: f64,
    shin: f64,
}

/// The angle between `v` and `d`, degrees; `None` when either has no length.
fn angle3(v: [f64; 3], d: [f64; 3]) -> Option<f64> {
    let (nv, nd) = (norm3(v), norm3(d));
    if !(nv > 1e-6 && nd > 1e-6) {
        return None;
    }
    let cos = (0..3).map(|i| v[i] * d[i]).sum::<f64>() / (nv * nd);
    Some(cos.clamp(-1.0, 1.0).acos().to_degrees())
}

fn norm3(v: [f64; 3]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

impl WorldJoints {
    /// How far below the hips each ankle is along the torso, in torso
    /// lengths; `None` when a shoulder, hip or ankle is not seen.
    fn ankle_drops(&self) -> Option<[f64; 2]> {
        let (h, up, torso) = self.torso()?;
        let drop = |a: [f64; 3]| -> f64 {
            (0..3).map(|i| (h[i] - a[i]) * up[i]).sum::<f64>() / (torso * torso)
        };
        Some([drop(self.ankles[0]?), drop(self.ankles[1]?)])
    }

    /// The photo's down as a unit vector; `None` when up is not known.
    fn down(&self) -> Option<[f64; 3]> {
        let n = norm3(self.up);
        (n > 0.5).then(|| self.up.map(|v| -v / n))
    }

    /// Each leg whose hip, knee and ankle are seen, measured against the
    /// unit direction `down`.
    fn legs(&self, down: [f64; 3]) -> Vec<Leg3d> {
        (0..2)
            .filter_map(|i| {
                let (h, k, a) = (self.hips[i]?, self.knees[i]?, self.ankles[i]?);
                let thigh = angle3([0, 1, 2].map(|j| k[j] - h[j]), down)?;
                let shin = angle3([0, 1, 2].map(|j| a[j] - k[j]), down)?;
                Some(Leg3d { thigh, shin })
            })
            .collect()
    }
}

fn legs_words(legs: &[Leg3d]) -> String {
    legs.iter()
        .map(|l| format!("thigh {:.0} deg, shin {:.0} deg from down", l.thigh, l.shin))
        .collect::<Vec<_>>()
        .join("; ")
}

/// "On the floor", low, for a person whose posture the photo left unknown
/// (bent over, leaning, or upright over bent legs), from the pose model's
/// 3-D joints: the torso at least [`HORIZONTAL_DEG`] from the photo's up
/// (upright in the photo, it lies along the line of sight) over shins
/// across it (more than [`DOWN_DEG`] from down) on every leg seen whole:
/// on hands and knees or lying with the knees bent. Bent over on one's
/// feet puts the shins down. An upright torso over kneeling legs is not
/// claimed: the knees may be on a chair, a bed or a counter as well as the
/// floor.
///
/// `None` otherwise: a posture already known, the torso less than
/// horizontal, legs not seen whole or disagreeing, or shins down.
pub fn low_on_the_floor(
    estimate: &PostureEstimate,
    world: &WorldJoints,
) -> Option<PostureEstimate> {
    if estimate.posture != Posture::Unknown {
        return None;
    }
    let lean = torso_from(world, world.up)?;
    if lean < HORIZONTAL_DEG {
        return None;
    }
    let legs = world.legs(world.down()?);
    if legs.is_empty() || !legs.iter().all(|l| l.shin > DOWN_DEG) {
        return None;
    }
    Some(PostureEstimate {
        posture: Posture::OnFloor,
        reason: format!(
            "{}; in 3-D the torso {lean:.0} deg from vertical (>= {HORIZONTAL_DEG:.0}), {}: over shins across (> {DOWN_DEG:.0} deg), on hands and knees or lying with the knees bent, on the floor",
            estimate.reason,
            legs_words(&legs)
        ),
        bent_legs_hips: None,
        torso_px: None,
    })
}

/// A seat holds the hips a seat's height above the feet: both ankles at
/// least this many torso lengths below the hips, along the torso. The
/// lowest seat (0.40 m) against an adult's 0.45 m torso is 0.9; a third is
/// left for the model's depth error. Above [`FLOOR_DROP_TORSO`], so that
/// feet at the hips' height never count as a seat's.
pub const SEAT_DROP_TORSO: f64 = 0.6;

/// "Sitting" on a seat the detector was unsure of: `seated` is
/// [`sitting_on`]'s answer for such a seat (a person sitting on a chair
/// hides most of it, so it is seen less surely than a free one), kept only
/// when the pose model's 3-D joints put both ankles at least
/// [`SEAT_DROP_TORSO`] torso lengths below the hips: the feet a seat's
/// height down, as two signals agree. `None` otherwise (a person on the
/// floor in front of a chair has the feet at the hips' height).
pub fn on_a_hidden_seat(seated: PostureEstimate, world: &WorldJoints) -> Option<PostureEstimate> {
    if seated.posture != Posture::Sitting {
        return None;
    }
    let drops = world.ankle_drops()?;
    if !drops.iter().all(|d| d.is_finite() && *d >= SEAT_DROP_TORSO) {
        return None;
    }
    Some(PostureEstimate {
        reason: format!(
            "{}, seen unsurely (a person sitting hides it); in 3-D the ankles are {:.2} and {:.2} torso lengths below the hips (>= {SEAT_DROP_TORSO:.1}: a seat's height): on it",
            seated.reason, drops[0], drops[1]
        ),
        ..seated
    })
}

fn mid(a: [Option<PixelPoint>; 2]) -> Option<(f64, f64)> {
    let (p, q) = (a[0]?, a[1]?);
    Some(((p.x_px + q.x_px) / 2.0, (p.y_px + q.y_px) / 2.0))
}

/// Angle of the vector (dx, dy) from the photo's downward vertical, degrees (0..180).
fn from_down(dx: f64, dy: f64) -> f64 {
    dx.abs().atan2(dy).to_degrees()
}

/// One leg's thigh and shin angles from the vertical and its length, pixels.
fn leg(
    hip: Option<PixelPoint>,
    knee: Option<PixelPoint>,
    ankle: Option<PixelPoint>,
) -> Option<(f64, f64, f64)> {
    let (h, k, a) = (hip?, knee?, ankle?);
    let thigh = from_down(k.x_px - h.x_px, k.y_px - h.y_px);
    let shin = from_down(a.x_px - k.x_px, a.y_px - k.y_px);
    let length =
        (k.x_px - h.x_px).hypot(k.y_px - h.y_px) + (a.x_px - k.x_px).hypot(a.y_px - k.y_px);
    Some((thigh, shin, length))
}

/// The posture the keypoints show, with the reason.
pub fn posture_of(k: &Keypoints) -> PostureEstimate {
    let unknown = |reason: String| PostureEstimate {
        posture: Posture::Unknown,
        reason,
        bent_legs_hips: None,
        torso_px: None,
    };
    let (Some(s), Some(h)) = (mid(k.shoulders), mid(k.hips)) else {
        return unknown("shoulders or hips not seen".into());
    };
    // Shoulders above the hips is 0 degrees: measure from the upward vertical.
    let torso = from_down(s.0 - h.0, h.1 - s.1);
    let torso_len = (s.0 - h.0).hypot(s.1 - h.1);
    if torso_len < 1.0 {
        return unknown("torso too small to measure".into());
    }
    let legs: Vec<(f64, f64, f64)> = (0..2)
        .filter_map(|i| leg(k.hips[i], k.knees[i], k.ankles[i]))
        .collect();
    if torso <= UPRIGHT_DEG {
        let straight = legs.iter().find(|(thigh, shin, len)| {
            *thigh <= LEG_UPRIGHT_DEG
                && *shin <= LEG_UPRIGHT_DEG
                && *len >= LEG_OVER_TORSO * torso_len
        });
        return match straight {
            Some((thigh, shin, len)) => PostureEstimate {
                bent_legs_hips: None,
                torso_px: None,
                posture: Posture::Standing,
                reason: format!(
                    "torso {torso:.0} deg from vertical (<= {UPRIGHT_DEG:.0}), a leg straight below it (thigh {thigh:.0} deg, shin {shin:.0} deg, {:.1}x the torso)",
                    len / torso_len
                ),
            },
            None => PostureEstimate {
                bent_legs_hips: PixelPoint::try_from([h.0, h.1]).ok(),
                ..unknown(format!(
                    "torso upright ({torso:.0} deg) but no straight leg below it: sitting, kneeling or crouching, on a chair or the floor"
                ))
            },
        };
    }
    if torso >= HORIZONTAL_DEG {
        if legs.is_empty() {
            return unknown(format!(
                "torso {torso:.0} deg from vertical but legs not seen: bent over or lying"
            ));
        }
        if let Some((thigh, ..)) = legs.iter().find(|(thigh, ..)| *thigh < LEG_NOT_UPRIGHT_DEG) {
            return unknown(format!(
                "torso {torso:.0} deg from vertical over an upright thigh ({thigh:.0} deg): bent over"
            ));
        }
        let thighs: Vec<String> = legs.iter().map(|(t, ..)| format!("{t:.0}")).collect();
        return PostureEstimate {
            bent_legs_hips: None,
            torso_px: PixelPoint::try_from([(s.0 + h.0) / 2.0, (s.1 + h.1) / 2.0]).ok(),
            posture: Posture::Lying,
            reason: format!(
                "torso {torso:.0} deg from vertical (>= {HORIZONTAL_DEG:.0}) and thigh(s) at {} deg, not upright below it",
                thighs.join(", ")
            ),
        };
    }
    unknown(format!("torso leaning {torso:.0} deg from vertical"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(x: f64, y: f64) -> Option<PixelPoint> {
        PixelPoint::try_from([x, y]).ok()
    }

    /// A figure: shoulders at y 100, hips at 200; legs given per case.
    fn figure(knee: (f64, f64), ankle: (f64, f64)) -> Keypoints {
        Keypoints {
            nose: p(100.0, 85.0),
            shoulders: [p(90.0, 100.0), p(110.0, 100.0)],
            hips: [p(95.0, 200.0), p(105.0, 200.0)],
            knees: [p(knee.0, knee.1), None],
            ankles: [p(ankle.0, ankle.1), None],
        }
    }

    /// The standing figure turned a quarter: shoulders left of the hips,
    /// the legs straight out to the right (torso centred at 150, 100).
    fn lying_figure() -> Keypoints {
        Keypoints {
            nose: None,
            shoulders: [p(100.0, 90.0), p(100.0, 110.0)],
            hips: [p(200.0, 95.0), p(200.0, 105.0)],
            knees: [p(300.0, 95.0), None],
            ankles: [p(400.0, 95.0), None],
        }
    }

    #[test]
    fn standing_needs_an_upright_torso_over_a_straight_leg() {
        // Thigh 95,200 -> 95,300 and shin -> 95,400: 2x the torso.
        let e = posture_of(&figure((95.0, 300.0), (95.0, 400.0)));
        assert_eq!(e.posture, Posture::Standing, "{}", e.reason);
        assert!(e.reason.contains("2.0x the torso"), "{}", e.reason);
        // Sitting on a chair or the floor: the thigh goes forward (horizontal in the photo).
        let e = posture_of(&figure((170.0, 210.0), (175.0, 300.0)));
        assert_eq!(e.posture, Posture::Unknown, "{}", e.reason);
        // Legs foreshortened towards the camera: too short to be a standing leg.
        let e = posture_of(&figure((95.0, 240.0), (95.0, 280.0)));
        assert_eq!(e.posture, Posture::Unknown, "{}", e.reason);
    }

    #[test]
    fn lying_needs_a_horizontal_torso_with_legs_not_upright() {
        // The standing figure turned a quarter: shoulders left of the hips.
        let k = lying_figure();
        let e = posture_of(&k);
        assert_eq!(e.posture, Posture::Lying, "{}", e.reason);
        // Bent over a table: torso horizontal, but standing on an upright thigh.
        let bent = Keypoints {
            knees: [p(200.0, 200.0), None],
            ankles: [p(200.0, 300.0), None],
            ..k
        };
        assert_eq!(posture_of(&bent).posture, Posture::Unknown);
        // Legs not seen: bent or lying, MARS cannot tell.
        let no_legs = Keypoints {
            knees: [None, None],
            ankles: [None, None],
            ..k
        };
        assert_eq!(posture_of(&no_legs).posture, Posture::Unknown);
        assert_eq!(posture_of(&Keypoints::default()).posture, Posture::Unknown);
    }

    #[test]
    fn a_person_lying_on_a_bed_is_not_lying_on_the_floor() {
        // The figure lying on its side, torso centred at (150, 100).
        let k = lying_figure();
        let e = posture_of(&k);
        assert_eq!(e.posture, Posture::Lying, "{}", e.reason);
        let bed = PixelBox::new(50.0, 60.0, 450.0, 260.0).expect("box");
        let on = lying_on(&e, &[("bed-1", bed)]).expect("on the bed");
        assert_eq!(on.posture, Posture::Resting);
        assert!(
            on.reason.ends_with("the torso on bed-1 (above the lowest 25% of its box): lying on it, not on the floor"),
            "{}",
            on.reason
        );
        // On the floor in front of a sofa: the torso in its lowest quarter.
        let sofa = PixelBox::new(50.0, -200.0, 450.0, 110.0).expect("box");
        assert!(lying_on(&e, &[("sofa-1", sofa)]).is_none());
        // Nowhere near one, or not lying at all.
        assert!(lying_on(&e, &[]).is_none());
        let standing = posture_of(&figure((95.0, 300.0), (95.0, 400.0)));
        assert!(lying_on(&standing, &[("bed-1", bed)]).is_none());
    }

    #[test]
    fn bent_legs_sit_only_on_a_seat_above_its_lowest_quarter() {
        // Upright torso, thigh forward and shin down: sitting or crouching.
        let e = posture_of(&figure((160.0, 210.0), (160.0, 300.0)));
        assert_eq!(e.posture, Posture::Unknown, "{}", e.reason);
        let hips = e.bent_legs_hips.expect("hips");
        assert_eq!((hips.x_px, hips.y_px), (100.0, 200.0));
        let seat = |y0: f64, y1: f64| PixelBox::new(50.0, y0, 250.0, y1).unwrap();
        // A chair from y 120 to 320: hips at 200 are above 270, on it.
        let s = sitting_on(&e, &[("chair-1", seat(120.0, 320.0))]).expect("sitting");
        assert_eq!(s.posture, Posture::Sitting);
        assert!(s.reason.contains("the hips on chair-1"), "{}", s.reason);
        // A sofa from 60 to 220: hips at 200 are in its lowest quarter
        // (below 180): on the floor in front of it, not on it.
        assert!(sitting_on(&e, &[("sofa-1", seat(60.0, 220.0))]).is_none());
        // No seat, or one beside the person: unknown stays unknown.
        assert!(sitting_on(&e, &[]).is_none());
        let beside = PixelBox::new(300.0, 120.0, 400.0, 320.0).unwrap();
        assert!(sitting_on(&e, &[("chair-2", beside)]).is_none());
        // A standing person is not made to sit.
        let standing = posture_of(&figure((95.0, 300.0), (95.0, 400.0)));
        assert!(sitting_on(&standing, &[("chair-1", seat(120.0, 320.0))]).is_none());
    }

    /// Both legs bent, the feet 100 px below the hips in the photo, and
    /// its estimate: an upright torso over no straight leg (unknown).
    fn bent_figure() -> (Keypoints, PostureEstimate) {
        let k = Keypoints {
            knees: [p(160.0, 210.0), p(170.0, 210.0)],
            ankles: [p(160.0, 300.0), p(170.0, 300.0)],
            ..figure((160.0, 210.0), (160.0, 300.0))
        };
        let e = posture_of(&k);
        assert_eq!(e.posture, Posture::Unknown, "{}", e.reason);
        (k, e)
    }

    /// 3-D joints of a seated or squatting body: shoulders 0.45 m above
    /// the hips (y up), no knees, both ankles `ankle_y` m up and `forward`
    /// m in front.
    fn feet_at(ankle_y: f64, forward: f64) -> WorldJoints {
        WorldJoints {
            shoulders: [Some([-0.15, 0.45, 0.0]), Some([0.15, 0.45, 0.0])],
            hips: [Some([-0.1, 0.0, 0.0]), Some([0.1, 0.0, 0.0])],
            knees: [None, None],
            ankles: [
                Some([-0.1, ankle_y, forward]),
                Some([0.1, ankle_y, forward]),
            ],
            up: [0.0, 1.0, 0.0],
        }
    }

    #[test]
    fn bent_legs_are_on_the_floor_when_the_feet_are_at_the_hips_height() {
        let (k, e) = bent_figure();
        // 3-D joints: shoulders 0.45 m above the hips (y up), ankles at
        // `ankle_y` metres, 0.8 m in front.
        let body = |ankle_y: f64| feet_at(ankle_y, 0.8);
        // Legs out on the floor: the feet 0.09 m below the hips (0.2 torso).
        let on = on_floor(&e, &k, &body(-0.09)).expect("on the floor");
        assert_eq!(on.posture, Posture::OnFloor);
        assert!(
            on.reason
                .contains("the ankles are 0.20 and 0.20 torso lengths below the hips (<= 0.45"),
            "{}",
            on.reason
        );
        // On a seat 0.45 m high: the feet a torso length below the hips.
        assert!(on_floor(&e, &k, &body(-0.45)).is_none());
        // Just past the limit (0.21 m = 0.47 torso), or one ankle unseen.
        assert!(on_floor(&e, &k, &body(-0.21)).is_none());
        let one_ankle = WorldJoints {
            ankles: [Some([0.0, -0.09, 0.8]), None],
            ..body(-0.09)
        };
        assert!(on_floor(&e, &k, &one_ankle).is_none());
        // The same body turned (lying on its side in the model's frame)
        // measures the same: only the torso's direction counts.
        let turned = |p: Option<[f64; 3]>| p.map(|[x, y, z]| [y, -x, z]);
        let b = body(-0.09);
        let sideways = WorldJoints {
            shoulders: b.shoulders.map(turned),
            hips: b.hips.map(turned),
            knees: b.knees.map(turned),
            ankles: b.ankles.map(turned),
            up: [1.0, 0.0, 0.0],
        };
        assert_eq!(
            on_floor(&e, &k, &sideways).map(|o| o.posture),
            Some(Posture::OnFloor)
        );
        // With the feet more
        // than a quarter torso (25 px) above the hips the legs are raised
        // or guessed: not on the floor; at 20 px above they still are.
        let feet_at = |y: f64| Keypoints {
            ankles: [p(160.0, y), p(170.0, y)],
            ..k
        };
        assert!(on_floor(&e, &feet_at(170.0), &body(-0.09)).is_none());
        assert!(on_floor(&e, &feet_at(180.0), &body(-0.09)).is_some());
        // A standing person is not put on the floor.
        let standing = posture_of(&figure((95.0, 300.0), (95.0, 400.0)));
        assert!(on_floor(&standing, &k, &body(-0.09)).is_none());
    }

    #[test]
    fn an_upright_torso_over_bent_legs_is_upright_when_it_is_upright_in_3d() {
        let (_, e) = bent_figure();
        // Shoulders 0.45 m above the hips, `lean` m towards the camera.
        let body = |lean: f64| WorldJoints {
            shoulders: [Some([-0.15, 0.45, lean]), Some([0.15, 0.45, lean])],
            hips: [Some([-0.1, 0.0, 0.0]), Some([0.1, 0.0, 0.0])],
            knees: [None, None],
            ankles: [None, None],
            up: [0.0, 1.0, 0.0],
        };
        let u = upright(&e, &body(0.0)).expect("upright");
        assert_eq!(u.posture, Posture::Upright);
        assert!(
            u.reason.contains("in 3-D the torso is 0 deg from vertical"),
            "{}",
            u.reason
        );
        // Upright only in the photo: the torso points at the camera (63 deg).
        assert!(upright(&e, &body(0.9)).is_none());
        // No 3-D up to measure against, or not an upright torso at all.
        let no_up = WorldJoints {
            up: [0.0; 3],
            ..body(0.0)
        };
        assert!(upright(&e, &no_up).is_none());
        let lying = posture_of(&lying_figure());
        assert!(upright(&lying, &body(0.0)).is_none());
    }

    #[test]
    fn standing_in_the_photo_but_along_the_line_of_sight_is_unknown() {
        let standing = posture_of(&figure((95.0, 300.0), (95.0, 400.0)));
        assert_eq!(standing.posture, Posture::Standing);
        // The model's frame: y down, as in the photo; the photo's up is -y.
        let torso = |dir: [f64; 3]| WorldJoints {
            shoulders: [Some([-0.15, dir[1], dir[2]]), Some([0.15, dir[1], dir[2]])],
            hips: [Some([-0.1, 0.0, 0.0]), Some([0.1, 0.0, 0.0])],
            knees: [None, None],
            ankles: [None, None],
            up: [0.0, -1.0, 0.0],
        };
        // Upright, leaning 20 deg towards the camera: still standing.
        let (s20, c20) = 20f64.to_radians().sin_cos();
        let e = standing_in_3d(standing.clone(), &torso([0.0, -0.5 * c20, -0.5 * s20]));
        assert_eq!(e.posture, Posture::Standing, "{}", e.reason);
        // 70 deg towards the camera: lying along the line of sight.
        let (s70, c70) = 70f64.to_radians().sin_cos();
        let e = standing_in_3d(standing.clone(), &torso([0.0, -0.5 * c70, -0.5 * s70]));
        assert_eq!(e.posture, Posture::Unknown);
        assert!(
            e.reason
                .ends_with("but in 3-D the torso is 70 deg from vertical (> 30): along the line of sight, perhaps lying towards or away from the camera"),
            "{}",
            e.reason
        );
        // No 3-D joints (or no up): the photo's estimate stands.
        let e = standing_in_3d(standing.clone(), &WorldJoints::default());
        assert_eq!(e.posture, Posture::Standing);
        // Only "standing" is checked.
        let lying = posture_of(&lying_figure());
        let e = standing_in_3d(lying, &torso([0.0, -0.5 * c70, -0.5 * s70]));
        assert_eq!(e.posture, Posture::Lying);
    }

    #[test]
    fn a_seat_seen_unsurely_holds_a_person_whose_feet_are_a_seat_s_height_down() {
        let (_, e) = bent_figure();
        let chair = PixelBox::new(40.0, 100.0, 260.0, 300.0).expect("box");
        let seated = sitting_on(&e, &[("chair-1", chair)]).expect("hips on the chair");
        // Shoulders 0.45 m above the hips, the feet `ankle_y` m.
        let body = |ankle_y: f64| feet_at(ankle_y, 0.4);
        let on = on_a_hidden_seat(seated.clone(), &body(-0.40)).expect("on it");
        assert_eq!(on.posture, Posture::Sitting);
        assert!(
            on.reason.ends_with("the hips on chair-1 (above the lowest 25% of its box), seen unsurely (a person sitting hides it); in 3-D the ankles are 0.89 and 0.89 torso lengths below the hips (>= 0.6: a seat's height): on it"),
            "{}",
            on.reason
        );
        // The feet at the hips' height (on the floor in front of it), or
        // just short of a seat's height: not on it.
        assert!(on_a_hidden_seat(seated.clone(), &body(-0.09)).is_none());
        assert!(on_a_hidden_seat(seated.clone(), &body(-0.26)).is_none());
        let no_ankles = WorldJoints {
            ankles: [None, None],
            ..body(-0.40)
        };
        assert!(on_a_hidden_seat(seated, &no_ankles).is_none());
        // Only a sitting answer is confirmed.
        assert!(on_a_hidden_seat(e, &body(-0.40)).is_none());
    }

    #[test]
    fn bent_over_the_shins_along_the_floor_is_on_the_floor() {
        let bent = |reason: &str| PostureEstimate {
            posture: Posture::Unknown,
            reason: reason.into(),
            bent_legs_hips: None,
            torso_px: None,
        };
        // Metres, y up; the hips 0.45 m above the floor.
        let both = |p: [f64; 3]| [Some([-0.1, p[1], p[2]]), Some([0.1, p[1], p[2]])];
        let body = |shoulders: [f64; 3], knees: [f64; 3], ankles: [f64; 3]| WorldJoints {
            shoulders: both(shoulders),
            hips: both([0.0, 0.45, 0.0]),
            knees: both(knees),
            ankles: both(ankles),
            up: [0.0, 1.0, 0.0],
        };
        let forward = [0.0, 0.45, 0.45];
        // On hands and knees: the torso horizontal, the thighs down, the
        // shins back along the floor.
        let fours = body(forward, [0.0, 0.0, 0.05], [0.0, 0.0, -0.4]);
        let f = low_on_the_floor(&bent("bent over"), &fours).expect("on all fours");
        assert_eq!(f.posture, Posture::OnFloor);
        assert_eq!(
            f.reason,
            "bent over; in 3-D the torso 90 deg from vertical (>= 60), thigh 6 deg, shin 90 deg from down; thigh 6 deg, shin 90 deg from down: over shins across (> 45 deg), on hands and knees or lying with the knees bent, on the floor"
        );
        // Curled on one's side: thighs and shins across.
        let curled = body(forward, [0.0, 0.45, 0.45], [0.0, 0.3, 0.0]);
        assert!(low_on_the_floor(&bent("bent over"), &curled).is_some());
        // Bent over on one's feet: shins down.
        let feet = body(forward, [0.0, 0.0, 0.0], [0.0, -0.45, 0.0]);
        assert!(low_on_the_floor(&bent("bent over"), &feet).is_none());
        // Kneeling up (the torso upright in 3-D), perhaps on a chair or
        // counter: not claimed. Upright only in the photo (bent legs
        // there), horizontal in 3-D: lying along the line of sight.
        let kneeling = body([0.0, 0.9, 0.0], [0.0, 0.0, 0.05], [0.0, 0.0, -0.4]);
        let photo_upright = PostureEstimate {
            bent_legs_hips: PixelPoint::try_from([100.0, 200.0]).ok(),
            ..bent("torso upright")
        };
        assert!(low_on_the_floor(&photo_upright, &kneeling).is_none());
        assert!(low_on_the_floor(&photo_upright, &fours).is_some());
        // One leg's shin down and one across disagree; legs not seen
        // whole, no up to measure from, or a posture already known: nothing.
        let mixed = WorldJoints {
            ankles: [Some([-0.1, 0.0, -0.4]), Some([0.1, -0.45, 0.05])],
            ..fours
        };
        assert!(low_on_the_floor(&bent("bent over"), &mixed).is_none());
        let no_knees = WorldJoints {
            knees: [None, None],
            ..fours
        };
        assert!(low_on_the_floor(&bent("bent over"), &no_knees).is_none());
        let no_up = WorldJoints {
            up: [0.0; 3],
            ..fours
        };
        assert!(low_on_the_floor(&bent("bent over"), &no_up).is_none());
        let lying = posture_of(&lying_figure());
        assert!(low_on_the_floor(&lying, &fours).is_none());
    }

    #[test]
    fn a_face_s_age_is_its_two_likeliest_years_weighted() {
        // 60% at 3 years (class 2), 30% at 5 (class 4), the rest spread.
        let mut p = vec![0.1 / 98.0; 100];
        p[2] = 0.6;
        p[4] = 0.3;
        let age = FaceAge::from_classes(&p, 30.0).expect("a reading");
        assert!((age.years - (3.0 * 0.6 + 5.0 * 0.3) / 0.9).abs() < 1e-6);
        let read = child_by_face_age(age);
        assert!(read.child && !read.adult, "{read:?}");
        assert!(
            read.words.contains("3.7 years") && read.words.contains("< 13"),
            "{read:?}"
        );
        let at = |years: f64| {
            child_by_face_age(FaceAge {
                years,
                span_px: 30.0,
            })
        };
        assert!(!at(13.0).child && !at(13.0).adult, "{:?}", at(13.0));
        assert!(at(15.0).words.contains("13-18: neither"), "{:?}", at(15.0));
        assert!(at(18.0).adult && !at(18.0).child, "{:?}", at(18.0));
        // The model's output malformed: no reading, not a guess.
        assert!(FaceAge::from_classes(&[f32::NAN; 100], 30.0).is_none());
        assert!(FaceAge::from_classes(&[0.0; 100], 30.0).is_none());
        assert!(FaceAge::from_classes(&[1.0], 30.0).is_none());
    }

    #[test]
    fn an_adult_s_face_sets_the_head_s_breadth_aside_but_not_a_standing_body_s_proportions() {
        let face = |years: f64| {
            Some(child_by_face_age(FaceAge {
                years,
                span_px: 30.0,
            }))
        };
        let yes = |w: &str| Some((true, w.to_string()));
        let no = |w: &str| Some((false, w.to_string()));
        // A young face decides, whatever else says.
        let v = child_verdict(face(4.0), no("proportions"), no("head")).expect("a verdict");
        assert!(v.0 && v.1.contains("read at 4.0 years"), "{v:?}");
        // An adult lying side-on: a child's head-to-shoulders ratio, a face read at 34.
        let v = child_verdict(face(34.0), None, yes("ear to ear 0.60")).expect("a verdict");
        assert!(!v.0, "{v:?}");
        assert!(
            v.1.starts_with("ear to ear 0.60, set aside: the face (30 px across) read at 34.0"),
            "{v:?}"
        );
        // A face between a child's and an adult's sets nothing aside.
        let v = child_verdict(face(15.0), None, yes("ear to ear 0.60")).expect("a verdict");
        assert_eq!(v, (true, "ear to ear 0.60".into()));
        // Without a face read, the head's breadth counts as before.
        assert_eq!(
            child_verdict(None, None, yes("ear to ear 0.60")),
            Some((true, "ear to ear 0.60".into()))
        );
        // A standing toddler whose small face read older: the proportions stand.
        assert_eq!(
            child_verdict(face(31.0), yes("nose to shoulders 0.21"), None),
            Some((true, "nose to shoulders 0.21".into()))
        );
        // Nothing says child: every reading, in order.
        let v = child_verdict(face(40.0), no("nose to shoulders 0.14"), None).expect("a verdict");
        assert!(!v.0);
        assert!(
            v.1.contains("read at 40.0 years") && v.1.ends_with("; nose to shoulders 0.14"),
            "{v:?}"
        );
        assert_eq!(child_verdict(None, None, None), None);
    }

    #[test]
    fn a_child_by_the_breadth_of_the_head_in_any_posture() {
        let p = |x: f64, y: f64| PixelPoint::try_from([x, y]).ok();
        // An adult: ears 14 px apart over shoulders 33 px apart (0.42).
        let adult = child_by_head_breadth(
            [p(100.0, 50.0), p(114.0, 50.0)],
            [p(90.0, 80.0), p(123.0, 80.0)],
            None,
        )
        .expect("measured");
        assert!(!adult.0, "{}", adult.1);
        // A toddler lying down: 11.5 over 20 (0.575), turned 90 degrees.
        let toddler = child_by_head_breadth(
            [p(50.0, 100.0), p(50.0, 111.5)],
            [p(70.0, 95.0), p(70.0, 115.0)],
            None,
        )
        .expect("measured");
        assert!(toddler.0, "{}", toddler.1);
        // 0.48: a child's only where a cot says a small child lives here.
        let between = |c| {
            child_by_head_breadth(
                [p(0.0, 0.0), p(24.0, 0.0)],
                [p(0.0, 30.0), p(50.0, 30.0)],
                c,
            )
            .expect("measured")
        };
        assert!(!between(None).0);
        let (child, why) = between(Some("crib (classifier 0.41)"));
        assert!(child && why.contains("crib"), "{why}");
        // Not measured: an ear unseen, or shoulders too close to measure.
        assert!(
            child_by_head_breadth([p(0.0, 0.0), None], [p(0.0, 9.0), p(30.0, 9.0)], None).is_none()
        );
        assert!(
            child_by_head_breadth([p(0.0, 0.0), p(5.0, 0.0)], [p(0.0, 9.0), p(8.0, 9.0)], None)
                .is_none()
        );
    }

    #[test]
    fn a_child_by_the_head_s_share_of_a_standing_body() {
        // Shoulders at y 100, ankles at 400: 300 px of body below them.
        let adult = figure((95.0, 300.0), (95.0, 400.0));
        let standing = posture_of(&adult);
        assert_eq!(standing.posture, Posture::Standing);
        // The nose 15 px up: 0.05 of the body (an adult's head is 0.12-0.15).
        let (child, why) = child_by_proportions(&adult, &standing).expect("measured");
        assert!(!child, "{why}");
        assert!(why.contains("0.05 of shoulders to ankles (< 0.19"), "{why}");
        // The nose 63 px up: 0.21, a toddler's.
        let toddler = Keypoints {
            nose: p(100.0, 37.0),
            ..adult
        };
        let (child, why) = child_by_proportions(&toddler, &standing).expect("measured");
        assert!(child, "{why}");
        assert!(
            why.contains("0.21 of shoulders to ankles (>= 0.19"),
            "{why}"
        );
        // Not standing, or no nose: not judged.
        let sitting = posture_of(&figure((160.0, 210.0), (160.0, 300.0)));
        assert!(child_by_proportions(&toddler, &sitting).is_none());
        let no_nose = Keypoints {
            nose: None,
            ..adult
        };
        assert!(child_by_proportions(&no_nose, &standing).is_none());
    }
}
