//! What alerts whom, and when: pure functions of a report, an alert, the
//! contacts and the time, so every decision can be tested with a clock the
//! test controls and explained from its inputs.
//!
//! - An analysis raises one alert per place and hazard family for its High
//!   risks: critical for a person on the floor by evidence (the posture
//!   rules) and for fire or smoke, warning for every other High risk. A
//!   question MARS asks because it could not tell (an unsure person, an
//!   unchecked family) is no alert: it stays on the analysis page.
//! - The same analysis resolves the open alerts of its place whose family it
//!   checked and found clear, or that the caregiver reported absent.
//! - A warning or info alert goes once to every contact who wants its
//!   level; quiet hours hold it back to their end, and a cooldown per
//!   dedupe key drops a repeat. A critical alert is never held: it goes to
//!   the first contact at once, is sent again every `resend_every`, and
//!   after each `escalate_after` without an acknowledgement the next
//!   contact is added, until someone acknowledges it.

use mars_core::Report;
use mars_core::coverage::{CoverageStatus, family_of};
use mars_core::hazard::HazardFamily;
use mars_core::risk::{Level, RuleId};
use mars_storage::plans::{AnalysisAlerts, Sighting};
use mars_wire::{AlertEventKind, AlertLevel, AlertRecord};
use std::collections::BTreeMap;

/// The alerts of an analysis: what it saw that alerts someone, and what
/// it showed gone.
pub fn analysis_alerts(report: &Report) -> AnalysisAlerts {
    let Some(risks) = &report.risks else {
        // Risk assessment off: nothing was checked, so nothing is cleared.
        return AnalysisAlerts::default();
    };
    let mut seen: BTreeMap<String, Sighting> = BTreeMap::new();
    // A question (a person MARS could not judge) is no evidence: it stays
    // on the page, whatever its level.
    let question =
        |r: &&mars_core::risk::Risk| r.findings.iter().all(|f| f.rule == RuleId::UnsurePerson);
    for r in risks
        .risks
        .iter()
        .filter(|r| r.level == Level::High)
        .filter(|r| !question(r))
    {
        let family = family_of(&report.scene, r);
        let critical = match family {
            Some(HazardFamily::Fire) => true,
            Some(HazardFamily::People) => r
                .findings
                .iter()
                .any(|f| matches!(f.rule, RuleId::PersonLying | RuleId::PersonOnFloor)),
            _ => false,
        };
        let level = if critical {
            AlertLevel::Critical
        } else {
            AlertLevel::Warning
        };
        let concern = family.map_or("other", HazardFamily::slug).to_owned();
        let evidence = r
            .findings
            .first()
            .map(|f| format!(" ({:?}: {})", f.rule, f.text))
            .unwrap_or_default();
        let line = format!("High risk {}: {}{evidence}", r.id, r.description);
        seen.entry(concern.clone())
            .and_modify(|s| {
                if level.rank() > s.level.rank() {
                    s.level = level;
                }
                s.message.push_str("; ");
                s.message.push_str(&line);
            })
            .or_insert(Sighting {
                concern,
                level,
                message: line,
                family: family.map(|f| f.slug().to_owned()),
            });
    }
    let mut cleared = Vec::new();
    for c in &risks.coverage.families {
        let slug = c.family.slug();
        if seen.contains_key(slug) {
            continue;
        }
        let unresolved = risks
            .coverage
            .unresolved
            .iter()
            .any(|u| u.family == c.family);
        let why = match c.status {
            CoverageStatus::NothingFound if !unresolved => {
                format!("{} checked and nothing found", c.family)
            }
            CoverageStatus::Found if !unresolved => {
                format!("{}: nothing High left", c.family)
            }
            CoverageStatus::Answered if c.answer.as_ref().is_some_and(|(present, _)| !present) => {
                format!("{} reported absent by the caregiver", c.family)
            }
            _ => continue,
        };
        cleared.push((slug.to_owned(), why));
    }
    AnalysisAlerts {
        seen: seen.into_values().collect(),
        cleared,
    }
}

