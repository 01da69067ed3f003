//! Alerts as rows: one open alert per dedupe key, moved from raised to
//! acknowledged to resolved, each step a line of its timeline and of the
//! audit log; and the durable outbox of their notifications (what is due,
//! its tries and results). What to raise, whom to tell and when is the
//! alerting service's; this module stores what it decides, each decision
//! in one transaction with the change that caused it.

use super::{StoreError, audit, now_ms, stored};
use mars_wire::{Actor, Subject};

pub use mars_wire::{
    Acknowledged, AlertDetail, AlertEvent, AlertEventKind, AlertLevel, AlertQuery, AlertRecord,
    AlertState, ChannelKind, Delivery, DeliveryStatus, Resolution,
};

aggregate! {
    /// The store's alerts, their events and notifications.
    Alerts, alerts
}

type Tx<'c> = sqlx::Transaction<'c, sqlx::Any>;

/// Something seen that an alert is about.
#[derive(Debug, Clone, PartialEq)]
pub struct Raise {
    /// The place, hazard and person: one open alert per key.
    pub key: String,
    /// How urgent it is now.
    pub level: AlertLevel,
    /// What it concerns: `analysis:3`, `robot:2`.
    pub subject: String,
    /// What was seen, in words, with the rule and numbers.
    pub message: String,
    /// The room, if any.
    pub room_id: Option<i64>,
    /// The hazard family, if any.
    pub family: Option<String>,
    /// The analysis that saw it, if any.
    pub analysis_id: Option<i64>,
}

impl Raise {
    /// An alert about an event that is not a hazard of a place (a robot, a
    /// command, a plan): keyed by its subject and `concern`.
    pub fn event(level: AlertLevel, subject: String, concern: &str, message: String) -> Raise {
        Raise {
            key: format!("{subject}/{concern}"),
            level,
            subject,
            message,
            room_id: None,
            family: None,
            analysis_id: None,
        }
    }
}

/// What [`Alerts::resolve_answered`] did.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Answered {
    /// Alerts resolved by their plan done.
    pub resolved: Vec<i64>,
    /// Alerts waiting for a new frame of their room, with the room.
    pub verifying: Vec<(i64, i64)>,
}

/// What [`raise`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Raised {
    /// A new alert.
    New(i64),
    /// The open alert of the key, at a higher level than before.
    Rose(i64),
    /// The open alert of the key, seen again at no higher level.
    Seen(i64),
}

impl Raised {
    /// The alert's id.
    pub fn id(self) -> i64 {
        match self {
            Raised::New(id) | Raised::Rose(id) | Raised::Seen(id) => id,
        }
    }
}

const COLUMNS: &str = "id, at_ms, level, state, dedupe_key, subject, message, room_id, family, times_seen, last_seen_ms, first_analysis_id, last_analysis_id, acked_by, acked_ms, ack_note, resolved_by, resolved_ms, resolved_reason, resolved_analysis_id, watched, climbed";

#[derive(sqlx::FromRow)]
struct AlertRow {
    id: i64,
    at_ms: i64,
    level: String,
    state: String,
    dedupe_key: String,
    subject: String,
    message: String,
    room_id: Option<i64>,
    family: Option<String>,
    times_seen: i64,
    last_seen_ms: i64,
    first_analysis_id: Option<i64>,
    last_analysis_id: Option<i64>,
    acked_by: Option<String>,
    acked_ms: Option<i64>,
    ack_note: String,
    resolved_by: Option<String>,
    resolved_ms: Option<i64>,
    resolved_reason: String,
    resolved_analysis_id: Option<i64>,
    watched: Option<String>,
    climbed: i64,
}

impl TryFrom<AlertRow> for AlertRecord {
    type Error = StoreError;
    fn try_from(r: AlertRow) -> Result<Self, StoreError> {
        Ok(AlertRecord {
            id: r.id,
            at_ms: r.at_ms,
            level: stored("alert level", &r.level, AlertLevel::from_name)?,
            state: stored("alert state", &r.state, AlertState::from_name)?,
            key: r.dedupe_key,
            subject: r.subject.into(),
            message: r.message,
            room_id: r.room_id,
            family: r.family,
            times_seen: r.times_seen,
            last_seen_ms: r.last_seen_ms,
            first_analysis_id: r.first_analysis_id,
            last_analysis_id: r.last_analysis_id,
            acknowledged: match (r.acked_by, r.acked_ms) {
                (Some(by), Some(at_ms)) => Some(Acknowledged {
                    by,
                    at_ms,
                    note: r.ack_note,
                }),
                _ => None,
            },
            resolved: match (r.resolved_by, r.resolved_ms) {
                (Some(by), Some(at_ms)) => Some(Resolution {
                    by,
                    at_ms,
                    reason: r.resolved_reason,
                    analysis_id: r.resolved_analysis_id,
                }),
                _ => None,
            },
            watched: r.watched,
            climbed: u32::try_from(r.climbed).unwrap_or(0),
        })
    }
}

