//! A person's posture from body keypoints in the photo (a pose model's
//! shoulders, hips, knees and ankles), by a rule that says which numbers
//! decided it. Conservative where a mistake hides a fall: it says
//! "standing" only for an upright torso over straight, upright legs, and
//! "lying" only for a horizontal torso whose legs are not upright below it;
//! everything else (sitting, kneeling, bent over, too little seen) stays
//! unknown, so a person is asked to look.

use crate::geometry::PixelPoint;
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
    /// Left and right shoulder.
    pub shoulders: [Option<PixelPoint>; 2],
    /// Left and right hip.
    pub hips: [Option<PixelPoint>; 2],
    /// Left and right knee.
    pub knees: [Option<PixelPoint>; 2],
    /// Left and right ankle.
    pub ankles: [Option<PixelPoint>; 2],
}

/// A posture with the numbers behind it.
#[derive(Debug, Clone, PartialEq)]
pub struct PostureEstimate {
    /// The posture; `Unknown` when the rule cannot tell.
    pub posture: Posture,
    /// In words: which angles and lengths decided it.
    pub reason: String,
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
                posture: Posture::Standing,
                reason: format!(
                    "torso {torso:.0} deg from vertical (<= {UPRIGHT_DEG:.0}), a leg straight below it (thigh {thigh:.0} deg, shin {shin:.0} deg, {:.1}x the torso)",
                    len / torso_len
                ),
            },
            None => unknown(format!(
                "torso upright ({torso:.0} deg) but no straight leg below it: sitting, kneeling or crouching, on a chair or the floor"
            )),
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
            shoulders: [p(90.0, 100.0), p(110.0, 100.0)],
            hips: [p(95.0, 200.0), p(105.0, 200.0)],
            knees: [p(knee.0, knee.1), None],
            ankles: [p(ankle.0, ankle.1), None],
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
        let k = Keypoints {
            shoulders: [p(100.0, 90.0), p(100.0, 110.0)],
            hips: [p(200.0, 95.0), p(200.0, 105.0)],
            knees: [p(300.0, 95.0), None],
            ankles: [p(400.0, 95.0), None],
        };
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
}
