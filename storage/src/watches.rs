//! Watches as rows: what looks at a room and how often, its secret sealed
//! by the watching service, and what its looks saw (counters, the last
//! analysed frame's signature, the person it follows). When to look and
//! what a frame means is the watching service's; a look is claimed by one
//! instance at a time (its next run moved ahead in one statement), so
//! several instances on one database never look twice.

use super::{StoreError, audit, now_ms};
use mars_wire::{Actor, Subject};
use mars_wire::{CameraPose, WatchKind, WatchView};

aggregate! {
    /// The store's watches of rooms and what they saw.
    Watches, watches
}

/// A watch to add, checked by the watching service.
#[derive(Debug, Clone, PartialEq)]
pub struct NewWatchRow {
    /// The room.
    pub room_id: i64,
    /// Camera or robot.
    pub kind: WatchKind,
    /// The camera's snapshot URL.
    pub url: Option<String>,
    /// The camera's user name.
    pub username: Option<String>,
    /// The camera's password or token, sealed (never the secret itself).
    pub sealed_secret: Option<Vec<u8>>,
    /// The robot.
    pub robot_id: Option<i64>,
    /// The robot's viewpoint.
    pub viewpoint: Option<CameraPose>,
    /// Between looks, seconds.
    pub every_s: u32,
    /// Between looks at night, seconds.
    pub night_every_s: Option<u32>,
    /// The night, local time (`22:00-07:00`).
    pub night_hours: Option<String>,
}

/// What the watching service keeps between looks, beside the view.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct WatchMemory {
    /// The camera's password or token, sealed.
    pub sealed_secret: Option<Vec<u8>>,
    /// The last analysed frame's signature.
    pub signature: Option<Vec<u8>>,
    /// The last frame's content hash.
    pub frame_hash: Option<String>,
    /// The person followed, as the watching service wrote it (JSON).
    pub track: Option<String>,
    /// The `observe` command out for it, if any.
    pub command_id: Option<i64>,
}

/// What one look saw.
#[derive(Debug, Clone, PartialEq)]
pub enum Seen {
    /// The frame did not change since the last one.
    Unchanged {
        /// Its content hash.
        frame_hash: String,
    },
    /// The frame was analysed (its signature was kept when it was queued).
    Analysed {
        /// The analysis.
        analysis_id: i64,
    },
}

/// A look to record.
#[derive(Debug, Clone, PartialEq)]
pub struct Look {
    /// When, ms since the epoch.
    pub at_ms: i64,
    /// The next look, ms since the epoch (kept when `None`).
    pub next_run_ms: Option<i64>,
    /// What it saw, in words.
    pub result: String,
    /// Unchanged or analysed.
    pub seen: Seen,
    /// The person followed after it (JSON), if any.
    pub track: Option<String>,
    /// The person in words, if followed.
    pub person: Option<String>,
    /// Older frames this one replaced before they were analysed.
    pub superseded: u64,
}

#[derive(sqlx::FromRow)]
struct Row {
    id: i64,
    room_id: i64,
    kind: String,
    url: Option<String>,
    username: Option<String>,
    has_secret: i64,
    robot_id: Option<i64>,
    viewpoint: Option<String>,
    every_s: i64,
    night_every_s: Option<i64>,
    night_hours: Option<String>,
    created_by: String,
    created_ms: i64,
    last_run_ms: Option<i64>,
    next_run_ms: i64,
    last_result: String,
    failures: i64,
    frames: i64,
    unchanged: i64,
    analysed: i64,
    superseded: i64,
    last_analysis_id: Option<i64>,
    person: Option<String>,
}

const COLUMNS: &str = "id, room_id, kind, url, username,
    CASE WHEN secret IS NULL THEN 0 ELSE 1 END AS has_secret, robot_id, viewpoint, every_s,
    night_every_s, night_hours, created_by, created_ms, last_run_ms, next_run_ms, last_result,
    failures, frames, unchanged, analysed, superseded, last_analysis_id, person";

fn corrupt(reason: impl ToString) -> StoreError {
    StoreError::Corrupt {
        what: "watch",
        reason: reason.to_string(),
    }
}

fn count(v: i64) -> u64 {
    u64::try_from(v).unwrap_or(0)
}

