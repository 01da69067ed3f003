//! The `[alerts]` settings: the channels notifications travel through,
//! the contacts in the order they are asked, and the ladder's times. The
//! config file's channels and contacts come first; those set on the
//! dashboard (kept in the database) follow them. All are checked the same
//! way: a channel that cannot work (a URL that is not http or https, a
//! secret whose variable is unset, a contact naming no channel) is
//! reported and left out, and every other channel works as configured.

use super::policy::{Contact, Ladder, QuietHours};
use mars_wire::{AlertLevel, ChannelKind};
use serde::Deserialize;

/// The `[alerts]` table of the config file.
#[derive(Debug, Default, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AlertsConfig {
    /// The address people open the dashboard at (`https://mars.home:8080`):
    /// notifications link to it. Without it they carry no links.
    pub public_url: Option<String>,
    /// An unacknowledged critical alert is sent again this often, seconds (default 300).
    pub resend_every_s: Option<u64>,
    /// Without an acknowledgement for this long the next contact is added, seconds (default 900).
    pub escalate_after_s: Option<u64>,
    /// A warning or info of the same place and hazard is not sent to a
    /// contact again within this time, seconds (default 1800).
    pub cooldown_s: Option<u64>,
    /// Local time minus UTC for quiet hours, minutes (default 0).
    pub utc_offset_min: Option<i32>,
    /// How long a notification's acknowledge link works, seconds (default 86400).
    pub link_valid_s: Option<u64>,
    /// How long a failing notification is tried again, seconds (default 90000, 25 h).
    pub retry_for_s: Option<u64>,
    /// The wait before the first retry of a failed notification, seconds
    /// (default 30; each later wait doubles, to at most an hour).
    pub retry_after_s: Option<u64>,
    /// The channels (`[[alerts.channels]]`).
    #[serde(default)]
    pub channels: Vec<ChannelConfig>,
    /// The contacts in the order they are asked (`[[alerts.contacts]]`).
    #[serde(default)]
    pub contacts: Vec<ContactConfig>,
}

/// One `[[alerts.channels]]` entry.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChannelConfig {
    /// Its name, which contacts refer to.
    pub name: String,
    /// `webhook`, `ntfy`, `mqtt` or `email`.
    pub kind: ChannelKind,
    /// Where to: the webhook's URL, the ntfy topic's URL
    /// (`https://ntfy.sh/TOPIC`), the broker (`mqtt://HOST:1883`), or the
    /// mail server (`smtp://HOST:25` plain, `smtps://HOST:465`,
    /// `smtp+starttls://HOST:587`).
    pub url: String,
    /// The environment variable holding the webhook's signing secret
    /// (required for webhooks; the secret is never in the file).
    #[serde(default)]
    pub secret_env: Option<String>,
    /// The environment variable holding an ntfy access token, if the topic needs one.
    #[serde(default)]
    pub token_env: Option<String>,
    /// The broker's or mail server's user name.
    #[serde(default)]
    pub username: Option<String>,
    /// The environment variable holding that user's password.
    #[serde(default)]
    pub password_env: Option<String>,
    /// MQTT: the prefix of MARS's topics (default `mars`).
    #[serde(default)]
    pub topic_prefix: Option<String>,
    /// MQTT: Home Assistant's discovery prefix (default `homeassistant`).
    #[serde(default)]
    pub discovery_prefix: Option<String>,
    /// E-mail: the sender's address.
    #[serde(default)]
    pub from: Option<String>,
    /// E-mail: the recipient's address.
    #[serde(default)]
    pub to: Option<String>,
    /// Whether notifications through it carry a small photo of what was
    /// seen, with people pixelated (default false: no photo leaves).
    #[serde(default)]
    pub thumbnail: bool,
    /// The secret itself, for a channel set on the dashboard (or read from
    /// its variable for one of the file).
    #[serde(skip)]
    pub secret: Option<Secret>,
    /// Why it cannot be used before it is checked (an unset variable, a
    /// secret that would not unseal).
    #[serde(skip)]
    pub unusable: Option<String>,
    /// Whether it was set on the dashboard (else in the config file).
    #[serde(skip)]
    pub from_page: bool,
}

