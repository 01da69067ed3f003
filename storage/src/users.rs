//! Caregiver accounts and their sessions. Passwords are stored as argon2id
//! hashes (PHC strings with their salt); session tokens are 256 random bits
//! stored as SHA-256, each with its own CSRF token. Failed logins are
//! counted per user name in the database, so throttling holds across
//! server instances.

use super::{Store, StoreError, audit, now_ms};
use argon2::Argon2;
use argon2::password_hash::{PasswordHash, PasswordHasher, PasswordVerifier, SaltString};
use rand::RngCore;
use sha2::{Digest, Sha256};
use std::fmt;

pub use mars_wire::{Role, User};

/// A new session: the cookie value (shown once) and its CSRF token.
pub struct NewSession {
    /// The secret for the session cookie.
    pub token: String,
    /// Sent back in `X-CSRF-Token` on every state-changing request.
    pub csrf: String,
    /// When it ends, ms since the epoch.
    pub expires_ms: i64,
}

impl fmt::Debug for NewSession {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("NewSession(<redacted>)")
    }
}

/// Why a login or account change was refused.
#[derive(Debug, thiserror::Error)]
pub enum AccountError {
    /// Wrong user name or password (which of the two is not said).
    #[error("wrong user name or password")]
    BadCredentials,
    /// Too many failures lately.
    #[error("too many failed logins; try again in {retry_after_s} s")]
    Throttled {
        /// Seconds until the next try is accepted.
        retry_after_s: i64,
    },
    /// The name is taken.
    #[error("user {0:?} exists already")]
    Exists(String),
    /// The request is unacceptable.
    #[error("{0}")]
    Invalid(String),
    /// Storage failed.
    #[error(transparent)]
    Store(#[from] StoreError),
}

impl From<sqlx::Error> for AccountError {
    fn from(e: sqlx::Error) -> Self {
        AccountError::Store(StoreError::Db(e))
    }
}

/// Failed logins of one account within [`THROTTLE_WINDOW_MS`] before each
/// further try waits (1 s, then 2, 4, ... up to [`MAX_USER_DELAY_S`]).
pub const MAX_FAILURES: i64 = 5;
/// The longest wait between tries of one account, seconds.
pub const MAX_USER_DELAY_S: i64 = 60;
/// Failed logins from one address within the window before its tries wait
/// (doubling up to the whole window).
pub const MAX_SOURCE_FAILURES: i64 = 10;
/// Failed logins of one account from every address together within the
/// window before a try from a browser it never signed in from waits, even
/// from an address that has not failed (doubling up to
/// [`MAX_USER_DELAY_S`]). Well above what a few addresses can fail under
/// their own delays, so guessing from them delays only themselves.
pub const MAX_ACCOUNT_FAILURES: i64 = 100;
/// Longest password checked, bytes (longer ones are wrong without hashing).
pub const MAX_PASSWORD_BYTES: usize = 1024;
/// Passwords hashed at once, at most (argon2id uses about 19 MiB each).
pub const MAX_PARALLEL_HASHES: usize = 4;

/// The wait after `over` failures past the free ones: 1 s, doubling, at
/// most `cap_s`.
fn backoff_s(over: i64, cap_s: i64) -> i64 {
    1i64.checked_shl(over.clamp(0, 30) as u32)
        .unwrap_or(i64::MAX)
        .min(cap_s)
}

/// The permits for password hashing.
fn hashing() -> &'static tokio::sync::Semaphore {
    static PERMITS: tokio::sync::Semaphore = tokio::sync::Semaphore::const_new(MAX_PARALLEL_HASHES);
    &PERMITS
}
/// The window failed logins are counted in, milliseconds (15 minutes).
pub const THROTTLE_WINDOW_MS: i64 = 15 * 60 * 1000;
/// How long a session lasts, milliseconds (12 hours).
pub const SESSION_MS: i64 = 12 * 60 * 60 * 1000;
/// How long a session may go unused before it ends, milliseconds (30 minutes).
pub const IDLE_MS: i64 = 30 * 60 * 1000;
/// How stale a session's last-use time may get before a request renews it,
/// milliseconds (so not every request writes).
const SEEN_EVERY_MS: i64 = 60 * 1000;
/// Shortest password accepted, characters.
pub const MIN_PASSWORD_CHARS: usize = 10;

