//! Robots and their tokens: a token is shown once at registration and only
//! its SHA-256 is stored (tokens are 256 random bits, so a fast hash is
//! enough; caregiver passwords will use argon2).

use super::{StoreError, alerts, audit, now_ms};
use mars_wire::{Actor, Subject};
use mars_wire::{CommandStatus, PlanStatus};
use rand::RngCore;
use sha2::{Digest, Sha256};
use std::fmt;

pub use mars_wire::{Connection, RobotInfo, RobotMode, RunningCommand};

aggregate! {
    /// The store's robots, their tokens, stops and rooms.
    Robots, robots
}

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

/// A robot's token as presented with a queue request (lease, heartbeat,
/// ack), and the robot it named when this process last looked it up. The
/// queue's statements check the token again in the round trip that does
/// the work, so a token revoked or rotated by any process stops working at
/// once, and a request answers 401 rather than touching the queue.
#[derive(Clone, PartialEq, Eq)]
pub struct Presented {
    /// The robot the token named.
    pub robot: RobotId,
    /// The token's SHA-256, hex, as stored.
    pub(crate) hash: String,
}

impl fmt::Debug for Presented {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Presented(robot {})", self.robot.0)
    }
}

/// Token hash -> robot, for tokens this process saw work. Only looked-up
/// tokens get in (a flood of wrong tokens adds nothing); a hash whose check
/// fails in a statement leaves; past [`TOKEN_CACHE_MAX`] entries it starts
/// over.
#[derive(Debug, Clone, Default)]
pub(crate) struct TokenCache(
    std::sync::Arc<std::sync::Mutex<std::collections::HashMap<String, RobotId>>>,
);

/// Most token hashes kept (a fleet's robots, with room for rotations).
const TOKEN_CACHE_MAX: usize = 10_000;

impl TokenCache {
    fn get(&self, hash: &str) -> Option<RobotId> {
        self.0.lock().ok()?.get(hash).copied()
    }
    fn put(&self, hash: String, robot: RobotId) {
        if let Ok(mut m) = self.0.lock() {
            if m.len() >= TOKEN_CACHE_MAX {
                m.clear();
            }
            m.insert(hash, robot);
        }
    }
    /// Forgets a hash whose check failed.
    pub(crate) fn forget(&self, hash: &str) {
        if let Ok(mut m) = self.0.lock() {
            m.remove(hash);
        }
    }
}

/// Why a robot's rooms were not set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RoomsRefused {
    /// There is no such robot.
    NoRobot,
    /// There is no room with this id.
    NoRoom(i64),
}

