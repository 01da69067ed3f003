//! Changing the alert settings from the dashboard: an administrator adds,
//! changes and removes channels (the config file's stay as the file says);
//! each caregiver chooses the channels that reach them, their lowest level
//! and quiet hours; an administrator orders the contacts. Every change is
//! checked as the file's settings are, stored and audited, put in force in
//! this process at once, and in the others on the change they hear.

use super::Dispatcher;
use super::channels::{ChannelConfig, Secret, channel};
use super::policy::QuietHours;
use mars_storage::alert_settings::StoredChannel;
use mars_wire::Actor;
use mars_wire::{ChannelChoice, ChannelSettings, ContactSettings, MyContact};

/// Longest secret, characters.
pub const MAX_SECRET_CHARS: usize = 1000;
/// Longest URL, user name, prefix or address, characters.
pub const MAX_FIELD_CHARS: usize = 2000;

/// A settings change that cannot be made.
#[derive(Debug, thiserror::Error)]
pub enum SettingsError {
    /// The settings cannot work; why.
    #[error("{0}")]
    Invalid(String),
    /// A channel of the config file.
    #[error("the channel {0:?} is set in the configuration file: change it there")]
    FileChannel(String),
    /// No such channel or contact.
    #[error("{0}")]
    NotFound(String),
    /// Storage failed.
    #[error(transparent)]
    Store(#[from] mars_storage::StoreError),
}

fn bounded(what: &str, v: &Option<String>, max: usize) -> Result<(), SettingsError> {
    match v {
        Some(t) if t.chars().count() > max || t.chars().any(char::is_control) => Err(
            SettingsError::Invalid(format!("{what} must be at most {max} printable characters")),
        ),
        _ => Ok(()),
    }
}

/// An empty field is no value.
fn given(v: &Option<String>) -> Option<String> {
    v.as_ref()
        .map(|t| t.trim().to_owned())
        .filter(|t| !t.is_empty())
}

impl Dispatcher {
    /// Adds the channel, or changes the dashboard's channel of its name, on
    /// behalf of `by`; a change without a secret keeps the one it had.
    pub async fn put_channel(
        &self,
        s: &ChannelSettings,
        by: &Actor,
    ) -> Result<mars_wire::ChannelsView, SettingsError> {
        let name = s.name.trim().to_owned();
        if name.is_empty()
            || name.len() > 100
            || !name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
        {
            return Err(SettingsError::Invalid(format!(
                "a channel's name is 1 to 100 letters, digits, '-', '_' or '.', not {name:?}"
            )));
        }
        if self.base.file.channels.iter().any(|c| c.name == name) {
            return Err(SettingsError::FileChannel(name));
        }
        for (what, v, max) in [
            ("url", &Some(s.url.clone()), MAX_FIELD_CHARS),
            ("username", &s.username, MAX_FIELD_CHARS),
            ("secret", &s.secret, MAX_SECRET_CHARS),
            ("topic_prefix", &s.topic_prefix, MAX_FIELD_CHARS),
            ("discovery_prefix", &s.discovery_prefix, MAX_FIELD_CHARS),
            ("from", &s.from, MAX_FIELD_CHARS),
            ("to", &s.to, MAX_FIELD_CHARS),
        ] {
            bounded(what, v, max)?;
        }
        let secret = match given(&s.secret) {
            Some(new) => Some(new),
            None => self.kept_secret(&name).await?,
        };
        let cfg = ChannelConfig {
            name: name.clone(),
            kind: s.kind,
            url: s.url.trim().to_owned(),
            secret_env: None,
            token_env: None,
            username: given(&s.username),
            password_env: None,
            topic_prefix: given(&s.topic_prefix),
            discovery_prefix: given(&s.discovery_prefix),
            from: given(&s.from),
            to: given(&s.to),
            thumbnail: s.thumbnail,
            secret: secret.clone().map(Secret::new),
            unusable: None,
            from_page: true,
        };
        channel(&cfg).map_err(|why| SettingsError::Invalid(format!("channel {name:?}: {why}")))?;
        let sealed_secret = match (&secret, &self.key) {
            (None, _) => None,
            (Some(plain), Some(k)) => Some(k.seal(&name, plain)),
            (Some(_), None) => {
                return Err(SettingsError::Invalid(
                    "this process has no key to seal secrets with (see MARS_SECRET_KEY)".into(),
                ));
            }
        };
        self.store
            .alert_settings()
            .put_alert_channel(&StoredChannel {
                name,
                kind: cfg.kind,
                url: cfg.url,
                username: cfg.username,
                sealed_secret,
                topic_prefix: cfg.topic_prefix,
                discovery_prefix: cfg.discovery_prefix,
                from: cfg.from,
                to: cfg.to,
                thumbnail: cfg.thumbnail,
                updated_by: by.to_string(),
                updated_ms: mars_storage::now_ms(),
            })
            .await?;
        self.reload().await?;
        Ok(self.status().await?)
    }