fn random_hex(n: usize) -> String {
    let mut b = vec![0u8; n];
    rand::rng().fill_bytes(&mut b);
    hex::encode(b)
}

fn sha256(s: &str) -> String {
    hex::encode(Sha256::digest(s.as_bytes()))
}

/// The argon2id hash (PHC string) of a password.
pub fn hash_password(password: &str) -> Result<String, AccountError> {
    let mut salt = [0u8; 16];
    rand::rng().fill_bytes(&mut salt);
    let salt = SaltString::encode_b64(&salt).map_err(|e| AccountError::Invalid(e.to_string()))?;
    Argon2::default()
        .hash_password(password.as_bytes(), &salt)
        .map(|h| h.to_string())
        .map_err(|e| AccountError::Invalid(e.to_string()))
}

fn verify(password: &str, phc: &str) -> bool {
    PasswordHash::new(phc).is_ok_and(|h| {
        Argon2::default()
            .verify_password(password.as_bytes(), &h)
            .is_ok()
    })
}

/// A hash of a password nobody has, verified when the user does not exist so
/// that a wrong name costs as much time as a wrong password.
fn decoy() -> &'static str {
    static DECOY: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    DECOY.get_or_init(|| hash_password(&random_hex(16)).unwrap_or_default())
}

/// Checks a user name: 1-64 letters, digits or . _ - @.
fn check_name(username: &str) -> Result<(), AccountError> {
    let ok_name = !username.is_empty()
        && username.len() <= 64
        && username
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "._-@".contains(c));
    if ok_name {
        Ok(())
    } else {
        Err(AccountError::Invalid(
            "a user name is 1-64 letters, digits or . _ - @".into(),
        ))
    }
}

/// Checks a new account's name and password, as [`Store::create_user`]
/// does, so that a caller can refuse bad input before touching a database.
pub fn check_new_account(username: &str, password: &str) -> Result<(), AccountError> {
    check_name(username)?;
    if password.len() > MAX_PASSWORD_BYTES {
        return Err(AccountError::Invalid(format!(
            "a password has at most {MAX_PASSWORD_BYTES} bytes"
        )));
    }
    if password.chars().count() < MIN_PASSWORD_CHARS {
        return Err(AccountError::Invalid(format!(
            "a password needs at least {MIN_PASSWORD_CHARS} characters"
        )));
    }
    Ok(())
}

/// What disabling or enabling an account did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SetDisabled {
    /// Done, and audited.
    Done,
    /// There is no such account.
    NoSuchAccount,
    /// Refused: it is the last enabled administrator.
    LastAdmin,
}

fn roles_text(roles: &[Role]) -> String {
    roles
        .iter()
        .map(|r| r.as_str())
        .collect::<Vec<_>>()
        .join(",")
}

pub(crate) fn parse_roles(s: &str) -> Vec<Role> {
    s.split(',').filter_map(Role::from_name).collect()
}

impl Store {
    /// Creates an account. `actor` is who did it, for the audit log.
    #[tracing::instrument(name = "storage.create_user", level = "debug", skip_all, fields(actor))]
    pub async fn create_user(
        &self,
        username: &str,
        password: &str,
        roles: &[Role],
        actor: &str,
    ) -> Result<User, AccountError> {
        check_new_account(username, password)?;
        if roles.is_empty() {
            return Err(AccountError::Invalid(
                "a user needs at least one role".into(),
            ));
        }
        let phc = hash_password(password)?;
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        let inserted: Result<(i64,), sqlx::Error> = sqlx::query_as(
            "INSERT INTO users (username, password_hash, roles, created_ms) VALUES ($1, $2, $3, $4) RETURNING id",
        )
        .bind(username)
        .bind(&phc)
        .bind(roles_text(roles))
        .bind(now_ms())
        .fetch_one(&mut *tx)
        .await;
        let (id,) = match inserted {
            Err(sqlx::Error::Database(d)) if d.is_unique_violation() => {
                return Err(AccountError::Exists(username.into()));
            }
            other => other?,
        };
        audit(
            &mut *tx,
            actor,
            "create_user",
            &format!("user:{username}"),
            &roles_text(roles),
        )
        .await?;
        tx.commit().await?;
        Ok(User {
            id,
            username: username.into(),
            roles: roles.to_vec(),
        })
    }

