//! A watched viewpoint over time (behaviour.md §8): how often it is looked at,
//! whether a frame changed since the last one analysed, and what a run of
//! frames says of the person that one frame cannot.
//!
//! - A frame is compared with the last analysed one on a 32x24 colour
//!   thumbnail ([`Signature`]): unchanged, it counts as seen without the
//!   models.
//! - A person on the floor by evidence (a posture measured lying or down on
//!   the floor) is critical at once. A person whose posture stays unknown,
//!   or who has not moved, across [`MIN_FRAMES`] frames spanning
//!   `long_lie_s` is critical too. Getting up settles it. Moving ends the
//!   run of a person whose posture was unknown, and leaving the view ends
//!   one that was not yet critical; a critical run goes on through frames
//!   where no one is seen (the detector misses many people on the floor).

use crate::clock::DailyHours;
use crate::scene::{Posture, SceneDescription};
use serde::{Deserialize, Serialize};

/// Width of a frame's signature, cells.
pub const SIGNATURE_W: usize = 32;
/// Height of a frame's signature, cells.
pub const SIGNATURE_H: usize = 24;
/// A cell differing by more than this in any colour is changed, levels
/// (0-255): well above a camera's noise once averaged over a cell.
pub const CELL_CHANGED_LEVELS: u8 = 24;
/// A frame with more than this share of its cells changed is changed: 8
/// cells of 768, about a person lying across the far end of a room.
pub const CHANGED_SHARE: f64 = 0.01;
/// A frame whose mean difference exceeds this is changed however it is
/// spread (the light went on or off), levels.
pub const CHANGED_MEAN_LEVELS: f64 = 8.0;
/// A long lie needs at least this many frames of the person.
pub const MIN_FRAMES: u32 = 3;
/// The person moved when their place in the image shifted by more than
/// this share of the image's diagonal between frames.
pub const MOVED_SHARE: f64 = 0.05;

/// A frame reduced to 32x24 cells of red, green and blue, row by row:
/// what a frame is compared by.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Signature(Vec<u8>);

/// A signature of the wrong size.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("a frame signature has {SIGNATURE_W}x{SIGNATURE_H}x3 values, not {0}")]
pub struct BadSignature(pub usize);

impl Signature {
    /// Values per signature: three per cell.
    pub const LEN: usize = SIGNATURE_W * SIGNATURE_H * 3;

    /// The cells' red, green and blue, row by row.
    pub fn new(cells: Vec<u8>) -> Result<Signature, BadSignature> {
        if cells.len() == Self::LEN {
            Ok(Signature(cells))
        } else {
            Err(BadSignature(cells.len()))
        }
    }

    /// The cells' red, green and blue, row by row.
    pub fn cells(&self) -> &[u8] {
        &self.0
    }

    /// How this frame differs from `earlier`.
    pub fn compare(&self, earlier: &Signature) -> FrameChange {
        let (mut sum, mut changed) = (0u64, 0usize);
        for (a, b) in self.0.chunks_exact(3).zip(earlier.0.chunks_exact(3)) {
            let d: [u8; 3] = std::array::from_fn(|i| a[i].abs_diff(b[i]));
            sum += d.iter().map(|v| u64::from(*v)).sum::<u64>();
            changed += usize::from(d.iter().any(|v| *v > CELL_CHANGED_LEVELS));
        }
        let n = (self.0.len() / 3).max(1) as f64;
        FrameChange {
            mean_levels: sum as f64 / (3.0 * n),
            changed_share: changed as f64 / n,
        }
    }
}

/// How much a frame differs from the last analysed one.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FrameChange {
    /// Mean difference of the cells, grey levels.
    pub mean_levels: f64,
    /// Share of cells that changed by more than [`CELL_CHANGED_LEVELS`].
    pub changed_share: f64,
}

impl FrameChange {
    /// Whether the frame must be analysed again.
    pub fn changed(&self) -> bool {
        self.changed_share > CHANGED_SHARE || self.mean_levels > CHANGED_MEAN_LEVELS
    }
}

impl std::fmt::Display for FrameChange {
    /// `2.1 levels mean, 0.4% of cells changed`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{:.1} levels mean, {:.1}% of cells changed",
            self.mean_levels,
            self.changed_share * 100.0
        )
    }
}

/// How often a watch looks: every `every_s`, and every `night_every_s`
/// during its night.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Schedule {
    /// Between runs, seconds.
    pub every_s: u32,
    /// The night's interval and hours, if it differs.
    pub night: Option<(u32, DailyHours)>,
}