impl TryFrom<Row> for WatchView {
    type Error = StoreError;
    fn try_from(r: Row) -> Result<Self, StoreError> {
        let secs = |v: i64| u32::try_from(v).map_err(|_| corrupt(format!("interval {v}")));
        Ok(WatchView {
            id: r.id,
            room_id: r.room_id,
            kind: WatchKind::from_name(&r.kind)
                .ok_or_else(|| corrupt(format!("kind {:?}", r.kind)))?,
            url: r.url,
            username: r.username,
            has_secret: r.has_secret != 0,
            robot_id: r.robot_id,
            viewpoint: r
                .viewpoint
                .map(|v| serde_json::from_str(&v).map_err(corrupt))
                .transpose()?,
            every_s: secs(r.every_s)?,
            night_every_s: r.night_every_s.map(secs).transpose()?,
            night_hours: r.night_hours,
            created_by: r.created_by,
            created_ms: r.created_ms,
            last_run_ms: r.last_run_ms,
            next_run_ms: r.next_run_ms,
            last_result: r.last_result,
            failures: u32::try_from(r.failures).unwrap_or(u32::MAX),
            frames: count(r.frames),
            unchanged: count(r.unchanged),
            analysed: count(r.analysed),
            superseded: count(r.superseded),
            last_analysis_id: r.last_analysis_id,
            person: r.person,
        })
    }
}