pub use mars_core::clock::{BadHours as BadQuietHours, DailyHours as QuietHours};

/// A person who is told, in the order they are asked.
#[derive(Debug, Clone, PartialEq)]
pub struct Contact {
    /// Their name (an account's user name, or any name).
    pub name: String,
    /// The channels that reach them.
    pub channels: Vec<String>,
    /// The lowest level they are told of.
    pub min_level: AlertLevel,
    /// When warnings and info wait.
    pub quiet: Option<QuietHours>,
    /// Whether a caregiver set it on the dashboard (else the config file).
    pub from_page: bool,
}

/// The times of the ladder, milliseconds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Ladder {
    /// An unacknowledged critical alert is sent again this often.
    pub resend_every_ms: i64,
    /// Without an acknowledgement for this long, the next contact is added.
    pub escalate_after_ms: i64,
    /// A warning or info of the same dedupe key is not sent to a contact
    /// again within this time.
    pub cooldown_ms: i64,
    /// Local time minus UTC, minutes (for quiet hours).
    pub utc_offset_min: i32,
}

impl Default for Ladder {
    fn default() -> Self {
        Ladder {
            resend_every_ms: 5 * 60_000,
            escalate_after_ms: 15 * 60_000,
            cooldown_ms: 30 * 60_000,
            utc_offset_min: 0,
        }
    }
}

/// One notification to send to one contact through one channel.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Planned {
    /// The contact.
    pub contact: String,
    /// The channel.
    pub channel: String,
    /// When, milliseconds since the epoch.
    pub due_ms: i64,
    /// Why it waits, if it does.
    pub held: Option<String>,
}

/// The contacts told of `level`, in their order.
fn eligible(contacts: &[Contact], level: AlertLevel) -> Vec<&Contact> {
    contacts
        .iter()
        .filter(|c| level.rank() >= c.min_level.rank())
        .collect()
}

fn each_channel(c: &Contact, due_ms: i64, held: Option<String>) -> Vec<Planned> {
    c.channels
        .iter()
        .map(|ch| Planned {
            contact: c.name.clone(),
            channel: ch.clone(),
            due_ms,
            held: held.clone(),
        })
        .collect()
}

/// The contacts' notifications of an alert that was raised or rose at
/// `now`. `last_sent(contact)`: when that contact was last sent one of the
/// alert's dedupe key. Dropped repeats are left out.
pub fn first_round(
    alert: &AlertRecord,
    contacts: &[Contact],
    ladder: &Ladder,
    now: i64,
    last_sent: impl Fn(&str) -> Option<i64>,
) -> Vec<Planned> {
    let who = eligible(contacts, alert.level);
    if alert.level == AlertLevel::Critical {
        return who
            .first()
            .map(|c| each_channel(c, now, None))
            .unwrap_or_default();
    }
    let mut out = Vec::new();
    for c in who {
        if last_sent(&c.name).is_some_and(|t| now - t < ladder.cooldown_ms) {
            continue;
        }
        match c
            .quiet
            .and_then(|q| q.ends_after(now, ladder.utc_offset_min))
        {
            Some(end) => out.extend(each_channel(
                c,
                end,
                Some(format!("{}'s quiet hours", c.name)),
            )),
            None => out.extend(each_channel(c, now, None)),
        }
    }
    out
}

/// A re-send round of an unacknowledged critical alert at `now`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Round {
    /// The notifications.
    pub planned: Vec<Planned>,
    /// Contacts told for the first time in this round.
    pub escalated_to: Vec<String>,
    /// When the next round is due.
    pub next_due_ms: i64,
}

/// How many eligible contacts an unacknowledged alert raised at `raised_ms`
/// reaches at `t`: one, one more per `escalate_after` passed, and one more
/// per rung `climbed` early.
fn reached(raised_ms: i64, t: i64, ladder: &Ladder, climbed: u32, eligible: usize) -> usize {
    let steps = (t - raised_ms).max(0) / ladder.escalate_after_ms.max(1);
    (1 + steps as usize + climbed as usize).min(eligible)
}