    /// How many accounts exist.
    #[tracing::instrument(name = "storage.user_count", level = "debug", skip_all)]
    pub async fn user_count(&self) -> Result<i64, StoreError> {
        let (n,): (i64,) = sqlx::query_as("SELECT COUNT(*) FROM users")
            .fetch_one(self.pool())
            .await?;
        Ok(n)
    }

    /// Checks a password and opens a session; every outcome is audited.
    ///
    /// Failures are counted per user name, whether or not an account has it
    /// (so a made-up name is answered as a real one is, and names cannot be
    /// found by their throttling), and per source address (`source`, when
    /// known; the caller keys IPv6 by its /64) within
    /// [`THROTTLE_WINDOW_MS`]. Past [`MAX_FAILURES`] of an account from one
    /// address, each further try from there waits a delay that doubles with
    /// every failure up to [`MAX_USER_DELAY_S`], so guessing is slow while
    /// the owner, signing in from elsewhere, is not held back; past
    /// [`MAX_ACCOUNT_FAILURES`] from every address together the delay holds
    /// for every address (a browser the owner signed in from before is
    /// exempt, below); past [`MAX_SOURCE_FAILURES`] from one address, for
    /// any name, the delay grows up to the whole window. Without a known
    /// address the account's own [`MAX_FAILURES`] apply. A try is counted before its
    /// password is checked (a row is written first), so parallel guesses
    /// cannot all slip under the limit; a throttled try is not checked and
    /// not counted. At most [`MAX_PARALLEL_HASHES`] passwords are hashed at
    /// once (argon2id takes about 19 MiB each). Names longer than 64 bytes or
    /// with other characters than an account may have, and passwords over
    /// [`MAX_PASSWORD_BYTES`], are refused without being stored.
    ///
    /// A try from a browser this account signed in from before (`device`:
    /// the id of a device cookie the caller checked was issued for this
    /// name) counts against that device alone, with the account's policy,
    /// so nobody guessing elsewhere can keep the owner out.
    #[tracing::instrument(name = "storage.login", level = "debug", skip_all)]
    pub async fn login(
        &self,
        username: &str,
        password: &str,
        source: Option<std::net::IpAddr>,
        device: Option<&str>,
    ) -> Result<(User, NewSession), AccountError> {
        let now = now_ms();
        let valid_name = check_name(username).is_ok();
        let actor = if valid_name {
            format!("user:{username}")
        } else {
            "user:(not a valid name)".to_owned()
        };
        let row: Option<(i64, String, String)> = if valid_name {
            sqlx::query_as(
                "SELECT id, password_hash, roles FROM users WHERE username = $1 AND disabled_ms IS NULL",
            )
                .bind(username)
                .fetch_optional(self.pool())
                .await?
        } else {
            None
        };
        // The counters this try counts against, each with its policy.
        let mut keys: Vec<(String, i64, i64)> = Vec::new();
        match device.filter(|_| valid_name) {
            Some(d) => keys.push((format!("device:{d}"), MAX_FAILURES, MAX_USER_DELAY_S)),
            None => match source {
                // The account's delay runs per address, so guesses from
                // elsewhere do not hold the owner back; all addresses
                // together have a higher limit of their own.
                Some(ip) => {
                    keys.push((
                        format!("addr:{ip}"),
                        MAX_SOURCE_FAILURES,
                        THROTTLE_WINDOW_MS / 1000,
                    ));
                    if valid_name {
                        keys.push((
                            format!("user:{username}@{ip}"),
                            MAX_FAILURES,
                            MAX_USER_DELAY_S,
                        ));
                        keys.push((
                            format!("user:{username}"),
                            MAX_ACCOUNT_FAILURES,
                            MAX_USER_DELAY_S,
                        ));
                    }
                }
                None if valid_name => {
                    keys.push((format!("user:{username}"), MAX_FAILURES, MAX_USER_DELAY_S));
                }
                None => {}
            },
        }
        self.count_try(&keys, now, &actor, "login_throttled")
            .await?;
        let ok = if password.len() > MAX_PASSWORD_BYTES {
            false
        } else {
            let pass = password.to_owned();
            let phc = row
                .as_ref()
                .map_or_else(|| decoy().to_owned(), |r| r.1.clone());
            let _permit = hashing().acquire().await.ok();
            // argon2 takes tens of milliseconds of CPU: off the async threads.
            tokio::task::spawn_blocking(move || verify(&pass, &phc))
                .await
                .unwrap_or(false)
        };
        let Some((id, _, roles)) = row.filter(|_| ok) else {
            audit(self.pool(), &actor, "login_failed", "session", "").await?;
            return Err(AccountError::BadCredentials);
        };
        let session = NewSession {
            token: random_hex(32),
            csrf: random_hex(32),
            expires_ms: now + SESSION_MS,
        };
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        for (key, _, _) in &keys {
            sqlx::query("DELETE FROM login_failures WHERE username = $1")
                .bind(key)
                .execute(&mut *tx)
                .await?;
        }
        sqlx::query("DELETE FROM login_failures WHERE at_ms < $1")
            .bind(now - THROTTLE_WINDOW_MS)
            .execute(&mut *tx)
            .await?;
        sqlx::query("DELETE FROM sessions WHERE expires_ms < $1")
            .bind(now)
            .execute(&mut *tx)
            .await?;
        sqlx::query(
            "INSERT INTO sessions (token_hash, user_id, csrf, expires_ms, seen_ms) VALUES ($1, $2, $3, $4, $5)",
        )
        .bind(sha256(&session.token))
        .bind(id)
        .bind(&session.csrf)
        .bind(session.expires_ms)
        .bind(now)
        .execute(&mut *tx)
        .await?;
        audit(&mut *tx, &actor, "login", "session", "").await?;
        tx.commit().await?;
        Ok((
            User {
                id,
                username: username.into(),
                roles: parse_roles(&roles),
            },
            session,
        ))
    }

