//! Accounts whose owner chooses the password through a one-time link: an
//! administrator invites someone, or resets a forgotten password, and hands
//! over the link. The link's token is 256 random bits, stored as SHA-256,
//! and works once, for [`INVITE_MS`]. Until it is used the account has a
//! password nobody knows, so it cannot sign in.

use super::{
    AccountError, Role, User, Users, check_name, check_password, hash_password_off_thread,
    parse_roles, random_hex, sha256,
};
use crate::{StoreError, audit, now_ms};
use mars_wire::{Account, Actor, Subject};

/// How long an invitation or reset link works, milliseconds (7 days).
pub const INVITE_MS: i64 = 7 * 24 * 60 * 60 * 1000;

/// A link made: the account, the token (shown once) and when it ends.
pub struct Link {
    /// The account.
    pub user: User,
    /// The secret of the link.
    pub token: String,
    /// Until when it works, ms since the epoch.
    pub expires_ms: i64,
}

impl std::fmt::Debug for Link {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Link")
            .field("user", &self.user)
            .field("expires_ms", &self.expires_ms)
            .finish_non_exhaustive()
    }
}

/// What a reset did.
#[derive(Debug)]
pub enum Reset {
    /// The account's password no longer works, its sessions ended, and the
    /// link chooses a new one.
    Done(Link),
    /// There is no such account.
    NoSuchAccount,
}

/// Checks the roles an account may hold: at least one, a viewer alone.
pub(super) fn check_roles(roles: &[Role]) -> Result<(), AccountError> {
    if roles.is_empty() {
        return Err(AccountError::Invalid(
            "a user needs at least one role".into(),
        ));
    }
    if roles.contains(&Role::Viewer) && roles.len() > 1 {
        return Err(AccountError::Invalid(
            "a viewer holds no other role: a caregiver or administrator already sees what a viewer sees".into(),
        ));
    }
    Ok(())
}

/// The hash of a password nobody knows, for an account waiting for its link.
async fn unknown_password() -> Result<String, AccountError> {
    hash_password_off_thread(&random_hex(32)).await
}

impl Users<'_> {
    /// Every account, by name, with when one of its sessions was last used.
    #[tracing::instrument(name = "storage.accounts", level = "debug", skip_all)]
    pub async fn accounts(self) -> Result<Vec<Account>, StoreError> {
        type Row = (
            i64,
            String,
            String,
            i64,
            Option<i64>,
            Option<i64>,
            Option<i64>,
        );
        let rows: Vec<Row> = sqlx::query_as(
            "SELECT u.id, u.username, u.roles, u.created_ms, u.disabled_ms, u.invite_expires_ms,
                    (SELECT MAX(s.seen_ms) FROM sessions s WHERE s.user_id = u.id)
             FROM users u ORDER BY u.username",
        )
        .fetch_all(self.pool())
        .await?;
        Ok(rows
            .into_iter()
            .map(
                |(id, username, roles, created_ms, disabled_ms, invited, seen)| Account {
                    id,
                    username,
                    roles: parse_roles(&roles),
                    created_ms,
                    disabled_ms,
                    invited_until_ms: invited,
                    seen_ms: seen,
                },
            )
            .collect())
    }

    /// Makes an account whose owner chooses the password through the link
    /// returned; audited as `invite_user` by `actor`.
    #[tracing::instrument(name = "storage.invite", level = "debug", skip_all)]
    pub async fn invite(
        self,
        username: &str,
        roles: &[Role],
        actor: &Actor,
    ) -> Result<Link, AccountError> {
        check_name(username)?;
        check_roles(roles)?;
        let phc = unknown_password().await?;
        let token = random_hex(32);
        let expires_ms = now_ms() + INVITE_MS;
        let user = self
            .insert_account(
                username,
                &phc,
                roles,
                Some((&sha256(&token), expires_ms)),
                "invite_user",
                actor,
            )
            .await?;
        Ok(Link {
            user,
            token,
            expires_ms,
        })
    }

    /// Resets account `id`'s password: the old one stops working, its
    /// sessions end, and the link returned chooses a new one (a link sent
    /// before stops working). Audited as `reset_password` by `actor`.
    #[tracing::instrument(name = "storage.reset_password", level = "debug", skip_all)]
    pub async fn reset_password(self, id: i64, actor: &Actor) -> Result<Reset, AccountError> {
        let phc = unknown_password().await?;
        let token = random_hex(32);
        let expires_ms = now_ms() + INVITE_MS;
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        let row: Option<(String, String)> = sqlx::query_as(
            "UPDATE users SET password_hash = $1, invite_hash = $2, invite_expires_ms = $3
             WHERE id = $4 RETURNING username, roles",
        )
        .bind(&phc)
        .bind(sha256(&token))
        .bind(expires_ms)
        .bind(id)
        .fetch_optional(&mut *tx)
        .await?;
        let Some((username, roles)) = row else {
            return Ok(Reset::NoSuchAccount);
        };
        let ended = sqlx::query("DELETE FROM sessions WHERE user_id = $1")
            .bind(id)
            .execute(&mut *tx)
            .await?
            .rows_affected();
        audit(
            &mut *tx,
            actor,
            "reset_password",
            &Subject::User(id.to_string()),
            &format!("{ended} sessions ended"),
        )
        .await?;
        tx.commit().await?;
        Ok(Reset::Done(Link {
            user: User {
                id,
                username,
                roles: parse_roles(&roles),
            },
            token,
            expires_ms,
        }))
    }

    /// Sets the password of the account whose link has `token`, if the link
    /// still works and the account is enabled; the link then works no more.
    /// Audited as `accept_invitation` by the account. `None`: no such link.
    #[tracing::instrument(name = "storage.accept_invitation", level = "debug", skip_all)]
    pub async fn accept_invitation(
        self,
        token: &str,
        password: &str,
    ) -> Result<Option<User>, AccountError> {
        check_password(password)?;
        // A token no link has costs no hashing.
        let live: Option<(i64,)> = sqlx::query_as(
            "SELECT id FROM users WHERE invite_hash = $1 AND invite_expires_ms > $2 AND disabled_ms IS NULL",
        )
        .bind(sha256(token))
        .bind(now_ms())
        .fetch_optional(self.pool())
        .await?;
        if live.is_none() {
            return Ok(None);
        }
        let phc = hash_password_off_thread(password).await?;
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        let row: Option<(i64, String, String)> = sqlx::query_as(
            "UPDATE users SET password_hash = $1, invite_hash = NULL, invite_expires_ms = NULL
             WHERE invite_hash = $2 AND invite_expires_ms > $3 AND disabled_ms IS NULL
             RETURNING id, username, roles",
        )
        .bind(&phc)
        .bind(sha256(token))
        .bind(now_ms())
        .fetch_optional(&mut *tx)
        .await?;
        let Some((id, username, roles)) = row else {
            return Ok(None);
        };
        let user = User {
            id,
            username,
            roles: parse_roles(&roles),
        };
        audit(
            &mut *tx,
            &user.actor(),
            "accept_invitation",
            &Subject::User(id.to_string()),
            "",
        )
        .await?;
        tx.commit().await?;
        Ok(Some(user))
    }
}
