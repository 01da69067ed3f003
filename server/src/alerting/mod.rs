//! The alerting service: what an analysis raises and resolves (`policy`),
//! the channels and contacts (`channels`), one try of one notification
//! (`deliver`), and the dispatcher here, which turns alert changes into
//! notifications in the durable outbox and works the outbox off.
//!
//! Every step is a row first: a change to an alert and its timeline event
//! are one transaction; fanning an event out to its notifications and
//! marking it heard are one; each try is recorded with its result. So a
//! crash or restart loses nothing, and a notification is delivered at
//! least once, the same idempotency key on every try.

pub mod channels;
pub mod deliver;
pub mod mqtt;
pub mod policy;

use channels::Alerting;
use mars_storage::Store;
use mars_storage::alerts::{NewNotification, Outgoing, PendingEvent, Raise, ResendDue, TryResult};
use mars_wire::{
    ALERT_NOTIFICATION_SCHEMA, AlertEventKind, AlertLevel, AlertNotification, AlertState,
};
use sha2::Digest;
use std::sync::Arc;
use std::time::Duration;

/// How often the dispatcher looks for work.
pub const TICK: Duration = Duration::from_millis(500);
/// Notifications tried at once, at most.
const BATCH: i64 = 32;
/// A claimed notification is not handed to another instance for this long, ms.
const CLAIM_MS: i64 = 60_000;

/// The dispatcher: the settings, the store, an HTTP client and a
/// connection per MQTT broker.
#[derive(Debug, Clone)]
pub struct Dispatcher {
    store: Store,
    cfg: Arc<Alerting>,
    client: reqwest::Client,
    mqtt: Arc<std::collections::BTreeMap<String, mqtt::MqttLink>>,
    /// The latest test of each channel, from the settings page.
    tests: Arc<std::sync::Mutex<std::collections::BTreeMap<String, mars_wire::ChannelTest>>>,
}

/// What one tick did.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct Tick {
    /// Events fanned out.
    pub events: usize,
    /// Re-send rounds put in the outbox.
    pub rounds: usize,
    /// Tries made.
    pub tries: usize,
    /// Of which delivered.
    pub delivered: usize,
}

impl Tick {
    /// Whether anything changed.
    pub fn any(&self) -> bool {
        self.events + self.rounds + self.tries > 0
    }
}

impl Dispatcher {
    /// A dispatcher over `store` with checked settings (robots count as
    /// lost after 30 s silent; a stop over MQTT needs nothing else done).
    /// Connects to the MQTT brokers, so it needs a tokio runtime.
    pub fn new(store: Store, cfg: Alerting) -> Dispatcher {
        Dispatcher::with(store, cfg, 30_000, Arc::new(|_| {}))
    }

    /// A dispatcher whose MQTT links see robots lost after
    /// `heartbeat_limit_ms` and call `on_stop` after a stop over MQTT.
    pub fn with(
        store: Store,
        cfg: Alerting,
        heartbeat_limit_ms: i64,
        on_stop: mqtt::OnStop,
    ) -> Dispatcher {
        let mqtt = cfg
            .channels
            .iter()
            .filter(|c| c.kind == mars_wire::ChannelKind::Mqtt)
            .map(|c| {
                (
                    c.name.clone(),
                    mqtt::MqttLink::start(c, store.clone(), heartbeat_limit_ms, on_stop.clone()),
                )
            })
            .collect();
        let client = reqwest::Client::builder()
            .timeout(deliver::TIMEOUT)
            .redirect(reqwest::redirect::Policy::none())
            .build()
            .unwrap_or_default();
        Dispatcher {
            store,
            cfg: Arc::new(cfg),
            client,
            mqtt: Arc::new(mqtt),
            tests: Arc::default(),
        }
    }