    /// Counts one try against each of `keys` (key, free tries, longest
    /// delay in seconds) before it is checked. Past a key's free tries
    /// within [`THROTTLE_WINDOW_MS`] a try must wait a delay that doubles
    /// with each failure, from the latest one, and is refused as
    /// [`AccountError::Throttled`]. A try that must wait writes no row, so a
    /// flood of refused tries adds nothing to anyone's count; one that may
    /// go on writes its row before the check and looks again, so parallel
    /// tries see each other and cannot all slip under the limit (the rows of
    /// one that is then refused are taken back). A refusal is audited as
    /// `action` once per window and limiting key, not once per try.
    async fn count_try(
        &self,
        keys: &[(String, i64, i64)],
        now: i64,
        actor: &str,
        action: &str,
    ) -> Result<(), AccountError> {
        let mut limiting = self.waits(keys, now, &[]).await?;
        if limiting.is_empty() {
            let mut reserved = Vec::new();
            for (key, _, _) in keys {
                let (id,): (i64,) = sqlx::query_as(
                    "INSERT INTO login_failures (username, at_ms) VALUES ($1, $2) RETURNING id",
                )
                .bind(key)
                .bind(now)
                .fetch_one(self.pool())
                .await?;
                reserved.push(id);
            }
            limiting = self.waits(keys, now, &reserved).await?;
            if limiting.is_empty() {
                return Ok(());
            }
            for id in &reserved {
                sqlx::query("DELETE FROM login_failures WHERE id = $1")
                    .bind(id)
                    .execute(self.pool())
                    .await?;
            }
        }
        let wait_s = limiting.iter().map(|(_, w)| *w).max().unwrap_or(1);
        // A marker row per limiting key (under its own prefix, so it counts
        // as no failure) says the window's refusals are audited already.
        let mut first = false;
        for (key, _) in limiting {
            let marker = format!("audited:{key}");
            let (seen,): (i64,) = sqlx::query_as(
                "SELECT COUNT(*) FROM login_failures WHERE username = $1 AND at_ms > $2",
            )
            .bind(&marker)
            .bind(now - THROTTLE_WINDOW_MS)
            .fetch_one(self.pool())
            .await?;
            if seen == 0 {
                sqlx::query("INSERT INTO login_failures (username, at_ms) VALUES ($1, $2)")
                    .bind(&marker)
                    .bind(now)
                    .execute(self.pool())
                    .await?;
                first = true;
            }
        }
        if first {
            self.audit(
                actor,
                action,
                "session",
                "further refusals within 15 minutes are not logged one by one",
            )
            .await?;
        }
        Err(AccountError::Throttled {
            retry_after_s: wait_s,
        })
    }