    /// The secret the dashboard's channel `name` holds now, opened.
    async fn kept_secret(&self, name: &str) -> Result<Option<String>, SettingsError> {
        let stored = self.store.alert_settings().alert_channels().await?;
        let sealed = stored
            .into_iter()
            .find(|c| c.name == name)
            .and_then(|c| c.sealed_secret);
        Ok(match (sealed, &self.key) {
            (Some(s), Some(k)) => k.open(name, &s),
            _ => None,
        })
    }

    /// Removes the dashboard's channel `name`, on behalf of `by`.
    pub async fn remove_channel(&self, name: &str, by: &Actor) -> Result<(), SettingsError> {
        if self.base.file.channels.iter().any(|c| c.name == name) {
            return Err(SettingsError::FileChannel(name.to_owned()));
        }
        if !self
            .store
            .alert_settings()
            .delete_alert_channel(name, by)
            .await?
        {
            return Err(SettingsError::NotFound(format!(
                "no channel set on the dashboard is named {name:?}"
            )));
        }
        self.reload().await?;
        Ok(())
    }

    /// The channels `user` can choose and how they are told now.
    pub fn my_contact(&self, user: &str) -> MyContact {
        let cfg = self.settings();
        let at = cfg.contacts.iter().position(|k| k.name == user);
        let l = &cfg.ladder;
        MyContact {
            channels: cfg
                .channels
                .iter()
                .map(|c| ChannelChoice {
                    name: c.name.clone(),
                    kind: c.kind,
                })
                .collect(),
            contact: at.map(|i| super::contact_view(&cfg.contacts[i])),
            position: at.map(|i| i + 1),
            contacts: cfg.contacts.len(),
            ladder: super::ladder_words(l),
        }
    }

    /// Sets how `user` is told: at least one usable channel, a level, and
    /// quiet hours that read.
    pub async fn set_contact(
        &self,
        user: &str,
        s: &ContactSettings,
        by: &Actor,
    ) -> Result<MyContact, SettingsError> {
        if self.base.file.contacts.iter().any(|k| k.name == user) {
            return Err(SettingsError::Invalid(format!(
                "{user} is a contact in the configuration file: change it there"
            )));
        }
        let cfg = self.settings();
        let mut chosen: Vec<String> = Vec::new();
        for c in &s.channels {
            if !cfg.channels.iter().any(|k| &k.name == c) {
                return Err(SettingsError::Invalid(format!(
                    "no usable channel is named {c:?}"
                )));
            }
            if !chosen.contains(c) {
                chosen.push(c.clone());
            }
        }
        if chosen.is_empty() {
            return Err(SettingsError::Invalid(
                "choose at least one channel (or stop being told)".into(),
            ));
        }
        let quiet = given(&s.quiet_hours);
        if let Some(q) = &quiet {
            QuietHours::parse(q).map_err(|e| SettingsError::Invalid(e.to_string()))?;
        }
        self.store
            .alert_settings()
            .put_alert_contact(user, &chosen, s.min_level, quiet.as_deref(), by)
            .await?;
        self.reload().await?;
        Ok(self.my_contact(user))
    }

    /// Stops telling `who` outside the dashboard, on behalf of `by`.
    pub async fn remove_contact(&self, who: &str, by: &Actor) -> Result<(), SettingsError> {
        if !self
            .store
            .alert_settings()
            .delete_alert_contact(who, by)
            .await?
        {
            return Err(SettingsError::NotFound(format!(
                "{who} has no notification choices set on the dashboard"
            )));
        }
        self.reload().await?;
        Ok(())
    }

    /// Moves the dashboard's contact `who` one place earlier or later.
    pub async fn move_contact(
        &self,
        who: &str,
        earlier: bool,
        by: &Actor,
    ) -> Result<mars_wire::ChannelsView, SettingsError> {
        if !self
            .store
            .alert_settings()
            .alert_contacts()
            .await?
            .iter()
            .any(|k| k.user == who)
        {
            return Err(SettingsError::NotFound(format!(
                "{who} has no notification choices set on the dashboard"
            )));
        }
        self.store
            .alert_settings()
            .move_alert_contact(who, earlier, by)
            .await?;
        self.reload().await?;
        Ok(self.status().await?)
    }
}
