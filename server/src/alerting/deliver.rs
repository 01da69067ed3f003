//! One try of one notification over HTTP: a signed webhook, or an ntfy
//! push with its title, priority, tags, click link and Acknowledge action.
//! Every try says where it went and how many bytes left the machine.

use super::channels::{Channel, Secret};
use hmac::{Hmac, Mac};
use mars_wire::{AlertLevel, AlertNotification, ChannelKind};
use sha2::Sha256;
use std::time::Duration;

/// The longest wait for a receiver's answer.
pub const TIMEOUT: Duration = Duration::from_secs(10);

/// What one try came to.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Sent {
    /// Whether the receiver took it (a 2xx answer).
    pub ok: bool,
    /// The answer, or why there was none, in words.
    pub words: String,
    /// Bytes sent (body and the headers MARS sets).
    pub bytes: i64,
}

/// `v1=HEX`: HMAC-SHA256 under `secret` of `TIMESTAMP.BODY`. A receiver
/// computes the same from the `X-Mars-Timestamp` header and the raw body,
/// compares in constant time, and refuses timestamps more than five
/// minutes away from its clock.
pub fn signature(secret: &Secret, timestamp_s: i64, body: &[u8]) -> String {
    // HMAC takes a key of any length, so this never refuses; an empty
    // signature would be refused by every receiver.
    let Ok(mut mac) = Hmac::<Sha256>::new_from_slice(secret.expose().as_bytes()) else {
        return String::new();
    };
    mac.update(timestamp_s.to_string().as_bytes());
    mac.update(b".");
    mac.update(body);
    format!("v1={}", hex::encode(mac.finalize().into_bytes()))
}

/// Sends `n` through the HTTP channel `ch` (a webhook or ntfy) at `now_ms`.
pub async fn send(
    client: &reqwest::Client,
    ch: &Channel,
    n: &AlertNotification,
    photo: Option<&[u8]>,
    now_ms: i64,
) -> Sent {
    let with = if photo.is_some() {
        ", with a thumbnail (people pixelated)"
    } else {
        ""
    };
    let (req, bytes) = match ch.kind {
        ChannelKind::Webhook => {
            let mut n = n.clone();
            n.thumbnail_jpeg_base64 = photo.map(|p| {
                use base64::Engine;
                base64::engine::general_purpose::STANDARD.encode(p)
            });
            webhook(client, ch, &n, now_ms)
        }
        ChannelKind::Ntfy => ntfy(client, ch, n, photo),
        ChannelKind::Mqtt | ChannelKind::Email => {
            return Sent {
                ok: false,
                words: format!("{} is not an HTTP channel", ch.kind),
                bytes: 0,
            };
        }
    };
    match req.timeout(TIMEOUT).send().await {
        Ok(r) => {
            let status = r.status();
            Sent {
                ok: status.is_success(),
                words: format!("HTTP {}{with}", status.as_u16()),
                bytes,
            }
        }
        Err(e) => Sent {
            ok: false,
            words: if e.is_timeout() {
                format!("no answer within {} s", TIMEOUT.as_secs())
            } else if e.is_connect() {
                "could not connect".to_owned()
            } else {
                format!("failed: {e}")
            },
            bytes,
        },
    }
}

fn webhook(
    client: &reqwest::Client,
    ch: &Channel,
    n: &AlertNotification,
    now_ms: i64,
) -> (reqwest::RequestBuilder, i64) {
    let body = serde_json::to_vec(n).unwrap_or_default();
    let ts = now_ms.div_euclid(1000);
    let sig = ch
        .secret
        .as_ref()
        .map(|s| signature(s, ts, &body))
        .unwrap_or_default();
    let headers = [
        ("content-type", "application/json".to_owned()),
        ("idempotency-key", n.idempotency_key.clone()),
        ("x-mars-timestamp", ts.to_string()),
        ("x-mars-signature", sig),
    ];
    post(client, ch, body, &headers)
}

