//! Rooms and their standing facts: a photo belongs to a named room; the
//! caregiver's facts about it (hazards confirmed there, doorway widths,
//! dismissed regions, the person's usual place, answers) are kept with who
//! and when, applied to later analyses, and removed (never deleted: the row
//! keeps who removed it) when no longer true.

use super::{StoreError, audit, now_ms};
use mars_core::room::{Fact, RoomFact};
use mars_wire::{Actor, Subject};
use mars_wire::{RoomDetail, RoomFactRecord, RoomHolds, RoomInfo, RoomSummary};

aggregate! {
    /// The store's rooms and what is remembered of them.
    Rooms, rooms
}

/// Longest room name, characters.
pub const MAX_ROOM_NAME_CHARS: usize = 100;
/// Most facts in force in one room.
pub const MAX_FACTS: usize = 200;

/// A room request that cannot be honoured.
#[derive(Debug, thiserror::Error)]
pub enum RoomError {
    /// No such room or fact.
    #[error("{0} not found")]
    NotFound(String),
    /// The name is taken.
    #[error("a room named {0:?} exists already")]
    Exists(String),
    /// A name that is empty, too long or not printable.
    #[error("a room name must be 1 to {MAX_ROOM_NAME_CHARS} printable characters")]
    BadName,
    /// Too many facts.
    #[error("room {room} would hold {count} facts; at most {MAX_FACTS} are kept")]
    TooManyFacts {
        /// The room.
        room: i64,
        /// How many it would hold.
        count: usize,
    },
    /// Storage failed.
    #[error(transparent)]
    Store(#[from] StoreError),
}

impl From<sqlx::Error> for RoomError {
    fn from(e: sqlx::Error) -> Self {
        RoomError::Store(StoreError::Db(e))
    }
}

fn corrupt(reason: impl ToString) -> RoomError {
    RoomError::Store(StoreError::Corrupt {
        what: "room fact",
        reason: reason.to_string(),
    })
}

type RoomRow = (i64, String, i64, String);

fn info(r: RoomRow) -> RoomInfo {
    RoomInfo {
        id: r.0,
        name: r.1,
        created_ms: r.2,
        created_by: r.3,
    }
}

impl Rooms<'_> {
    /// Makes a room.
    #[tracing::instrument(name = "storage.create_room", level = "debug", skip_all)]
    pub async fn create_room(self, name: &str, by: &Actor) -> Result<RoomInfo, RoomError> {
        let name = name.trim();
        if name.is_empty()
            || name.chars().count() > MAX_ROOM_NAME_CHARS
            || name.chars().any(char::is_control)
        {
            return Err(RoomError::BadName);
        }
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        let taken: Option<(i64,)> = sqlx::query_as("SELECT id FROM rooms WHERE name = $1")
            .bind(name)
            .fetch_optional(&mut *tx)
            .await?;
        if taken.is_some() {
            return Err(RoomError::Exists(name.into()));
        }
        let now = now_ms();
        let (id,): (i64,) = sqlx::query_as(
            "INSERT INTO rooms (name, created_ms, created_by) VALUES ($1, $2, $3) RETURNING id",
        )
        .bind(name)
        .bind(now)
        .bind(by.to_string())
        .fetch_one(&mut *tx)
        .await?;
        audit(&mut *tx, by, "room.create", &Subject::Room(id), name).await?;
        tx.commit().await?;
        Ok(RoomInfo {
            id,
            name: name.into(),
            created_ms: now,
            created_by: by.to_string(),
        })
    }

    /// One room's name and dates.
    pub async fn room_info(self, id: i64) -> Result<RoomInfo, RoomError> {
        let row: Option<RoomRow> =
            sqlx::query_as("SELECT id, name, created_ms, created_by FROM rooms WHERE id = $1")
                .bind(id)
                .fetch_optional(self.pool())
                .await?;
        row.map(info)
            .ok_or_else(|| RoomError::NotFound(format!("room {id}")))
    }

    /// The facts in force in a room, oldest first.
    #[tracing::instrument(name = "storage.room_facts", level = "debug", skip_all)]
    pub async fn room_facts(self, id: i64) -> Result<Vec<RoomFact>, RoomError> {
        let rows: Vec<(i64, String, String, i64)> = sqlx::query_as(
            "SELECT id, fact, created_by, created_ms FROM room_facts
             WHERE room_id = $1 AND removed_ms IS NULL ORDER BY id",
        )
        .bind(id)
        .fetch_all(self.pool())
        .await?;
        rows.into_iter()
            .map(|(fid, fact, by, at)| {
                Ok(RoomFact {
                    id: fid,
                    fact: serde_json::from_str(&fact).map_err(corrupt)?,
                    by,
                    at_ms: at,
                })
            })
            .collect()
    }

    /// A room with its facts in force.
    pub async fn room(self, id: i64) -> Result<RoomDetail, RoomError> {
        let room = self.room_info(id).await?;
        let facts = self
            .room_facts(id)
            .await?
            .into_iter()
            .map(|f| RoomFactRecord {
                id: f.id,
                fact: f.fact,
                created_by: f.by,
                created_ms: f.at_ms,
            })
            .collect();
        Ok(RoomDetail { room, facts })
    }