/// The round of an alert that just climbed a rung early (its person did
/// not answer): everyone reached now, the newly reached told first.
pub fn climb_round(alert: &AlertRecord, contacts: &[Contact], ladder: &Ladder, now: i64) -> Round {
    round_since(
        alert,
        contacts,
        ladder,
        now,
        (now, alert.climbed.saturating_sub(1)),
    )
}

/// The re-send round due at `now` for an open critical alert.
pub fn resend_round(alert: &AlertRecord, contacts: &[Contact], ladder: &Ladder, now: i64) -> Round {
    round_since(
        alert,
        contacts,
        ladder,
        now,
        (now - ladder.resend_every_ms, alert.climbed),
    )
}

/// The round at `now` to everyone the ladder reaches, the contacts it did
/// not reach at `before` (a time, the rungs climbed then) named as newly told.
fn round_since(
    alert: &AlertRecord,
    contacts: &[Contact],
    ladder: &Ladder,
    now: i64,
    before: (i64, u32),
) -> Round {
    let who = eligible(contacts, alert.level);
    let before = reached(alert.at_ms, before.0, ladder, before.1, who.len());
    let now_reached = reached(alert.at_ms, now, ladder, alert.climbed, who.len());
    Round {
        planned: who[..now_reached]
            .iter()
            .flat_map(|c| each_channel(c, now, None))
            .collect(),
        escalated_to: who[before.min(now_reached)..now_reached]
            .iter()
            .map(|c| c.name.clone())
            .collect(),
        next_due_ms: now + ladder.resend_every_ms,
    }
}

/// Why a notification of an event is sent, in the webhook's words.
pub fn reason(kind: AlertEventKind) -> &'static str {
    match kind {
        AlertEventKind::Raised => "raised",
        AlertEventKind::Rose => "rose",
        AlertEventKind::Acknowledged => "acknowledged",
        AlertEventKind::Resolved => "resolved",
        AlertEventKind::Escalated => "escalated",
        _ => "update",
    }
}

/// How long a failed delivery waits before its next try: `first_ms` (30 s
/// by default), doubling to at most an hour.
pub fn backoff_ms(attempts_so_far: i64, first_ms: i64) -> i64 {
    let n = attempts_so_far.clamp(0, 20) as u32;
    first_ms.max(1).saturating_mul(1_i64 << n).min(3_600_000)
}

#[cfg(test)]
mod tests {
    use super::*;
    use mars_wire::AlertState;

    const MIN: i64 = 60_000;

    fn alert(level: AlertLevel, at_ms: i64) -> AlertRecord {
        AlertRecord {
            id: 1,
            at_ms,
            level,
            state: AlertState::Open,
            key: "room:1/people".into(),
            subject: "analysis:1".into(),
            message: "High risk".into(),
            room_id: Some(1),
            family: Some("people".into()),
            times_seen: 1,
            last_seen_ms: at_ms,
            first_analysis_id: Some(1),
            last_analysis_id: Some(1),
            acknowledged: None,
            resolved: None,
            watched: None,
            climbed: 0,
        }
    }

    fn contacts() -> Vec<Contact> {
        ["anna", "ben", "cleo"]
            .iter()
            .map(|n| Contact {
                name: (*n).into(),
                channels: vec![format!("{n}-phone")],
                min_level: AlertLevel::Warning,
                quiet: None,
                from_page: false,
            })
            .collect()
    }