/// One `[[alerts.contacts]]` entry.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContactConfig {
    /// Their name.
    pub name: String,
    /// The channels that reach them.
    pub channels: Vec<String>,
    /// The lowest level they are told of (default warning).
    pub min_level: Option<AlertLevel>,
    /// When warnings and info wait, local time: `22:00-07:00`.
    pub quiet_hours: Option<String>,
    /// Whether a caregiver set it on the dashboard (else in the config file).
    #[serde(skip)]
    pub from_page: bool,
}

/// A secret that never prints.
#[derive(Clone, PartialEq, Eq, Default)]
pub struct Secret(String);

impl Secret {
    /// A secret.
    pub fn new(s: impl Into<String>) -> Secret {
        Secret(s.into())
    }
    /// The secret's bytes, for signing.
    pub fn expose(&self) -> &str {
        &self.0
    }
}

impl std::fmt::Debug for Secret {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Secret(***)")
    }
}

/// A channel that was checked and can be used.
#[derive(Debug, Clone, PartialEq)]
pub struct Channel {
    /// Its name.
    pub name: String,
    /// How it travels.
    pub kind: ChannelKind,
    /// Where to.
    pub url: reqwest::Url,
    /// The webhook's signing secret, the ntfy token, or the broker's or
    /// mail server's password.
    pub secret: Option<Secret>,
    /// Whether a contact uses it (else it hears of every alert's changes).
    pub for_contacts: bool,
    /// The broker's or mail server's user name.
    pub username: Option<String>,
    /// MQTT: the prefix of MARS's topics.
    pub topic_prefix: String,
    /// MQTT: Home Assistant's discovery prefix.
    pub discovery_prefix: String,
    /// E-mail: the sender, checked.
    pub from: Option<lettre::message::Mailbox>,
    /// E-mail: the recipient, checked.
    pub to: Option<lettre::message::Mailbox>,
    /// Whether notifications carry a thumbnail with people pixelated.
    pub thumbnail: bool,
    /// Whether it was set on the dashboard.
    pub from_page: bool,
}

impl Channel {
    /// The host notifications through it go to.
    pub fn host(&self) -> String {
        match (self.url.host_str(), self.url.port()) {
            (Some(h), Some(p)) => format!("{h}:{p}"),
            (Some(h), None) => h.to_owned(),
            _ => String::new(),
        }
    }
}

/// The alert settings, checked.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Alerting {
    /// The dashboard's public address, without a trailing slash.
    pub public_url: Option<String>,
    /// The ladder's times.
    pub ladder: Ladder,
    /// How long an acknowledge link works, milliseconds.
    pub link_valid_ms: i64,
    /// How long a failing notification is tried, milliseconds.
    pub retry_for_ms: i64,
    /// The wait before a failed notification's first retry, milliseconds.
    pub retry_after_ms: i64,
    /// The usable channels.
    pub channels: Vec<Channel>,
    /// The contacts in order, with only usable channels.
    pub contacts: Vec<Contact>,
    /// What could not be used, in words (shown at start and on the API).
    pub problems: Vec<String>,
    /// The config file's settings, their secrets read: what the settings
    /// set on the dashboard are added to.
    pub file: AlertsConfig,
}

impl Alerting {
    /// The channel of a name.
    pub fn channel(&self, name: &str) -> Option<&Channel> {
        self.channels.iter().find(|c| c.name == name)
    }
}

/// Checks the config file's settings; `env` reads an environment variable.
pub fn check(c: &AlertsConfig, env: impl Fn(&str) -> Option<String>) -> Alerting {
    let mut file = c.clone();
    for ch in &mut file.channels {
        let (var, what) = match ch.kind {
            ChannelKind::Webhook => (&ch.secret_env, "secret"),
            ChannelKind::Ntfy => (&ch.token_env, "token"),
            ChannelKind::Mqtt | ChannelKind::Email => (&ch.password_env, "password"),
        };
        if let Some(v) = var {
            match env(v).filter(|s| !s.is_empty()) {
                Some(s) => ch.secret = Some(Secret(s)),
                None => ch.unusable = Some(format!("the {what} variable {v} is not set")),
            }
        }
    }
    checked(file)
}

impl Alerting {
    /// These settings with the channels and contacts set on the dashboard
    /// after the file's (a name the file uses already is a problem).
    pub fn with_page(
        &self,
        channels: Vec<ChannelConfig>,
        contacts: Vec<ContactConfig>,
    ) -> Alerting {
        let mut all = self.file.clone();
        all.channels.extend(channels);
        all.contacts.extend(contacts);
        let mut a = checked(all);
        a.file = self.file.clone();
        a
    }
}

