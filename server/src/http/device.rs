//! Device cookies: a browser that signed in to an account is given a
//! cookie naming that account, signed by this server. A later sign-in to
//! the same account that carries it has its wrong passwords counted against
//! that browser alone, not against the account or the address, so someone
//! guessing from elsewhere (from two addresses, or behind the same NAT or
//! proxy) cannot keep the owner out of their own account; a thief of the
//! cookie is slowed by the browser's own delay, as anyone else is by the
//! account's.

use hmac::{Hmac, Mac};
use sha2::Sha256;

/// The cookie's name.
pub const COOKIE: &str = "mars_device";
/// How long a browser stays known, seconds (a year; renewed at each sign-in).
pub const MAX_AGE_S: i64 = 365 * 24 * 60 * 60;
/// Bytes of a device's random id.
const ID_BYTES: usize = 16;

/// The key device cookies are signed with.
#[derive(Clone)]
pub struct DeviceKey([u8; 32]);

impl std::fmt::Debug for DeviceKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("DeviceKey(..)")
    }
}

impl DeviceKey {
    /// A key of this process alone: its cookies are known until it stops.
    pub fn random() -> Self {
        DeviceKey(rand::random())
    }

    /// The installation's key for device cookies, the same in every
    /// instance on one database and after a restart.
    pub fn from_secret(key: &crate::alerting::sealed::SecretKey) -> Self {
        DeviceKey(key.derive("mars device cookies v1"))
    }

    fn mac(&self, username: &str, id: &str) -> Hmac<Sha256> {
        let mut mac =
            <Hmac<Sha256> as Mac>::new_from_slice(&self.0).expect("HMAC takes a key of any length");
        mac.update(username.as_bytes());
        mac.update(b"\0");
        mac.update(id.as_bytes());
        mac
    }

    /// A new cookie value for `username`: `NAME.ID.MAC`, the name and id in
    /// hex (so any account name fits a cookie).
    pub fn issue(&self, username: &str) -> String {
        let id = hex::encode(rand::random::<[u8; ID_BYTES]>());
        let tag = hex::encode(self.mac(username, &id).finalize().into_bytes());
        format!("{}.{id}.{tag}", hex::encode(username))
    }

    /// The device id a cookie value holds when it is this server's, for
    /// `username`; anything else (another account's, forged, damaged) is
    /// `None`.
    pub fn check(&self, username: &str, value: &str) -> Option<String> {
        let mut parts = value.split('.');
        let (name, id, tag) = (parts.next()?, parts.next()?, parts.next()?);
        if parts.next().is_some() || id.len() != 2 * ID_BYTES {
            return None;
        }
        if hex::decode(name).ok()? != username.as_bytes() {
            return None;
        }
        hex::decode(id).ok()?;
        self.mac(username, id)
            .verify_slice(&hex::decode(tag).ok()?)
            .ok()?;
        Some(id.to_owned())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cookie_holds_for_its_account_and_key_only() {
        let key = DeviceKey::random();
        let value = key.issue("carol@home");
        let id = key.check("carol@home", &value).expect("its own");
        assert_eq!(id.len(), 32);
        assert_eq!(key.check("dave", &value), None, "another account");
        assert_eq!(DeviceKey::random().check("carol@home", &value), None);
        let mut forged = value.clone();
        let last = if forged.ends_with('0') { "1" } else { "0" };
        forged.replace_range(forged.len() - 1.., last);
        assert_eq!(key.check("carol@home", &forged), None);
        assert_eq!(key.check("carol@home", "carol"), None);
        assert_eq!(key.check("carol@home", &format!("{value}.x")), None);
    }

    #[test]
    fn the_cookie_is_found_among_others() {
        let mut h = axum::http::HeaderMap::new();
        h.insert(
            axum::http::header::COOKIE,
            "mars_session=abc; mars_device=x.y.z".parse().unwrap(),
        );
        assert_eq!(crate::http::auth::cookie_value(&h, COOKIE), Some("x.y.z"));
    }
}
