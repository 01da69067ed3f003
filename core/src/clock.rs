//! Hours of the day in local time, for what changes with the clock: when
//! warnings wait (quiet hours), how often a room is looked at (a watch's
//! night).

/// Hours of every day in local time (quiet hours, a watch's night): `start` to `end`, minutes after midnight
/// (`end` before `start` runs over midnight).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DailyHours {
    /// Minutes after local midnight.
    pub start_min: u32,
    /// Minutes after local midnight.
    pub end_min: u32,
}

/// Hours that cannot be read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("hours {0:?} are not HH:MM-HH:MM (for example 22:00-07:00)")]
pub struct BadHours(pub String);

impl DailyHours {
    /// `22:00-07:00`.
    pub fn parse(s: &str) -> Result<DailyHours, BadHours> {
        let bad = || BadHours(s.to_owned());
        let clock = |t: &str| -> Option<u32> {
            let (h, m) = t.trim().split_once(':')?;
            let (h, m): (u32, u32) = (h.parse().ok()?, m.parse().ok()?);
            (h < 24 && m < 60 && !t.trim().starts_with('+')).then_some(h * 60 + m)
        };
        let (a, b) = s.split_once('-').ok_or_else(bad)?;
        let (start_min, end_min) = (clock(a).ok_or_else(bad)?, clock(b).ok_or_else(bad)?);
        if start_min == end_min {
            return Err(bad());
        }
        Ok(DailyHours { start_min, end_min })
    }

    /// When the hours that hold `now` end, or `None` outside them.
    /// `utc_offset_min`: local time minus UTC, minutes.
    pub fn ends_after(&self, now_ms: i64, utc_offset_min: i32) -> Option<i64> {
        const DAY: i64 = 24 * 60;
        let local_min = (now_ms.div_euclid(60_000) + i64::from(utc_offset_min)).rem_euclid(DAY);
        let (s, e) = (i64::from(self.start_min), i64::from(self.end_min));
        let inside = if s < e {
            (s..e).contains(&local_min)
        } else {
            local_min >= s || local_min < e
        };
        if !inside {
            return None;
        }
        let wait_min = (e - local_min).rem_euclid(DAY);
        // From the start of this minute.
        Some(now_ms - now_ms.rem_euclid(60_000) + wait_min * 60_000)
    }
}

impl std::fmt::Display for DailyHours {
    /// `22:00-07:00`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{:02}:{:02}-{:02}:{:02}",
            self.start_min / 60,
            self.start_min % 60,
            self.end_min / 60,
            self.end_min % 60
        )
    }
}