    /// The keys of `keys` whose tries must wait at `now`, with the wait in
    /// seconds; the rows `mine` (this try's own) are not counted.
    async fn waits<'k>(
        &self,
        keys: &'k [(String, i64, i64)],
        now: i64,
        mine: &[i64],
    ) -> Result<Vec<(&'k String, i64)>, AccountError> {
        let mut waits = Vec::new();
        for (i, (key, free, cap_s)) in keys.iter().enumerate() {
            let (before, latest): (i64, Option<i64>) = sqlx::query_as(
                "SELECT COUNT(*), MAX(at_ms) FROM login_failures WHERE username = $1 AND at_ms > $2 AND id <> $3",
            )
            .bind(key)
            .bind(now - THROTTLE_WINDOW_MS)
            .bind(mine.get(i).copied().unwrap_or(-1))
            .fetch_one(self.pool())
            .await?;
            if before >= *free {
                let delay_ms = 1000 * backoff_s(before - free, *cap_s);
                let elapsed = (now - latest.unwrap_or(now)).max(0);
                if elapsed < delay_ms {
                    waits.push((key, (delay_ms - elapsed + 999) / 1000));
                }
            }
        }
        Ok(waits)
    }

    /// Forgets the counted wrong passwords of user `name` (its sign-ins and
    /// password changes), or with `None` of every name and address, so the
    /// next try is checked at once; audited. Returns the tries forgotten.
    #[tracing::instrument(name = "storage.unlock", level = "debug", skip_all)]
    pub async fn unlock(&self, name: Option<&str>, actor: &str) -> Result<u64, StoreError> {
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        let forgotten = match name {
            Some(name) => {
                let id: Option<(i64,)> = sqlx::query_as("SELECT id FROM users WHERE username = $1")
                    .bind(name)
                    .fetch_optional(&mut *tx)
                    .await?;
                let keys = [
                    format!("user:{name}"),
                    format!("audited:user:{name}"),
                    id.map_or_else(String::new, |(id,)| format!("password:{id}")),
                    id.map_or_else(String::new, |(id,)| format!("audited:password:{id}")),
                ];
                let mut n = 0;
                for key in keys.iter().filter(|k| !k.is_empty()) {
                    let gone = sqlx::query("DELETE FROM login_failures WHERE username = $1")
                        .bind(key)
                        .execute(&mut *tx)
                        .await?
                        .rows_affected();
                    if !key.starts_with("audited:") {
                        n += gone;
                    }
                }
                // Its per-address counts: the same tries again, not counted twice.
                for prefix in [format!("user:{name}@"), format!("audited:user:{name}@")] {
                    sqlx::query(
                        "DELETE FROM login_failures WHERE substr(username, 1, length($1)) = $1",
                    )
                    .bind(&prefix)
                    .execute(&mut *tx)
                    .await?;
                }
                n
            }
            None => {
                let (n,): (i64,) = sqlx::query_as(
                    "SELECT COUNT(*) FROM login_failures WHERE username NOT LIKE 'audited:%'",
                )
                .fetch_one(&mut *tx)
                .await?;
                sqlx::query("DELETE FROM login_failures")
                    .execute(&mut *tx)
                    .await?;
                u64::try_from(n).unwrap_or(0)
            }
        };
        let subject = name.map_or_else(|| "everyone".to_owned(), |n| format!("user:{n}"));
        audit(
            &mut *tx,
            actor,
            "unlock",
            &subject,
            &format!("{forgotten} rows"),
        )
        .await?;
        tx.commit().await?;
        Ok(forgotten)
    }

    /// The user and CSRF token of a live session.
    #[tracing::instrument(name = "storage.session", level = "debug", skip_all)]
    pub async fn session(&self, token: &str) -> Result<Option<(User, String)>, StoreError> {
        let now = now_ms();
        let token_hash = sha256(token);
        let row: Option<(i64, String, String, String, i64)> = sqlx::query_as(
            "SELECT u.id, u.username, u.roles, s.csrf, s.seen_ms FROM sessions s JOIN users u ON u.id = s.user_id
             WHERE s.token_hash = $1 AND s.expires_ms > $2 AND s.seen_ms > $3 AND u.disabled_ms IS NULL",
        )
        .bind(&token_hash)
        .bind(now)
        .bind(now - IDLE_MS)
        .fetch_optional(self.pool())
        .await?;
        let Some((id, username, roles, csrf, seen)) = row else {
            return Ok(None);
        };
        if now - seen > SEEN_EVERY_MS {
            sqlx::query("UPDATE sessions SET seen_ms = $1 WHERE token_hash = $2")
                .bind(now)
                .bind(&token_hash)
                .execute(self.pool())
                .await?;
        }
        Ok(Some((
            User {
                id,
                username,
                roles: parse_roles(&roles),
            },
            csrf,
        )))
    }

    /// Whether the session of `token` is still in force (read only: it does
    /// not count as activity).
    pub async fn session_in_force(&self, token: &str) -> Result<bool, StoreError> {
        let now = now_ms();
        let row: Option<(i64,)> = sqlx::query_as(
            "SELECT s.user_id FROM sessions s JOIN users u ON u.id = s.user_id
             WHERE s.token_hash = $1 AND s.expires_ms > $2 AND s.seen_ms > $3 AND u.disabled_ms IS NULL",
        )
        .bind(sha256(token))
        .bind(now)
        .bind(now - IDLE_MS)
        .fetch_optional(self.pool())
        .await?;
        Ok(row.is_some())
    }

    /// Ends every session of `user` but the one whose token is `keep`; how many.
    #[tracing::instrument(name = "storage.end_sessions", level = "debug", skip_all)]
    pub async fn end_sessions(&self, user: &User, keep: Option<&str>) -> Result<u64, StoreError> {
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        let done = sqlx::query("DELETE FROM sessions WHERE user_id = $1 AND token_hash <> $2")
            .bind(user.id)
            .bind(keep.map(sha256).unwrap_or_default())
            .execute(&mut *tx)
            .await?;
        audit(
            &mut *tx,
            &user.actor(),
            "end_sessions",
            "session",
            &format!("{} sessions", done.rows_affected()),
        )
        .await?;
        tx.commit().await?;
        Ok(done.rows_affected())
    }

    /// Changes `user`'s password after checking the current one; every other
    /// session of theirs ends. How many ended.
    #[tracing::instrument(name = "storage.change_password", level = "debug", skip_all)]
    pub async fn change_password(
        &self,
        user: &User,
        current: &str,
        new: &str,
        keep: &str,
    ) -> Result<u64, AccountError> {
        check_new_account(&user.username, new)?;
        // Wrong current passwords are counted as an account's wrong logins
        // are (under a key of their own): a session alone cannot guess it.
        let keys = [(
            format!("password:{}", user.id),
            MAX_FAILURES,
            MAX_USER_DELAY_S,
        )];
        let now = now_ms();
        self.count_try(&keys, now, &user.actor(), "change_password_throttled")
            .await?;
        let (phc,): (String,) = sqlx::query_as("SELECT password_hash FROM users WHERE id = $1")
            .bind(user.id)
            .fetch_one(self.pool())
            .await?;
        let ok = current.len() <= MAX_PASSWORD_BYTES && {
            let current = current.to_owned();
            let _permit = hashing().acquire().await.ok();
            tokio::task::spawn_blocking(move || verify(&current, &phc))
                .await
                .unwrap_or(false)
        };
        if !ok {
            self.audit(&user.actor(), "change_password_failed", "session", "")
                .await?;
            return Err(AccountError::BadCredentials);
        }
        let new = new.to_owned();
        let hashed = {
            let _permit = hashing().acquire().await.ok();
            tokio::task::spawn_blocking(move || hash_password(&new))
                .await
                .map_err(|e| AccountError::Invalid(e.to_string()))?
        }?;
        sqlx::query("UPDATE users SET password_hash = $1 WHERE id = $2")
            .bind(hashed)
            .bind(user.id)
            .execute(self.pool())
            .await?;
        sqlx::query("DELETE FROM login_failures WHERE username = $1")
            .bind(&keys[0].0)
            .execute(self.pool())
            .await?;
        self.audit(&user.actor(), "change_password", "session", "")
            .await?;
        Ok(self.end_sessions(user, Some(keep)).await?)
    }

    /// Disables (or enables again) an account: a disabled one cannot sign
    /// in and its sessions end. The last enabled administrator is never
    /// disabled, so someone can always manage accounts and robots.
    #[tracing::instrument(name = "storage.set_disabled", level = "debug", skip_all)]
    pub async fn set_disabled(
        &self,
        id: i64,
        disabled: bool,
        actor: &str,
    ) -> Result<SetDisabled, StoreError> {
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        let enabled: Vec<(i64, String)> =
            sqlx::query_as(super::sql::enabled_accounts(self.backend()))
                .fetch_all(&mut *tx)
                .await?;
        let admin = |roles: &str| parse_roles(roles).contains(&Role::Admin);
        if disabled
            && enabled.iter().any(|(u, r)| *u == id && admin(r))
            && !enabled.iter().any(|(u, r)| *u != id && admin(r))
        {
            return Ok(SetDisabled::LastAdmin);
        }
        let done = sqlx::query("UPDATE users SET disabled_ms = $1 WHERE id = $2")
            .bind(disabled.then(now_ms))
            .bind(id)
            .execute(&mut *tx)
            .await?;
        if done.rows_affected() == 0 {
            return Ok(SetDisabled::NoSuchAccount);
        }
        if disabled {
            sqlx::query("DELETE FROM sessions WHERE user_id = $1")
                .bind(id)
                .execute(&mut *tx)
                .await?;
        }
        audit(
            &mut *tx,
            actor,
            if disabled {
                "disable_user"
            } else {
                "enable_user"
            },
            &format!("user:{id}"),
            "",
        )
        .await?;
        tx.commit().await?;
        Ok(SetDisabled::Done)
    }

    /// Ends a session.
    #[tracing::instrument(name = "storage.logout", level = "debug", skip_all)]
    pub async fn logout(&self, token: &str, user: &User) -> Result<(), StoreError> {
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        sqlx::query("DELETE FROM sessions WHERE token_hash = $1")
            .bind(sha256(token))
            .execute(&mut *tx)
            .await?;
        audit(&mut *tx, &user.actor(), "logout", "session", "").await?;
        tx.commit().await?;
        Ok(())
    }
}
