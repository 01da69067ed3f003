//! The alert channels and contacts set on the dashboard, beside those of
//! the config file: each channel's address and, sealed by the alerting
//! service, its secret; each caregiver's own channels, lowest level and
//! quiet hours, and their place in the order contacts are asked. Storage
//! keeps them and audits every change; the alerting service checks them.

use super::{StoreError, audit, now_ms};
use mars_wire::{Actor, Subject};
use mars_wire::{AlertLevel, ChannelKind};

aggregate! {
    /// The store's alert channels and contacts: who is told, and through what.
    AlertSettings, alert_settings
}

/// A channel as kept.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StoredChannel {
    /// Its name, unique among the channels.
    pub name: String,
    /// How it travels.
    pub kind: ChannelKind,
    /// Where to.
    pub url: String,
    /// The broker's or mail server's user name.
    pub username: Option<String>,
    /// The secret, sealed (never the secret itself).
    pub sealed_secret: Option<Vec<u8>>,
    /// MQTT: the prefix of MARS's topics.
    pub topic_prefix: Option<String>,
    /// MQTT: Home Assistant's discovery prefix.
    pub discovery_prefix: Option<String>,
    /// E-mail: the sender.
    pub from: Option<String>,
    /// E-mail: the recipient.
    pub to: Option<String>,
    /// Whether notifications through it carry a thumbnail of the photo.
    pub thumbnail: bool,
    /// Who set it last.
    pub updated_by: String,
    /// When, milliseconds since the epoch.
    pub updated_ms: i64,
}

/// A caregiver's choice of how they are told, as kept.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StoredContact {
    /// The caregiver's user name.
    pub user: String,
    /// Their place in the order contacts are asked (lower first).
    pub position: i64,
    /// The channels that reach them.
    pub channels: Vec<String>,
    /// The lowest level they are told of.
    pub min_level: AlertLevel,
    /// When warnings and info wait, local time (`22:00-07:00`).
    pub quiet_hours: Option<String>,
    /// When they set it, milliseconds since the epoch.
    pub updated_ms: i64,
}

type ChannelRow = (
    String,
    String,
    String,
    Option<String>,
    Option<Vec<u8>>,
    Option<String>,
    Option<String>,
    Option<String>,
    Option<String>,
    i64,
    String,
    i64,
);

type ContactRow = (String, i64, String, String, Option<String>, i64);

fn corrupt(what: &'static str, reason: impl ToString) -> StoreError {
    StoreError::Corrupt {
        what,
        reason: reason.to_string(),
    }
}

fn channel(r: ChannelRow) -> Result<StoredChannel, StoreError> {
    Ok(StoredChannel {
        kind: ChannelKind::from_name(&r.1)
            .ok_or_else(|| corrupt("alert channel", format!("kind {:?}", r.1)))?,
        name: r.0,
        url: r.2,
        username: r.3,
        sealed_secret: r.4,
        topic_prefix: r.5,
        discovery_prefix: r.6,
        from: r.7,
        to: r.8,
        thumbnail: r.9 != 0,
        updated_by: r.10,
        updated_ms: r.11,
    })
}

fn contact(r: ContactRow) -> Result<StoredContact, StoreError> {
    Ok(StoredContact {
        channels: serde_json::from_str(&r.2).map_err(|e| corrupt("alert contact", e))?,
        min_level: AlertLevel::from_name(&r.3)
            .ok_or_else(|| corrupt("alert contact", format!("level {:?}", r.3)))?,
        user: r.0,
        position: r.1,
        quiet_hours: r.4,
        updated_ms: r.5,
    })
}