/// One line of an alert's timeline. `notify`: channels hear of it (the
/// dispatcher fans it out to them), in the same transaction as the change.
pub(crate) async fn event(
    tx: &mut Tx<'_>,
    alert: i64,
    kind: AlertEventKind,
    actor: &Actor,
    detail: &str,
    notify: bool,
) -> Result<(), StoreError> {
    sqlx::query(
        "INSERT INTO alert_events (alert_id, at_ms, kind, actor, detail, dispatched) VALUES ($1, $2, $3, $4, $5, $6)",
    )
    .bind(alert)
    .bind(now_ms())
    .bind(kind.as_str())
    .bind(actor.to_string())
    .bind(detail)
    .bind(i32::from(!notify))
    .execute(&mut **tx)
    .await?;
    Ok(())
}

async fn open_of(tx: &mut Tx<'_>, key: &str) -> Result<Option<(i64, String)>, StoreError> {
    Ok(
        sqlx::query_as(
            "SELECT id, level FROM alerts WHERE dedupe_key = $1 AND state <> 'resolved'",
        )
        .bind(key)
        .fetch_optional(&mut **tx)
        .await?,
    )
}

/// Raises `r`, or updates the open alert of its key: times seen, last seen,
/// the latest analysis, and the level and message when the level rose. A
/// new alert and a risen level are notified; the same level again is not.
/// A risen alert is open again even if someone had taken it on (their
/// acknowledgement stays on its timeline): it is a new situation.
pub async fn raise(tx: &mut Tx<'_>, r: &Raise) -> Result<Raised, StoreError> {
    let now = now_ms();
    // Twice at most: another instance may open the key's alert between the
    // look-up and the insert (the unique index refuses the second).
    for _ in 0..2 {
        if let Some((id, level)) = open_of(tx, &r.key).await? {
            let was = stored("alert level", &level, AlertLevel::from_name)?;
            let rose = r.level.rank() > was.rank();
            sqlx::query(
                "UPDATE alerts SET times_seen = times_seen + 1, last_seen_ms = $1,
                   last_analysis_id = COALESCE($2, last_analysis_id),
                   level = CASE WHEN $3 THEN $4 ELSE level END,
                   message = CASE WHEN $3 THEN $5 ELSE message END,
                   subject = CASE WHEN $3 THEN $6 ELSE subject END,
                   state = CASE WHEN $3 THEN 'open' ELSE state END,
                   acked_by = CASE WHEN $3 THEN NULL ELSE acked_by END,
                   acked_ms = CASE WHEN $3 THEN NULL ELSE acked_ms END,
                   ack_note = CASE WHEN $3 THEN '' ELSE ack_note END
                 WHERE id = $7",
            )
            .bind(now)
            .bind(r.analysis_id)
            .bind(rose)
            .bind(r.level.as_str())
            .bind(&r.message)
            .bind(&r.subject)
            .bind(id)
            .execute(&mut **tx)
            .await?;
            if rose {
                let detail = format!("{was} -> {}: {}", r.level, r.message);
                event(tx, id, AlertEventKind::Rose, &Actor::Mars, &detail, true).await?;
                audit(
                    &mut **tx,
                    &Actor::Mars,
                    "alert_rose",
                    &Subject::Alert(id),
                    &detail,
                )
                .await?;
                return Ok(Raised::Rose(id));
            }
            return Ok(Raised::Seen(id));
        }
        let row: Option<(i64,)> = sqlx::query_as(
            "INSERT INTO alerts (at_ms, level, subject, message, read, state, dedupe_key, room_id, family, times_seen, last_seen_ms, first_analysis_id, last_analysis_id)
             VALUES ($1, $2, $3, $4, 0, 'open', $5, $6, $7, 1, $1, $8, $8)
             ON CONFLICT DO NOTHING RETURNING id",
        )
        .bind(now)
        .bind(r.level.as_str())
        .bind(&r.subject)
        .bind(&r.message)
        .bind(&r.key)
        .bind(r.room_id)
        .bind(&r.family)
        .bind(r.analysis_id)
        .fetch_optional(&mut **tx)
        .await?;
        if let Some((id,)) = row {
            event(
                tx,
                id,
                AlertEventKind::Raised,
                &Actor::Mars,
                &r.message,
                true,
            )
            .await?;
            audit(
                &mut **tx,
                &Actor::Mars,
                "alert_raised",
                &Subject::Alert(id),
                &format!("{} {}: {}", r.level, r.key, r.message),
            )
            .await?;
            return Ok(Raised::New(id));
        }
    }
    Err(StoreError::Corrupt {
        what: "alert",
        reason: format!("the open alert of {} could be neither read nor made", r.key),
    })
}

/// Resolves the open (or acknowledged) alert of `key`, if there is one:
/// its evidence is `reason` (and the analysis that showed it, if any).
pub async fn resolve_key(
    tx: &mut Tx<'_>,
    key: &str,
    by: &Actor,
    reason: &str,
    analysis_id: Option<i64>,
) -> Result<Option<i64>, StoreError> {
    let Some((id, _)) = open_of(tx, key).await? else {
        return Ok(None);
    };
    resolve_id(tx, id, by, reason, analysis_id).await?;
    Ok(Some(id))
}