/// The shortest interval a watch may have, seconds.
pub const MIN_EVERY_S: u32 = 10;
/// The longest, seconds (a day).
pub const MAX_EVERY_S: u32 = 86_400;

/// A schedule that cannot be.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("a watch looks every {MIN_EVERY_S} s to {MAX_EVERY_S} s, not every {0} s")]
pub struct BadSchedule(pub u32);

impl Schedule {
    /// Checked intervals.
    pub fn new(every_s: u32, night: Option<(u32, DailyHours)>) -> Result<Schedule, BadSchedule> {
        for s in std::iter::once(every_s).chain(night.map(|(s, _)| s)) {
            if !(MIN_EVERY_S..=MAX_EVERY_S).contains(&s) {
                return Err(BadSchedule(s));
            }
        }
        Ok(Schedule { every_s, night })
    }

    /// The interval in force at `now_ms`, milliseconds. `utc_offset_min`:
    /// local time minus UTC, minutes.
    pub fn interval_ms(&self, now_ms: i64, utc_offset_min: i32) -> i64 {
        let s = match self.night {
            Some((s, hours)) if hours.ends_after(now_ms, utc_offset_min).is_some() => s,
            _ => self.every_s,
        };
        i64::from(s) * 1000
    }
}

/// Why a person is a concern over time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Down {
    /// On the floor by evidence: a posture measured lying or down there.
    OnFloor,
    /// Their posture could not be told, frame after frame.
    Unknown,
}

/// The person followed across a viewpoint's frames.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Track {
    /// Why they are followed.
    pub down: Down,
    /// The first frame of this run, ms since the epoch.
    pub since_ms: i64,
    /// The latest frame, ms since the epoch.
    pub last_ms: i64,
    /// Frames of the run, unchanged ones included.
    pub frames: u32,
    /// Where they were in the last analysed frame, as shares of the
    /// image's width and height.
    pub at: Option<[f64; 2]>,
}

impl Track {
    /// How long the run has lasted, milliseconds.
    pub fn lasted_ms(&self) -> i64 {
        self.last_ms.saturating_sub(self.since_ms)
    }

    /// Whether it is critical: on the floor by evidence, or long enough
    /// over enough frames (`long_lie_ms`: the profile's `long_lie_s`).
    pub fn is_critical(&self, long_lie_ms: i64) -> bool {
        self.down == Down::OnFloor || (self.frames >= MIN_FRAMES && self.lasted_ms() >= long_lie_ms)
    }
}

/// What one frame showed of the person.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Sight {
    /// The frame did not change since the last analysed one.
    Unchanged,
    /// Nobody in view.
    Nobody,
    /// A person, with their posture and place (shares of the image).
    Person {
        /// As measured.
        posture: Posture,
        /// Their place in the image, if known.
        at: Option<[f64; 2]>,
    },
}

impl Sight {
    /// What an analysed scene shows of its person.
    pub fn of(scene: &SceneDescription) -> Sight {
        let Some(user) = &scene.user else {
            return Sight::Nobody;
        };
        let at = match (user.position_px, &scene.image) {
            (Some(p), Some(img)) if img.width_px > 0 && img.height_px > 0 => Some([
                p.x_px / f64::from(img.width_px),
                p.y_px / f64::from(img.height_px),
            ]),
            _ => None,
        };
        Sight::Person {
            posture: user.posture,
            at,
        }
    }
}

/// What a frame means for the person, in words the alert and the page use.
#[derive(Debug, Clone, PartialEq)]
pub enum Verdict {
    /// Nothing to follow.
    Clear,
    /// Followed, not yet a concern (posture unknown for less than the limit).
    Following(Track),
    /// A long lie or a person on the floor: critical.
    Critical(Track),
    /// The person was seen up again: the run ended, and so does its alert.
    Settled(String),
    /// A person followed before the run was critical is no longer in view:
    /// the following ends, and no alert is settled by what was not seen.
    Gone,
}

