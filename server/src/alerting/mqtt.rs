//! MQTT for Home Assistant and any other broker client: MARS's state as
//! retained topics under a prefix (`mars` by default), an availability
//! topic with a last will, and Home Assistant's MQTT discovery, so HA shows
//! per room a "person on the floor" and a "fire" binary sensor and an
//! "unchecked hazards" sensor, per robot its connectivity and a "stop"
//! button. A stop is always safe, so the button is the one command MARS
//! takes over MQTT; approval never goes over MQTT. Who may publish to the
//! command topics is the broker's ACL: MARS's own user and the broker's
//! trusted clients.
//!
//! Topics (`P` the prefix, `D` the discovery prefix, `homeassistant`):
//! - `P/status`: `online`, or `offline` (the last will).
//! - `P/alert/ID`: the alert as JSON while it is active; emptied (retained
//!   removed) when it is resolved.
//! - `P/room/ID/person_on_floor`, `P/room/ID/fire`: `ON` (an active alert),
//!   `OFF` (the latest analysis checked and found none), or `None`, which
//!   Home Assistant shows as unknown (no analysis yet, or the latest could
//!   not check it), with `.../attributes` (the alert, its state and who
//!   took it on, or why it is unknown);
//!   `P/room/ID/unchecked`: how many families its latest analysis could not check.
//! - `P/robot/ID/connectivity`: `ON` / `OFF`; `P/robot/ID/stop/set`: send
//!   `STOP` to stop it.
//! - `D/binary_sensor/mars_room_ID/person_on_floor/config` and the like.

use super::channels::Channel;
use mars_storage::Store;
use mars_storage::robots::RobotId;
use mars_wire::Actor;
use mars_wire::{AlertLevel, AlertRecord, AlertState, Connection};
use rumqttc::{AsyncClient, Event, LastWill, MqttOptions, Packet, QoS};
use serde_json::json;
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// What a stop pressed over MQTT must also do (wake the robot's poll, tell
/// the pages): given the robot's id.
pub type OnStop = Arc<dyn Fn(i64) + Send + Sync>;

/// The link's state, for tries and the settings page.
#[derive(Debug, Default, Clone, PartialEq, Eq)]
pub struct LinkState {
    /// Whether the broker accepted the connection and it is up.
    pub connected: bool,
    /// The last connection error, in words.
    pub last_error: String,
    /// Full syncs made (one per connection).
    pub syncs: u64,
}

/// One broker connection, kept up by its own task.
#[derive(Clone)]
pub struct MqttLink {
    client: AsyncClient,
    prefix: String,
    discovery: String,
    state: Arc<Mutex<LinkState>>,
    store: Store,
    heartbeat_limit_ms: i64,
    host: String,
    /// Set by [`MqttLink::stop`]: the connection is not made again.
    stopped: Arc<std::sync::atomic::AtomicBool>,
}

impl std::fmt::Debug for MqttLink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MqttLink")
            .field("host", &self.host)
            .field("prefix", &self.prefix)
            .finish_non_exhaustive()
    }
}

fn lock(m: &Mutex<LinkState>) -> std::sync::MutexGuard<'_, LinkState> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

