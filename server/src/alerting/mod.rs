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
pub mod sealed;
pub mod settings;
pub mod thumbnail;

use channels::Alerting;
use mars_storage::Store;
use mars_storage::alerts::{NewNotification, Outgoing, PendingEvent, Raise, ResendDue, TryResult};
use mars_wire::{
    ALERT_NOTIFICATION_SCHEMA, AlertEventKind, AlertLevel, AlertNotification, AlertState,
};
use mars_wire::{Actor, Subject};
use sha2::Digest;
use std::sync::Arc;
use std::time::Duration;

/// How often the dispatcher looks for work.
pub const TICK: Duration = Duration::from_millis(500);
/// The MQTT leadership is checked every this many ticks (every 2 s).
const LEAD_EVERY: u64 = 4;
/// Notifications tried at once, at most.
const BATCH: i64 = 32;
/// A claimed notification is not handed to another instance for this long, ms.
const CLAIM_MS: i64 = 60_000;

/// The dispatcher: the settings, the store, an HTTP client and a
/// connection per MQTT broker.
#[derive(Clone)]
pub struct Dispatcher {
    store: Store,
    /// The config file's settings.
    base: Arc<Alerting>,
    /// Those with the dashboard's channels and contacts: what is in force.
    cfg: Arc<std::sync::RwLock<Arc<Alerting>>>,
    /// What seals the secrets of channels set on the dashboard.
    key: Option<sealed::SecretKey>,
    client: reqwest::Client,
    mqtt: Arc<
        std::sync::Mutex<std::collections::BTreeMap<String, (channels::Channel, mqtt::MqttLink)>>,
    >,
    heartbeat_limit_ms: i64,
    on_stop: mqtt::OnStop,
    /// Whether this instance holds the broker connections (on PostgreSQL
    /// one instance does, so one last will speaks for MARS).
    mqtt_leader: Arc<std::sync::atomic::AtomicBool>,
    /// The latest thumbnail made, by analysis: the channels and re-tries
    /// of one alert share it instead of decoding the photo again.
    thumbnail: Arc<std::sync::Mutex<Option<(i64, Thumbnail)>>>,
    /// The latest test of each channel, from the settings page.
    tests: Arc<std::sync::Mutex<std::collections::BTreeMap<String, mars_wire::ChannelTest>>>,
}

impl std::fmt::Debug for Dispatcher {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Dispatcher")
            .field("settings", &self.settings())
            .finish_non_exhaustive()
    }
}

/// A made thumbnail, or none (no photo, people not checked, unreadable).
type Thumbnail = Option<Arc<Vec<u8>>>;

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