impl AlertSettings<'_> {
    /// The channels set on the dashboard, by name.
    #[tracing::instrument(name = "storage.alert_channels", level = "debug", skip_all)]
    pub async fn alert_channels(self) -> Result<Vec<StoredChannel>, StoreError> {
        let rows: Vec<ChannelRow> = sqlx::query_as(
            "SELECT name, kind, url, username, secret, topic_prefix, discovery_prefix,
                    mail_from, mail_to, thumbnail, updated_by, updated_ms
             FROM alert_channels ORDER BY name",
        )
        .fetch_all(self.pool())
        .await?;
        rows.into_iter().map(channel).collect()
    }

    /// Adds the channel, or replaces the one of its name; audited without
    /// the secret. True when it was new.
    #[tracing::instrument(name = "storage.put_alert_channel", level = "debug", skip_all)]
    pub async fn put_alert_channel(self, c: &StoredChannel) -> Result<bool, StoreError> {
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        let old: Option<(String,)> =
            sqlx::query_as("SELECT name FROM alert_channels WHERE name = $1")
                .bind(&c.name)
                .fetch_optional(&mut *tx)
                .await?;
        sqlx::query(
            "INSERT INTO alert_channels (name, kind, url, username, secret, topic_prefix,
                 discovery_prefix, mail_from, mail_to, thumbnail, updated_by, updated_ms)
             VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12)
             ON CONFLICT (name) DO UPDATE SET kind = $2, url = $3, username = $4,
                 secret = $5, topic_prefix = $6, discovery_prefix = $7, mail_from = $8,
                 mail_to = $9, thumbnail = $10, updated_by = $11, updated_ms = $12",
        )
        .bind(&c.name)
        .bind(c.kind.as_str())
        .bind(&c.url)
        .bind(&c.username)
        .bind(&c.sealed_secret)
        .bind(&c.topic_prefix)
        .bind(&c.discovery_prefix)
        .bind(&c.from)
        .bind(&c.to)
        .bind(i64::from(c.thumbnail))
        .bind(&c.updated_by)
        .bind(c.updated_ms)
        .execute(&mut *tx)
        .await?;
        let detail = format!(
            "{} to {}{}{}",
            c.kind,
            c.url,
            if c.sealed_secret.is_some() {
                ", with a secret"
            } else {
                ""
            },
            if c.thumbnail { ", with thumbnails" } else { "" }
        );
        let action = if old.is_none() {
            "alert_channel.add"
        } else {
            "alert_channel.change"
        };
        audit(
            &mut *tx,
            &Actor::from(c.updated_by.as_str()),
            action,
            &Subject::from(format!("channel:{}", c.name)),
            &detail,
        )
        .await?;
        tx.commit().await?;
        Ok(old.is_none())
    }

    /// Removes the channel set on the dashboard of this name; audited.
    /// False when there was none.
    #[tracing::instrument(name = "storage.delete_alert_channel", level = "debug", skip_all)]
    pub async fn delete_alert_channel(self, name: &str, by: &Actor) -> Result<bool, StoreError> {
        self.delete_audited(
            "DELETE FROM alert_channels WHERE name = $1",
            name,
            by,
            "alert_channel.remove",
            &Subject::from(format!("channel:{name}")),
        )
        .await
    }

    /// Runs `delete` (one `$1` parameter, `key`) and audits it when it removed a row.
    async fn delete_audited(
        self,
        delete: &str,
        key: &str,
        by: &Actor,
        action: &str,
        subject: &Subject,
    ) -> Result<bool, StoreError> {
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        let gone = sqlx::query(delete)
            .bind(key)
            .execute(&mut *tx)
            .await?
            .rows_affected()
            > 0;
        if gone {
            audit(&mut *tx, by, action, subject, "").await?;
        }
        tx.commit().await?;
        Ok(gone)
    }

    /// The caregivers' own contact choices, in the order they are asked.
    #[tracing::instrument(name = "storage.alert_contacts", level = "debug", skip_all)]
    pub async fn alert_contacts(self) -> Result<Vec<StoredContact>, StoreError> {
        let rows: Vec<ContactRow> = sqlx::query_as(
            "SELECT username, position, channels, min_level, quiet_hours, updated_ms
             FROM alert_contacts ORDER BY position, username",
        )
        .fetch_all(self.pool())
        .await?;
        rows.into_iter().map(contact).collect()
    }

    /// Sets how `user` is told (on behalf of `by`), keeping their place in the order (a new
    /// contact is asked last); audited.
    #[tracing::instrument(name = "storage.put_alert_contact", level = "debug", skip_all)]
    pub async fn put_alert_contact(
        self,
        user: &str,
        channels: &[String],
        min_level: AlertLevel,
        quiet_hours: Option<&str>,
        by: &Actor,
    ) -> Result<StoredContact, StoreError> {
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        let place: Option<(i64,)> =
            sqlx::query_as("SELECT position FROM alert_contacts WHERE username = $1")
                .bind(user)
                .fetch_optional(&mut *tx)
                .await?;
        let position = match place {
            Some((p,)) => p,
            None => {
                let (last,): (Option<i64>,) =
                    sqlx::query_as("SELECT MAX(position) FROM alert_contacts")
                        .fetch_one(&mut *tx)
                        .await?;
                last.map_or(1, |p| p + 1)
            }
        };
        let list = serde_json::to_string(channels).map_err(|e| corrupt("alert contact", e))?;
        let now = now_ms();
        sqlx::query(
            "INSERT INTO alert_contacts (username, position, channels, min_level, quiet_hours, updated_ms)
             VALUES ($1, $2, $3, $4, $5, $6)
             ON CONFLICT (username) DO UPDATE SET channels = $3, min_level = $4,
                 quiet_hours = $5, updated_ms = $6",
        )
        .bind(user)
        .bind(position)
        .bind(&list)
        .bind(min_level.as_str())
        .bind(quiet_hours)
        .bind(now)
        .execute(&mut *tx)
        .await?;
        audit(
            &mut *tx,
            by,
            "alert_contact.set",
            &Subject::from(format!("contact:{user}")),
            &format!(
                "{min_level} and above through {}; quiet hours {}",
                if channels.is_empty() {
                    "no channel".to_owned()
                } else {
                    channels.join(", ")
                },
                quiet_hours.unwrap_or("none")
            ),
        )
        .await?;
        tx.commit().await?;
        Ok(StoredContact {
            user: user.to_owned(),
            position,
            channels: channels.to_vec(),
            min_level,
            quiet_hours: quiet_hours.map(str::to_owned),
            updated_ms: now,
        })
    }

    /// Stops telling `user` outside the dashboard; audited. False when they
    /// were no contact.
    #[tracing::instrument(name = "storage.delete_alert_contact", level = "debug", skip_all)]
    pub async fn delete_alert_contact(self, user: &str, by: &Actor) -> Result<bool, StoreError> {
        self.delete_audited(
            "DELETE FROM alert_contacts WHERE username = $1",
            user,
            by,
            "alert_contact.remove",
            &Subject::from(format!("contact:{user}")),
        )
        .await
    }

    /// Moves `user` one place earlier (`earlier`) or later in the order
    /// contacts are asked; audited. False when they are no contact or
    /// already first or last.
    #[tracing::instrument(name = "storage.move_alert_contact", level = "debug", skip_all)]
    pub async fn move_alert_contact(
        self,
        user: &str,
        earlier: bool,
        by: &Actor,
    ) -> Result<bool, StoreError> {
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        let order: Vec<(String, i64)> = sqlx::query_as(
            "SELECT username, position FROM alert_contacts ORDER BY position, username",
        )
        .fetch_all(&mut *tx)
        .await?;
        let Some(at) = order.iter().position(|(u, _)| u == user) else {
            return Ok(false);
        };
        let other = match (earlier, at) {
            (true, 0) => return Ok(false),
            (true, _) => at - 1,
            (false, _) if at + 1 >= order.len() => return Ok(false),
            (false, _) => at + 1,
        };
        // Positions are renumbered 1.. in the new order, so ties cannot stay.
        let mut names: Vec<&str> = order.iter().map(|(u, _)| u.as_str()).collect();
        names.swap(at, other);
        for (i, u) in names.iter().enumerate() {
            sqlx::query("UPDATE alert_contacts SET position = $1 WHERE username = $2")
                .bind(i as i64 + 1)
                .bind(*u)
                .execute(&mut *tx)
                .await?;
        }
        audit(
            &mut *tx,
            by,
            "alert_contact.move",
            &Subject::from(format!("contact:{user}")),
            &format!("now asked {}", other + 1),
        )
        .await?;
        tx.commit().await?;
        Ok(true)
    }
}
