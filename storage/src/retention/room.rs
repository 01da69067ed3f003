//! Erasing a room by hand: the room and everything MARS keeps of it, in
//! one transaction, audited by number. It waits while an alert about the
//! room is not resolved (someone may still need to act) and while a robot
//! works on a plan made there.

use super::{delete_alerts, erase_chains, ids_words, working_plan};
use crate::{Store, StoreError, audit};
use mars_wire::{Actor, AlertState, RoomErased, Subject};

/// What erasing a room did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RoomErasure {
    /// Gone, with what went along.
    Done(RoomErased),
    /// There is no such room.
    NoSuchRoom,
    /// Refused: this alert about the room is not resolved.
    AlertOpen(i64),
    /// Refused: a robot works on this plan made in the room.
    RobotWorking(String),
}

impl Store {
    /// Erases the room `id` by hand, as `actor`, at `now_ms`: its analyses
    /// (every version) with their plans and commands, its alerts with their
    /// timelines, notifications and links, its watches with the frames they
    /// waited on, its standing facts and which robots may file into it, and
    /// the bytes of its photos that nothing kept uses. Alerts of other
    /// rooms that named one of its analyses keep their words and forget the
    /// link. Audited as `erase_room` with ids and counts, never content.
    #[tracing::instrument(name = "storage.erase_room", level = "debug", skip_all, fields(room = id))]
    pub async fn erase_room(
        &self,
        id: i64,
        now_ms: i64,
        actor: &Actor,
    ) -> Result<RoomErasure, StoreError> {
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        let known: Option<i64> = sqlx::query_scalar("SELECT id FROM rooms WHERE id = $1")
            .bind(id)
            .fetch_optional(&mut *tx)
            .await?;
        if known.is_none() {
            return Ok(RoomErasure::NoSuchRoom);
        }
        let open: Option<i64> = sqlx::query_scalar(
            "SELECT id FROM alerts WHERE room_id = $1 AND state <> $2 ORDER BY id LIMIT 1",
        )
        .bind(id)
        .bind(AlertState::Resolved.as_str())
        .fetch_optional(&mut *tx)
        .await?;
        if let Some(alert) = open {
            return Ok(RoomErasure::AlertOpen(alert));
        }
        let analyses: Vec<i64> = sqlx::query_scalar(
            "SELECT id FROM analyses WHERE COALESCE(root_id, id) IN
                 (SELECT COALESCE(root_id, id) FROM analyses WHERE room_id = $1)
             ORDER BY id",
        )
        .bind(id)
        .fetch_all(&mut *tx)
        .await?;
        if let Some(plan) = working_plan(&mut tx, &analyses).await? {
            return Ok(RoomErasure::RobotWorking(plan));
        }
        let alerts: Vec<i64> =
            sqlx::query_scalar("SELECT id FROM alerts WHERE room_id = $1 ORDER BY id")
                .bind(id)
                .fetch_all(&mut *tx)
                .await?;
        delete_alerts(&mut tx, &alerts).await?;
        let frames: Vec<String> = sqlx::query_scalar(
            "SELECT DISTINCT photo_hash FROM analysis_jobs
             WHERE watch_id IN (SELECT id FROM watches WHERE room_id = $1)",
        )
        .bind(id)
        .fetch_all(&mut *tx)
        .await?;
        sqlx::query(
            "DELETE FROM analysis_jobs WHERE watch_id IN (SELECT id FROM watches WHERE room_id = $1)",
        )
        .bind(id)
        .execute(&mut *tx)
        .await?;
        let (plans, commands, photos, alert_links) =
            erase_chains(&mut tx, &analyses, &frames, now_ms).await?;
        let mut gone = [0u64; 3];
        for (n, sql) in gone.iter_mut().zip([
            "DELETE FROM watches WHERE room_id = $1",
            "DELETE FROM robot_rooms WHERE room_id = $1",
            "DELETE FROM room_facts WHERE room_id = $1",
        ]) {
            *n = sqlx::query(sql)
                .bind(id)
                .execute(&mut *tx)
                .await?
                .rows_affected();
        }
        let [watches, robots, facts] = gone;
        sqlx::query("DELETE FROM rooms WHERE id = $1")
            .bind(id)
            .execute(&mut *tx)
            .await?;
        audit(
            &mut *tx,
            actor,
            "erase_room",
            &Subject::Room(id),
            &format!(
                "{} analysis version(s) ({}), {plans} plan(s), {commands} command(s), {photos} photo(s) erased, {} alert(s) ({}), {watches} watch(es), {facts} fact(s), {robots} robot assignment(s), {alert_links} alert link(s) forgotten",
                analyses.len(),
                ids_words(&analyses),
                alerts.len(),
                ids_words(&alerts),
            ),
        )
        .await?;
        tx.commit().await?;
        Ok(RoomErasure::Done(RoomErased {
            room: id,
            analyses,
            plans,
            commands,
            photos,
            facts,
            watches,
            robots,
            alerts: alerts.len() as u64,
            alert_links,
        }))
    }
}
