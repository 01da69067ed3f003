//! Robots and their tokens: a token is shown once at registration and only
//! its SHA-256 is stored (tokens are 256 random bits, so a fast hash is
//! enough; caregiver passwords will use argon2).

use super::{Store, StoreError, now_ms};
use rand::RngCore;
use sha2::{Digest, Sha256};
use std::fmt;

/// A robot's id.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct RobotId(pub i64);

/// A secret that never prints.
#[derive(Clone, PartialEq, Eq)]
pub struct Token(String);

impl Token {
    /// The secret itself, to hand to the robot once.
    pub fn expose(&self) -> &str {
        &self.0
    }
    /// A token a robot presented.
    pub fn from_presented(s: &str) -> Self {
        Token(s.to_owned())
    }
}

impl fmt::Debug for Token {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("Token(<redacted>)")
    }
}

fn hash(t: &Token) -> String {
    hex::encode(Sha256::digest(t.0.as_bytes()))
}

impl Store {
    /// Registers a robot; returns its id and its token (shown once, stored hashed).
    pub async fn register_robot(&self, name: &str) -> Result<(RobotId, Token), StoreError> {
        let mut bytes = [0u8; 32];
        rand::rng().fill_bytes(&mut bytes);
        let token = Token(format!("mars_{}", hex::encode(bytes)));
        let (id,): (i64,) = sqlx::query_as(
            "INSERT INTO robots (name, token_hash, created_ms) VALUES ($1, $2, $3) RETURNING id",
        )
        .bind(name)
        .bind(hash(&token))
        .bind(now_ms())
        .fetch_one(self.pool())
        .await?;
        self.audit("admin", "register_robot", &format!("robot:{id}"), name)
            .await?;
        Ok((RobotId(id), token))
    }

    /// The robot a token belongs to, if any.
    pub async fn authenticate_robot(&self, token: &Token) -> Result<Option<RobotId>, StoreError> {
        let row: Option<(i64,)> = sqlx::query_as("SELECT id FROM robots WHERE token_hash = $1")
            .bind(hash(token))
            .fetch_optional(self.pool())
            .await?;
        Ok(row.map(|(id,)| RobotId(id)))
    }
}