    fn report_of(objects: serde_json::Value, user: bool) -> Report {
        let mut scene = serde_json::json!({
            "room": {"type": "living_room", "source": "given"},
            "floor": {"extent_m": {"min_x": -2.0, "min_y": 0.0, "max_x": 3.5, "max_y": 5.0}},
            "objects": objects,
            "robot": {"position_m": [0.0, 0.5]}
        });
        if user {
            scene["user"] = serde_json::json!({"object": "person-1"});
        }
        let scene: mars_core::SceneDescription =
            mars_core::parse_json(&scene.to_string()).expect("scene");
        mars_core::analyze(
            &scene,
            &mars_core::UserProfile::default(),
            &mars_core::RobotProfile::default(),
            mars_core::Ablation::default(),
        )
    }

    fn person(posture: &str, confidence: f64) -> serde_json::Value {
        serde_json::json!({"id": "person-1", "category": "person", "label": "person", "confidence": confidence,
            "box_px": [200, 300, 520, 420],
            "footprint": {"centre_m": [1.0, 3.0], "width_m": 0.5, "depth_m": 1.7},
            "attributes": {"posture": posture}})
    }

    #[test]
    fn a_person_lying_on_the_floor_is_critical_with_its_rule_and_a_standing_one_clears_people() {
        let down = analysis_alerts(&report_of(serde_json::json!([person("lying", 0.93)]), true));
        let people = down
            .seen
            .iter()
            .find(|s| s.concern == "people")
            .expect("people");
        assert_eq!(people.level, AlertLevel::Critical);
        assert!(people.message.contains("PersonLying"), "{}", people.message);
        assert!(!down.cleared.iter().any(|(c, _)| c == "people"));
        let up = analysis_alerts(&report_of(
            serde_json::json!([person("standing", 0.93)]),
            true,
        ));
        assert!(
            !up.seen.iter().any(|s| s.concern == "people"),
            "{:?}",
            up.seen
        );
        let why = up
            .cleared
            .iter()
            .find(|(c, _)| c == "people")
            .map(|(_, w)| w.as_str())
            .expect("people cleared");
        assert!(why.starts_with("people and falls"), "{why}");
    }

    #[test]
    fn fire_is_critical_a_sharp_object_is_a_warning_and_risk_off_clears_nothing() {
        let r = report_of(
            serde_json::json!([
                person("standing", 0.93),
                {"id": "fire-1", "category": "fire", "label": "fire", "confidence": 0.9,
                 "footprint": {"centre_m": [1.5, 3.2], "width_m": 0.4, "depth_m": 0.4}},
                {"id": "knife-1", "category": "sharp", "label": "knife", "confidence": 0.9,
                 "footprint": {"centre_m": [1.2, 3.0], "width_m": 0.2, "depth_m": 0.05}, "elevation_m": 0.0}
            ]),
            true,
        );
        let a = analysis_alerts(&r);
        let level = |c: &str| a.seen.iter().find(|s| s.concern == c).map(|s| s.level);
        assert_eq!(level("fire"), Some(AlertLevel::Critical), "{:?}", a.seen);
        let high_sharp = r.risks.iter().flat_map(|x| &x.risks).any(|x| {
            x.level == Level::High
                && x.findings
                    .iter()
                    .any(|f| matches!(f.rule, RuleId::Sharp | RuleId::SharpNearUser))
        });
        assert_eq!(level("sharp"), high_sharp.then_some(AlertLevel::Warning));
        assert!(!a.cleared.iter().any(|(c, _)| c == "fire"));
        let mut off = r.clone();
        off.risks = None;
        assert_eq!(
            analysis_alerts(&off),
            AnalysisAlerts::default(),
            "nothing checked, nothing cleared"
        );
    }