impl MqttLink {
    /// Connects to the channel's broker and keeps the connection up (the
    /// task reconnects after each error, a second apart).
    pub fn start(ch: &Channel, store: Store, heartbeat_limit_ms: i64, on_stop: OnStop) -> MqttLink {
        let host = ch.url.host_str().unwrap_or("localhost").to_owned();
        let port = ch.url.port().unwrap_or(1883);
        let prefix = ch.topic_prefix.clone();
        let id = format!("mars-{}-{:08x}", ch.name, rand::random::<u32>());
        let mut o = MqttOptions::new(id, host.clone(), port);
        o.set_keep_alive(Duration::from_secs(15));
        o.set_last_will(LastWill::new(
            format!("{prefix}/status"),
            "offline",
            QoS::AtLeastOnce,
            true,
        ));
        if let Some(user) = &ch.username {
            o.set_credentials(
                user.clone(),
                ch.secret
                    .as_ref()
                    .map(|s| s.expose().to_owned())
                    .unwrap_or_default(),
            );
        }
        let (client, mut events) = AsyncClient::new(o, 256);
        let link = MqttLink {
            client,
            prefix,
            discovery: ch.discovery_prefix.clone(),
            state: Arc::default(),
            store,
            heartbeat_limit_ms,
            host: format!("{host}:{port}"),
            stopped: Arc::default(),
        };
        let me = link.clone();
        tokio::spawn(async move {
            loop {
                match events.poll().await {
                    Ok(Event::Incoming(Packet::ConnAck(_))) => {
                        {
                            let mut s = lock(&me.state);
                            s.connected = true;
                            s.last_error.clear();
                        }
                        let m = me.clone();
                        // Not in this loop: publishing waits on it.
                        tokio::spawn(async move {
                            // A clean session each time: subscribe again.
                            let stop = format!("{}/robot/+/stop/set", m.prefix);
                            if let Err(e) = m.client.subscribe(stop, QoS::AtLeastOnce).await {
                                tracing::warn!(error = %e, "MQTT subscribe failed");
                            }
                            if let Err(e) = m.sync_all().await {
                                tracing::warn!(error = %e, "MQTT sync failed");
                            }
                            lock(&m.state).syncs += 1;
                        });
                    }
                    Ok(Event::Incoming(Packet::Publish(p))) => {
                        me.command(&p.topic, &p.payload, &on_stop).await;
                    }
                    Ok(_) => {}
                    Err(_) if me.stopped.load(std::sync::atomic::Ordering::Relaxed) => break,
                    Err(e) => {
                        {
                            let mut s = lock(&me.state);
                            s.connected = false;
                            s.last_error = describe(&e);
                        }
                        tracing::warn!(error = %e, broker = %me.host, "MQTT connection failed; trying again");
                        tokio::time::sleep(Duration::from_secs(1)).await;
                    }
                }
            }
        });
        link
    }

    /// Closes the connection for good, and the task ends. `offline`: its
    /// channel changed or was removed, so MARS is marked offline on the
    /// broker; else another instance took the connection over and speaks
    /// for MARS.
    pub fn stop(&self, offline: bool) {
        use std::sync::atomic::Ordering;
        self.stopped.store(true, Ordering::Relaxed);
        if offline {
            let _ = self.client.try_publish(
                format!("{}/status", self.prefix),
                QoS::AtLeastOnce,
                true,
                "offline",
            );
        }
        let _ = self.client.try_disconnect();
        let mut s = lock(&self.state);
        s.connected = false;
        s.last_error = if offline {
            "closed: the channel was changed or removed".into()
        } else {
            "closed: another instance holds the connection".into()
        };
    }

    /// The broker's host and port.
    pub fn host(&self) -> &str {
        &self.host
    }

    /// The connection's state now.
    pub fn state(&self) -> LinkState {
        lock(&self.state).clone()
    }

    async fn command(&self, topic: &str, payload: &[u8], on_stop: &OnStop) {
        let Some(id) = topic
            .strip_prefix(&format!("{}/robot/", self.prefix))
            .and_then(|t| t.strip_suffix("/stop/set"))
            .and_then(|id| id.parse::<i64>().ok())
        else {
            return;
        };
        if payload != b"STOP" {
            tracing::warn!(topic, "MQTT: a stop needs the payload STOP; ignored");
            return;
        }
        match self
            .store
            .robots()
            .emergency_stop(RobotId(id), &Actor::from("mqtt"))
            .await
        {
            Ok(true) => {
                tracing::warn!(robot = id, "emergency stop over MQTT");
                on_stop(id);
            }
            Ok(false) => tracing::warn!(robot = id, "MQTT stop for no such robot"),
            Err(e) => tracing::warn!(robot = id, error = %e, "MQTT stop failed"),
        }
    }

    async fn put_all(
        &self,
        entries: impl IntoIterator<Item = (String, Vec<u8>)>,
    ) -> Result<usize, String> {
        let mut n = 0;
        for (t, b) in entries {
            n += self.put(t, b).await.map_err(|e| e.to_string())?;
        }
        Ok(n)
    }

    async fn put(&self, topic: String, payload: Vec<u8>) -> Result<usize, rumqttc::ClientError> {
        let n = topic.len() + payload.len();
        self.client
            .publish(topic, QoS::AtLeastOnce, true, payload)
            .await?;
        Ok(n)
    }

    /// Publishes availability, every discovery config and every state:
    /// what a (re)connected broker and Home Assistant need. Bytes published.
    pub async fn sync_all(&self) -> Result<usize, String> {
        let p = &self.prefix;
        let mut n = self
            .put(format!("{p}/status"), b"online".to_vec())
            .await
            .map_err(|e| e.to_string())?;
        let rooms = self.store.rooms().list().await.map_err(|e| e.to_string())?;
        for r in &rooms {
            n += self.discover_room(r.room.id, &r.room.name).await?;
        }
        let robots = self
            .store
            .robots()
            .list(self.heartbeat_limit_ms)
            .await
            .map_err(|e| e.to_string())?;
        for r in &robots {
            n += self.discover_robot(r.id, &r.name).await?;
        }
        n += self.publish_states().await?;
        Ok(n)
    }

