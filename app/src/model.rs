//! What the dashboard reads from the caregiver API: the wire types of
//! `mars-wire` (the very types the server serves), and how times are shown.

pub use mars_wire::{
    Account, AlertDetail, AlertLevel, AlertRecord, AlertState, AnalysisAlerts, AnalysisRecord,
    AnalysisSummary, AuditEntry, ChannelKind, ChannelSettings, ChannelsView, CommandStatus,
    Connection, ContactView, Invitation, MyContact, PlanStatus, PlanView, ProfileKind,
    ProfileVersion, Registered, RobotInfo, Role, RoomDetail, RoomHolds, RoomSummary, SessionEntry,
    SessionInfo, Status, Subject, person_profiles,
};

/// A time in ms since the epoch as `YYYY-MM-DD HH:MM:SS` UTC.
pub fn utc(ms: i64) -> String {
    let s = ms.div_euclid(1000);
    let (days, rem) = (s.div_euclid(86_400), s.rem_euclid(86_400));
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02} {:02}:{:02}:{:02}",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn times_are_utc_dates() {
        assert_eq!(utc(0), "1970-01-01 00:00:00");
        assert_eq!(utc(1_781_000_000_000), "2026-06-09 10:13:20");
        assert_eq!(utc(951_782_400_000), "2000-02-29 00:00:00");
    }
}