fn checked(c: AlertsConfig) -> Alerting {
    let mut problems = Vec::new();
    let used: std::collections::BTreeSet<&str> = c
        .contacts
        .iter()
        .flat_map(|k| k.channels.iter().map(String::as_str))
        .collect();
    let mut channels: Vec<Channel> = Vec::new();
    for ch in &c.channels {
        match channel(ch) {
            _ if channels.iter().any(|o| o.name == ch.name) => {
                problems.push(format!("channel {:?}: the name is used twice", ch.name));
            }
            Ok(mut k) => {
                k.for_contacts = used.contains(ch.name.as_str());
                channels.push(k);
            }
            Err(why) => problems.push(format!("channel {:?}: {why}", ch.name)),
        }
    }
    let mut contacts: Vec<Contact> = Vec::new();
    for k in &c.contacts {
        if contacts.iter().any(|o| o.name == k.name) {
            problems.push(format!("contact {:?}: the name is listed twice", k.name));
            continue;
        }
        let quiet = match k.quiet_hours.as_deref().map(QuietHours::parse).transpose() {
            Ok(q) => q,
            Err(e) => {
                problems.push(format!("contact {:?}: {e}; told at any hour", k.name));
                None
            }
        };
        let mut reach = Vec::new();
        for name in &k.channels {
            if channels.iter().any(|ch| &ch.name == name) {
                reach.push(name.clone());
            } else if !c.channels.iter().any(|ch| &ch.name == name) {
                problems.push(format!(
                    "contact {:?}: no channel is named {name:?}",
                    k.name
                ));
            }
        }
        if reach.is_empty() {
            problems.push(format!(
                "contact {:?}: no usable channel, so they are not told",
                k.name
            ));
            continue;
        }
        contacts.push(Contact {
            name: k.name.clone(),
            channels: reach,
            min_level: k.min_level.unwrap_or(AlertLevel::Warning),
            quiet,
            from_page: k.from_page,
        });
    }
    let public_url = match c.public_url.as_deref().map(reqwest::Url::parse) {
        None => None,
        Some(Ok(u)) if matches!(u.scheme(), "http" | "https") => {
            Some(u.as_str().trim_end_matches('/').to_owned())
        }
        Some(_) => {
            problems
                .push("public_url is not an http(s) address: notifications carry no links".into());
            None
        }
    };
    let ms = |s: Option<u64>, default_s: u64| {
        (s.unwrap_or(default_s).clamp(1, 30 * 86_400) * 1000) as i64
    };
    Alerting {
        public_url,
        ladder: Ladder {
            resend_every_ms: ms(c.resend_every_s, 300),
            escalate_after_ms: ms(c.escalate_after_s, 900),
            cooldown_ms: ms(c.cooldown_s, 1800),
            utc_offset_min: c.utc_offset_min.unwrap_or(0).clamp(-14 * 60, 14 * 60),
        },
        link_valid_ms: ms(c.link_valid_s, 86_400),
        retry_for_ms: ms(c.retry_for_s, 90_000),
        retry_after_ms: ms(c.retry_after_s, 30),
        channels,
        contacts,
        problems,
        file: c,
    }
}