    /// Every channel and how it is doing, the contacts in order, and what
    /// in the settings could not be used.
    pub async fn status(&self) -> Result<mars_wire::ChannelsView, mars_storage::StoreError> {
        let news = self.store.channel_news().await?;
        let tests = self
            .tests
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .clone();
        let channels = self
            .cfg
            .channels
            .iter()
            .map(|c| {
                let link = self.mqtt.get(&c.name).map(mqtt::MqttLink::state);
                let last = news.iter().find(|(d, _)| d.channel == c.name);
                mars_wire::ChannelStatus {
                    name: c.name.clone(),
                    kind: c.kind,
                    host: c.host(),
                    contacts: self
                        .cfg
                        .contacts
                        .iter()
                        .filter(|k| k.channels.contains(&c.name))
                        .map(|k| k.name.clone())
                        .collect(),
                    connected: link.as_ref().map(|l| l.connected),
                    connection_error: link.map(|l| l.last_error).unwrap_or_default(),
                    last: last.map(|(d, _)| d.clone()),
                    failing: last.is_some_and(|(_, f)| *f),
                    test: tests.get(&c.name).cloned(),
                }
            })
            .collect();
        let l = &self.cfg.ladder;
        Ok(mars_wire::ChannelsView {
            channels,
            contacts: self
                .cfg
                .contacts
                .iter()
                .map(|k| {
                    format!(
                        "{}: {} and above through {}{}",
                        k.name,
                        k.min_level,
                        k.channels.join(", "),
                        k.quiet
                            .map(|q| format!(
                                "; quiet {:02}:{:02}-{:02}:{:02}",
                                q.start_min / 60,
                                q.start_min % 60,
                                q.end_min / 60,
                                q.end_min % 60
                            ))
                            .unwrap_or_default()
                    )
                })
                .collect(),
            problems: self.cfg.problems.clone(),
            ladder: format!(
                "critical alerts are sent again every {} min and reach the next contact after each {} min unanswered; a warning of the same place and hazard is not sent to a contact again within {} min",
                l.resend_every_ms / 60_000,
                l.escalate_after_ms / 60_000,
                l.cooldown_ms / 60_000
            ),
        })
    }

    /// Sends a test notification through `channel` now, on behalf of `by`;
    /// `None` when there is no such channel. Audited.
    pub async fn send_test(
        &self,
        channel: &str,
        by: &str,
    ) -> Result<Option<mars_wire::ChannelTest>, mars_storage::StoreError> {
        let Some(ch) = self.cfg.channel(channel) else {
            return Ok(None);
        };
        let now = mars_storage::now_ms();
        let alert = mars_wire::AlertRecord {
            id: 0,
            at_ms: now,
            level: AlertLevel::Info,
            state: AlertState::Open,
            key: format!("test/{}", ch.name),
            subject: format!("channel:{}", ch.name),
            message: format!("A test from MARS, sent by {by}: this channel works."),
            room_id: None,
            family: None,
            times_seen: 1,
            last_seen_ms: now,
            first_analysis_id: None,
            last_analysis_id: None,
            acknowledged: None,
            resolved: None,
        };
        let note = AlertNotification {
            schema: ALERT_NOTIFICATION_SCHEMA.to_owned(),
            idempotency_key: format!("mars-test-{}-{now}", ch.name),
            reason: "test".into(),
            alert,
            url: None,
            acknowledge_url: None,
        };
        let sent = self.send_through(ch, &note, now, true).await;
        let t = mars_wire::ChannelTest {
            ok: sent.ok,
            result: sent.words,
            host: ch.host(),
            bytes: sent.bytes,
            at_ms: now,
            by: by.to_owned(),
        };
        self.store
            .audit(
                by,
                "notification_test",
                &format!("channel:{}", ch.name),
                &format!("to {} ({} bytes): {}", t.host, t.bytes, t.result),
            )
            .await?;
        self.tests
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .insert(ch.name.clone(), t.clone());
        Ok(Some(t))
    }

    /// The MQTT link of a channel.
    pub fn mqtt(&self, channel: &str) -> Option<&mqtt::MqttLink> {
        self.mqtt.get(channel)
    }

    /// The settings.
    pub fn settings(&self) -> &Alerting {
        &self.cfg
    }

    /// One round of work at `now` (milliseconds since the epoch): fan out
    /// new events, put due re-sends in the outbox, try due notifications.
    pub async fn tick(&self, now: i64) -> Result<Tick, mars_storage::StoreError> {
        let mut t = Tick::default();
        if self.cfg.channels.is_empty() {
            // Nothing to tell: events are marked heard so they do not pile up.
            for e in self.store.undispatched_events(256).await? {
                self.store.fan_out(&e, &[], None).await?;
            }
            return Ok(t);
        }
        for e in self.store.undispatched_events(64).await? {
            let (notes, resend) = self.fan(&e, now).await?;
            if self.store.fan_out(&e, &notes, resend).await? {
                t.events += 1;
            }
        }
        for due in self.store.resends_due(now).await? {
            let (notes, next, escalated) = self.round(&due, now);
            if self
                .store
                .resend(&due, &notes, Some(next), &escalated)
                .await?
            {
                t.rounds += 1;
            }
        }
        for n in self.store.claim_due(now, BATCH, CLAIM_MS).await? {
            t.tries += 1;
            if self.try_one(&n, now).await? {
                t.delivered += 1;
            }
        }
        Ok(t)
    }

