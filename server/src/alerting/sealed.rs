//! Secrets of channels set on the dashboard, sealed at rest: a webhook's
//! signing secret, an ntfy token or a broker's password has to be sent, so
//! it cannot be hashed like a password; it is kept encrypted with
//! XChaCha20-Poly1305 under this installation's key, bound to the
//! channel's name. The key comes from `MARS_SECRET_KEY` (64 hex digits;
//! every instance on one PostgreSQL database needs the same) or else from
//! `secret.key` in the data folder, made on first use and readable by its
//! owner only. A database copied without the key holds no usable secret.

use chacha20poly1305::aead::{Aead, KeyInit, Payload};
use chacha20poly1305::{XChaCha20Poly1305, XNonce};
use std::path::Path;

/// The nonce's length, bytes: sealed secrets start with it.
const NONCE: usize = 24;

/// The installation's key.
#[derive(Clone)]
pub struct SecretKey([u8; 32]);

impl std::fmt::Debug for SecretKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("SecretKey(***)")
    }
}

/// Why the key could not be had.
#[derive(Debug, thiserror::Error)]
pub enum KeyError {
    /// `MARS_SECRET_KEY` or the key file is not 64 hex digits.
    #[error("{0} is not 64 hex digits")]
    Malformed(String),
    /// The key file could not be read or made.
    #[error("the key file {path}: {source}")]
    File {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
}

impl SecretKey {
    /// A key of these bytes.
    pub fn from_bytes(b: [u8; 32]) -> SecretKey {
        SecretKey(b)
    }

    /// The key of `hex` (64 hex digits); `what` names it in the error.
    pub fn parse(hex_text: &str, what: &str) -> Result<SecretKey, KeyError> {
        let bytes = hex::decode(hex_text.trim()).map_err(|_| KeyError::Malformed(what.into()))?;
        let b: [u8; 32] = bytes
            .try_into()
            .map_err(|_| KeyError::Malformed(what.into()))?;
        Ok(SecretKey(b))
    }

    /// `MARS_SECRET_KEY`'s value when given, else the key in `file`,
    /// made there (mode 0600) when there is none.
    pub fn load(env_value: Option<&str>, file: &Path) -> Result<SecretKey, KeyError> {
        if let Some(v) = env_value.filter(|v| !v.trim().is_empty()) {
            return SecretKey::parse(v, "MARS_SECRET_KEY");
        }
        let io = |source| KeyError::File {
            path: file.display().to_string(),
            source,
        };
        match std::fs::read_to_string(file) {
            Ok(text) => SecretKey::parse(&text, &file.display().to_string()),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                if let Some(dir) = file.parent().filter(|d| !d.as_os_str().is_empty()) {
                    crate::files::private_dir(dir).map_err(io)?;
                }
                let key: [u8; 32] = rand::random();
                write_private(file, &hex::encode(key)).map_err(io)?;
                tracing::info!(file = %file.display(), "made the key that seals channel secrets");
                Ok(SecretKey(key))
            }
            Err(e) => Err(io(e)),
        }
    }

    /// A key of its own for `purpose` (HMAC-SHA256 of the purpose under
    /// this key), so that one installation key serves several uses without
    /// one use's output revealing another's.
    pub fn derive(&self, purpose: &str) -> [u8; 32] {
        use hmac::{Hmac, Mac};
        let mut mac = <Hmac<sha2::Sha256> as Mac>::new_from_slice(&self.0)
            .expect("HMAC takes a key of any length");
        mac.update(purpose.as_bytes());
        mac.finalize().into_bytes().into()
    }

    /// `secret` sealed for the channel `name`: the nonce, then the cipher text.
    pub fn seal(&self, name: &str, secret: &str) -> Vec<u8> {
        let nonce: [u8; NONCE] = rand::random();
        let cipher = XChaCha20Poly1305::new((&self.0).into());
        let sealed = cipher
            .encrypt(
                XNonce::from_slice(&nonce),
                Payload {
                    msg: secret.as_bytes(),
                    aad: name.as_bytes(),
                },
            )
            .unwrap_or_default();
        [nonce.as_slice(), &sealed].concat()
    }