async fn resolve_id(
    tx: &mut Tx<'_>,
    id: i64,
    by: &Actor,
    reason: &str,
    analysis_id: Option<i64>,
) -> Result<(), StoreError> {
    sqlx::query(
        "UPDATE alerts SET state = 'resolved', resolved_by = $1, resolved_ms = $2, resolved_reason = $3,
           resolved_analysis_id = $4, resend_due_ms = NULL WHERE id = $5",
    )
    .bind(by.to_string())
    .bind(now_ms())
    .bind(reason)
    .bind(analysis_id)
    .bind(id)
    .execute(&mut **tx)
    .await?;
    event(tx, id, AlertEventKind::Resolved, by, reason, true).await?;
    audit(&mut **tx, by, "alert_resolved", &Subject::Alert(id), reason).await?;
    Ok(())
}

/// Why an alert could not be moved.
#[derive(Debug, thiserror::Error)]
pub enum AlertError {
    /// No such alert.
    #[error("alert {0} not found")]
    NotFound(i64),
    /// It has ended already.
    #[error("alert {id} was resolved by {by}: {reason}")]
    Resolved {
        /// The alert.
        id: i64,
        /// Who ended it.
        by: String,
        /// Why.
        reason: String,
    },
    /// The link is unknown, used or expired.
    #[error("this link is {0}")]
    Link(&'static str),
    /// Storage failed.
    #[error(transparent)]
    Store(#[from] StoreError),
}

impl From<sqlx::Error> for AlertError {
    fn from(e: sqlx::Error) -> Self {
        AlertError::Store(e.into())
    }
}

/// A notification to put in the outbox.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NewNotification {
    /// The channel's name.
    pub channel: String,
    /// How it travels.
    pub kind: ChannelKind,
    /// The contact it is for ("" for a channel that gets every alert).
    pub contact: String,
    /// Why it is sent: raised, rose, resent, escalated, acknowledged, resolved.
    pub reason: String,
    /// The same for every try.
    pub idempotency_key: String,
    /// The first try, milliseconds since the epoch (later than now when held).
    pub due_ms: i64,
    /// Why it waits, when it is held: recorded on the timeline.
    pub held: Option<String>,
}

/// An event channels are still to hear of, with its alert as it is now.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PendingEvent {
    /// The event.
    pub id: i64,
    /// Its kind.
    pub kind: AlertEventKind,
    /// When.
    pub at_ms: i64,
    /// The alert.
    pub alert: AlertRecord,
}

/// A notification due to be tried.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Outgoing {
    /// Id.
    pub id: i64,
    /// The channel's name.
    pub channel: String,
    /// The contact.
    pub contact: String,
    /// Why it is sent.
    pub reason: String,
    /// Its idempotency key.
    pub idempotency_key: String,
    /// Tries before this one.
    pub attempts: i64,
    /// When it was put in the outbox.
    pub created_ms: i64,
    /// The alert as it is now.
    pub alert: AlertRecord,
}

/// What became of one try.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum TryResult {
    /// Delivered.
    Delivered,
    /// Failed; tried again at `retry_ms`, or given up when `None`.
    Failed {
        /// The next try, milliseconds since the epoch.
        retry_ms: Option<i64>,
    },
    /// Not sent: no longer needed (the alert ended while it was held).
    Dropped,
}

/// An alert whose re-send to its contacts is due.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ResendDue {
    /// The alert.
    pub alert: AlertRecord,
    /// Rounds sent so far (the first notification is round 1).
    pub rounds: i64,
}

#[derive(sqlx::FromRow)]
struct DueRow {
    id: i64,
    channel: String,
    contact: String,
    reason: String,
    idem_key: String,
    attempts: i64,
    created_ms: i64,
    alert_id: i64,
    due_ms: i64,
}

#[derive(sqlx::FromRow)]
struct DeliveryRow {
    id: i64,
    channel: String,
    kind: String,
    contact: String,
    idem_key: String,
    status: String,
    attempts: i64,
    host: String,
    bytes: i64,
    last_result: String,
    delivered_ms: Option<i64>,
}

fn delivery(r: DeliveryRow) -> Result<Delivery, StoreError> {
    Ok(Delivery {
        id: r.id,
        channel: r.channel,
        kind: stored("channel kind", &r.kind, ChannelKind::from_name)?,
        contact: r.contact,
        idempotency_key: r.idem_key,
        status: stored("delivery status", &r.status, DeliveryStatus::from_name)?,
        attempts: r.attempts,
        host: r.host,
        bytes: r.bytes,
        last_result: r.last_result,
        delivered_ms: r.delivered_ms,
    })
}