    /// The notifications of one event: every channel no contact uses hears
    /// of every change; contacts hear of a raise or a rise by the ladder.
    async fn fan(
        &self,
        e: &PendingEvent,
        now: i64,
    ) -> Result<(Vec<NewNotification>, Option<i64>), mars_storage::StoreError> {
        let reason = policy::reason(e.kind);
        let mut notes: Vec<NewNotification> = self
            .cfg
            .channels
            .iter()
            .filter(|c| !c.for_contacts)
            .map(|c| NewNotification {
                channel: c.name.clone(),
                kind: c.kind,
                contact: String::new(),
                reason: reason.to_owned(),
                idempotency_key: format!("mars-alert-{}-event-{}-{}", e.alert.id, e.id, c.name),
                due_ms: now,
                held: None,
            })
            .collect();
        let mut resend = None;
        if matches!(e.kind, AlertEventKind::Raised | AlertEventKind::Rose)
            && e.alert.state == AlertState::Open
        {
            let mut last = std::collections::HashMap::new();
            for c in &self.cfg.contacts {
                last.insert(
                    c.name.clone(),
                    self.store.last_notified(&e.alert.key, &c.name).await?,
                );
            }
            let planned =
                policy::first_round(&e.alert, &self.cfg.contacts, &self.cfg.ladder, now, |c| {
                    last.get(c).copied().flatten()
                });
            if e.alert.level == AlertLevel::Critical && !planned.is_empty() {
                resend = Some(now + self.cfg.ladder.resend_every_ms);
            }
            notes.extend(planned.into_iter().filter_map(|p| {
                let ch = self.cfg.channel(&p.channel)?;
                Some(NewNotification {
                    idempotency_key: format!(
                        "mars-alert-{}-event-{}-{}-{}",
                        e.alert.id, e.id, p.contact, p.channel
                    ),
                    channel: p.channel,
                    kind: ch.kind,
                    contact: p.contact,
                    reason: reason.to_owned(),
                    due_ms: p.due_ms,
                    held: p.held,
                })
            }));
        }
        Ok((notes, resend))
    }

    fn round(&self, due: &ResendDue, now: i64) -> (Vec<NewNotification>, i64, Vec<String>) {
        let r = policy::resend_round(&due.alert, &self.cfg.contacts, &self.cfg.ladder, now);
        let notes = r
            .planned
            .into_iter()
            .filter_map(|p| {
                let ch = self.cfg.channel(&p.channel)?;
                let reason = if r.escalated_to.contains(&p.contact) {
                    "escalated"
                } else {
                    "resent"
                };
                Some(NewNotification {
                    idempotency_key: format!(
                        "mars-alert-{}-round-{}-{}-{}",
                        due.alert.id,
                        due.rounds + 1,
                        p.contact,
                        p.channel
                    ),
                    channel: p.channel,
                    kind: ch.kind,
                    contact: p.contact,
                    reason: reason.to_owned(),
                    due_ms: p.due_ms,
                    held: None,
                })
            })
            .collect();
        (notes, r.next_due_ms, r.escalated_to)
    }

    /// One try; true when delivered.
    async fn try_one(&self, n: &Outgoing, now: i64) -> Result<bool, mars_storage::StoreError> {
        let Some(ch) = self.cfg.channel(&n.channel) else {
            // A channel taken out of the settings since: nothing can carry it.
            self.store
                .record_try(
                    n,
                    &TryResult::Failed { retry_ms: None },
                    "the channel is no longer configured",
                    "",
                    0,
                )
                .await?;
            return Ok(false);
        };
        let contact_news = !n.contact.is_empty()
            && matches!(
                n.reason.as_str(),
                "raised" | "rose" | "resent" | "escalated"
            );
        if contact_news && n.alert.state != AlertState::Open {
            let words = format!("not sent: the alert was {} meanwhile", n.alert.state);
            self.store
                .record_try(n, &TryResult::Dropped, &words, &ch.host(), 0)
                .await?;
            return Ok(false);
        }
        let acknowledge_url = match (&self.cfg.public_url, contact_news) {
            (Some(base), true) => Some(self.ack_link(base, n, now).await?),
            _ => None,
        };
        let note = AlertNotification {
            schema: ALERT_NOTIFICATION_SCHEMA.to_owned(),
            idempotency_key: n.idempotency_key.clone(),
            reason: n.reason.clone(),
            alert: n.alert.clone(),
            url: self
                .cfg
                .public_url
                .as_ref()
                .map(|b| format!("{b}/alerts/{}", n.alert.id)),
            acknowledge_url,
        };
        let sent = self.send_through(ch, &note, now, false).await;
        let result = if sent.ok {
            TryResult::Delivered
        } else if now - n.created_ms + policy::backoff_ms(n.attempts, self.cfg.retry_after_ms)
            <= self.cfg.retry_for_ms
        {
            TryResult::Failed {
                retry_ms: Some(now + policy::backoff_ms(n.attempts, self.cfg.retry_after_ms)),
            }
        } else {
            TryResult::Failed { retry_ms: None }
        };
        self.store
            .record_try(n, &result, &sent.words, &ch.host(), sent.bytes)
            .await?;
        let failing_key = format!("channel:{}/failing", ch.name);
        match result {
            TryResult::Delivered => {
                self.store
                    .resolve_alert_key(&failing_key, &format!("{} delivered again", ch.name))
                    .await?;
            }
            TryResult::Failed { retry_ms: None } => {
                self.store
                    .raise_alert(&Raise::event(
                        AlertLevel::Warning,
                        format!("channel:{}", ch.name),
                        "failing",
                        format!(
                            "notifications through {} ({}) keep failing: gave up on one after {} tries ({}); check the channel's settings",
                            ch.name,
                            ch.host(),
                            n.attempts + 1,
                            sent.words
                        ),
                    ))
                    .await?;
            }
            _ => {}
        }
        Ok(sent.ok)
    }