impl Robots<'_> {
    /// Registers a robot; returns its id and its token (shown once, stored hashed).
    #[tracing::instrument(
        name = "storage.register_robot",
        level = "debug",
        skip_all,
        fields(name)
    )]
    pub async fn register_robot(self, name: &str) -> Result<(RobotId, Token), StoreError> {
        self.register_robot_with(name, None, &Actor::Other("admin".into()))
            .await
    }

    /// The robot profile a robot was registered with, if any (`None` for no such robot too).
    pub async fn robot_profile_id(self, robot: RobotId) -> Result<Option<i64>, StoreError> {
        let row: Option<(Option<i64>,)> =
            sqlx::query_as("SELECT profile_id FROM robots WHERE id = $1")
                .bind(robot.0)
                .fetch_optional(self.pool())
                .await?;
        Ok(row.and_then(|r| r.0))
    }

    /// Registers a robot with a robot profile (its capabilities) on behalf of `actor`.
    #[tracing::instrument(
        name = "storage.register_robot_with",
        level = "debug",
        skip_all,
        fields(name, profile_id, actor)
    )]
    pub async fn register_robot_with(
        self,
        name: &str,
        profile_id: Option<i64>,
        actor: &Actor,
    ) -> Result<(RobotId, Token), StoreError> {
        let token = Token::new();
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        let (id,): (i64,) = sqlx::query_as(
            "INSERT INTO robots (name, token_hash, created_ms, profile_id) VALUES ($1, $2, $3, $4) RETURNING id",
        )
        .bind(name)
        .bind(hash(&token))
        .bind(now_ms())
        .bind(profile_id)
        .fetch_one(&mut *tx)
        .await?;
        audit(&mut *tx, actor, "register_robot", &Subject::Robot(id), name).await?;
        tx.commit().await?;
        Ok((RobotId(id), token))
    }

    /// Every robot with its queue and state, by id; its connection as of
    /// now, with state reports due every `heartbeat_limit_ms`.
    #[tracing::instrument(name = "storage.robots", level = "debug", skip_all)]
    pub async fn list(self, heartbeat_limit_ms: i64) -> Result<Vec<RobotInfo>, StoreError> {
        type Row = (
            i64,
            String,
            Option<i64>,
            Option<i64>,
            i64,
            i64,
            i64,
            i64,
            Option<i64>,
            Option<String>,
            Option<i32>,
            Option<i64>,
        );
        let rows: Vec<Row> = sqlx::query_as(
            "SELECT r.id, r.name, r.profile_id, r.stopped_ms,
                    COALESCE(SUM(CASE WHEN c.status = $1 THEN 1 ELSE 0 END), 0),
                    COALESCE(SUM(CASE WHEN c.status = $2 THEN 1 ELSE 0 END), 0),
                    COALESCE(SUM(CASE WHEN c.status = $3 THEN 1 ELSE 0 END), 0),
                    COALESCE(SUM(CASE WHEN c.status = $4 THEN 1 ELSE 0 END), 0),
                    r.seen_ms, r.mode, r.battery_pct, r.out_of_service_ms
             FROM robots r LEFT JOIN commands c ON c.robot_id = r.id
             GROUP BY r.id, r.name, r.profile_id, r.stopped_ms,
                      r.seen_ms, r.mode, r.battery_pct, r.out_of_service_ms
             ORDER BY r.id",
        )
        .bind(CommandStatus::Queued.as_str())
        .bind(CommandStatus::Leased.as_str())
        .bind(CommandStatus::Done.as_str())
        .bind(CommandStatus::Failed.as_str())
        .fetch_all(self.pool())
        .await?;
        let now = now_ms();
        type Running = (i64, i64, String, i64, Option<String>, Option<i64>);
        let running: Vec<Running> = sqlx::query_as(
            "SELECT robot_id, id, plan_id, seq, feedback, feedback_ms FROM commands WHERE status = $1",
        )
        .bind(CommandStatus::Leased.as_str())
        .fetch_all(self.pool())
        .await?;
        let mut running: std::collections::HashMap<i64, RunningCommand> = running
            .into_iter()
            .map(|(robot, id, plan_id, seq, feedback, feedback_ms)| {
                let feedback = crate::stored_json("command feedback", feedback)?;
                Ok((
                    robot,
                    RunningCommand {
                        id,
                        plan_id,
                        seq: seq as u32,
                        feedback,
                        feedback_ms,
                    },
                ))
            })
            .collect::<Result<_, StoreError>>()?;
        let assigned: Vec<(i64, i64)> =
            sqlx::query_as("SELECT robot_id, room_id FROM robot_rooms ORDER BY room_id")
                .fetch_all(self.pool())
                .await?;
        let mut rooms: std::collections::HashMap<i64, Vec<i64>> = Default::default();
        for (robot, room) in assigned {
            rooms.entry(robot).or_default().push(room);
        }
        rows.into_iter()
            .map(
                |(
                    id,
                    name,
                    profile_id,
                    stopped_ms,
                    queued,
                    leased,
                    done,
                    failed,
                    seen_ms,
                    mode,
                    battery,
                    out_of_service_ms,
                )| {
                    let mode = mode
                        .map(|m| super::stored("robot mode", &m, RobotMode::from_name))
                        .transpose()?;
                    Ok(RobotInfo {
                        id,
                        name,
                        profile_id,
                        stopped_ms,
                        queued,
                        leased,
                        done,
                        failed,
                        connection: Connection::of(seen_ms, mode, now, heartbeat_limit_ms),
                        seen_ms,
                        mode,
                        battery_pct: battery.and_then(|b| u8::try_from(b).ok()),
                        out_of_service_ms,
                        running: running.remove(&id),
                        room_ids: rooms.remove(&id).unwrap_or_default(),
                    })
                },
            )
            .collect()
    }

    /// Records a robot's state report now: its mode and battery, and that
    /// it is in touch (a lost connection it had is over). Whether it is out
    /// of service and whether it is under an emergency stop; `None` when
    /// there is no such robot.
    #[tracing::instrument(name = "storage.report_state", level = "debug", skip_all, fields(robot = robot.0))]
    pub async fn report_state(
        self,
        robot: RobotId,
        mode: RobotMode,
        battery_pct: Option<u8>,
    ) -> Result<Option<(bool, bool)>, StoreError> {
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        // A write first (SQLite then holds the write lock): whether its
        // connection had been lost.
        let was_lost =
            sqlx::query("UPDATE robots SET lost_ms = NULL WHERE id = $1 AND lost_ms IS NOT NULL")
                .bind(robot.0)
                .execute(&mut *tx)
                .await?
                .rows_affected()
                > 0;
        let row: Option<(Option<i64>, Option<i64>)> = sqlx::query_as(
            "UPDATE robots SET seen_ms = $1, mode = $2, battery_pct = $3
             WHERE id = $4 RETURNING out_of_service_ms, stopped_ms",
        )
        .bind(now_ms())
        .bind(mode.as_str())
        .bind(battery_pct.map(i32::from))
        .bind(robot.0)
        .fetch_optional(&mut *tx)
        .await?;
        let Some((out_of_service, stopped)) = row else {
            return Ok(None);
        };
        if was_lost {
            alerts::resolve_key(
                &mut tx,
                &format!("robot:{}/connection", robot.0),
                &Actor::Mars,
                &format!("robot {} is in touch again ({mode})", robot.0),
                None,
            )
            .await?;
        }
        tx.commit().await?;
        Ok(Some((out_of_service.is_some(), stopped.is_some())))
    }

    /// Takes a robot out of service (no command is dispatched to it; its
    /// queue waits) or puts it back, on behalf of `actor`. False when there
    /// is no such robot.
    #[tracing::instrument(name = "storage.set_in_service", level = "debug", skip_all, fields(robot = robot.0, in_service, actor))]
    pub async fn set_in_service(
        self,
        robot: RobotId,
        in_service: bool,
        actor: &Actor,
    ) -> Result<bool, StoreError> {
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        let done = if in_service {
            sqlx::query("UPDATE robots SET out_of_service_ms = NULL WHERE id = $1")
                .bind(robot.0)
                .execute(&mut *tx)
                .await?
        } else {
            sqlx::query(
                "UPDATE robots SET out_of_service_ms = COALESCE(out_of_service_ms, $1) WHERE id = $2",
            )
            .bind(now_ms())
            .bind(robot.0)
            .execute(&mut *tx)
            .await?
        };
        if done.rows_affected() == 0 {
            return Ok(false);
        }
        audit(
            &mut *tx,
            actor,
            if in_service {
                "in_service"
            } else {
                "out_of_service"
            },
            &Subject::Robot(robot.0),
            "",
        )
        .await?;
        self.notify_robot_in(&mut tx, robot.0).await?;
        tx.commit().await?;
        Ok(true)
    }

    /// Sets the rooms robot `robot` may file observations into (replacing
    /// the ones it had), on behalf of `actor`; audited. The rooms it files
    /// into now, in order and once each; or what is wrong with the request:
    /// no such robot, or a room that does not exist.
    #[tracing::instrument(name = "storage.set_robot_rooms", level = "debug", skip_all, fields(robot = robot.0, actor))]
    pub async fn set_robot_rooms(
        self,
        robot: RobotId,
        rooms: &[i64],
        actor: &Actor,
    ) -> Result<Result<Vec<i64>, RoomsRefused>, StoreError> {
        let mut rooms = rooms.to_vec();
        rooms.sort_unstable();
        rooms.dedup();
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        let known: Option<(i64,)> = sqlx::query_as("SELECT id FROM robots WHERE id = $1")
            .bind(robot.0)
            .fetch_optional(&mut *tx)
            .await?;
        if known.is_none() {
            return Ok(Err(RoomsRefused::NoRobot));
        }
        for &room in &rooms {
            let known: Option<(i64,)> = sqlx::query_as("SELECT id FROM rooms WHERE id = $1")
                .bind(room)
                .fetch_optional(&mut *tx)
                .await?;
            if known.is_none() {
                return Ok(Err(RoomsRefused::NoRoom(room)));
            }
        }
        sqlx::query("DELETE FROM robot_rooms WHERE robot_id = $1")
            .bind(robot.0)
            .execute(&mut *tx)
            .await?;
        let now = now_ms();
        for &room in &rooms {
            sqlx::query(
                "INSERT INTO robot_rooms (robot_id, room_id, assigned_ms, assigned_by) VALUES ($1, $2, $3, $4)",
            )
            .bind(robot.0)
            .bind(room)
            .bind(now)
            .bind(actor.to_string())
            .execute(&mut *tx)
            .await?;
        }
        let detail = if rooms.is_empty() {
            "no room".to_owned()
        } else {
            let ids: Vec<String> = rooms.iter().map(i64::to_string).collect();
            format!("rooms {}", ids.join(", "))
        };
        audit(
            &mut *tx,
            actor,
            "robot_rooms",
            &Subject::Robot(robot.0),
            &detail,
        )
        .await?;
        self.notify_robot_in(&mut tx, robot.0).await?;
        tx.commit().await?;
        Ok(Ok(rooms))
    }

    /// Whether robot `robot` may file observations into room `room`.
    #[tracing::instrument(name = "storage.robot_files_into", level = "debug", skip_all, fields(robot = robot.0, room))]
    pub async fn robot_files_into(self, robot: RobotId, room: i64) -> Result<bool, StoreError> {
        let row: Option<(i64,)> =
            sqlx::query_as("SELECT room_id FROM robot_rooms WHERE robot_id = $1 AND room_id = $2")
                .bind(robot.0)
                .bind(room)
                .fetch_optional(self.pool())
                .await?;
        Ok(row.is_some())
    }

    /// Alerts the caregiver, once each, of the robots whose last state
    /// report is older than `heartbeat_limit_ms` and that did not sign off
    /// (High when one holds a lease: a command may be half done). Safe on
    /// several instances at once. The robots alerted now.
    #[tracing::instrument(name = "storage.sweep_lost_robots", level = "debug", skip_all)]
    pub async fn sweep_lost_robots(self, heartbeat_limit_ms: i64) -> Result<Vec<i64>, StoreError> {
        let now = now_ms();
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        // Claimed in one statement: another instance's sweep finds them taken.
        let lost: Vec<(i64, String, i64)> = sqlx::query_as(
            "UPDATE robots SET lost_ms = $1
             WHERE seen_ms < $2 AND lost_ms IS NULL AND mode <> $3
             RETURNING id, name, seen_ms",
        )
        .bind(now)
        .bind(now - heartbeat_limit_ms)
        .bind(RobotMode::Offline.as_str())
        .fetch_all(&mut *tx)
        .await?;
        for (id, name, seen) in &lost {
            let (leased,): (i64,) =
                sqlx::query_as("SELECT COUNT(*) FROM commands WHERE robot_id = $1 AND status = $2")
                    .bind(id)
                    .bind(CommandStatus::Leased.as_str())
                    .fetch_one(&mut *tx)
                    .await?;
            let leased = &leased;
            // Lost while executing is critical: a command may be half done.
            let level = if *leased > 0 {
                alerts::AlertLevel::Critical
            } else {
                alerts::AlertLevel::Info
            };
            alerts::raise(
                &mut tx,
                &alerts::Raise::event(
                level,
                format!("robot:{id}"),
                "connection",
                format!(
                    "robot {id} ({name}): connection lost, no report for {:.0} s (limit {:.0} s){}",
                    (now - seen) as f64 / 1000.0,
                    heartbeat_limit_ms as f64 / 1000.0,
                    if *leased > 0 {
                        "; it holds a command that may be half done"
                    } else {
                        ""
                    }
                ),
                ),
            )
            .await?;
        }
        tx.commit().await?;
        if !lost.is_empty() {
            tracing::warn!(robots = lost.len(), "robots lost their connection");
        }
        Ok(lost.into_iter().map(|r| r.0).collect())
    }

    /// Emergency stop: the robot gets no command until resumed; its waiting
    /// and leased commands are cancelled (a heartbeat or ack of the leased
    /// one is refused with the reason), their plans are cancelled, and the
    /// caregiver gets an alert. False when there is no such robot.
    #[tracing::instrument(name = "storage.emergency_stop", level = "debug", skip_all, fields(robot = robot.0, actor))]
    pub async fn emergency_stop(self, robot: RobotId, actor: &Actor) -> Result<bool, StoreError> {
        let now = now_ms();
        // Its own connection: a stop never queues behind other requests for one.
        let mut tx = crate::begin_on(self.urgent_pool()).await?;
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
        alerts::raise(
            &mut tx,
            &alerts::Raise::event(
                alerts::AlertLevel::Critical,
                format!("robot:{}", robot.0),
                "stop",
                format!(
                    "robot {} stopped: {reason}; {} commands cancelled",
                    robot.0,
                    cancelled.rows_affected()
                ),
            ),
        )
        .await?;
        audit(
            &mut *tx,
            actor,
            "emergency_stop",
            &Subject::Robot(robot.0),
            &format!("{} commands cancelled", cancelled.rows_affected()),
        )
        .await?;
        self.notify_robot_in(&mut tx, robot.0).await?;
        tx.commit().await?;
        tracing::warn!(robot = robot.0, by = %actor, "emergency stop");
        Ok(true)
    }

    /// Lifts an emergency stop. False when there is no such robot.
    #[tracing::instrument(name = "storage.resume_robot", level = "debug", skip_all, fields(robot = robot.0, actor))]
    pub async fn resume_robot(self, robot: RobotId, actor: &Actor) -> Result<bool, StoreError> {
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        let done = sqlx::query("UPDATE robots SET stopped_ms = NULL WHERE id = $1")
            .bind(robot.0)
            .execute(&mut *tx)
            .await?;
        if done.rows_affected() == 0 {
            return Ok(false);
        }
        audit(&mut *tx, actor, "resume", &Subject::Robot(robot.0), "").await?;
        alerts::resolve_key(
            &mut tx,
            &format!("robot:{}/stop", robot.0),
            actor,
            &format!("robot {} resumed by {actor}", robot.0),
            None,
        )
        .await?;
        self.notify_robot_in(&mut tx, robot.0).await?;
        tx.commit().await?;
        Ok(true)
    }

    /// The robot a token belongs to, if any.
    #[tracing::instrument(name = "storage.authenticate_robot", level = "debug", skip_all)]
    pub async fn authenticate_robot(self, token: &Token) -> Result<Option<RobotId>, StoreError> {
        let row: Option<(i64,)> = sqlx::query_as("SELECT id FROM robots WHERE token_hash = $1")
            .bind(hash(token))
            .fetch_optional(self.pool())
            .await?;
        Ok(row.map(|(id,)| RobotId(id)))
    }

    /// The robot a token presented with a queue request names, if any: from
    /// this process's memory when the token worked here before (the queue's
    /// statements then check it again as they run), else looked up.
    pub async fn present_robot_token(self, token: &Token) -> Result<Option<Presented>, StoreError> {
        let hash = hash(token);
        if let Some(robot) = self.tokens.get(&hash) {
            return Ok(Some(Presented { robot, hash }));
        }
        let row: Option<(i64,)> = sqlx::query_as("SELECT id FROM robots WHERE token_hash = $1")
            .bind(&hash)
            .fetch_optional(self.pool())
            .await?;
        Ok(row.map(|(id,)| {
            self.tokens.put(hash.clone(), RobotId(id));
            Presented {
                robot: RobotId(id),
                hash,
            }
        }))
    }

    /// Whether the presented token is still the robot's (a look-up, for a
    /// queue statement that changed nothing and must say why).
    pub(crate) async fn still_valid(self, who: &Presented) -> Result<bool, StoreError> {
        let row: Option<(i64,)> =
            sqlx::query_as("SELECT id FROM robots WHERE id = $1 AND token_hash = $2")
                .bind(who.robot.0)
                .bind(&who.hash)
                .fetch_optional(self.pool())
                .await?;
        if row.is_none() {
            self.tokens.forget(&who.hash);
        }
        Ok(row.is_some())
    }

    /// Gives the robot a new token; the old one stops working at once. The
    /// robot's name and its new token, or `None` when there is no such robot.
    #[tracing::instrument(name = "storage.rotate_robot_token", level = "debug", skip_all, fields(robot = robot.0))]
    pub async fn rotate_robot_token(
        self,
        robot: RobotId,
        actor: &Actor,
    ) -> Result<Option<(String, Token)>, StoreError> {
        let token = Token::new();
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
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
            &Subject::Robot(robot.0),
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
        self,
        robot: RobotId,
        actor: &Actor,
    ) -> Result<bool, StoreError> {
        // The hash of a token nobody holds (never shown).
        let nobody = hash(&Token::new());
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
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
            &Subject::Robot(robot.0),
            "",
        )
        .await?;
        tx.commit().await?;
        Ok(true)
    }
}