fn locked<T>(m: &std::sync::Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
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
        let d = Dispatcher::build(store, cfg, heartbeat_limit_ms, on_stop, true);
        d.connect(&d.settings());
        d
    }

    /// Like [`Dispatcher::with`], for one of several instances: it holds
    /// the MQTT links only while it leads ([`run`] finds out, and takes
    /// them over when the leader is gone).
    pub fn led(
        store: Store,
        cfg: Alerting,
        heartbeat_limit_ms: i64,
        on_stop: mqtt::OnStop,
    ) -> Dispatcher {
        Dispatcher::build(store, cfg, heartbeat_limit_ms, on_stop, false)
    }

    fn build(
        store: Store,
        cfg: Alerting,
        heartbeat_limit_ms: i64,
        on_stop: mqtt::OnStop,
        leader: bool,
    ) -> Dispatcher {
        let client = reqwest::Client::builder()
            .timeout(deliver::TIMEOUT)
            .redirect(reqwest::redirect::Policy::none())
            .build()
            .unwrap_or_default();
        let cfg = Arc::new(cfg);
        Dispatcher {
            store,
            base: cfg.clone(),
            cfg: Arc::new(std::sync::RwLock::new(cfg)),
            key: None,
            client,
            mqtt: Arc::default(),
            heartbeat_limit_ms,
            on_stop,
            mqtt_leader: Arc::new(std::sync::atomic::AtomicBool::new(leader)),
            thumbnail: Arc::default(),
            tests: Arc::default(),
        }
    }

    /// Says whether this instance leads (holds the broker connections) and
    /// opens or closes them to match.
    pub fn set_mqtt_leader(&self, leads: bool) {
        let was = self
            .mqtt_leader
            .swap(leads, std::sync::atomic::Ordering::SeqCst);
        if was != leads {
            tracing::info!(
                leads,
                "this instance's hold of the MQTT connections changed"
            );
            self.connect(&self.settings());
        }
    }

    /// This dispatcher with the key that seals the secrets of channels set
    /// on the dashboard (without one, such channels cannot hold secrets).
    pub fn with_key(mut self, key: sealed::SecretKey) -> Dispatcher {
        self.key = Some(key);
        self
    }

    /// Tells the next contact of `alert` now, before its time (its person
    /// did not answer a robot's question): a rung climbed, with `why` on
    /// its timeline, and the round sent. The contacts newly told.
    pub async fn escalate_now(
        &self,
        alert: i64,
        by: &Actor,
        why: &str,
    ) -> Result<Vec<String>, mars_storage::StoreError> {
        if self.store.alerts().climb(alert, by, why).await?.is_none() {
            return Ok(Vec::new());
        }
        let Some(due) = self.store.alerts().open_round(alert).await? else {
            return Ok(Vec::new());
        };
        let cfg = self.settings();
        let now = mars_storage::now_ms();
        let (notes, next, escalated_to) = notes_of(
            &cfg,
            &due,
            policy::climb_round(&due.alert, &cfg.contacts, &cfg.ladder, now),
        );
        self.store
            .alerts()
            .resend(&due, &notes, Some(next), &escalated_to)
            .await?;
        Ok(escalated_to)
    }

    /// The settings in force now.
    pub fn settings(&self) -> Arc<Alerting> {
        self.cfg
            .read()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .clone()
    }

    /// Keeps one MQTT link per broker channel of `cfg`: a new or changed
    /// channel gets a new connection, a removed one's is closed.
    fn connect(&self, cfg: &Alerting) {
        let leads = self.mqtt_leader.load(std::sync::atomic::Ordering::SeqCst);
        let mut links = locked(&self.mqtt);
        let wanted: Vec<&channels::Channel> = cfg
            .channels
            .iter()
            .filter(|c| c.kind == mars_wire::ChannelKind::Mqtt && leads)
            .collect();
        links.retain(|name, (ch, link)| {
            let keep = wanted.iter().any(|w| *w == ch);
            if !keep {
                tracing::info!(channel = %name, leads, "closing an MQTT link");
                link.stop(leads);
            }
            keep
        });
        for ch in wanted {
            if !links.contains_key(&ch.name) {
                let link = mqtt::MqttLink::start(
                    ch,
                    self.store.clone(),
                    self.heartbeat_limit_ms,
                    self.on_stop.clone(),
                );
                links.insert(ch.name.clone(), (ch.clone(), link));
            }
        }
    }

    /// Reads the channels and contacts set on the dashboard again and puts
    /// them in force after the config file's. A sealed secret that does
    /// not open with this installation's key leaves its channel out, said
    /// why.
    pub async fn reload(&self) -> Result<(), mars_storage::StoreError> {
        let stored = self.store.alert_settings().alert_channels().await?;
        let people = self.store.alert_settings().alert_contacts().await?;
        let page_channels = stored
            .into_iter()
            .map(|c| {
                let (secret, unusable) = match (&c.sealed_secret, &self.key) {
                    (None, _) => (None, None),
                    (Some(s), Some(k)) => match k.open(&c.name, s) {
                        Some(plain) => (Some(channels::Secret::new(plain)), None),
                        None => (None, Some("its secret does not open with this installation's key (MARS_SECRET_KEY or secret.key differs from the one that sealed it): enter it again".to_owned())),
                    },
                    (Some(_), None) => (None, Some("its secret is sealed, and this process has no key to open it".to_owned())),
                };
                channels::ChannelConfig {
                    name: c.name,
                    kind: c.kind,
                    url: c.url,
                    secret_env: None,
                    token_env: None,
                    username: c.username,
                    password_env: None,
                    topic_prefix: c.topic_prefix,
                    discovery_prefix: c.discovery_prefix,
                    from: c.from,
                    to: c.to,
                    thumbnail: c.thumbnail,
                    secret,
                    unusable,
                    from_page: true,
                }
            })
            .collect();
        let page_contacts = people
            .into_iter()
            .map(|k| channels::ContactConfig {
                name: k.user,
                channels: k.channels,
                min_level: Some(k.min_level),
                quiet_hours: k.quiet_hours,
                from_page: true,
            })
            .collect();
        let next = Arc::new(self.base.with_page(page_channels, page_contacts));
        self.connect(&next);
        *self
            .cfg
            .write()
            .unwrap_or_else(std::sync::PoisonError::into_inner) = next;
        Ok(())
    }

    /// The key that seals dashboard channels' secrets, if this process has one.
    pub fn key(&self) -> Option<&sealed::SecretKey> {
        self.key.as_ref()
    }

    /// Every channel and how it is doing, the contacts in order, and what
    /// in the settings could not be used.
    pub async fn status(&self) -> Result<mars_wire::ChannelsView, mars_storage::StoreError> {
        let news = self.store.alerts().channel_news().await?;
        let tests = self
            .tests
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .clone();
        let cfg = self.settings();
        let links = locked(&self.mqtt).clone();
        let channels = cfg
            .channels
            .iter()
            .map(|c| {
                let link = links.get(&c.name).map(|(_, l)| l.state());
                let last = news.iter().find(|(d, _)| d.channel == c.name);
                mars_wire::ChannelStatus {
                    name: c.name.clone(),
                    kind: c.kind,
                    host: c.host(),
                    contacts: cfg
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
                    thumbnail: c.thumbnail,
                    page: c.from_page.then(|| mars_wire::ChannelSettings {
                        name: c.name.clone(),
                        kind: c.kind,
                        url: c.url.to_string(),
                        username: c.username.clone(),
                        secret: None,
                        topic_prefix: Some(c.topic_prefix.clone()),
                        discovery_prefix: Some(c.discovery_prefix.clone()),
                        from: c.from.as_ref().map(ToString::to_string),
                        to: c.to.as_ref().map(ToString::to_string),
                        thumbnail: c.thumbnail,
                    }),
                    has_secret: c.secret.is_some(),
                }
            })
            .collect();
        let l = &cfg.ladder;
        Ok(mars_wire::ChannelsView {
            channels,
            contacts: cfg.contacts.iter().map(contact_view).collect(),
            problems: cfg.problems.clone(),
            ladder: ladder_words(l),
        })
    }

    /// Sends a test notification through `channel` now, on behalf of `by`;
    /// `None` when there is no such channel. Audited.
    pub async fn send_test(
        &self,
        channel: &str,
        by: &Actor,
    ) -> Result<Option<mars_wire::ChannelTest>, mars_storage::StoreError> {
        let cfg = self.settings();
        let Some(ch) = cfg.channel(channel) else {
            return Ok(None);
        };
        let now = mars_storage::now_ms();
        let alert = mars_wire::AlertRecord {
            id: 0,
            at_ms: now,
            level: AlertLevel::Info,
            state: AlertState::Open,
            key: format!("test/{}", ch.name),
            subject: mars_wire::Subject::Other(format!("channel:{}", ch.name)),
            message: format!("A test from MARS, sent by {by}: this channel works."),
            room_id: None,
            family: None,
            times_seen: 1,
            last_seen_ms: now,
            first_analysis_id: None,
            last_analysis_id: None,
            acknowledged: None,
            resolved: None,
            watched: None,
            climbed: 0,
        };
        let note = AlertNotification {
            schema: ALERT_NOTIFICATION_SCHEMA.to_owned(),
            idempotency_key: format!("mars-test-{}-{now}", ch.name),
            reason: "test".into(),
            alert,
            url: None,
            acknowledge_url: None,
            thumbnail_jpeg_base64: None,
        };
        let sent = self.send_through(ch, &note, now, true).await;
        let t = mars_wire::ChannelTest {
            ok: sent.ok,
            result: sent.words,
            host: ch.host(),
            bytes: sent.bytes,
            at_ms: now,
            by: by.to_string(),
        };
        self.store
            .audit(
                by,
                "notification_test",
                &Subject::from(format!("channel:{}", ch.name)),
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
    pub fn mqtt(&self, channel: &str) -> Option<mqtt::MqttLink> {
        locked(&self.mqtt).get(channel).map(|(_, l)| l.clone())
    }

    /// One pass of the alert loop at `now` (milliseconds since the epoch): fan out
    /// new events, put due re-sends in the outbox, try due notifications.
    pub async fn tick(&self, now: i64) -> Result<Tick, mars_storage::StoreError> {
        let mut t = Tick::default();
        let cfg = self.settings();
        if cfg.channels.is_empty() {
            // Nothing to tell: events are marked heard so they do not pile up.
            for e in self.store.alerts().undispatched_events(256).await? {
                self.store.alerts().fan_out(&e, &[], None).await?;
            }
            return Ok(t);
        }
        for e in self.store.alerts().undispatched_events(64).await? {
            let (notes, resend) = self.fan(&cfg, &e, now).await?;
            if self.store.alerts().fan_out(&e, &notes, resend).await? {
                t.events += 1;
            }
        }
        for due in self.store.alerts().resends_due(now).await? {
            let (notes, next, escalated) = round(&cfg, &due, now);
            if self
                .store
                .alerts()
                .resend(&due, &notes, Some(next), &escalated)
                .await?
            {
                t.rounds += 1;
            }
        }
        for n in self.store.alerts().claim_due(now, BATCH, CLAIM_MS).await? {
            t.tries += 1;
            if self.try_one(&cfg, &n, now).await? {
                t.delivered += 1;
            }
        }
        Ok(t)
    }

    /// The notifications of one event: every channel no contact uses hears
    /// of every change; contacts hear of a raise or a rise by the ladder.
    async fn fan(
        &self,
        cfg: &Alerting,
        e: &PendingEvent,
        now: i64,
    ) -> Result<(Vec<NewNotification>, Option<i64>), mars_storage::StoreError> {
        let reason = policy::reason(e.kind);
        let mut notes: Vec<NewNotification> = cfg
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
            for c in &cfg.contacts {
                last.insert(
                    c.name.clone(),
                    self.store
                        .alerts()
                        .last_notified(&e.alert.key, &c.name)
                        .await?,
                );
            }
            let planned = policy::first_round(&e.alert, &cfg.contacts, &cfg.ladder, now, |c| {
                last.get(c).copied().flatten()
            });
            if e.alert.level == AlertLevel::Critical && !planned.is_empty() {
                resend = Some(now + cfg.ladder.resend_every_ms);
            }
            notes.extend(planned.into_iter().filter_map(|p| {
                let ch = cfg.channel(&p.channel)?;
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

    /// One try; true when delivered.
    async fn try_one(
        &self,
        cfg: &Alerting,
        n: &Outgoing,
        now: i64,
    ) -> Result<bool, mars_storage::StoreError> {
        let Some(ch) = cfg.channel(&n.channel) else {
            // A channel taken out of the settings since: nothing can carry it.
            self.store
                .alerts()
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
                .alerts()
                .record_try(n, &TryResult::Dropped, &words, &ch.host(), 0)
                .await?;
            return Ok(false);
        }
        let acknowledge_url = match (&cfg.public_url, contact_news) {
            (Some(base), true) => Some(self.ack_link(cfg, base, n, now).await?),
            _ => None,
        };
        let note = AlertNotification {
            schema: ALERT_NOTIFICATION_SCHEMA.to_owned(),
            idempotency_key: n.idempotency_key.clone(),
            reason: n.reason.clone(),
            alert: n.alert.clone(),
            url: cfg
                .public_url
                .as_ref()
                .map(|b| format!("{b}/alerts/{}", n.alert.id)),
            acknowledge_url,
            thumbnail_jpeg_base64: None,
        };
        let with_photo = ch.thumbnail
            && matches!(
                n.reason.as_str(),
                "raised" | "rose" | "resent" | "escalated"
            );
        let photo = match n.alert.last_analysis_id {
            Some(id) if with_photo => self.thumbnail_of(id).await,
            _ => None,
        };
        let sent = self
            .send_through_with(ch, &note, photo.as_deref().map(Vec::as_slice), now, false)
            .await;
        let result = if sent.ok {
            TryResult::Delivered
        } else if now - n.created_ms + policy::backoff_ms(n.attempts, cfg.retry_after_ms)
            <= cfg.retry_for_ms
        {
            TryResult::Failed {
                retry_ms: Some(now + policy::backoff_ms(n.attempts, cfg.retry_after_ms)),
            }
        } else {
            TryResult::Failed { retry_ms: None }
        };
        self.store
            .alerts()
            .record_try(n, &result, &sent.words, &ch.host(), sent.bytes)
            .await?;
        let failing_key = format!("channel:{}/failing", ch.name);
        match result {
            TryResult::Delivered => {
                self.store
                    .alerts()
                    .resolve_alert_key(
                        &failing_key,
                        &Actor::Mars,
                        &format!("{} delivered again", ch.name),
                        None,
                    )
                    .await?;
            }
            TryResult::Failed { retry_ms: None } => {
                self.store
                    .alerts().raise_alert(&Raise::event(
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

    /// The thumbnail of the analysis's photo, made once per analysis.
    async fn thumbnail_of(&self, analysis: i64) -> Thumbnail {
        if let Some((id, made)) = locked(&self.thumbnail).as_ref()
            && *id == analysis
        {
            return made.clone();
        }
        let made = self.make_thumbnail(analysis).await.map(Arc::new);
        *locked(&self.thumbnail) = Some((analysis, made.clone()));
        made
    }

    /// The thumbnail of the analysis's photo, people pixelated; `None`
    /// when it has no photo or it cannot be made (the notification goes
    /// without it).
    async fn make_thumbnail(&self, analysis: i64) -> Option<Vec<u8>> {
        let record = match self.store.plans().analysis(analysis).await {
            Ok(r) => r,
            Err(e) => {
                tracing::warn!(error = %e, analysis, "no thumbnail: the analysis cannot be read");
                return None;
            }
        };
        let hash = record.photo_hash.as_deref()?;
        // Pixelated are the people MARS found: where it could not look for
        // people, someone may be in the photo unboxed, so it stays here.
        let people_checked = record.report.risks.as_ref().is_some_and(|r| {
            r.coverage
                .family(mars_core::hazard::HazardFamily::People)
                .is_some_and(|c| c.status != mars_core::coverage::CoverageStatus::NotCheckable)
        });
        if !people_checked {
            tracing::info!(
                analysis,
                "no thumbnail: people could not be checked in the photo"
            );
            return None;
        }
        let (_, bytes) = self.store.photos().photo_bytes(hash).await.ok().flatten()?;
        let people: Vec<thumbnail::PersonBox> = record
            .report
            .scene
            .objects
            .iter()
            .filter(|o| o.category == mars_core::scene::Category::Person)
            .filter_map(|o| o.box_px.as_ref())
            .map(|b| [b.xmin(), b.ymin(), b.xmax(), b.ymax()])
            .collect();
        match tokio::task::spawn_blocking(move || thumbnail::make(&bytes, &people)).await {
            Ok(Ok(jpeg)) => Some(jpeg),
            Ok(Err(why)) => {
                tracing::warn!(analysis, why, "no thumbnail");
                None
            }
            Err(e) => {
                tracing::warn!(analysis, error = %e, "no thumbnail");
                None
            }
        }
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
        self.send_through_with(ch, note, None, now, test).await
    }

    /// Like [`Dispatcher::send_through`], with a thumbnail for a channel
    /// marked for them (MQTT carries none: its topics hold state).
    async fn send_through_with(
        &self,
        ch: &channels::Channel,
        note: &AlertNotification,
        photo: Option<&[u8]>,
        now: i64,
        test: bool,
    ) -> deliver::Sent {
        use mars_wire::ChannelKind;
        match ch.kind {
            ChannelKind::Webhook | ChannelKind::Ntfy => {
                deliver::send(&self.client, ch, note, photo, now).await
            }
            ChannelKind::Email => deliver::email(ch, note, photo).await,
            ChannelKind::Mqtt => match self.mqtt(&ch.name) {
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
        cfg: &Alerting,
        base: &str,
        n: &Outgoing,
        now: i64,
    ) -> Result<String, mars_storage::StoreError> {
        let token = hex::encode(rand::random::<[u8; 32]>());
        self.store
            .alerts()
            .add_ack_link(
                &token_hash(&token),
                n.alert.id,
                &n.contact,
                now + cfg.link_valid_ms,
            )
            .await?;
        Ok(format!("{base}/ack/{token}"))
    }
}

/// The alerts whose answering plan is done: resolved by it, or, in a
/// watched room, waiting for a frame that shows the hazard gone (the
/// room's watches look at once).
pub async fn settle_answered(
    store: &mars_storage::Store,
) -> Result<mars_storage::alerts::Answered, mars_storage::StoreError> {
    let a = store.alerts().resolve_answered().await?;
    for (alert, room) in &a.verifying {
        look_again(store, *alert, *room).await;
    }
    Ok(a)
}

/// Makes the watches of `room` look now: a plan that answered `alert` is done.
async fn look_again(store: &mars_storage::Store, alert: i64, room: i64) {
    let watches = match store.watches().list(Some(room)).await {
        Ok(w) => w,
        Err(e) => {
            tracing::warn!(error = %e, room, "the watches of a room could not be read");
            return;
        }
    };
    for w in watches {
        let why = format!("the plan answering alert {alert} is done: is the hazard gone?");
        if let Err(e) = store.watches().look_now(w.id, &Actor::Mars, &why).await {
            tracing::warn!(error = %e, watch = w.id, "a watch could not be asked to look");
        }
    }
}

/// The notifications of a re-send round: the contacts the ladder has
/// reached so far, and the next due time.
fn round(cfg: &Alerting, due: &ResendDue, now: i64) -> (Vec<NewNotification>, i64, Vec<String>) {
    notes_of(
        cfg,
        due,
        policy::resend_round(&due.alert, &cfg.contacts, &cfg.ladder, now),
    )
}

/// A round's notifications, next due time and newly reached contacts.
fn notes_of(
    cfg: &Alerting,
    due: &ResendDue,
    r: policy::Round,
) -> (Vec<NewNotification>, i64, Vec<String>) {
    let notes = r
        .planned
        .into_iter()
        .filter_map(|p| {
            let ch = cfg.channel(&p.channel)?;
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

/// The ladder's times, in words.
pub fn ladder_words(l: &policy::Ladder) -> String {
    format!(
        "critical alerts are sent again every {} min and reach the next contact after each {} min unanswered; a warning of the same place and hazard is not sent to a contact again within {} min",
        l.resend_every_ms / 60_000,
        l.escalate_after_ms / 60_000,
        l.cooldown_ms / 60_000
    )
}

/// A contact as the API shows it.
pub fn contact_view(k: &policy::Contact) -> mars_wire::ContactView {
    mars_wire::ContactView {
        name: k.name.clone(),
        channels: k.channels.clone(),
        min_level: k.min_level,
        quiet_hours: k.quiet.map(|q| q.to_string()),
        from_page: k.from_page,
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
pub async fn run(d: Dispatcher, changes: crate::changes::Changes) {
    if let Err(e) = d.reload().await {
        tracing::warn!(error = %e, "reading the alert settings set on the dashboard failed; the config file's are in force");
    }
    for p in &d.settings().problems {
        eprintln!("mars: alerts: {p}");
    }
    let mut heard = changes.subscribe();
    let mut lead = mars_storage::leadership::Leadership::new(&d.store, "mars:alerts:mqtt");
    let mut ticks = 0u64;
    let mut tick = tokio::time::interval(TICK);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        let ticked = tokio::select! {
            _ = tick.tick() => true,
            c = heard.recv() => match c {
                Ok(mars_wire::Change::AlertSettings) => {
                    if let Err(e) = d.reload().await {
                        tracing::warn!(error = %e, "reading the changed alert settings failed; trying again at the next change");
                    }
                    false
                }
                Err(tokio::sync::broadcast::error::RecvError::Lagged(_)) => {
                    // A settings change may be among those missed.
                    if let Err(e) = d.reload().await {
                        tracing::warn!(error = %e, "reading the alert settings failed; trying again at the next change");
                    }
                    false
                }
                Ok(mars_wire::Change::Alert { .. }) => false,
                Ok(_) => continue,
                Err(tokio::sync::broadcast::error::RecvError::Closed) => return,
            },
        };
        match d.tick(mars_storage::now_ms()).await {
            Ok(t) if t.any() => changes.publish(mars_wire::Change::Alert { alert: None }),
            Ok(_) => {}
            Err(e) => tracing::warn!(error = %e, "alert dispatch failed; trying again"),
        }
        // Plans finish on the robots' schedule: once a tick is soon enough.
        if ticked {
            match settle_answered(&d.store).await {
                Ok(a) if !a.resolved.is_empty() || !a.verifying.is_empty() => {
                    changes.publish(mars_wire::Change::Alert { alert: None });
                }
                Ok(_) => {}
                Err(e) => {
                    tracing::warn!(error = %e, "resolving alerts of done plans failed; trying again");
                }
            }
        }
        // Who holds the broker connections: checked every LEAD_EVERY ticks.
        if ticked {
            if ticks.is_multiple_of(LEAD_EVERY) {
                d.set_mqtt_leader(lead.check().await);
            }
            ticks += 1;
        }
    }
}