impl Watches<'_> {
    /// Adds a watch, due at once; audited (a robot watch's route is
    /// approved by its maker), never with its secret.
    #[tracing::instrument(name = "storage.add_watch", level = "debug", skip_all)]
    pub async fn add_watch(self, w: &NewWatchRow, by: &Actor) -> Result<WatchView, StoreError> {
        let now = now_ms();
        let viewpoint = w
            .viewpoint
            .map(|v| serde_json::to_string(&v).map_err(corrupt))
            .transpose()?;
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        let (id,): (i64,) = sqlx::query_as(
            "INSERT INTO watches (room_id, kind, url, username, secret, robot_id, viewpoint,
                 every_s, night_every_s, night_hours, created_by, created_ms, next_run_ms)
             VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $12) RETURNING id",
        )
        .bind(w.room_id)
        .bind(w.kind.as_str())
        .bind(&w.url)
        .bind(&w.username)
        .bind(&w.sealed_secret)
        .bind(w.robot_id)
        .bind(viewpoint)
        .bind(i64::from(w.every_s))
        .bind(w.night_every_s.map(i64::from))
        .bind(&w.night_hours)
        .bind(by.to_string())
        .bind(now)
        .fetch_one(&mut *tx)
        .await?;
        let what = match (w.kind, &w.url, w.robot_id) {
            (WatchKind::Camera, Some(url), _) => format!("camera {url}"),
            (WatchKind::Robot, _, Some(robot)) => {
                format!("robot:{robot} (its route to the viewpoint approved)")
            }
            _ => w.kind.to_string(),
        };
        audit(
            &mut *tx,
            by,
            "watch.add",
            &Subject::Watch(id),
            &format!("room:{} by {what} every {} s", w.room_id, w.every_s),
        )
        .await?;
        tx.commit().await?;
        self.watch(id)
            .await?
            .ok_or_else(|| corrupt(format!("watch {id} vanished")))
    }

    /// Ends a watch; audited. False when there was none.
    #[tracing::instrument(name = "storage.remove_watch", level = "debug", skip_all)]
    pub async fn remove_watch(self, id: i64, by: &Actor) -> Result<bool, StoreError> {
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        let done =
            sqlx::query("UPDATE watches SET removed_ms = $1 WHERE id = $2 AND removed_ms IS NULL")
                .bind(now_ms())
                .bind(id)
                .execute(&mut *tx)
                .await?
                .rows_affected()
                == 1;
        if done {
            audit(&mut *tx, by, "watch.remove", &Subject::Watch(id), "").await?;
        }
        tx.commit().await?;
        Ok(done)
    }

    /// The watches in force, of one room or all, oldest first.
    #[tracing::instrument(name = "storage.watches", level = "debug", skip_all)]
    pub async fn list(self, room: Option<i64>) -> Result<Vec<WatchView>, StoreError> {
        let rows: Vec<Row> = sqlx::query_as(&format!(
            "SELECT {COLUMNS} FROM watches WHERE removed_ms IS NULL AND ($1 IS NULL OR room_id = $1) ORDER BY id"
        ))
        .bind(room)
        .fetch_all(self.pool())
        .await?;
        rows.into_iter().map(WatchView::try_from).collect()
    }

    /// A watch in force.
    pub async fn watch(self, id: i64) -> Result<Option<WatchView>, StoreError> {
        let row: Option<Row> = sqlx::query_as(&format!(
            "SELECT {COLUMNS} FROM watches WHERE id = $1 AND removed_ms IS NULL"
        ))
        .bind(id)
        .fetch_optional(self.pool())
        .await?;
        row.map(WatchView::try_from).transpose()
    }

    /// What the watching service kept of a watch.
    pub async fn watch_memory(self, id: i64) -> Result<WatchMemory, StoreError> {
        type MemoryRow = (
            Option<Vec<u8>>,
            Option<Vec<u8>>,
            Option<String>,
            Option<String>,
            Option<i64>,
        );
        let row: Option<MemoryRow> = sqlx::query_as(
            "SELECT secret, signature, frame_hash, track, command_id FROM watches WHERE id = $1",
        )
        .bind(id)
        .fetch_optional(self.pool())
        .await?;
        Ok(row
            .map(
                |(sealed_secret, signature, frame_hash, track, command_id)| WatchMemory {
                    sealed_secret,
                    signature,
                    frame_hash,
                    track,
                    command_id,
                },
            )
            .unwrap_or_default())
    }

    /// The watches due at `now_ms`, soonest first, at most `limit`: each
    /// with the next run it was due at, to claim it by.
    pub async fn due_watches(self, now_ms: i64, limit: i64) -> Result<Vec<(i64, i64)>, StoreError> {
        Ok(sqlx::query_as(
            "SELECT id, next_run_ms FROM watches WHERE removed_ms IS NULL AND next_run_ms <= $1
             ORDER BY next_run_ms LIMIT $2",
        )
        .bind(now_ms)
        .bind(limit)
        .fetch_all(self.pool())
        .await?)
    }

    /// Claims a due look: moves its next run to `until_ms` if it is still
    /// `due_ms` (no other instance took it). A look that dies is due again
    /// at `until_ms`.
    pub async fn claim_watch(
        self,
        id: i64,
        due_ms: i64,
        until_ms: i64,
    ) -> Result<bool, StoreError> {
        let _turn = self.write_turn().await;
        Ok(sqlx::query(
            "UPDATE watches SET next_run_ms = $1 WHERE id = $2 AND next_run_ms = $3 AND removed_ms IS NULL",
        )
        .bind(until_ms)
        .bind(id)
        .bind(due_ms)
        .execute(self.pool())
        .await?
        .rows_affected()
            == 1)
    }

    /// Makes a watch due now (a caregiver's "look now", or a plan done
    /// whose result must be seen); audited. False when there is no such
    /// watch.
    pub async fn look_now(self, id: i64, by: &Actor, why: &str) -> Result<bool, StoreError> {
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        let done =
            sqlx::query("UPDATE watches SET next_run_ms = $1 WHERE id = $2 AND removed_ms IS NULL")
                .bind(now_ms())
                .bind(id)
                .execute(&mut *tx)
                .await?
                .rows_affected()
                == 1;
        if done {
            audit(&mut *tx, by, "watch.look", &Subject::Watch(id), why).await?;
        }
        tx.commit().await?;
        Ok(done)
    }

    /// Records a look that saw a frame: the failures end. An unchanged
    /// frame counts as a frame here; an analysed one was counted when it
    /// was queued.
    #[tracing::instrument(name = "storage.record_look", level = "debug", skip_all)]
    pub async fn record_look(self, id: i64, l: &Look) -> Result<(), StoreError> {
        let (unchanged, analysis, hash) = match &l.seen {
            Seen::Unchanged { frame_hash } => (1i64, None, Some(frame_hash)),
            Seen::Analysed { analysis_id } => (0, Some(*analysis_id), None),
        };
        let _turn = self.write_turn().await;
        sqlx::query(
            "UPDATE watches SET
                 last_run_ms = CASE WHEN $4 = 1 THEN $1 ELSE last_run_ms END,
                 next_run_ms = COALESCE($2, next_run_ms), last_result = $3, failures = 0,
                 frames = frames + $4, unchanged = unchanged + $4, analysed = analysed + 1 - $4,
                 last_analysis_id = COALESCE($5, last_analysis_id),
                 frame_hash = COALESCE($6, frame_hash), track = $7, person = $8,
                 superseded = superseded + $9,
                 command_id = CASE WHEN $4 = 1 THEN NULL ELSE command_id END
             WHERE id = $10",
        )
        .bind(l.at_ms)
        .bind(l.next_run_ms)
        .bind(&l.result)
        .bind(unchanged)
        .bind(analysis)
        .bind(hash)
        .bind(&l.track)
        .bind(&l.person)
        .bind(i64::try_from(l.superseded).unwrap_or(i64::MAX))
        .bind(id)
        .execute(self.pool())
        .await?;
        Ok(())
    }

    /// Records a look that failed; how many have failed in a row now.
    pub async fn record_watch_failure(
        self,
        id: i64,
        at_ms: i64,
        next_run_ms: i64,
        reason: &str,
    ) -> Result<u32, StoreError> {
        let _turn = self.write_turn().await;
        let row: Option<(i64,)> = sqlx::query_as(
            "UPDATE watches SET last_run_ms = $1, next_run_ms = $2, last_result = $3,
                 failures = failures + 1, command_id = NULL
             WHERE id = $4 RETURNING failures",
        )
        .bind(at_ms)
        .bind(next_run_ms)
        .bind(reason)
        .bind(id)
        .fetch_optional(self.pool())
        .await?;
        Ok(row.map_or(0, |(n,)| u32::try_from(n).unwrap_or(u32::MAX)))
    }

    /// Notes the `observe` command sent for a look, and the next run.
    pub async fn watch_sent(
        self,
        id: i64,
        command_id: i64,
        at_ms: i64,
        next_run_ms: i64,
        result: &str,
    ) -> Result<(), StoreError> {
        let _turn = self.write_turn().await;
        sqlx::query(
            "UPDATE watches SET command_id = $1, last_run_ms = $2, next_run_ms = $3, last_result = $4 WHERE id = $5",
        )
        .bind(command_id)
        .bind(at_ms)
        .bind(next_run_ms)
        .bind(result)
        .bind(id)
        .execute(self.pool())
        .await?;
        Ok(())
    }

    /// Sets what a watch says of the person on the open alert of `key`
    /// and counts the frame as a sighting. The alert's id, if one is open.
    pub async fn note_watched(self, key: &str, words: &str) -> Result<Option<i64>, StoreError> {
        let _turn = self.write_turn().await;
        let row: Option<(i64,)> = sqlx::query_as(
            "UPDATE alerts SET watched = $1, last_seen_ms = $2, times_seen = times_seen + 1
             WHERE dedupe_key = $3 AND state <> 'resolved' RETURNING id",
        )
        .bind(words)
        .bind(now_ms())
        .bind(key)
        .fetch_optional(self.pool())
        .await?;
        Ok(row.map(|(id,)| id))
    }
}

