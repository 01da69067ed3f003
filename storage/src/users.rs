//! Caregiver accounts and their sessions. Passwords are stored as argon2id
//! hashes (PHC strings with their salt); session tokens are 256 random bits
//! stored as SHA-256, each with its own CSRF token. Failed logins are
//! counted per user name in the database, so throttling holds across
//! server instances.

use super::{StoreError, audit, now_ms};
use argon2::Argon2;
use argon2::password_hash::{PasswordHash, PasswordHasher, PasswordVerifier, SaltString};
use mars_wire::{Actor, Subject};
use rand::RngCore;
use sha2::{Digest, Sha256};
use std::fmt;

pub use mars_wire::{Role, User};

mod invitations;
pub use invitations::{INVITE_MS, Link, Reset};

aggregate! {
    /// The store's accounts, sessions and sign-in tries.
    Users, users
}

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

/// An enabled account as a sign-in checks it ([`Users::sign_in_account`]).
pub struct SignInAccount {
    /// Its id.
    pub id: i64,
    /// Its name.
    pub username: String,
    /// Its password's argon2id hash (PHC string).
    pub password_hash: String,
    /// What it may do.
    pub roles: Vec<Role>,
}

impl fmt::Debug for SignInAccount {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("SignInAccount")
            .field("id", &self.id)
            .field("username", &self.username)
            .field("roles", &self.roles)
            .finish_non_exhaustive()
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

/// Longest password checked, bytes (longer ones are wrong without hashing).
pub const MAX_PASSWORD_BYTES: usize = 1024;
/// Passwords hashed at once, at most (argon2id uses about 19 MiB each).
pub const MAX_PARALLEL_HASHES: usize = 4;

/// The permits for password hashing.
fn hashing() -> &'static tokio::sync::Semaphore {
    static PERMITS: tokio::sync::Semaphore = tokio::sync::Semaphore::const_new(MAX_PARALLEL_HASHES);
    &PERMITS
}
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

/// Hex characters of a session's hash that name it to its owner: a
/// session's token is 256 random bits and its hash cannot be turned back,
/// so the start of the hash names it without giving it away.
const SESSION_ID_CHARS: usize = 16;

/// The name of the session whose token's hash is `hash`.
fn session_id(hash: &str) -> &str {
    hash.get(..SESSION_ID_CHARS).unwrap_or(hash)
}

/// Longest device name kept, characters.
const MAX_DEVICE_CHARS: usize = 200;