    fn device(&self, kind: &str, id: i64, name: &str) -> serde_json::Value {
        json!({
            "identifiers": [format!("mars_{kind}_{id}")],
            "name": format!("MARS {name}"),
            "manufacturer": "MARS",
            "model": if kind == "room" { "watched room" } else { "assistive robot" },
        })
    }

    fn config(
        &self,
        component: &str,
        node: &str,
        object: &str,
        body: serde_json::Value,
    ) -> (String, Vec<u8>) {
        let mut body = body;
        body["availability_topic"] = json!(format!("{}/status", self.prefix));
        body["unique_id"] = json!(format!("{node}_{object}"));
        (
            format!("{}/{component}/{node}/{object}/config", self.discovery),
            body.to_string().into_bytes(),
        )
    }

    async fn discover_room(&self, id: i64, name: &str) -> Result<usize, String> {
        let p = &self.prefix;
        let node = format!("mars_room_{id}");
        let dev = self.device("room", id, name);
        let entries = [
            self.config(
                "binary_sensor",
                &node,
                "person_on_floor",
                json!({
                    "name": "Person on the floor",
                    "device_class": "safety",
                    "state_topic": format!("{p}/room/{id}/person_on_floor"),
                    "json_attributes_topic": format!("{p}/room/{id}/person_on_floor/attributes"),
                    "payload_on": "ON", "payload_off": "OFF",
                    "device": dev.clone(),
                }),
            ),
            self.config(
                "binary_sensor",
                &node,
                "fire",
                json!({
                    "name": "Fire or smoke",
                    "device_class": "smoke",
                    "state_topic": format!("{p}/room/{id}/fire"),
                    "json_attributes_topic": format!("{p}/room/{id}/fire/attributes"),
                    "payload_on": "ON", "payload_off": "OFF",
                    "device": dev.clone(),
                }),
            ),
            self.config(
                "sensor",
                &node,
                "unchecked",
                json!({
                    "name": "Unchecked hazards",
                    "state_topic": format!("{p}/room/{id}/unchecked"),
                    "unit_of_measurement": "families",
                    "device": dev,
                }),
            ),
        ];
        self.put_all(entries).await
    }

    async fn discover_robot(&self, id: i64, name: &str) -> Result<usize, String> {
        let p = &self.prefix;
        let node = format!("mars_robot_{id}");
        let dev = self.device("robot", id, name);
        let entries = [
            self.config(
                "binary_sensor",
                &node,
                "connectivity",
                json!({
                    "name": "Connected",
                    "device_class": "connectivity",
                    "state_topic": format!("{p}/robot/{id}/connectivity"),
                    "payload_on": "ON", "payload_off": "OFF",
                    "device": dev.clone(),
                }),
            ),
            self.config(
                "button",
                &node,
                "stop",
                json!({
                    "name": "Emergency stop",
                    "command_topic": format!("{p}/robot/{id}/stop/set"),
                    "payload_press": "STOP",
                    "device": dev,
                }),
            ),
        ];
        self.put_all(entries).await
    }