/// The next state of the person at a viewpoint after a frame at `at_ms`:
/// `track` is the run so far, `long_lie_ms` the profile's `long_lie_s`.
pub fn step(track: Option<Track>, sight: Sight, at_ms: i64, long_lie_ms: i64) -> Verdict {
    let judged = |t: Track| {
        if t.is_critical(long_lie_ms) {
            Verdict::Critical(t)
        } else {
            Verdict::Following(t)
        }
    };
    let start = |down, at| Track {
        down,
        since_ms: at_ms,
        last_ms: at_ms,
        frames: 1,
        at,
    };
    let moved = |from: Option<[f64; 2]>, to: Option<[f64; 2]>| match (from, to) {
        (Some(a), Some(b)) => {
            // Shares of width and height, measured on the unit square's diagonal.
            ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt() / 2f64.sqrt() > MOVED_SHARE
        }
        _ => false,
    };
    match (track, sight) {
        (None, Sight::Unchanged | Sight::Nobody) => Verdict::Clear,
        (Some(t), Sight::Unchanged) => judged(Track {
            last_ms: at_ms.max(t.last_ms),
            frames: t.frames.saturating_add(1),
            ..t
        }),
        // The detector misses many people lying on the floor: a person
        // seen down, or still for a long lie, is not taken as gone because
        // no one is seen.
        (Some(t), Sight::Nobody) if t.is_critical(long_lie_ms) => judged(Track {
            last_ms: at_ms.max(t.last_ms),
            frames: t.frames.saturating_add(1),
            ..t
        }),
        (Some(_), Sight::Nobody) => Verdict::Gone,
        (t, Sight::Person { posture, at }) => {
            let down = match posture {
                Posture::Lying | Posture::OnFloor => Down::OnFloor,
                // Upright on a seat or the floor is not known to be up.
                Posture::Unknown | Posture::Upright => Down::Unknown,
                Posture::Standing | Posture::Sitting | Posture::Resting => {
                    let how = match posture {
                        Posture::Standing => "standing",
                        Posture::Sitting => "sitting",
                        _ => "resting on a bed or sofa",
                    };
                    return match t {
                        Some(_) => Verdict::Settled(format!("seen up again ({how})")),
                        None => Verdict::Clear,
                    };
                }
            };
            match t {
                // Moving with their posture unknown: they are not lying still.
                Some(t) if down == Down::Unknown && t.down == Down::Unknown && moved(t.at, at) => {
                    judged(start(down, at))
                }
                // Still on the floor, or still unknown: the run goes on. Down
                // by evidence outranks unknown; the run keeps its start.
                Some(t) => judged(Track {
                    down: if down == Down::OnFloor || t.down == Down::OnFloor {
                        Down::OnFloor
                    } else {
                        Down::Unknown
                    },
                    last_ms: at_ms.max(t.last_ms),
                    frames: t.frames.saturating_add(1),
                    at: at.or(t.at),
                    ..t
                }),
                None => judged(start(down, at)),
            }
        }
    }
}

impl Verdict {
    /// The run being followed, if any.
    pub fn track(&self) -> Option<Track> {
        match self {
            Verdict::Following(t) | Verdict::Critical(t) => Some(*t),
            Verdict::Clear | Verdict::Settled(_) | Verdict::Gone => None,
        }
    }
}

/// `4 min 05 s`, `12 s`, `2 h 03 min`: how long, for people.
pub fn duration_words(ms: i64) -> String {
    let s = ms.max(0) / 1000;
    match s {
        0..60 => format!("{s} s"),
        60..3600 => format!("{} min {:02} s", s / 60, s % 60),
        _ => format!("{} h {:02} min", s / 3600, (s % 3600) / 60),
    }
}