/// A device's name as a session keeps it: printable characters, at most
/// [`MAX_DEVICE_CHARS`] of them.
fn device_name(device: &str) -> String {
    device
        .chars()
        .filter(|c| !c.is_control())
        .take(MAX_DEVICE_CHARS)
        .collect::<String>()
        .trim()
        .to_owned()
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

/// Whether `password` is the one hashed in `phc` (a hash nobody's password
/// has when there is no account, so a wrong name costs as much time as a
/// wrong password). Passwords over [`MAX_PASSWORD_BYTES`] are wrong without
/// hashing; at most [`MAX_PARALLEL_HASHES`] are hashed at once, off the
/// async threads (argon2id takes tens of milliseconds of CPU).
pub async fn password_matches(password: &str, phc: Option<&str>) -> bool {
    if password.len() > MAX_PASSWORD_BYTES {
        return false;
    }
    let pass = password.to_owned();
    let phc = phc.map_or_else(|| decoy().to_owned(), str::to_owned);
    let _permit = hashing().acquire().await.ok();
    tokio::task::spawn_blocking(move || verify(&pass, &phc))
        .await
        .unwrap_or(false)
}

/// [`hash_password`] under the same limit on hashes at once, off the
/// async threads.
pub async fn hash_password_off_thread(password: &str) -> Result<String, AccountError> {
    let pass = password.to_owned();
    let _permit = hashing().acquire().await.ok();
    tokio::task::spawn_blocking(move || hash_password(&pass))
        .await
        .map_err(|e| AccountError::Invalid(e.to_string()))?
}

/// Whether `username` is a name an account may have.
pub fn valid_name(username: &str) -> bool {
    check_name(username).is_ok()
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

/// Checks a new account's name and password, as [`Users::create_user`]
/// does, so that a caller can refuse bad input before touching a database.
pub fn check_new_account(username: &str, password: &str) -> Result<(), AccountError> {
    check_name(username)?;
    check_password(password)
}

/// Checks a new password: [`MIN_PASSWORD_CHARS`] characters to
/// [`MAX_PASSWORD_BYTES`] bytes.
pub fn check_password(password: &str) -> Result<(), AccountError> {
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

/// What setting an account's roles did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SetRoles {
    /// Done (and audited when they changed).
    Done,
    /// There is no such account.
    NoSuchAccount,
    /// Refused: it is the last enabled administrator.
    LastAdmin,
}

/// Whether `id` is the only enabled administrator, read in `tx` (on
/// PostgreSQL the enabled accounts stay locked until it ends, so two
/// changes at once see each other's).
async fn last_admin(
    tx: &mut sqlx::Transaction<'static, sqlx::Any>,
    backend: crate::Backend,
    id: i64,
) -> Result<bool, StoreError> {
    let enabled: Vec<(i64, String)> = sqlx::query_as(super::sql::enabled_accounts(backend))
        .fetch_all(&mut **tx)
        .await?;
    let admin = |roles: &str| parse_roles(roles).contains(&Role::Admin);
    Ok(enabled.iter().any(|(u, r)| *u == id && admin(r))
        && !enabled.iter().any(|(u, r)| *u != id && admin(r)))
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

impl Users<'_> {
    /// Creates an account. `actor` is who did it, for the audit log.
    #[tracing::instrument(name = "storage.create_user", level = "debug", skip_all, fields(actor))]
    pub async fn create_user(
        self,
        username: &str,
        password: &str,
        roles: &[Role],
        actor: &Actor,
    ) -> Result<User, AccountError> {
        check_new_account(username, password)?;
        invitations::check_roles(roles)?;
        let phc = hash_password(password)?;
        self.insert_account(username, &phc, roles, None, "create_user", actor)
            .await
    }

    /// Inserts an account (waiting for the link whose token hash and end
    /// `invite` holds, if given) with its audit line `action` by `actor`.
    async fn insert_account(
        self,
        username: &str,
        phc: &str,
        roles: &[Role],
        invite: Option<(&str, i64)>,
        action: &str,
        actor: &Actor,
    ) -> Result<User, AccountError> {
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        let inserted: Result<(i64,), sqlx::Error> = sqlx::query_as(
            "INSERT INTO users (username, password_hash, roles, created_ms, invite_hash, invite_expires_ms)
             VALUES ($1, $2, $3, $4, $5, $6) RETURNING id",
        )
        .bind(username)
        .bind(phc)
        .bind(roles_text(roles))
        .bind(now_ms())
        .bind(invite.map(|(hash, _)| hash.to_owned()))
        .bind(invite.map(|(_, until)| until))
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
            action,
            &Subject::User(username.to_string()),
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
    pub async fn user_count(self) -> Result<i64, StoreError> {
        let (n,): (i64,) = sqlx::query_as("SELECT COUNT(*) FROM users")
            .fetch_one(self.pool())
            .await?;
        Ok(n)
    }

    /// The enabled account named `username`, as a sign-in checks it.
    #[tracing::instrument(name = "storage.sign_in_account", level = "debug", skip_all)]
    pub async fn sign_in_account(
        self,
        username: &str,
    ) -> Result<Option<SignInAccount>, StoreError> {
        let row: Option<(i64, String, String)> = sqlx::query_as(
            "SELECT id, password_hash, roles FROM users WHERE username = $1 AND disabled_ms IS NULL",
        )
        .bind(username)
        .fetch_optional(self.pool())
        .await?;
        Ok(row.map(|(id, password_hash, roles)| SignInAccount {
            id,
            username: username.to_owned(),
            password_hash,
            roles: parse_roles(&roles),
        }))
    }

    /// The id of the account named `name`, enabled or not.
    pub async fn user_id(self, name: &str) -> Result<Option<i64>, StoreError> {
        let id: Option<(i64,)> = sqlx::query_as("SELECT id FROM users WHERE username = $1")
            .bind(name)
            .fetch_optional(self.pool())
            .await?;
        Ok(id.map(|(id,)| id))
    }

    /// The failed tries counted under `key` since `since_ms` (ms since the
    /// epoch), leaving out row `except`: how many, and when the latest was.
    pub async fn failed_tries(
        self,
        key: &str,
        since_ms: i64,
        except: Option<i64>,
    ) -> Result<(i64, Option<i64>), StoreError> {
        Ok(sqlx::query_as(
            "SELECT COUNT(*), MAX(at_ms) FROM login_failures WHERE username = $1 AND at_ms > $2 AND id <> $3",
        )
        .bind(key)
        .bind(since_ms)
        .bind(except.unwrap_or(-1))
        .fetch_one(self.pool())
        .await?)
    }

    /// Counts a try under `key` at `at_ms`, before it is checked; its row's id.
    pub async fn count_failed_try(self, key: &str, at_ms: i64) -> Result<i64, StoreError> {
        let (id,): (i64,) = sqlx::query_as(
            "INSERT INTO login_failures (username, at_ms) VALUES ($1, $2) RETURNING id",
        )
        .bind(key)
        .bind(at_ms)
        .fetch_one(self.pool())
        .await?;
        Ok(id)
    }

    /// Takes back the try counted as row `id`.
    pub async fn forget_failed_try(self, id: i64) -> Result<(), StoreError> {
        sqlx::query("DELETE FROM login_failures WHERE id = $1")
            .bind(id)
            .execute(self.pool())
            .await?;
        Ok(())
    }

    /// Marks the refusals under `key` as audited at `now`: true when they
    /// were not since `since_ms`, so the caller audits this one. The mark
    /// is a row under `audited:KEY`, which counts as no try.
    pub async fn first_refusal(
        self,
        key: &str,
        since_ms: i64,
        now: i64,
    ) -> Result<bool, StoreError> {
        let marker = format!("audited:{key}");
        let (seen,): (i64,) = sqlx::query_as(
            "SELECT COUNT(*) FROM login_failures WHERE username = $1 AND at_ms > $2",
        )
        .bind(&marker)
        .bind(since_ms)
        .fetch_one(self.pool())
        .await?;
        if seen > 0 {
            return Ok(false);
        }
        sqlx::query("INSERT INTO login_failures (username, at_ms) VALUES ($1, $2)")
            .bind(&marker)
            .bind(now)
            .execute(self.pool())
            .await?;
        Ok(true)
    }

    /// Opens a session for `account`, whose password the caller checked, in
    /// one transaction with its audit line: the tries counted under
    /// `forget` are forgotten, and with them every try and session that
    /// ended before `now` (tries older than `stale_before_ms`).
    #[tracing::instrument(name = "storage.open_session", level = "debug", skip_all)]
    pub async fn open_session(
        self,
        account: &SignInAccount,
        device: &str,
        forget: &[String],
        now: i64,
        stale_before_ms: i64,
    ) -> Result<(User, NewSession), StoreError> {
        let session = NewSession {
            token: random_hex(32),
            csrf: random_hex(32),
            expires_ms: now + SESSION_MS,
        };
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        for key in forget {
            sqlx::query("DELETE FROM login_failures WHERE username = $1")
                .bind(key)
                .execute(&mut *tx)
                .await?;
        }
        sqlx::query("DELETE FROM login_failures WHERE at_ms < $1")
            .bind(stale_before_ms)
            .execute(&mut *tx)
            .await?;
        sqlx::query("DELETE FROM sessions WHERE expires_ms < $1")
            .bind(now)
            .execute(&mut *tx)
            .await?;
        sqlx::query(
            "INSERT INTO sessions (token_hash, user_id, csrf, expires_ms, seen_ms, device, created_ms)
             VALUES ($1, $2, $3, $4, $5, $6, $7)",
        )
        .bind(sha256(&session.token))
        .bind(account.id)
        .bind(&session.csrf)
        .bind(session.expires_ms)
        .bind(now)
        .bind(device_name(device))
        .bind(now)
        .execute(&mut *tx)
        .await?;
        let user = User {
            id: account.id,
            username: account.username.clone(),
            roles: account.roles.clone(),
        };
        audit(
            &mut *tx,
            &user.actor(),
            "login",
            &Subject::Other("session".into()),
            "",
        )
        .await?;
        tx.commit().await?;
        Ok((user, session))
    }

    /// The password hash (PHC string) of account `user_id`.
    pub async fn password_hash(self, user_id: i64) -> Result<String, StoreError> {
        let (phc,): (String,) = sqlx::query_as("SELECT password_hash FROM users WHERE id = $1")
            .bind(user_id)
            .fetch_one(self.pool())
            .await?;
        Ok(phc)
    }

    /// Sets `user`'s password hash (`phc`), forgets the tries counted under
    /// `forget`, audits the change and ends every session of theirs but
    /// `keep`: how many ended.
    #[tracing::instrument(name = "storage.set_password_hash", level = "debug", skip_all)]
    pub async fn set_password_hash(
        self,
        user: &User,
        phc: &str,
        forget: &str,
        keep: &str,
    ) -> Result<u64, StoreError> {
        sqlx::query("UPDATE users SET password_hash = $1 WHERE id = $2")
            .bind(phc)
            .bind(user.id)
            .execute(self.pool())
            .await?;
        sqlx::query("DELETE FROM login_failures WHERE username = $1")
            .bind(forget)
            .execute(self.pool())
            .await?;
        self.audit(
            &user.actor(),
            "change_password",
            &Subject::Other("session".into()),
            "",
        )
        .await?;
        self.end_sessions(user, Some(keep)).await
    }

    /// Forgets counted tries, audited as `unlock` of `subject` by `actor`:
    /// those under each of `keys` (and their `audited:` marks), and those
    /// under keys starting with each of `prefixes` (the same tries again,
    /// per address: not counted), or with `None` every try. How many tries
    /// were forgotten.
    #[tracing::instrument(name = "storage.forget_tries", level = "debug", skip_all)]
    pub async fn forget_tries(
        self,
        keys: Option<(&[String], &[String])>,
        subject: &str,
        actor: &Actor,
    ) -> Result<u64, StoreError> {
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        let forgotten = match keys {
            Some((keys, prefixes)) => {
                let mut n = 0;
                for key in keys {
                    n += sqlx::query("DELETE FROM login_failures WHERE username = $1")
                        .bind(key)
                        .execute(&mut *tx)
                        .await?
                        .rows_affected();
                    sqlx::query("DELETE FROM login_failures WHERE username = $1")
                        .bind(format!("audited:{key}"))
                        .execute(&mut *tx)
                        .await?;
                }
                for prefix in prefixes
                    .iter()
                    .flat_map(|p| [p.clone(), format!("audited:{p}")])
                {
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
        audit(
            &mut *tx,
            actor,
            "unlock",
            &Subject::from(subject),
            &format!("{forgotten} rows"),
        )
        .await?;
        tx.commit().await?;
        Ok(forgotten)
    }

    /// The user and CSRF token of a live session.
    #[tracing::instrument(name = "storage.session", level = "debug", skip_all)]
    pub async fn session(self, token: &str) -> Result<Option<(User, String)>, StoreError> {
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
    pub async fn session_in_force(self, token: &str) -> Result<bool, StoreError> {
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

    /// The sessions of `user` still in force, the last used first; the one
    /// of `token` is `current`.
    #[tracing::instrument(name = "storage.sessions_of", level = "debug", skip_all)]
    pub async fn sessions_of(
        self,
        user: &User,
        token: &str,
    ) -> Result<Vec<mars_wire::SessionEntry>, StoreError> {
        let now = now_ms();
        let rows: Vec<(String, String, i64, i64)> = sqlx::query_as(
            "SELECT token_hash, device, created_ms, seen_ms FROM sessions
             WHERE user_id = $1 AND expires_ms > $2 AND seen_ms > $3
             ORDER BY seen_ms DESC, created_ms DESC",
        )
        .bind(user.id)
        .bind(now)
        .bind(now - IDLE_MS)
        .fetch_all(self.pool())
        .await?;
        let mine = sha256(token);
        Ok(rows
            .into_iter()
            .map(
                |(hash, device, created_ms, seen_ms)| mars_wire::SessionEntry {
                    id: session_id(&hash).to_owned(),
                    current: hash == mine,
                    device,
                    created_ms,
                    seen_ms,
                },
            )
            .collect())
    }

    /// Ends `user`'s session named `id` (as [`Users::sessions_of`] names
    /// it), audited as `end_session`; whether there was one.
    #[tracing::instrument(name = "storage.end_session", level = "debug", skip_all)]
    pub async fn end_session(self, user: &User, id: &str) -> Result<bool, StoreError> {
        if id.len() != SESSION_ID_CHARS || !id.bytes().all(|b| b.is_ascii_hexdigit()) {
            return Ok(false);
        }
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        // Hex digits only (checked above), so the pattern has no wildcard but its end.
        let done = sqlx::query("DELETE FROM sessions WHERE user_id = $1 AND token_hash LIKE $2")
            .bind(user.id)
            .bind(format!("{}%", id.to_ascii_lowercase()))
            .execute(&mut *tx)
            .await?
            .rows_affected();
        if done > 0 {
            audit(
                &mut *tx,
                &user.actor(),
                "end_session",
                &Subject::Other(format!("session:{id}")),
                "",
            )
            .await?;
        }
        tx.commit().await?;
        Ok(done > 0)
    }

    /// Ends every session of `user` but the one whose token is `keep`; how many.
    #[tracing::instrument(name = "storage.end_sessions", level = "debug", skip_all)]
    pub async fn end_sessions(self, user: &User, keep: Option<&str>) -> Result<u64, StoreError> {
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
            &Subject::Other("session".into()),
            &format!("{} sessions", done.rows_affected()),
        )
        .await?;
        tx.commit().await?;
        Ok(done.rows_affected())
    }

    /// Disables (or enables again) an account: a disabled one cannot sign
    /// in and its sessions end. The last enabled administrator is never
    /// disabled, so someone can always manage accounts and robots.
    #[tracing::instrument(name = "storage.set_disabled", level = "debug", skip_all)]
    pub async fn set_disabled(
        self,
        id: i64,
        disabled: bool,
        actor: &Actor,
    ) -> Result<SetDisabled, StoreError> {
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        if disabled && last_admin(&mut tx, self.backend(), id).await? {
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
            &Subject::User(id.to_string()),
            "",
        )
        .await?;
        tx.commit().await?;
        Ok(SetDisabled::Done)
    }

    /// Sets the roles of account `id` (at least one; a viewer alone), in
    /// force from its next request. The last enabled administrator keeps
    /// the role. Audited as `set_roles` with the roles before and after.
    #[tracing::instrument(name = "storage.set_roles", level = "debug", skip_all)]
    pub async fn set_roles(
        self,
        id: i64,
        roles: &[Role],
        actor: &Actor,
    ) -> Result<SetRoles, AccountError> {
        invitations::check_roles(roles)?;
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        if !roles.contains(&Role::Admin) && last_admin(&mut tx, self.backend(), id).await? {
            return Ok(SetRoles::LastAdmin);
        }
        let before: Option<String> = sqlx::query_scalar("SELECT roles FROM users WHERE id = $1")
            .bind(id)
            .fetch_optional(&mut *tx)
            .await?;
        let Some(before) = before else {
            return Ok(SetRoles::NoSuchAccount);
        };
        let held = parse_roles(&before);
        if held.len() == roles.len() && roles.iter().all(|r| held.contains(r)) {
            return Ok(SetRoles::Done);
        }
        sqlx::query("UPDATE users SET roles = $1 WHERE id = $2")
            .bind(roles_text(roles))
            .bind(id)
            .execute(&mut *tx)
            .await?;
        audit(
            &mut *tx,
            actor,
            "set_roles",
            &Subject::User(id.to_string()),
            &format!("{} -> {}", roles_text(&held), roles_text(roles)),
        )
        .await?;
        tx.commit().await?;
        Ok(SetRoles::Done)
    }

    /// Ends a session.
    #[tracing::instrument(name = "storage.logout", level = "debug", skip_all)]
    pub async fn logout(self, token: &str, user: &User) -> Result<(), StoreError> {
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        sqlx::query("DELETE FROM sessions WHERE token_hash = $1")
            .bind(sha256(token))
            .execute(&mut *tx)
            .await?;
        audit(
            &mut *tx,
            &user.actor(),
            "logout",
            &Subject::Other("session".into()),
            "",
        )
        .await?;
        tx.commit().await?;
        Ok(())
    }
}