    #[test]
    fn quiet_hours_over_midnight_end_at_their_end_in_local_time() {
        let q = QuietHours::parse("22:00-07:00").expect("parses");
        // 23:30 UTC with UTC+1: 00:30 local, 6 h 30 min before 07:00.
        let t = 23 * 60 * MIN + 30 * MIN;
        assert_eq!(q.ends_after(t, 60), Some(t + 390 * MIN));
        // 12:00 UTC: outside.
        assert_eq!(q.ends_after(12 * 60 * MIN, 60), None);
        // 21:59 local is outside, 22:00 inside.
        assert_eq!(q.ends_after(21 * 60 * MIN + 59 * MIN, 0), None);
        assert_eq!(q.ends_after(22 * 60 * MIN, 0), Some((24 + 7) * 60 * MIN));
        for bad in ["22-07", "25:00-07:00", "07:00-07:00", "", "7:00"] {
            assert!(QuietHours::parse(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn a_warning_waits_for_quiet_hours_and_a_critical_alert_does_not() {
        let mut cs = contacts();
        cs[0].quiet = Some(QuietHours::parse("00:00-06:00").expect("parses"));
        let ladder = Ladder::default();
        let three_am = 3 * 60 * MIN;
        let w = first_round(
            &alert(AlertLevel::Warning, three_am),
            &cs,
            &ladder,
            three_am,
            |_| None,
        );
        let anna = w.iter().find(|p| p.contact == "anna").expect("anna");
        assert_eq!(anna.due_ms, 6 * 60 * MIN, "held to 06:00");
        assert!(anna.held.is_some());
        assert!(w.iter().any(|p| p.contact == "ben" && p.due_ms == three_am));
        let c = first_round(
            &alert(AlertLevel::Critical, three_am),
            &cs,
            &ladder,
            three_am,
            |_| None,
        );
        assert_eq!(c.len(), 1, "the first contact only");
        assert_eq!((c[0].contact.as_str(), c[0].due_ms), ("anna", three_am));
        assert!(c[0].held.is_none());
    }

    #[test]
    fn info_reaches_only_contacts_who_want_it_and_a_repeat_within_the_cooldown_is_dropped() {
        let mut cs = contacts();
        cs[1].min_level = AlertLevel::Info;
        let ladder = Ladder::default();
        let i = first_round(&alert(AlertLevel::Info, 0), &cs, &ladder, 0, |_| None);
        assert_eq!(
            i.iter().map(|p| p.contact.as_str()).collect::<Vec<_>>(),
            ["ben"]
        );
        let t = 100 * MIN;
        let recent = |c: &str| (c == "anna").then_some(t - 10 * MIN);
        let w = first_round(&alert(AlertLevel::Warning, t), &cs, &ladder, t, recent);
        assert!(
            !w.iter().any(|p| p.contact == "anna"),
            "anna was told 10 min ago"
        );
        assert_eq!(w.len(), 2);
    }

    #[test]
    fn an_unacknowledged_critical_alert_is_resent_and_escalates_on_time() {
        let cs = contacts();
        let ladder = Ladder::default(); // every 5 min; next contact each 15 min
        let a = alert(AlertLevel::Critical, 0);
        let at = |m: i64| resend_round(&a, &cs, &ladder, m * MIN);
        let r5 = at(5);
        assert_eq!(r5.planned.len(), 1);
        assert!(r5.escalated_to.is_empty());
        assert_eq!(r5.next_due_ms, 10 * MIN);
        assert!(at(10).escalated_to.is_empty());
        let r15 = at(15);
        assert_eq!(
            r15.escalated_to,
            ["ben"],
            "15 min unanswered: the second contact"
        );
        assert_eq!(
            r15.planned
                .iter()
                .map(|p| p.contact.as_str())
                .collect::<Vec<_>>(),
            ["anna", "ben"]
        );
        assert!(at(20).escalated_to.is_empty());
        assert_eq!(at(30).escalated_to, ["cleo"]);
        assert_eq!(at(60).planned.len(), 3, "never more than the contacts");
        assert!(at(60).escalated_to.is_empty());
    }

    #[test]
    fn backoff_doubles_to_an_hour() {
        assert_eq!(backoff_ms(0, 30_000), 30_000);
        assert_eq!(backoff_ms(1, 30_000), 60_000);
        assert_eq!(backoff_ms(3, 30_000), 240_000);
        assert_eq!(backoff_ms(20, 30_000), 3_600_000);
        assert_eq!(backoff_ms(2, 1_000), 4_000);
    }
}
