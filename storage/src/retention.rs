//! Records older than the retention settings, removed with what hangs on
//! them: resolved alerts with their timelines, notifications and
//! acknowledgement links; analyses, a whole chain of versions at once,
//! with their plans and those plans' commands. Each removal is one
//! transaction with one audit row naming the ids (never their content);
//! the audit log itself is never removed.

mod room;

pub use room::RoomErasure;

use crate::{Store, StoreError, audit};
use mars_wire::{Actor, AlertState, PlanStatus, Subject};

/// Ids bound in one statement at most.
const CHUNK: usize = 200;

/// `$first, $first+1, …` for `n` binds.
fn marks(first: usize, n: usize) -> String {
    (first..first + n)
        .map(|i| format!("${i}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Runs `sql`, whose `$1..` are `ids`; the rows it touched.
async fn run_with(
    tx: &mut sqlx::Transaction<'static, sqlx::Any>,
    sql: &str,
    ids: &[i64],
) -> Result<u64, StoreError> {
    let mut q = sqlx::query(sql);
    for id in ids {
        q = q.bind(*id);
    }
    Ok(q.execute(&mut **tx).await?.rows_affected())
}

fn ids_words(ids: &[i64]) -> String {
    ids.iter()
        .map(i64::to_string)
        .collect::<Vec<_>>()
        .join(", ")
}

/// Deletes the analyses `ids` (whole chains of versions) with their plans
/// and the plans' commands; watches and jobs forget them. How many plans
/// and commands went.
async fn delete_analyses(
    tx: &mut sqlx::Transaction<'static, sqlx::Any>,
    ids: &[i64],
) -> Result<(u64, u64), StoreError> {
    let (mut plans, mut commands) = (0u64, 0u64);
    // What hangs on them first, every chunk (a chain may span two), then
    // the analyses, once no version names another as its parent.
    for chunk in ids.chunks(CHUNK) {
        let within = marks(1, chunk.len());
        commands += run_with(
            tx,
            &format!(
                "DELETE FROM commands WHERE plan_id IN (SELECT id FROM plans WHERE analysis_id IN ({within}))"
            ),
            chunk,
        )
        .await?;
        plans += run_with(
            tx,
            &format!("DELETE FROM plans WHERE analysis_id IN ({within})"),
            chunk,
        )
        .await?;
        for sql in [
            format!(
                "UPDATE watches SET last_analysis_id = NULL WHERE last_analysis_id IN ({within})"
            ),
            format!("UPDATE analysis_jobs SET analysis_id = NULL WHERE analysis_id IN ({within})"),
            format!("UPDATE analyses SET parent_id = NULL WHERE id IN ({within})"),
        ] {
            run_with(tx, &sql, chunk).await?;
        }
    }
    for chunk in ids.chunks(CHUNK) {
        let sql = format!(
            "DELETE FROM analyses WHERE id IN ({})",
            marks(1, chunk.len())
        );
        run_with(tx, &sql, chunk).await?;
    }
    Ok((plans, commands))
}

/// A plan of the analyses `ids` that is queued for a robot or that a robot
/// works on, if any.
async fn working_plan(
    tx: &mut sqlx::Transaction<'static, sqlx::Any>,
    ids: &[i64],
) -> Result<Option<String>, StoreError> {
    for chunk in ids.chunks(CHUNK) {
        let sql = format!(
            "SELECT id FROM plans WHERE status IN ($1, $2) AND analysis_id IN ({})",
            marks(3, chunk.len())
        );
        let mut q = sqlx::query_scalar::<_, String>(&sql)
            .bind(PlanStatus::Queued.as_str())
            .bind(PlanStatus::InProgress.as_str());
        for i in chunk {
            q = q.bind(*i);
        }
        if let Some(plan) = q.fetch_optional(&mut **tx).await? {
            return Ok(Some(plan));
        }
    }
    Ok(None)
}

/// What [`erase_chains`] took along: plans, commands, photos erased, alert
/// links forgotten.
type ChainsErased = (u64, u64, u64, u64);

/// Erases the analyses `ids` (whole chains of versions) by hand at
/// `now_ms`: their plans and commands go, alerts forget them, and the bytes
/// of their photos and depth maps, and of the `frames` waiting with them,
/// go unless a kept analysis or job uses them (the rows stay, as under
/// retention).
async fn erase_chains(
    tx: &mut sqlx::Transaction<'static, sqlx::Any>,
    ids: &[i64],
    frames: &[String],
    now_ms: i64,
) -> Result<ChainsErased, StoreError> {
    let mut photos: Vec<String> = frames.to_vec();
    let mut alerts = 0;
    for chunk in ids.chunks(CHUNK) {
        let within = marks(1, chunk.len());
        let sql = format!(
            "SELECT photo_hash FROM analyses WHERE id IN ({within}) AND photo_hash IS NOT NULL
             UNION SELECT depth_hash FROM analyses WHERE id IN ({within}) AND depth_hash IS NOT NULL"
        );
        let mut q = sqlx::query_scalar::<_, String>(&sql);
        for i in chunk {
            q = q.bind(*i);
        }
        photos.extend(q.fetch_all(&mut **tx).await?);
        for column in [
            "first_analysis_id",
            "last_analysis_id",
            "resolved_analysis_id",
        ] {
            let sql = format!("UPDATE alerts SET {column} = NULL WHERE {column} IN ({within})");
            alerts += run_with(tx, &sql, chunk).await?;
        }
    }
    photos.sort();
    photos.dedup();
    let (plans, commands) = delete_analyses(tx, ids).await?;
    let mut erased = 0;
    for hash in &photos {
        erased += sqlx::query(
            "UPDATE photos SET bytes = $1, removed_ms = $2 WHERE hash = $3 AND removed_ms IS NULL
             AND NOT EXISTS (SELECT 1 FROM analyses WHERE photo_hash = $3 OR depth_hash = $3)
             AND NOT EXISTS (SELECT 1 FROM analysis_jobs WHERE photo_hash = $3)",
        )
        .bind(Vec::<u8>::new())
        .bind(now_ms)
        .bind(hash)
        .execute(&mut **tx)
        .await?
        .rows_affected();
    }
    Ok((plans, commands, erased, alerts))
}

/// Deletes the alerts `ids` with their events, notifications and links.
async fn delete_alerts(
    tx: &mut sqlx::Transaction<'static, sqlx::Any>,
    ids: &[i64],
) -> Result<(), StoreError> {
    for chunk in ids.chunks(CHUNK) {
        let within = marks(1, chunk.len());
        for sql in [
            format!("DELETE FROM ack_links WHERE alert_id IN ({within})"),
            format!("DELETE FROM notifications WHERE alert_id IN ({within})"),
            format!("DELETE FROM alert_events WHERE alert_id IN ({within})"),
            format!("DELETE FROM alerts WHERE id IN ({within})"),
        ] {
            run_with(tx, &sql, chunk).await?;
        }
    }
    Ok(())
}

/// What erasing an analysis did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Erased {
    /// Gone: every version (their ids), with what went along.
    Done(mars_wire::AnalysisErased),
    /// There is no such analysis.
    NoSuchAnalysis,
    /// Refused: a robot works on this plan of it.
    RobotWorking(String),
}

impl Store {
    /// Erases the analysis `id` by hand, as `actor`, at `now_ms`: every
    /// version of it, their plans and the plans' commands, and the bytes
    /// of its photos and depth maps that no other analysis uses (their rows
    /// stay, as under retention). Alerts that named it keep their words and
    /// forget the link. Refused while a robot works on one of its plans.
    /// Audited as `erase_analysis` with the ids and counts, never content.
    #[tracing::instrument(name = "storage.erase_analysis", level = "debug", skip_all, fields(analysis = id))]
    pub async fn erase_analysis(
        &self,
        id: i64,
        now_ms: i64,
        actor: &Actor,
    ) -> Result<Erased, StoreError> {
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        let ids: Vec<i64> = sqlx::query_scalar(
            "SELECT id FROM analyses WHERE COALESCE(root_id, id) =
                 (SELECT COALESCE(root_id, id) FROM analyses WHERE id = $1)
             ORDER BY id",
        )
        .bind(id)
        .fetch_all(&mut *tx)
        .await?;
        if ids.is_empty() {
            return Ok(Erased::NoSuchAnalysis);
        }
        if let Some(plan) = working_plan(&mut tx, &ids).await? {
            return Ok(Erased::RobotWorking(plan));
        }
        let (plans, commands, erased_photos, alerts) =
            erase_chains(&mut tx, &ids, &[], now_ms).await?;
        let done = mars_wire::AnalysisErased {
            analyses: ids.clone(),
            plans,
            commands,
            photos: erased_photos,
            alerts,
        };
        audit(
            &mut *tx,
            actor,
            "erase_analysis",
            &Subject::Analysis(id),
            &format!(
                "{} version(s) ({}), {plans} plan(s), {commands} command(s), {erased_photos} photo(s) erased, {alerts} alert link(s) forgotten",
                ids.len(),
                ids_words(&ids)
            ),
        )
        .await?;
        tx.commit().await?;
        Ok(Erased::Done(done))
    }

    /// Removes the alerts resolved before `before_ms` (ms since the epoch)
    /// with their events, notifications and links, audited as
    /// `alerts_removed` by `actor` saying `why`; their ids, oldest first.
    #[tracing::instrument(name = "storage.remove_alerts", level = "debug", skip_all)]
    pub async fn remove_alerts_resolved_before(
        &self,
        before_ms: i64,
        actor: &Actor,
        why: &str,
    ) -> Result<Vec<i64>, StoreError> {
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        let ids: Vec<i64> = sqlx::query_scalar(
            "SELECT id FROM alerts WHERE state = $1 AND resolved_ms < $2 ORDER BY id",
        )
        .bind(AlertState::Resolved.as_str())
        .bind(before_ms)
        .fetch_all(&mut *tx)
        .await?;
        if ids.is_empty() {
            return Ok(ids);
        }
        delete_alerts(&mut tx, &ids).await?;
        audit(
            &mut *tx,
            actor,
            "alerts_removed",
            &Subject::Other("alerts".into()),
            &format!("{} alert(s) {why}: {}", ids.len(), ids_words(&ids)),
        )
        .await?;
        tx.commit().await?;
        Ok(ids)
    }

    /// Removes the analyses whose newest version was made before
    /// `before_ms`, a chain of versions at once, with their plans and the
    /// plans' commands; a chain whose plan a robot is working on, or that
    /// an alert kept names as its evidence, stays (until the alert goes). Watches forget it as their
    /// last look. Audited as `analyses_removed` by `actor` saying `why`;
    /// the ids removed, oldest first.
    #[tracing::instrument(name = "storage.remove_analyses", level = "debug", skip_all)]
    pub async fn remove_analyses_before(
        &self,
        before_ms: i64,
        actor: &Actor,
        why: &str,
    ) -> Result<Vec<i64>, StoreError> {
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        let ids: Vec<i64> = sqlx::query_scalar(
            "SELECT a.id FROM analyses a
             WHERE COALESCE(a.root_id, a.id) IN (
                 SELECT COALESCE(root_id, id) FROM analyses
                 GROUP BY COALESCE(root_id, id) HAVING MAX(created_ms) < $1)
             AND NOT EXISTS (
                 SELECT 1 FROM plans p JOIN analyses b ON b.id = p.analysis_id
                 WHERE COALESCE(b.root_id, b.id) = COALESCE(a.root_id, a.id) AND p.status IN ($2, $3))
             AND NOT EXISTS (
                 SELECT 1 FROM alerts l JOIN analyses b
                   ON b.id = l.first_analysis_id OR b.id = l.last_analysis_id OR b.id = l.resolved_analysis_id
                 WHERE COALESCE(b.root_id, b.id) = COALESCE(a.root_id, a.id))
             ORDER BY a.id",
        )
        .bind(before_ms)
        .bind(PlanStatus::Queued.as_str())
        .bind(PlanStatus::InProgress.as_str())
        .fetch_all(&mut *tx)
        .await?;
        if ids.is_empty() {
            return Ok(ids);
        }
        let (plans, commands) = delete_analyses(&mut tx, &ids).await?;
        audit(
            &mut *tx,
            actor,
            "analyses_removed",
            &Subject::Other("analyses".into()),
            &format!(
                "{} analyses {why}, with {plans} plan(s) and {commands} command(s): {}",
                ids.len(),
                ids_words(&ids)
            ),
        )
        .await?;
        tx.commit().await?;
        Ok(ids)
    }
}