/// A POST of `body` with `headers` to the channel's URL, and the bytes it
/// sends (the body and those headers).
fn post(
    client: &reqwest::Client,
    ch: &Channel,
    body: impl Into<Vec<u8>>,
    headers: &[(&'static str, String)],
) -> (reqwest::RequestBuilder, i64) {
    let body = body.into();
    let bytes = body.len()
        + headers
            .iter()
            .map(|(k, v)| k.len() + v.len() + 4)
            .sum::<usize>();
    let mut req = client.post(ch.url.clone()).body(body);
    for (k, v) in headers {
        req = req.header(*k, v);
    }
    (req, bytes as i64)
}

/// ntfy's priority: 5 (max) for critical, 4 (high) for warning, 3 (default) for info.
pub fn ntfy_priority(level: AlertLevel) -> &'static str {
    match level {
        AlertLevel::Critical => "5",
        AlertLevel::Warning => "4",
        AlertLevel::Info => "3",
    }
}

/// An ntfy push: the text as the body, or with a thumbnail the JPEG as
/// the body (ntfy's attachment) and the text in the `message` header.
fn ntfy(
    client: &reqwest::Client,
    ch: &Channel,
    n: &AlertNotification,
    photo: Option<&[u8]>,
) -> (reqwest::RequestBuilder, i64) {
    let a = &n.alert;
    let (title, body) = words(n);
    let tags = match a.level {
        AlertLevel::Critical => "rotating_light",
        AlertLevel::Warning => "warning",
        AlertLevel::Info => "information_source",
    };
    // Header values must be visible ASCII: anything else becomes '?'.
    let ascii = |s: &str| -> String {
        s.chars()
            .map(|c| if (' '..='~').contains(&c) { c } else { '?' })
            .collect()
    };
    let mut headers = vec![
        ("title", ascii(&title)),
        ("priority", ntfy_priority(a.level).to_owned()),
        ("tags", tags.to_owned()),
    ];
    if let Some(u) = &n.url {
        headers.push(("click", u.clone()));
    }
    if let Some(u) = &n.acknowledge_url {
        headers.push((
            "actions",
            format!("http, Acknowledge, {u}, method=POST, clear=true"),
        ));
    }
    if let Some(t) = &ch.secret {
        headers.push(("authorization", format!("Bearer {}", t.expose())));
    }
    match photo {
        None => post(client, ch, body, &headers),
        Some(jpeg) => {
            // A header holds one line: the text's lines joined.
            headers.push(("message", ascii(&body.replace('\n', " | "))));
            headers.push(("filename", "mars-alert.jpg".to_owned()));
            post(client, ch, jpeg.to_vec(), &headers)
        }
    }
}

/// The subject and text of a notification in words: what a person reads
/// first on a phone or in a mailbox.
pub fn words(n: &AlertNotification) -> (String, String) {
    let a = &n.alert;
    let subject = format!(
        "MARS {}: {}",
        a.level,
        a.family.as_deref().map_or(a.key.as_str(), |f| f)
    );
    let mut text = match n.reason.as_str() {
        "raised" | "rose" => a.message.clone(),
        other => format!("{other}: {}", a.message),
    };
    if let Some(w) = &a.watched {
        text.push_str(&format!("\nWatched: {w}."));
    }
    if let Some(k) = &a.acknowledged {
        text.push_str(&format!("\nTaken on by {}.", k.by));
    }
    if let Some(u) = &n.url {
        text.push_str(&format!("\nSee it: {u}"));
    }
    if let Some(u) = &n.acknowledge_url {
        text.push_str(&format!("\nAcknowledge (once, from this link): {u}"));
    }
    (subject, text)
}

/// Sends `n` as an e-mail through the channel's SMTP server, with the
/// thumbnail attached when there is one.
pub async fn email(ch: &Channel, n: &AlertNotification, photo: Option<&[u8]>) -> Sent {
    use lettre::message::{Attachment, MultiPart, SinglePart, header::ContentType};
    use lettre::{AsyncSmtpTransport, AsyncTransport, Message, Tokio1Executor};
    let fail = |words: String| Sent {
        ok: false,
        words,
        bytes: 0,
    };
    let (Some(from), Some(to)) = (ch.from.clone(), ch.to.clone()) else {
        return fail("the channel has no from or to address".into());
    };
    let (subject, text) = words(n);
    let builder = Message::builder().from(from).to(to).subject(subject);
    let made = match photo {
        None => builder.header(ContentType::TEXT_PLAIN).body(text),
        Some(jpeg) => {
            let jpeg_type = ContentType::parse("image/jpeg").unwrap_or(ContentType::TEXT_PLAIN);
            builder.multipart(
                MultiPart::mixed()
                    .singlepart(SinglePart::plain(text))
                    .singlepart(
                        Attachment::new("mars-alert.jpg".into()).body(jpeg.to_vec(), jpeg_type),
                    ),
            )
        }
    };
    let with = if photo.is_some() {
        ", with a thumbnail (people pixelated)"
    } else {
        ""
    };
    let msg = match made {
        Ok(m) => m,
        Err(e) => return fail(format!("the message could not be made: {e}")),
    };
    let bytes = msg.formatted().len() as i64;
    let host = ch.url.host_str().unwrap_or("localhost").to_owned();
    let builder = match ch.url.scheme() {
        "smtps" => AsyncSmtpTransport::<Tokio1Executor>::relay(&host),
        "smtp+starttls" => AsyncSmtpTransport::<Tokio1Executor>::starttls_relay(&host),
        _ => Ok(AsyncSmtpTransport::<Tokio1Executor>::builder_dangerous(
            &host,
        )),
    };
    let mut builder = match builder {
        Ok(b) => b.timeout(Some(TIMEOUT)),
        Err(e) => return fail(format!("the mail server's TLS could not be set up: {e}")),
    };
    if let Some(p) = ch.url.port() {
        builder = builder.port(p);
    }
    if let (Some(user), Some(pass)) = (&ch.username, &ch.secret) {
        builder = builder.credentials(lettre::transport::smtp::authentication::Credentials::new(
            user.clone(),
            pass.expose().to_owned(),
        ));
    }
    match builder.build().send(msg).await {
        Ok(r) => Sent {
            ok: r.is_positive(),
            words: format!("SMTP {}{with}", r.code()),
            bytes,
        },
        Err(e) => Sent {
            ok: false,
            words: format!("the mail server did not take it: {e}"),
            bytes,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_signature_is_hmac_sha256_of_timestamp_dot_body() {
        let s = Secret::new("Jefe");
        let sig = signature(&s, 0, b"what do ya want for nothing?");
        // Python: hmac.new(b"Jefe", b"0.what do ya want for nothing?", hashlib.sha256).hexdigest()
        assert_eq!(
            sig,
            "v1=37f471929915ccd2cbbe79feb84ffcff4f2bb25e15fc41c2506687331ae179cc"
        );
        assert_ne!(sig, signature(&s, 1, b"what do ya want for nothing?"));
    }
}