/// Whether a robot can take a watch's command now.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RobotReady {
    /// Its name.
    pub name: String,
    /// Under an emergency stop since, ms since the epoch.
    pub stopped_ms: Option<i64>,
    /// Taken out of service since, ms since the epoch.
    pub out_of_service_ms: Option<i64>,
}

impl Watches<'_> {
    /// A robot's name and whether it takes commands; `None` when there is
    /// no such robot.
    pub async fn robot_ready(self, robot: i64) -> Result<Option<RobotReady>, StoreError> {
        let row: Option<(String, Option<i64>, Option<i64>)> =
            sqlx::query_as("SELECT name, stopped_ms, out_of_service_ms FROM robots WHERE id = $1")
                .bind(robot)
                .fetch_optional(self.pool())
                .await?;
        Ok(row.map(|(name, stopped_ms, out_of_service_ms)| RobotReady {
            name,
            stopped_ms,
            out_of_service_ms,
        }))
    }

    /// A command's status name and result, if it exists.
    pub async fn command_state(
        self,
        id: i64,
    ) -> Result<Option<(String, Option<String>)>, StoreError> {
        Ok(
            sqlx::query_as("SELECT status, result FROM commands WHERE id = $1")
                .bind(id)
                .fetch_optional(self.pool())
                .await?,
        )
    }

    /// A command as it was queued.
    pub async fn command_payload(
        self,
        id: i64,
    ) -> Result<Option<mars_core::command::Command>, StoreError> {
        let row: Option<(String,)> = sqlx::query_as("SELECT payload FROM commands WHERE id = $1")
            .bind(id)
            .fetch_optional(self.pool())
            .await?;
        row.map(|(p,)| serde_json::from_str(&p).map_err(corrupt))
            .transpose()
    }

    /// The id of the one command of a plan queued by a watch.
    pub async fn first_command_of(self, plan_id: &str) -> Result<Option<i64>, StoreError> {
        let row: Option<(i64,)> =
            sqlx::query_as("SELECT id FROM commands WHERE plan_id = $1 ORDER BY seq LIMIT 1")
                .bind(plan_id)
                .fetch_optional(self.pool())
                .await?;
        Ok(row.map(|(id,)| id))
    }
}