/// What a critical run says in an alert: `on the floor for 4 min 05 s
/// (6 frames)`, `posture not seen for 5 min 00 s and not moving (3 frames)`.
pub fn track_words(t: &Track) -> String {
    let how = match t.down {
        Down::OnFloor => "on the floor",
        Down::Unknown => "posture not seen, not moving,",
    };
    let frames = if t.frames == 1 { "frame" } else { "frames" };
    format!(
        "{how} for {} ({} {frames})",
        duration_words(t.lasted_ms()),
        t.frames
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    const LONG: i64 = 300_000;

    fn person(posture: Posture, x: f64) -> Sight {
        Sight::Person {
            posture,
            at: Some([x, 0.5]),
        }
    }

    #[test]
    fn a_person_on_the_floor_is_critical_at_once_and_the_run_grows_with_unchanged_frames() {
        let v = step(None, person(Posture::Lying, 0.5), 1_000, LONG);
        let Verdict::Critical(t) = v else {
            panic!("{v:?}")
        };
        assert_eq!((t.down, t.frames, t.lasted_ms()), (Down::OnFloor, 1, 0));
        let v = step(Some(t), Sight::Unchanged, 61_000, LONG);
        let Verdict::Critical(t) = v else {
            panic!("{v:?}")
        };
        assert_eq!((t.frames, t.lasted_ms()), (2, 60_000));
        assert_eq!(track_words(&t), "on the floor for 1 min 00 s (2 frames)");
        // Crawling on the floor is still on the floor.
        let v = step(Some(t), person(Posture::OnFloor, 0.8), 90_000, LONG);
        assert!(matches!(v, Verdict::Critical(t) if t.frames == 3 && t.since_ms == 1_000));
    }

    #[test]
    fn an_unknown_posture_is_critical_only_after_enough_frames_over_the_long_lie() {
        let mut t = None;
        let mut last = Verdict::Clear;
        for (i, at) in [0, 100_000, 200_000, 300_000].into_iter().enumerate() {
            last = step(t, person(Posture::Unknown, 0.5), at, LONG);
            t = last.track();
            if i < 3 {
                assert!(matches!(last, Verdict::Following(_)), "{i}: {last:?}");
            }
        }
        assert!(matches!(last, Verdict::Critical(t) if t.down == Down::Unknown && t.frames == 4));
        // Two frames a long lie apart are not enough frames.
        let t = step(None, person(Posture::Unknown, 0.5), 0, LONG).track();
        assert!(matches!(
            step(t, person(Posture::Unknown, 0.5), 10 * LONG, LONG),
            Verdict::Following(_)
        ));
    }

    #[test]
    fn moving_or_getting_up_or_leaving_settles_it() {
        let t = step(None, person(Posture::Unknown, 0.2), 0, LONG).track();
        let t = step(t, person(Posture::Unknown, 0.2), 200_000, LONG).track();
        // Moved by a fifth of the width: the run starts again.
        let v = step(t, person(Posture::Unknown, 0.4), 400_000, LONG);
        assert!(matches!(v, Verdict::Following(t) if t.since_ms == 400_000 && t.frames == 1));
        let down = step(None, person(Posture::Lying, 0.5), 0, LONG).track();
        assert_eq!(
            step(down, person(Posture::Standing, 0.5), 5_000, LONG),
            Verdict::Settled("seen up again (standing)".into())
        );
        // Not seen is not gone for a person seen down (the detector
        // misses many lying people); a person of unknown posture who is
        // no longer seen has left.
        assert!(matches!(
            step(down, Sight::Nobody, 5_000, LONG),
            Verdict::Critical(_)
        ));
        let unknown = step(None, person(Posture::Unknown, 0.5), 0, LONG).track();
        assert_eq!(step(unknown, Sight::Nobody, 5_000, LONG), Verdict::Gone);
        // A long lie is not ended by a frame where no one is seen either.
        let mut long = None;
        for at in [0, 150_000, 300_000] {
            long = step(long, person(Posture::Unknown, 0.5), at, LONG).track();
        }
        assert!(matches!(
            step(long, Sight::Nobody, 310_000, LONG),
            Verdict::Critical(t) if t.down == Down::Unknown && t.frames == 4
        ));
        assert_eq!(
            step(None, person(Posture::Sitting, 0.5), 0, LONG),
            Verdict::Clear
        );
        assert_eq!(step(None, Sight::Unchanged, 0, LONG), Verdict::Clear);
    }

    #[test]
    fn a_frame_changes_by_a_spread_or_a_local_difference_not_by_noise() {
        let base = Signature::new(vec![100; Signature::LEN]).expect("size");
        let mut noisy = base.cells().to_vec();
        for (i, c) in noisy.iter_mut().enumerate() {
            *c = c.wrapping_add((i % 7) as u8);
        }
        let noisy = Signature::new(noisy).expect("size");
        assert!(!noisy.compare(&base).changed(), "{}", noisy.compare(&base));
        // A person: 12 cells far from the background in red alone.
        let mut person = base.cells().to_vec();
        for c in person[900..936].iter_mut().step_by(3) {
            *c = 160;
        }
        let person = Signature::new(person).expect("size");
        assert!(person.compare(&base).changed());
        // The light: every cell 10 levels brighter.
        let light = Signature::new(vec![110; Signature::LEN]).expect("size");
        assert!(light.compare(&base).changed());
        assert_eq!(Signature::new(vec![0; 10]), Err(BadSignature(10)));
    }

    #[test]
    fn the_night_has_its_own_interval() {
        let night = DailyHours::parse("22:00-07:00").expect("parses");
        let s = Schedule::new(300, Some((1800, night))).expect("valid");
        let day_ms = 12 * 3_600_000;
        let late_ms = 23 * 3_600_000;
        assert_eq!(s.interval_ms(day_ms, 0), 300_000);
        assert_eq!(s.interval_ms(late_ms, 0), 1_800_000);
        // 23:00 UTC is 21:00 two hours west: day there.
        assert_eq!(s.interval_ms(late_ms, -120), 300_000);
        assert_eq!(Schedule::new(5, None), Err(BadSchedule(5)));
        assert_eq!(duration_words(3_725_000), "1 h 02 min");
    }
}