impl Alerts<'_> {
    /// Alerts, newest first (at most 500), filtered by state and room.
    #[tracing::instrument(name = "storage.alert_list", level = "debug", skip_all)]
    pub async fn alert_list(self, q: &AlertQuery) -> Result<Vec<AlertRecord>, StoreError> {
        let rows: Vec<AlertRow> = sqlx::query_as(&format!(
            "SELECT {COLUMNS} FROM alerts
             WHERE ($1 IS NULL OR state = $1) AND ($2 = 0 OR state <> 'resolved') AND ($3 IS NULL OR room_id = $3)
             ORDER BY id DESC LIMIT 500"
        ))
        .bind(q.state.map(AlertState::as_str))
        .bind(i32::from(q.active))
        .bind(q.room)
        .fetch_all(self.pool())
        .await?;
        rows.into_iter().map(AlertRecord::try_from).collect()
    }

    /// Every alert not yet resolved, oldest first.
    pub async fn active_alerts(self) -> Result<Vec<AlertRecord>, StoreError> {
        let mut v = self
            .alert_list(&AlertQuery {
                active: true,
                ..AlertQuery::default()
            })
            .await?;
        v.reverse();
        Ok(v)
    }

    /// One alert.
    pub async fn alert(self, id: i64) -> Result<Option<AlertRecord>, StoreError> {
        let row: Option<AlertRow> =
            sqlx::query_as(&format!("SELECT {COLUMNS} FROM alerts WHERE id = $1"))
                .bind(id)
                .fetch_optional(self.pool())
                .await?;
        row.map(AlertRecord::try_from).transpose()
    }

    /// An alert with its timeline and notifications.
    #[tracing::instrument(name = "storage.alert_detail", level = "debug", skip_all, fields(id = %id))]
    pub async fn alert_detail(self, id: i64) -> Result<Option<AlertDetail>, StoreError> {
        let Some(alert) = self.alert(id).await? else {
            return Ok(None);
        };
        let events: Vec<(i64, String, String, String)> = sqlx::query_as(
            "SELECT at_ms, kind, actor, detail FROM alert_events WHERE alert_id = $1 ORDER BY id",
        )
        .bind(id)
        .fetch_all(self.pool())
        .await?;
        let events = events
            .into_iter()
            .map(|(at_ms, kind, actor, detail)| {
                Ok(AlertEvent {
                    at_ms,
                    kind: stored("alert event", &kind, AlertEventKind::from_name)?,
                    actor,
                    detail,
                })
            })
            .collect::<Result<_, StoreError>>()?;
        let rows: Vec<DeliveryRow> = sqlx::query_as(
            "SELECT id, channel, kind, contact, idem_key, status, attempts, host, bytes, last_result, delivered_ms
             FROM notifications WHERE alert_id = $1 ORDER BY id",
        )
        .bind(id)
        .fetch_all(self.pool())
        .await?;
        let deliveries = rows
            .into_iter()
            .map(delivery)
            .collect::<Result<_, StoreError>>()?;
        Ok(Some(AlertDetail {
            alert,
            events,
            deliveries,
        }))
    }

    /// Raises an alert outside any other change (a channel that keeps failing).
    pub async fn raise_alert(self, r: &Raise) -> Result<Raised, StoreError> {
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        let raised = raise(&mut tx, r).await?;
        tx.commit().await?;
        Ok(raised)
    }

    /// Resolves the open alert of `key` by evidence, if there is one: `by`
    /// saw it (`mars`, `watch:3`), `reason` says what, `analysis_id` the
    /// frame that showed it.
    pub async fn resolve_alert_key(
        self,
        key: &str,
        by: &Actor,
        reason: &str,
        analysis_id: Option<i64>,
    ) -> Result<Option<i64>, StoreError> {
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        let id = resolve_key(&mut tx, key, by, reason, analysis_id).await?;
        tx.commit().await?;
        Ok(id)
    }

    /// Someone takes the alert on. Acknowledging an acknowledged alert
    /// keeps the first acknowledgement and changes nothing.
    #[tracing::instrument(name = "storage.acknowledge_alert", level = "debug", skip_all, fields(id = %id))]
    pub async fn acknowledge_alert(
        self,
        id: i64,
        by: &Actor,
        note: &str,
    ) -> Result<AlertRecord, AlertError> {
        {
            let _turn = self.write_turn().await;
            let mut tx = self.begin().await?;
            acknowledge(&mut tx, id, by, note).await?;
            tx.commit().await?;
        }
        self.alert(id).await?.ok_or(AlertError::NotFound(id))
    }

    /// A person ends the alert, with their reason.
    #[tracing::instrument(name = "storage.resolve_alert", level = "debug", skip_all, fields(id = %id))]
    pub async fn resolve_alert(
        self,
        id: i64,
        by: &Actor,
        reason: &str,
    ) -> Result<AlertRecord, AlertError> {
        {
            let _turn = self.write_turn().await;
            let mut tx = self.begin().await?;
            let row: Option<(String, Option<String>, String)> = sqlx::query_as(
                "SELECT state, resolved_by, resolved_reason FROM alerts WHERE id = $1",
            )
            .bind(id)
            .fetch_optional(&mut *tx)
            .await?;
            match row {
                None => return Err(AlertError::NotFound(id)),
                Some((state, by_, reason_)) if state == AlertState::Resolved.as_str() => {
                    return Err(AlertError::Resolved {
                        id,
                        by: by_.unwrap_or_default(),
                        reason: reason_,
                    });
                }
                Some(_) => {}
            }
            resolve_id(&mut tx, id, by, &format!("by hand: {reason}"), None).await?;
            tx.commit().await?;
        }
        self.alert(id).await?.ok_or(AlertError::NotFound(id))
    }

    /// Alerts whose answering plan is done: resolved with the plan as
    /// evidence, unless a watch looks at their room. Those wait for a frame
    /// that shows the hazard gone (marked, once per plan, with an event).
    pub async fn resolve_answered(self) -> Result<Answered, StoreError> {
        let due: Vec<(i64, String, Option<i64>, i64)> = sqlx::query_as(
            "SELECT a.id, p.id, a.room_id,
                    CASE WHEN EXISTS (SELECT 1 FROM watches w WHERE w.room_id = a.room_id AND w.removed_ms IS NULL)
                         THEN 1 ELSE 0 END
             FROM alerts a JOIN plans p ON p.analysis_id = a.last_analysis_id
             WHERE a.state <> 'resolved' AND p.status = 'done'
               AND (a.verify_plan IS NULL OR a.verify_plan <> p.id)",
        )
        .fetch_all(self.pool())
        .await?;
        let mut out = Answered::default();
        if due.is_empty() {
            return Ok(out);
        }
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        for (id, plan, room, watched) in due {
            let still: Option<(i64,)> =
                sqlx::query_as("SELECT id FROM alerts WHERE id = $1 AND state <> 'resolved'")
                    .bind(id)
                    .fetch_optional(&mut *tx)
                    .await?;
            if still.is_none() {
                continue;
            }
            match room.filter(|_| watched != 0) {
                Some(room) => {
                    sqlx::query(
                        "UPDATE alerts SET verify_plan = $1, verify_state = 'waiting' WHERE id = $2",
                    )
                    .bind(&plan)
                    .bind(id)
                    .execute(&mut *tx)
                    .await?;
                    let detail = format!(
                        "the plan that answered it ({plan}) is done: it resolves when a new frame of the room shows it gone"
                    );
                    event(
                        &mut tx,
                        id,
                        AlertEventKind::Checked,
                        &Actor::Mars,
                        &detail,
                        false,
                    )
                    .await?;
                    out.verifying.push((id, room));
                }
                None => {
                    resolve_id(
                        &mut tx,
                        id,
                        &Actor::Mars,
                        &format!("the plan that answered it ({plan}) is done (no watch looks at its room to see it)"),
                        None,
                    )
                    .await?;
                    out.resolved.push(id);
                }
            }
        }
        tx.commit().await?;
        Ok(out)
    }

    /// The alerts of `room` waiting for a frame after their plan was done:
    /// id, dedupe key, the plan.
    pub async fn awaiting_frame(self, room: i64) -> Result<Vec<(i64, String, String)>, StoreError> {
        Ok(sqlx::query_as(
            "SELECT id, dedupe_key, verify_plan FROM alerts
             WHERE room_id = $1 AND state <> 'resolved' AND verify_state = 'waiting' AND verify_plan IS NOT NULL",
        )
        .bind(room)
        .fetch_all(self.pool())
        .await?)
    }

    /// A line of `alert`'s timeline, audited: what was looked at or heard,
    /// by whom. `still`: the frame after its plan still shows the hazard (it
    /// stays open and no longer waits).
    pub async fn alert_checked(
        self,
        alert: i64,
        by: &Actor,
        detail: &str,
        still: bool,
    ) -> Result<(), StoreError> {
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        if still {
            sqlx::query("UPDATE alerts SET verify_state = 'still' WHERE id = $1")
                .bind(alert)
                .execute(&mut *tx)
                .await?;
        }
        event(&mut tx, alert, AlertEventKind::Checked, by, detail, false).await?;
        audit(
            &mut *tx,
            by,
            "alert_checked",
            &Subject::Alert(alert),
            detail,
        )
        .await?;
        tx.commit().await?;
        Ok(())
    }

    /// Climbs one rung of the ladder early (the next contact is told now)
    /// on an open alert, with why on its timeline; the alert as it is now.
    pub async fn climb(
        self,
        alert: i64,
        by: &Actor,
        why: &str,
    ) -> Result<Option<AlertRecord>, StoreError> {
        {
            let _turn = self.write_turn().await;
            let mut tx = self.begin().await?;
            let n = sqlx::query(
                "UPDATE alerts SET climbed = climbed + 1 WHERE id = $1 AND state = 'open'",
            )
            .bind(alert)
            .execute(&mut *tx)
            .await?
            .rows_affected();
            if n == 0 {
                return Ok(None);
            }
            event(&mut tx, alert, AlertEventKind::Checked, by, why, false).await?;
            audit(&mut *tx, by, "alert_climbed", &Subject::Alert(alert), why).await?;
            tx.commit().await?;
        }
        self.alert(alert).await
    }

    /// Timeline events channels have not heard of yet, oldest first.
    pub async fn undispatched_events(self, limit: i64) -> Result<Vec<PendingEvent>, StoreError> {
        let rows: Vec<(i64, i64, String, i64)> = sqlx::query_as(
            "SELECT id, alert_id, kind, at_ms FROM alert_events WHERE dispatched = 0 ORDER BY id LIMIT $1",
        )
        .bind(limit)
        .fetch_all(self.pool())
        .await?;
        let mut out = Vec::with_capacity(rows.len());
        for (id, alert, kind, at_ms) in rows {
            let Some(alert) = self.alert(alert).await? else {
                continue;
            };
            out.push(PendingEvent {
                id,
                kind: stored("alert event", &kind, AlertEventKind::from_name)?,
                at_ms,
                alert,
            });
        }
        Ok(out)
    }

    /// Puts the event's notifications in the outbox and marks it heard, in
    /// one transaction; a critical alert that was raised or rose gets its
    /// first re-send due at `resend_due_ms`. False when another instance
    /// took the event first.
    pub async fn fan_out(
        self,
        event: &PendingEvent,
        notes: &[NewNotification],
        resend_due_ms: Option<i64>,
    ) -> Result<bool, StoreError> {
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        let took =
            sqlx::query("UPDATE alert_events SET dispatched = 1 WHERE id = $1 AND dispatched = 0")
                .bind(event.id)
                .execute(&mut *tx)
                .await?;
        if took.rows_affected() == 0 {
            return Ok(false);
        }
        insert_notifications(&mut tx, &event.alert, notes).await?;
        if let Some(due) = resend_due_ms {
            sqlx::query(
                "UPDATE alerts SET resend_due_ms = $1, rounds = 1 WHERE id = $2 AND state = 'open'",
            )
            .bind(due)
            .bind(event.alert.id)
            .execute(&mut *tx)
            .await?;
        }
        tx.commit().await?;
        Ok(true)
    }

    /// An open alert with its round count, to send a round of it now.
    pub async fn open_round(self, id: i64) -> Result<Option<ResendDue>, StoreError> {
        let row: Option<(i64,)> =
            sqlx::query_as("SELECT rounds FROM alerts WHERE id = $1 AND state = 'open'")
                .bind(id)
                .fetch_optional(self.pool())
                .await?;
        let Some((rounds,)) = row else {
            return Ok(None);
        };
        Ok(self
            .alert(id)
            .await?
            .map(|alert| ResendDue { alert, rounds }))
    }

    /// Open alerts whose re-send is due at `now`.
    pub async fn resends_due(self, now: i64) -> Result<Vec<ResendDue>, StoreError> {
        let rows: Vec<(i64, i64)> = sqlx::query_as(
            "SELECT id, rounds FROM alerts WHERE state = 'open' AND resend_due_ms IS NOT NULL AND resend_due_ms <= $1 ORDER BY id",
        )
        .bind(now)
        .fetch_all(self.pool())
        .await?;
        let mut out = Vec::with_capacity(rows.len());
        for (id, rounds) in rows {
            if let Some(alert) = self.alert(id).await? {
                out.push(ResendDue { alert, rounds });
            }
        }
        Ok(out)
    }

    /// Puts a re-send round in the outbox and sets the next one (none when
    /// `next_due_ms` is `None`); `escalated_to` names the contacts added in
    /// this round, for the timeline. False when the alert was acknowledged,
    /// resolved or re-sent by another instance meanwhile.
    pub async fn resend(
        self,
        due: &ResendDue,
        notes: &[NewNotification],
        next_due_ms: Option<i64>,
        escalated_to: &[String],
    ) -> Result<bool, StoreError> {
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        let took = sqlx::query(
            "UPDATE alerts SET resend_due_ms = $1, rounds = rounds + 1 WHERE id = $2 AND state = 'open' AND rounds = $3",
        )
        .bind(next_due_ms)
        .bind(due.alert.id)
        .bind(due.rounds)
        .execute(&mut *tx)
        .await?;
        if took.rows_affected() == 0 {
            return Ok(false);
        }
        if !escalated_to.is_empty() {
            let detail = format!(
                "nobody acknowledged it: sent on to {}",
                escalated_to.join(", ")
            );
            event(
                &mut tx,
                due.alert.id,
                AlertEventKind::Escalated,
                &Actor::Mars,
                &detail,
                false,
            )
            .await?;
            audit(
                &mut *tx,
                &Actor::Mars,
                "alert_escalated",
                &Subject::Alert(due.alert.id),
                &detail,
            )
            .await?;
        }
        insert_notifications(&mut tx, &due.alert, notes).await?;
        tx.commit().await?;
        Ok(true)
    }

    /// When `contact` was last sent a notification of `key`, if ever.
    pub async fn last_notified(self, key: &str, contact: &str) -> Result<Option<i64>, StoreError> {
        let row: Option<(Option<i64>,)> = sqlx::query_as(
            "SELECT MAX(created_ms) FROM notifications WHERE dedupe_key = $1 AND contact = $2 AND status <> 'dropped'",
        )
        .bind(key)
        .bind(contact)
        .fetch_optional(self.pool())
        .await?;
        Ok(row.and_then(|(t,)| t))
    }

    /// Claims up to `limit` notifications due at `now`: each is not handed
    /// to another instance again before `now + claim_ms`.
    pub async fn claim_due(
        self,
        now: i64,
        limit: i64,
        claim_ms: i64,
    ) -> Result<Vec<Outgoing>, StoreError> {
        let rows: Vec<DueRow> = sqlx::query_as(
            "SELECT id, channel, contact, reason, idem_key, attempts, created_ms, alert_id, due_ms
             FROM notifications WHERE status = 'pending' AND due_ms <= $1 ORDER BY due_ms, id LIMIT $2",
        )
        .bind(now)
        .bind(limit)
        .fetch_all(self.pool())
        .await?;
        let mut out = Vec::with_capacity(rows.len());
        for r in rows {
            let DueRow {
                id,
                channel,
                contact,
                reason,
                idem_key: idempotency_key,
                attempts,
                created_ms,
                alert_id: alert,
                due_ms: due,
            } = r;
            let took = {
                let _turn = self.write_turn().await;
                sqlx::query(
                    "UPDATE notifications SET due_ms = $1 WHERE id = $2 AND status = 'pending' AND due_ms = $3",
                )
                .bind(now + claim_ms)
                .bind(id)
                .bind(due)
                .execute(self.pool())
                .await?
            };
            if took.rows_affected() == 0 {
                continue;
            }
            let Some(alert) = self.alert(alert).await? else {
                continue;
            };
            out.push(Outgoing {
                id,
                channel,
                contact,
                reason,
                idempotency_key,
                attempts,
                created_ms,
                alert,
            });
        }
        Ok(out)
    }

    /// Records one try of a notification: its result in words, where it
    /// went and how many bytes; on the alert's timeline and in the audit log.
    #[allow(clippy::too_many_arguments)]
    pub async fn record_try(
        self,
        n: &Outgoing,
        result: &TryResult,
        words: &str,
        host: &str,
        bytes: i64,
    ) -> Result<(), StoreError> {
        let now = now_ms();
        let (status, due, kind, action) = match result {
            TryResult::Delivered => (
                "delivered",
                now,
                AlertEventKind::Delivered,
                "notification_delivered",
            ),
            TryResult::Failed { retry_ms: Some(t) } => (
                "pending",
                *t,
                AlertEventKind::DeliveryFailed,
                "notification_failed",
            ),
            TryResult::Failed { retry_ms: None } => (
                "failed",
                now,
                AlertEventKind::GaveUp,
                "notification_gave_up",
            ),
            TryResult::Dropped => ("dropped", now, AlertEventKind::Held, "notification_dropped"),
        };
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        sqlx::query(
            "UPDATE notifications SET status = $1, due_ms = $2, attempts = attempts + $3, host = $4, bytes = $5,
               last_result = $6, delivered_ms = CASE WHEN $1 = 'delivered' THEN $7 ELSE delivered_ms END
             WHERE id = $8",
        )
        .bind(status)
        .bind(due)
        .bind(i64::from(*result != TryResult::Dropped))
        .bind(host)
        .bind(bytes)
        .bind(words)
        .bind(now)
        .bind(n.id)
        .execute(&mut *tx)
        .await?;
        let who = if n.contact.is_empty() {
            n.channel.clone()
        } else {
            format!("{} ({})", n.contact, n.channel)
        };
        let detail = format!("{} to {who} at {host}, {bytes} bytes: {words}", n.reason);
        event(&mut tx, n.alert.id, kind, &Actor::Mars, &detail, false).await?;
        audit(
            &mut *tx,
            &Actor::Mars,
            action,
            &Subject::Alert(n.alert.id),
            &detail,
        )
        .await?;
        tx.commit().await?;
        Ok(())
    }

    /// The alerts an analysis raised, saw last or resolved, and every notification
    /// of theirs that left (or tried to leave) the machine, oldest first.
    pub async fn analysis_alerts(
        self,
        analysis: i64,
    ) -> Result<(Vec<AlertRecord>, Vec<Delivery>), StoreError> {
        let rows: Vec<AlertRow> = sqlx::query_as(&format!(
            "SELECT {COLUMNS} FROM alerts
             WHERE first_analysis_id = $1 OR last_analysis_id = $1 OR resolved_analysis_id = $1 ORDER BY id"
        ))
        .bind(analysis)
        .fetch_all(self.pool())
        .await?;
        let alerts: Vec<AlertRecord> = rows
            .into_iter()
            .map(AlertRecord::try_from)
            .collect::<Result<_, _>>()?;
        let mut sent = Vec::new();
        for a in &alerts {
            let rows: Vec<DeliveryRow> = sqlx::query_as(
                "SELECT id, channel, kind, contact, idem_key, status, attempts, host, bytes, last_result, delivered_ms
                 FROM notifications WHERE alert_id = $1 AND attempts > 0 ORDER BY id",
            )
            .bind(a.id)
            .fetch_all(self.pool())
            .await?;
            for r in rows {
                sent.push(delivery(r)?);
            }
        }
        Ok((alerts, sent))
    }

    /// Each channel's latest notification that was tried, and whether its
    /// latest finished one was given up on.
    pub async fn channel_news(self) -> Result<Vec<(Delivery, bool)>, StoreError> {
        let rows: Vec<DeliveryRow> = sqlx::query_as(
            "SELECT id, channel, kind, contact, idem_key, status, attempts, host, bytes, last_result, delivered_ms
             FROM notifications WHERE id IN (SELECT MAX(id) FROM notifications WHERE attempts > 0 GROUP BY channel)",
        )
        .fetch_all(self.pool())
        .await?;
        let failed: Vec<(String,)> = sqlx::query_as(
            "SELECT channel FROM notifications WHERE status = 'failed' AND id IN
               (SELECT MAX(id) FROM notifications WHERE status IN ('delivered', 'failed') GROUP BY channel)",
        )
        .fetch_all(self.pool())
        .await?;
        rows.into_iter()
            .map(|r| {
                let failing = failed.iter().any(|(c,)| *c == r.channel);
                Ok((delivery(r)?, failing))
            })
            .collect()
    }

    /// Keeps a notification link's token hash: it acknowledges `alert` for
    /// `contact` once, until `expires_ms`.
    pub async fn add_ack_link(
        self,
        token_hash: &str,
        alert: i64,
        contact: &str,
        expires_ms: i64,
    ) -> Result<(), StoreError> {
        let _turn = self.write_turn().await;
        sqlx::query(
            "INSERT INTO ack_links (token_hash, alert_id, contact, expires_ms) VALUES ($1, $2, $3, $4)",
        )
        .bind(token_hash)
        .bind(alert)
        .bind(contact)
        .bind(expires_ms)
        .execute(self.pool())
        .await?;
        Ok(())
    }

    /// The alert and contact of an unused, unexpired link.
    pub async fn ack_link(
        self,
        token_hash: &str,
        now: i64,
    ) -> Result<(AlertRecord, String), AlertError> {
        let row: Option<(i64, String, i64, Option<i64>)> = sqlx::query_as(
            "SELECT alert_id, contact, expires_ms, used_ms FROM ack_links WHERE token_hash = $1",
        )
        .bind(token_hash)
        .fetch_optional(self.pool())
        .await?;
        let (alert, contact) = link_usable(row, now)?;
        let alert = self
            .alert(alert)
            .await?
            .ok_or(AlertError::NotFound(alert))?;
        Ok((alert, contact))
    }

    /// Acknowledges through a link, which is then used up.
    pub async fn ack_by_link(self, token_hash: &str, now: i64) -> Result<AlertRecord, AlertError> {
        let id = {
            let _turn = self.write_turn().await;
            let mut tx = self.begin().await?;
            let row: Option<(i64, String, i64, Option<i64>)> = sqlx::query_as(
                "SELECT alert_id, contact, expires_ms, used_ms FROM ack_links WHERE token_hash = $1",
            )
            .bind(token_hash)
            .fetch_optional(&mut *tx)
            .await?;
            let (id, contact) = link_usable(row, now)?;
            let used = sqlx::query(
                "UPDATE ack_links SET used_ms = $1 WHERE token_hash = $2 AND used_ms IS NULL",
            )
            .bind(now)
            .bind(token_hash)
            .execute(&mut *tx)
            .await?;
            if used.rows_affected() == 0 {
                return Err(AlertError::Link("used already"));
            }
            acknowledge(
                &mut tx,
                id,
                &Actor::from(format!("link:{contact}")),
                "through the notification's link",
            )
            .await?;
            tx.commit().await?;
            id
        };
        self.alert(id).await?.ok_or(AlertError::NotFound(id))
    }
}