    /// Publishes every room's and robot's state from the alerts and robots
    /// as they are now. Bytes published.
    pub async fn publish_states(&self) -> Result<usize, String> {
        let p = &self.prefix;
        let active = self
            .store
            .alerts()
            .active_alerts()
            .await
            .map_err(|e| e.to_string())?;
        let rooms = self.store.rooms().list().await.map_err(|e| e.to_string())?;
        let mut n = 0;
        for r in &rooms {
            let id = r.room.id;
            for (object, family, level) in [
                ("person_on_floor", "people", Some(AlertLevel::Critical)),
                ("fire", "fire", None),
            ] {
                let alert = active.iter().find(|a| {
                    a.room_id == Some(id)
                        && a.family.as_deref() == Some(family)
                        && level.is_none_or(|l| a.level == l)
                });
                // OFF only when the room's latest analysis checked the
                // family: a room never analysed, or whose latest analysis
                // could not check it, is unknown to Home Assistant ("None"),
                // never "nobody on the floor".
                let checked =
                    r.latest_analysis.is_some() && !r.unchecked.iter().any(|f| f == family);
                let on = match (alert, checked) {
                    (Some(_), _) => "ON",
                    (None, true) => "OFF",
                    (None, false) => "None",
                };
                n += self
                    .put(format!("{p}/room/{id}/{object}"), on.as_bytes().to_vec())
                    .await
                    .map_err(|e| e.to_string())?;
                let attrs = match alert {
                    Some(a) => json!({
                        "alert": a.id,
                        "state": a.state,
                        "level": a.level,
                        "since_ms": a.at_ms,
                        "acknowledged_by": a.acknowledged.as_ref().map(|k| k.by.clone()),
                        "message": a.message,
                    }),
                    None if checked => json!({}),
                    None => json!({
                        "checked": false,
                        "why": match r.latest_analysis {
                            None => "no analysis of this room yet".to_owned(),
                            Some(a) => format!("analysis {a} could not check {family}"),
                        },
                    }),
                };
                n += self
                    .put(
                        format!("{p}/room/{id}/{object}/attributes"),
                        attrs.to_string().into_bytes(),
                    )
                    .await
                    .map_err(|e| e.to_string())?;
            }
            n += self
                .put(
                    format!("{p}/room/{id}/unchecked"),
                    r.unchecked.len().to_string().into_bytes(),
                )
                .await
                .map_err(|e| e.to_string())?;
        }
        let robots = self
            .store
            .robots()
            .list(self.heartbeat_limit_ms)
            .await
            .map_err(|e| e.to_string())?;
        for r in &robots {
            let on = if r.connection == Connection::Online {
                "ON"
            } else {
                "OFF"
            };
            n += self
                .put(
                    format!("{p}/robot/{}/connectivity", r.id),
                    on.as_bytes().to_vec(),
                )
                .await
                .map_err(|e| e.to_string())?;
        }
        Ok(n)
    }

    /// Publishes one alert's state (removed when resolved) and every room's
    /// and robot's: one try of an MQTT notification. Bytes published.
    pub async fn publish_alert(&self, a: &AlertRecord) -> Result<usize, String> {
        let s = self.state();
        if !s.connected {
            return Err(if s.last_error.is_empty() {
                "not connected to the broker yet".to_owned()
            } else {
                format!("not connected to the broker: {}", s.last_error)
            });
        }
        let topic = format!("{}/alert/{}", self.prefix, a.id);
        let body = if a.state == AlertState::Resolved {
            Vec::new()
        } else {
            serde_json::to_vec(a).map_err(|e| e.to_string())?
        };
        let mut n = self.put(topic, body).await.map_err(|e| e.to_string())?;
        if let Some(room) = a.room_id
            && let Ok(info) = self.store.rooms().room_info(room).await
        {
            n += self.discover_room(room, &info.name).await?;
        }
        n += self.publish_states().await?;
        Ok(n)
    }
}

impl MqttLink {
    /// Publishes a test to `P/test` (not retained): one try of the settings
    /// page's "send a test".
    pub async fn publish_test(&self, n: &mars_wire::AlertNotification) -> super::deliver::Sent {
        let s = self.state();
        if !s.connected {
            return super::deliver::Sent {
                ok: false,
                words: if s.last_error.is_empty() {
                    "not connected to the broker yet".to_owned()
                } else {
                    format!("not connected to the broker: {}", s.last_error)
                },
                bytes: 0,
            };
        }
        let body = serde_json::to_vec(n).unwrap_or_default();
        let topic = format!("{}/test", self.prefix);
        let bytes = (topic.len() + body.len()) as i64;
        match self
            .client
            .publish(topic, QoS::AtLeastOnce, false, body)
            .await
        {
            Ok(()) => super::deliver::Sent {
                ok: true,
                words: "published".into(),
                bytes,
            },
            Err(e) => super::deliver::Sent {
                ok: false,
                words: format!("not published: {e}"),
                bytes: 0,
            },
        }
    }
}

/// A connection error in words a person can act on.
fn describe(e: &rumqttc::ConnectionError) -> String {
    use rumqttc::{ConnectReturnCode, ConnectionError};
    match e {
        ConnectionError::ConnectionRefused(
            ConnectReturnCode::BadUserNamePassword | ConnectReturnCode::NotAuthorized,
        ) => "the broker refused the user name or password".to_owned(),
        ConnectionError::ConnectionRefused(c) => {
            format!("the broker refused the connection ({c:?})")
        }
        ConnectionError::Io(io) => format!("the broker cannot be reached ({io})"),
        other => other.to_string(),
    }
}