    /// One try of `note` through `ch` at `now`; `test`: the settings
    /// page's test (on MQTT a message to the test topic, not the state).
    async fn send_through(
        &self,
        ch: &channels::Channel,
        note: &AlertNotification,
        now: i64,
        test: bool,
    ) -> deliver::Sent {
        use mars_wire::ChannelKind;
        match ch.kind {
            ChannelKind::Webhook | ChannelKind::Ntfy => {
                deliver::send(&self.client, ch, note, now).await
            }
            ChannelKind::Email => deliver::email(ch, note).await,
            ChannelKind::Mqtt => match self.mqtt.get(&ch.name) {
                None => deliver::Sent {
                    ok: false,
                    words: "no connection to the broker was started".into(),
                    bytes: 0,
                },
                Some(link) if test => link.publish_test(note).await,
                Some(link) => match link.publish_alert(&note.alert).await {
                    Ok(bytes) => deliver::Sent {
                        ok: true,
                        words: "published".into(),
                        bytes: bytes as i64,
                    },
                    Err(words) => deliver::Sent {
                        ok: false,
                        words,
                        bytes: 0,
                    },
                },
            },
        }
    }

    /// A single-use link that acknowledges the alert for the contact.
    async fn ack_link(
        &self,
        base: &str,
        n: &Outgoing,
        now: i64,
    ) -> Result<String, mars_storage::StoreError> {
        let token = hex::encode(rand::random::<[u8; 32]>());
        self.store
            .add_ack_link(
                &token_hash(&token),
                n.alert.id,
                &n.contact,
                now + self.cfg.link_valid_ms,
            )
            .await?;
        Ok(format!("{base}/ack/{token}"))
    }
}

/// How an acknowledge link's token is kept: its SHA-256, hex.
pub fn token_hash(token: &str) -> String {
    hex::encode(sha2::Sha256::digest(token.as_bytes()))
}

/// Runs the dispatcher until the process ends: at once when an alert
/// changes in this process, and every [`TICK`] for the rest (re-sends,
/// retries, other instances' alerts); tells the live pages when something
/// changed.
pub async fn run(d: Dispatcher, changes: crate::http::live::Changes) {
    for p in &d.cfg.problems {
        eprintln!("mars: alerts: {p}");
    }
    let mut heard = changes.subscribe();
    let mut tick = tokio::time::interval(TICK);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        let ticked = tokio::select! {
            _ = tick.tick() => true,
            c = heard.recv() => match c {
                Ok(mars_wire::Change::Alert) | Err(tokio::sync::broadcast::error::RecvError::Lagged(_)) => false,
                Ok(_) => continue,
                Err(tokio::sync::broadcast::error::RecvError::Closed) => return,
            },
        };
        match d.tick(mars_storage::now_ms()).await {
            Ok(t) if t.any() => changes.publish(mars_wire::Change::Alert),
            Ok(_) => {}
            Err(e) => tracing::warn!(error = %e, "alert dispatch failed; trying again"),
        }
        // Plans finish on the robots' schedule: once a tick is soon enough.
        if ticked && let Err(e) = d.store.resolve_answered().await {
            tracing::warn!(error = %e, "resolving alerts of done plans failed; trying again");
        }
    }
}