    /// The secret sealed for `name`; `None` when it was sealed under
    /// another key, for another channel, or is damaged.
    pub fn open(&self, name: &str, sealed: &[u8]) -> Option<String> {
        if sealed.len() <= NONCE {
            return None;
        }
        let (nonce, text) = sealed.split_at(NONCE);
        let cipher = XChaCha20Poly1305::new((&self.0).into());
        let plain = cipher
            .decrypt(
                XNonce::from_slice(nonce),
                Payload {
                    msg: text,
                    aad: name.as_bytes(),
                },
            )
            .ok()?;
        String::from_utf8(plain).ok()
    }
}

/// Where the key file is kept: beside a SQLite database, else in `data/`.
pub fn key_file(database_url: &str) -> std::path::PathBuf {
    let dir = database_url
        .strip_prefix("sqlite://")
        .map(|rest| rest.split('?').next().unwrap_or(""))
        .map(Path::new)
        .and_then(Path::parent)
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("data"));
    dir.join("secret.key")
}

#[cfg(unix)]
fn write_private(file: &Path, text: &str) -> std::io::Result<()> {
    use std::io::Write;
    use std::os::unix::fs::OpenOptionsExt;
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o600)
        .open(file)?;
    f.write_all(text.as_bytes())
}

#[cfg(not(unix))]
fn write_private(file: &Path, text: &str) -> std::io::Result<()> {
    std::fs::write(file, text)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sealed_secret_opens_only_with_its_key_and_channel() {
        let k = SecretKey::from_bytes([7; 32]);
        let sealed = k.seal("hooks", "s3cret");
        assert!(!String::from_utf8_lossy(&sealed).contains("s3cret"));
        assert_eq!(k.open("hooks", &sealed).as_deref(), Some("s3cret"));
        assert_eq!(k.open("other", &sealed), None, "bound to the channel");
        assert_eq!(SecretKey::from_bytes([8; 32]).open("hooks", &sealed), None);
        let mut bent = sealed.clone();
        let last = bent.len() - 1;
        bent[last] ^= 1;
        assert_eq!(k.open("hooks", &bent), None, "damage is found");
        assert_eq!(k.open("hooks", &sealed[..10]), None);
        assert_ne!(k.seal("hooks", "s3cret"), sealed, "a fresh nonce each time");
    }

    #[test]
    fn the_key_file_sits_beside_a_sqlite_database_else_in_data() {
        assert_eq!(
            key_file("sqlite:///var/lib/mars/mars.db?mode=rwc"),
            Path::new("/var/lib/mars/secret.key")
        );
        assert_eq!(
            key_file("sqlite://data/mars.db"),
            Path::new("data/secret.key")
        );
        assert_eq!(key_file("sqlite://mars.db"), Path::new("data/secret.key"));
        assert_eq!(
            key_file("postgres://mars:mars@localhost/mars"),
            Path::new("data/secret.key")
        );
    }

    #[test]
    fn the_key_is_made_once_privately_and_read_again() {
        let dir = std::env::temp_dir().join(format!("mars-key-{:08x}", rand::random::<u32>()));
        let file = dir.join("secret.key");
        let a = SecretKey::load(None, &file).expect("made");
        let b = SecretKey::load(None, &file).expect("read");
        assert_eq!(a.0, b.0);
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = std::fs::metadata(&file)
                .expect("there")
                .permissions()
                .mode();
            assert_eq!(mode & 0o777, 0o600);
        }
        let given = SecretKey::load(Some(&"ab".repeat(32)), &file).expect("given");
        assert_eq!(given.0, [0xab; 32]);
        let bad = SecretKey::load(Some("abc"), &file).unwrap_err();
        assert_eq!(bad.to_string(), "MARS_SECRET_KEY is not 64 hex digits");
        std::fs::write(&file, "not hex").expect("written");
        assert!(SecretKey::load(None, &file).is_err());
        let _ = std::fs::remove_dir_all(dir);
    }
}
