//! Robots and their tokens: a token is shown once at registration and only
//! its SHA-256 is stored (tokens are 256 random bits, so a fast hash is
//! enough; caregiver passwords will use argon2).

use super::plans::PlanStatus;
use super::queue::CommandStatus;
use super::{Store, StoreError, alerts, audit, now_ms};
use rand::RngCore;
use sha2::{Digest, Sha256};
use std::fmt;

pub use mars_wire::RobotInfo;

/// A robot's id.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct RobotId(pub i64);

/// A secret that never prints.
#[derive(Clone, PartialEq, Eq)]
pub struct Token(String);

impl Token {
    /// A new random token: 256 bits.
    fn new() -> Self {
        let mut bytes = [0u8; 32];
        rand::rng().fill_bytes(&mut bytes);
        Token(format!("mars_{}", hex::encode(bytes)))
    }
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
    #[tracing::instrument(
        name = "storage.register_robot",
        level = "debug",
        skip_all,
        fields(name)
    )]
    pub async fn register_robot(&self, name: &str) -> Result<(RobotId, Token), StoreError> {
        self.register_robot_with(name, None, "admin").await
    }

    /// Registers a robot with a robot profile (its capabilities) on behalf of `actor`.
    #[tracing::instrument(
        name = "storage.register_robot_with",
        level = "debug",
        skip_all,
        fields(name, profile_id, actor)
    )]
    pub async fn register_robot_with(
        &self,
        name: &str,
        profile_id: Option<i64>,
        actor: &str,
    ) -> Result<(RobotId, Token), StoreError> {
        let token = Token::new();
        let mut tx = self.pool().begin().await?;
        let (id,): (i64,) = sqlx::query_as(
            "INSERT INTO robots (name, token_hash, created_ms, profile_id) VALUES ($1, $2, $3, $4) RETURNING id",
        )
        .bind(name)
        .bind(hash(&token))
        .bind(now_ms())
        .bind(profile_id)
        .fetch_one(&mut *tx)
        .await?;
        audit(
            &mut *tx,
            actor,
            "register_robot",
            &format!("robot:{id}"),
            name,
        )
        .await?;
        tx.commit().await?;
        Ok((RobotId(id), token))
    }

    /// Every robot with its queue, by id.
    #[tracing::instrument(name = "storage.robots", level = "debug", skip_all)]
    pub async fn robots(&self) -> Result<Vec<RobotInfo>, StoreError> {
        type Row = (i64, String, Option<i64>, Option<i64>, i64, i64, i64, i64);
        let rows: Vec<Row> = sqlx::query_as(
            "SELECT r.id, r.name, r.profile_id, r.stopped_ms,
                    COALESCE(SUM(CASE WHEN c.status = $1 THEN 1 ELSE 0 END), 0),
                    COALESCE(SUM(CASE WHEN c.status = $2 THEN 1 ELSE 0 END), 0),
                    COALESCE(SUM(CASE WHEN c.status = $3 THEN 1 ELSE 0 END), 0),
                    COALESCE(SUM(CASE WHEN c.status = $4 THEN 1 ELSE 0 END), 0)
             FROM robots r LEFT JOIN commands c ON c.robot_id = r.id
             GROUP BY r.id, r.name, r.profile_id, r.stopped_ms ORDER BY r.id",
        )
        .bind(CommandStatus::Queued.as_str())
        .bind(CommandStatus::Leased.as_str())
        .bind(CommandStatus::Done.as_str())
        .bind(CommandStatus::Failed.as_str())
        .fetch_all(self.pool())
        .await?;
        Ok(rows
            .into_iter()
            .map(|r| RobotInfo {
                id: r.0,
                name: r.1,
                profile_id: r.2,
                stopped_ms: r.3,
                queued: r.4,
                leased: r.5,
                done: r.6,
                failed: r.7,
            })
            .collect())
    }

    /// Emergency stop: the robot gets no command until resumed; its waiting
    /// and leased commands are cancelled (a heartbeat or ack of the leased
    /// one is refused with the reason), their plans are cancelled, and the
    /// caregiver gets an alert. False when there is no such robot.
    #[tracing::instrument(name = "storage.emergency_stop", level = "debug", skip_all, fields(robot = robot.0, actor))]
    pub async fn emergency_stop(&self, robot: RobotId, actor: &str) -> Result<bool, StoreError> {
        let now = now_ms();
        // Its own connection: a stop never queues behind other requests for one.
        let mut tx = self.urgent_pool().begin().await?;
        let stopped =
            sqlx::query("UPDATE robots SET stopped_ms = COALESCE(stopped_ms, $1) WHERE id = $2")
                .bind(now)
                .bind(robot.0)
                .execute(&mut *tx)
                .await?;
        if stopped.rows_affected() == 0 {
            return Ok(false);
        }
        let reason = format!("emergency stop by {actor}");
        sqlx::query(
            "UPDATE plans SET status = $3, updated_ms = $1
             WHERE status IN ($4, $5) AND id IN
               (SELECT plan_id FROM commands WHERE robot_id = $2 AND status IN ($6, $7))",
        )
        .bind(now)
        .bind(robot.0)
        .bind(PlanStatus::Cancelled.as_str())
        .bind(PlanStatus::Queued.as_str())
        .bind(PlanStatus::InProgress.as_str())
        .bind(CommandStatus::Queued.as_str())
        .bind(CommandStatus::Leased.as_str())
        .execute(&mut *tx)
        .await?;
        let cancelled = sqlx::query(
            "UPDATE commands SET status = $4, result = $1, updated_ms = $2 WHERE robot_id = $3 AND status IN ($5, $6)",
        )
        .bind(&reason)
        .bind(now)
        .bind(robot.0)
        .bind(CommandStatus::Cancelled.as_str())
        .bind(CommandStatus::Queued.as_str())
        .bind(CommandStatus::Leased.as_str())
        .execute(&mut *tx)
        .await?;
        alerts::insert(
            &mut tx,
            alerts::AlertLevel::High,
            &format!("robot:{}", robot.0),
            &format!(
                "robot {} stopped: {reason}; {} commands cancelled",
                robot.0,
                cancelled.rows_affected()
            ),
        )
        .await?;
        audit(
            &mut *tx,
            actor,
            "emergency_stop",
            &format!("robot:{}", robot.0),
            &format!("{} commands cancelled", cancelled.rows_affected()),
        )
        .await?;
        self.notify_robot_in(&mut tx, robot.0).await?;
        tx.commit().await?;
        tracing::warn!(robot = robot.0, by = actor, "emergency stop");
        Ok(true)
    }

    /// Lifts an emergency stop. False when there is no such robot.
    #[tracing::instrument(name = "storage.resume_robot", level = "debug", skip_all, fields(robot = robot.0, actor))]
    pub async fn resume_robot(&self, robot: RobotId, actor: &str) -> Result<bool, StoreError> {
        let mut tx = self.pool().begin().await?;
        let done = sqlx::query("UPDATE robots SET stopped_ms = NULL WHERE id = $1")
            .bind(robot.0)
            .execute(&mut *tx)
            .await?;
        if done.rows_affected() == 0 {
            return Ok(false);
        }
        audit(&mut *tx, actor, "resume", &format!("robot:{}", robot.0), "").await?;
        self.notify_robot_in(&mut tx, robot.0).await?;
        tx.commit().await?;
        Ok(true)
    }

    /// The robot a token belongs to, if any.
    #[tracing::instrument(name = "storage.authenticate_robot", level = "debug", skip_all)]
    pub async fn authenticate_robot(&self, token: &Token) -> Result<Option<RobotId>, StoreError> {
        let row: Option<(i64,)> = sqlx::query_as("SELECT id FROM robots WHERE token_hash = $1")
            .bind(hash(token))
            .fetch_optional(self.pool())
            .await?;
        Ok(row.map(|(id,)| RobotId(id)))
    }

    /// Gives the robot a new token; the old one stops working at once. The
    /// robot's name and its new token, or `None` when there is no such robot.
    #[tracing::instrument(name = "storage.rotate_robot_token", level = "debug", skip_all, fields(robot = robot.0))]
    pub async fn rotate_robot_token(
        &self,
        robot: RobotId,
        actor: &str,
    ) -> Result<Option<(String, Token)>, StoreError> {
        let token = Token::new();
        let mut tx = self.pool().begin().await?;
        let name: Option<(String,)> =
            sqlx::query_as("UPDATE robots SET token_hash = $1 WHERE id = $2 RETURNING name")
                .bind(hash(&token))
                .bind(robot.0)
                .fetch_optional(&mut *tx)
                .await?;
        let Some((name,)) = name else {
            return Ok(None);
        };
        audit(
            &mut *tx,
            actor,
            "rotate_robot_token",
            &format!("robot:{}", robot.0),
            "",
        )
        .await?;
        tx.commit().await?;
        Ok(Some((name, token)))
    }

    /// Revokes the robot's token: no token works for it until rotated.
    /// False when there is no such robot.
    #[tracing::instrument(name = "storage.revoke_robot_token", level = "debug", skip_all, fields(robot = robot.0))]
    pub async fn revoke_robot_token(
        &self,
        robot: RobotId,
        actor: &str,
    ) -> Result<bool, StoreError> {
        // The hash of a token nobody holds (never shown).
        let nobody = hash(&Token::new());
        let mut tx = self.pool().begin().await?;
        let done = sqlx::query("UPDATE robots SET token_hash = $1 WHERE id = $2")
            .bind(format!("revoked:{nobody}"))
            .bind(robot.0)
            .execute(&mut *tx)
            .await?;
        if done.rows_affected() == 0 {
            return Ok(false);
        }
        audit(
            &mut *tx,
            actor,
            "revoke_robot_token",
            &format!("robot:{}", robot.0),
            "",
        )
        .await?;
        tx.commit().await?;
        Ok(true)
    }
}