/// Checks one channel; the reason when it cannot be used.
pub fn channel(ch: &ChannelConfig) -> Result<Channel, String> {
    if ch.name.trim().is_empty() || ch.name.chars().count() > 100 {
        return Err("a name of 1 to 100 characters is needed".into());
    }
    let url = reqwest::Url::parse(&ch.url).map_err(|e| format!("url {:?}: {e}", ch.url))?;
    let schemes: &[&str] = match ch.kind {
        ChannelKind::Webhook | ChannelKind::Ntfy => &["http", "https"],
        ChannelKind::Mqtt => &["mqtt"],
        ChannelKind::Email => &["smtp", "smtps", "smtp+starttls"],
    };
    if !schemes.contains(&url.scheme()) || url.host_str().is_none() {
        return Err(format!(
            "url {:?} is not a {} address",
            ch.url,
            schemes.join(" or ")
        ));
    }
    let mailbox = |v: &Option<String>,
                   what: &str|
     -> Result<Option<lettre::message::Mailbox>, String> {
        match v {
            None if ch.kind == ChannelKind::Email => Err(format!("an email channel needs {what}")),
            None => Ok(None),
            Some(a) => a
                .parse()
                .map(Some)
                .map_err(|e| format!("{what} {a:?} is not an e-mail address: {e}")),
        }
    };
    let (from, to) = (mailbox(&ch.from, "from")?, mailbox(&ch.to, "to")?);
    if let Some(why) = &ch.unusable {
        return Err(why.clone());
    }
    if ch.thumbnail && ch.kind == ChannelKind::Mqtt {
        return Err(
            "an MQTT channel carries no thumbnail (its topics hold state): leave thumbnail off"
                .into(),
        );
    }
    if ch.kind == ChannelKind::Webhook && ch.secret.is_none() {
        return Err(if ch.from_page {
            "a webhook needs its signing secret".into()
        } else {
            "a webhook needs secret_env: the variable holding its signing secret".into()
        });
    }
    let topic = |v: &Option<String>, default: &str| -> Result<String, String> {
        let t = v.clone().unwrap_or_else(|| default.to_owned());
        if t.is_empty() || t.contains(['+', '#']) || t.starts_with('/') || t.ends_with('/') {
            return Err(format!(
                "topic prefix {t:?} must be a plain topic (no +, # or edge /)"
            ));
        }
        Ok(t)
    };
    Ok(Channel {
        name: ch.name.clone(),
        kind: ch.kind,
        url,
        secret: ch.secret.clone(),
        for_contacts: false,
        username: ch.username.clone(),
        topic_prefix: topic(&ch.topic_prefix, "mars")?,
        discovery_prefix: topic(&ch.discovery_prefix, "homeassistant")?,
        from,
        to,
        thumbnail: ch.thumbnail,
        from_page: ch.from_page,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(toml_text: &str) -> AlertsConfig {
        toml::from_str(toml_text).expect("parses")
    }

    #[test]
    fn a_bad_channel_is_reported_and_left_out_and_the_others_work() {
        let c = parse(
            r#"
            public_url = "http://mars.home:8080/"
            [[channels]]
            name = "hooks"
            kind = "webhook"
            url = "ftp://example.invalid/x"
            secret_env = "S"
            [[channels]]
            name = "nosecret"
            kind = "webhook"
            url = "http://127.0.0.1:9/x"
            secret_env = "UNSET"
            [[channels]]
            name = "anna-phone"
            kind = "ntfy"
            url = "http://127.0.0.1:9/mars"
            [[channels]]
            name = "broker"
            kind = "mqtt"
            url = "http://127.0.0.1:1883"
            [[channels]]
            name = "mail"
            kind = "email"
            url = "smtp://127.0.0.1:25"
            from = "mars@home"
            to = "not an address"
            [[contacts]]
            name = "anna"
            channels = ["anna-phone", "hooks"]
            quiet_hours = "22:00-07:00"
            [[contacts]]
            name = "ben"
            channels = ["gone"]
            "#,
        );
        let a = check(&c, |v| (v == "S").then(|| "s3cret".to_owned()));
        assert_eq!(a.channels.len(), 1);
        assert!(a.channels[0].for_contacts);
        assert_eq!(a.public_url.as_deref(), Some("http://mars.home:8080"));
        assert_eq!(a.contacts.len(), 1);
        assert_eq!(a.contacts[0].channels, ["anna-phone"]);
        let all = a.problems.join("\n");
        assert!(
            all.contains(
                r#"channel "hooks": url "ftp://example.invalid/x" is not a http or https address"#
            ),
            "{all}"
        );
        assert!(
            all.contains(r#"channel "nosecret": the secret variable UNSET is not set"#),
            "{all}"
        );
        assert!(
            all.contains(r#"contact "ben": no channel is named "gone""#),
            "{all}"
        );
        assert!(
            all.contains(r#"channel "broker": url "http://127.0.0.1:1883" is not a mqtt address"#),
            "{all}"
        );
        assert!(
            all.contains(r#"channel "mail": to "not an address" is not an e-mail address"#),
            "{all}"
        );
        assert!(!format!("{a:?}").contains("s3cret"), "secrets never print");
    }

    #[test]
    fn an_unknown_key_or_kind_is_an_error() {
        assert!(toml::from_str::<AlertsConfig>("resend_every = 3").is_err());
        assert!(
            toml::from_str::<AlertsConfig>(
                "[[channels]]\nname = \"x\"\nkind = \"pigeon\"\nurl = \"http://a\""
            )
            .is_err()
        );
    }
}