    /// Adds standing facts to a room; each is audited.
    #[tracing::instrument(name = "storage.add_facts", level = "debug", skip_all)]
    pub async fn add_facts(
        self,
        room: i64,
        facts: &[Fact],
        by: &Actor,
    ) -> Result<Vec<i64>, RoomError> {
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        // Write first: SQLite takes the write lock here, not at the count.
        sqlx::query("UPDATE rooms SET name = name WHERE id = $1")
            .bind(room)
            .execute(&mut *tx)
            .await?;
        let (n,): (i64,) = sqlx::query_as(
            "SELECT COUNT(*) FROM room_facts WHERE room_id = $1 AND removed_ms IS NULL",
        )
        .bind(room)
        .fetch_one(&mut *tx)
        .await?;
        let exists: Option<(i64,)> = sqlx::query_as("SELECT id FROM rooms WHERE id = $1")
            .bind(room)
            .fetch_optional(&mut *tx)
            .await?;
        if exists.is_none() {
            return Err(RoomError::NotFound(format!("room {room}")));
        }
        let count = n as usize + facts.len();
        if count > MAX_FACTS {
            return Err(RoomError::TooManyFacts { room, count });
        }
        let now = now_ms();
        let mut ids = Vec::new();
        for f in facts {
            let body = serde_json::to_string(f).map_err(corrupt)?;
            let (id,): (i64,) = sqlx::query_as(
                "INSERT INTO room_facts (room_id, fact, created_ms, created_by) VALUES ($1, $2, $3, $4) RETURNING id",
            )
            .bind(room)
            .bind(&body)
            .bind(now)
            .bind(by.to_string())
            .fetch_one(&mut *tx)
            .await?;
            audit(
                &mut *tx,
                by,
                "room.fact.add",
                &Subject::Room(room),
                &format!("fact {id}: {body}"),
            )
            .await?;
            ids.push(id);
        }
        tx.commit().await?;
        Ok(ids)
    }

    /// Removes a fact from a room (kept, marked removed by whom).
    #[tracing::instrument(name = "storage.remove_fact", level = "debug", skip_all)]
    pub async fn remove_fact(self, room: i64, fact: i64, by: &Actor) -> Result<(), RoomError> {
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        let done = sqlx::query(
            "UPDATE room_facts SET removed_ms = $1, removed_by = $2
             WHERE id = $3 AND room_id = $4 AND removed_ms IS NULL",
        )
        .bind(now_ms())
        .bind(by.to_string())
        .bind(fact)
        .bind(room)
        .execute(&mut *tx)
        .await?;
        if done.rows_affected() == 0 {
            return Err(RoomError::NotFound(format!(
                "fact {fact} in force in room {room}"
            )));
        }
        audit(
            &mut *tx,
            by,
            "room.fact.remove",
            &Subject::Room(room),
            &format!("fact {fact}"),
        )
        .await?;
        tx.commit().await?;
        Ok(())
    }

    /// What MARS keeps of room `id`.
    async fn holds(self, id: i64) -> Result<RoomHolds, RoomError> {
        let row: (i64, i64, i64, i64, i64, i64) = sqlx::query_as(
            "SELECT
                (SELECT COUNT(DISTINCT COALESCE(root_id, id)) FROM analyses WHERE room_id = $1),
                (SELECT COUNT(*) FROM photos WHERE removed_ms IS NULL AND hash IN
                    (SELECT photo_hash FROM analyses WHERE room_id = $1
                     UNION SELECT depth_hash FROM analyses WHERE room_id = $1)),
                (SELECT COUNT(*) FROM watches WHERE room_id = $1 AND removed_ms IS NULL),
                (SELECT COUNT(*) FROM robot_rooms WHERE room_id = $1),
                (SELECT COUNT(*) FROM alerts WHERE room_id = $1),
                (SELECT COUNT(*) FROM alerts WHERE room_id = $1 AND state <> $2)",
        )
        .bind(id)
        .bind(mars_wire::AlertState::Resolved.as_str())
        .fetch_one(self.pool())
        .await?;
        let n = |v: i64| u64::try_from(v).unwrap_or(0);
        Ok(RoomHolds {
            analyses: n(row.0),
            photos: n(row.1),
            watches: n(row.2),
            robots: n(row.3),
            alerts: n(row.4),
            open_alerts: n(row.5),
        })
    }

    /// Every room with its latest analysis, what is still unchecked there
    /// and what MARS keeps of it.
    #[tracing::instrument(name = "storage.rooms", level = "debug", skip_all)]
    pub async fn list(self) -> Result<Vec<RoomSummary>, RoomError> {
        let rows: Vec<RoomRow> =
            sqlx::query_as("SELECT id, name, created_ms, created_by FROM rooms ORDER BY name")
                .fetch_all(self.pool())
                .await?;
        let mut out = Vec::new();
        for r in rows {
            let room = info(r);
            let (facts,): (i64,) = sqlx::query_as(
                "SELECT COUNT(*) FROM room_facts WHERE room_id = $1 AND removed_ms IS NULL",
            )
            .bind(room.id)
            .fetch_one(self.pool())
            .await?;
            let latest: Option<(i64, i64, String)> = sqlx::query_as(
                "SELECT id, created_ms, report FROM analyses WHERE room_id = $1 ORDER BY id DESC LIMIT 1",
            )
            .bind(room.id)
            .fetch_optional(self.pool())
            .await?;
            let (latest_analysis, latest_ms, unchecked, unresolved) = match latest {
                Some((id, at, report)) => {
                    let report: mars_core::Report =
                        serde_json::from_str(&report).map_err(corrupt)?;
                    let cov = report.risks.map(|r| r.coverage).unwrap_or_default();
                    (
                        Some(id),
                        Some(at),
                        cov.with_status(mars_core::coverage::CoverageStatus::NotCheckable)
                            .map(|c| c.family.slug().to_owned())
                            .collect(),
                        cov.unresolved.len(),
                    )
                }
                None => (None, None, Vec::new(), 0),
            };
            let holds = self.holds(room.id).await?;
            out.push(RoomSummary {
                room,
                holds,
                facts: facts as usize,
                latest_analysis,
                latest_ms,
                unchecked,
                unresolved,
            });
        }
        Ok(out)
    }
}