fn link_usable(
    row: Option<(i64, String, i64, Option<i64>)>,
    now: i64,
) -> Result<(i64, String), AlertError> {
    match row {
        None => Err(AlertError::Link("unknown")),
        Some((_, _, _, Some(_))) => Err(AlertError::Link("used already")),
        Some((_, _, expires, None)) if expires <= now => Err(AlertError::Link("expired")),
        Some((alert, contact, _, None)) => Ok((alert, contact)),
    }
}

async fn acknowledge(tx: &mut Tx<'_>, id: i64, by: &Actor, note: &str) -> Result<(), AlertError> {
    let row: Option<(String, Option<String>, String)> =
        sqlx::query_as("SELECT state, resolved_by, resolved_reason FROM alerts WHERE id = $1")
            .bind(id)
            .fetch_optional(&mut **tx)
            .await?;
    match row.as_ref().map(|r| (AlertState::from_name(&r.0), r)) {
        None => Err(AlertError::NotFound(id)),
        Some((Some(AlertState::Resolved), r)) => Err(AlertError::Resolved {
            id,
            by: r.1.clone().unwrap_or_default(),
            reason: r.2.clone(),
        }),
        Some((Some(AlertState::Acknowledged), _)) => Ok(()),
        Some(_) => {
            sqlx::query(
                "UPDATE alerts SET state = 'acknowledged', acked_by = $1, acked_ms = $2, ack_note = $3,
                   resend_due_ms = NULL WHERE id = $4",
            )
            .bind(by.to_string())
            .bind(now_ms())
            .bind(note)
            .bind(id)
            .execute(&mut **tx)
            .await?;
            let detail = if note.is_empty() {
                format!("taken on by {by}")
            } else {
                format!("taken on by {by}: {note}")
            };
            event(tx, id, AlertEventKind::Acknowledged, by, &detail, true).await?;
            audit(
                &mut **tx,
                by,
                "alert_acknowledged",
                &Subject::Alert(id),
                &detail,
            )
            .await?;
            Ok(())
        }
    }
}

async fn insert_notifications(
    tx: &mut Tx<'_>,
    alert: &AlertRecord,
    notes: &[NewNotification],
) -> Result<(), StoreError> {
    let now = now_ms();
    for n in notes {
        sqlx::query(
            "INSERT INTO notifications (alert_id, dedupe_key, channel, kind, contact, reason, idem_key, status, created_ms, due_ms)
             VALUES ($1, $2, $3, $4, $5, $6, $7, 'pending', $8, $9) ON CONFLICT DO NOTHING",
        )
        .bind(alert.id)
        .bind(&alert.key)
        .bind(&n.channel)
        .bind(n.kind.as_str())
        .bind(&n.contact)
        .bind(&n.reason)
        .bind(&n.idempotency_key)
        .bind(now)
        .bind(n.due_ms)
        .execute(&mut **tx)
        .await?;
        if let Some(why) = &n.held {
            let detail = format!("{} to {} ({}) held: {why}", n.reason, n.contact, n.channel);
            event(
                tx,
                alert.id,
                AlertEventKind::Held,
                &Actor::Mars,
                &detail,
                false,
            )
            .await?;
        }
    }
    Ok(())
}
