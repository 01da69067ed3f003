//! Records older than the retention settings, removed with what hangs on
//! them: resolved alerts with their timelines, notifications and
//! acknowledgement links; analyses, a whole chain of versions at once,
//! with their plans and those plans' commands. Each removal is one
//! transaction with one audit row naming the ids (never their content);
//! the audit log itself is never removed.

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

fn ids_words(ids: &[i64]) -> String {
    ids.iter()
        .map(i64::to_string)
        .collect::<Vec<_>>()
        .join(", ")
}

impl Store {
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
        for chunk in ids.chunks(CHUNK) {
            let within = marks(1, chunk.len());
            for sql in [
                format!("DELETE FROM ack_links WHERE alert_id IN ({within})"),
                format!("DELETE FROM notifications WHERE alert_id IN ({within})"),
                format!("DELETE FROM alert_events WHERE alert_id IN ({within})"),
                format!("DELETE FROM alerts WHERE id IN ({within})"),
            ] {
                let mut q = sqlx::query(&sql);
                for id in chunk {
                    q = q.bind(*id);
                }
                q.execute(&mut *tx).await?;
            }
        }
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
        let (mut plans, mut commands) = (0u64, 0u64);
        // What hangs on them first, every chunk (a chain may span two), then
        // the analyses, once no version names another as its parent.
        let hanging = |within: &str| {
            [
                format!(
                    "DELETE FROM commands WHERE plan_id IN (SELECT id FROM plans WHERE analysis_id IN ({within}))"
                ),
                format!("DELETE FROM plans WHERE analysis_id IN ({within})"),
                format!(
                    "UPDATE watches SET last_analysis_id = NULL WHERE last_analysis_id IN ({within})"
                ),
                format!(
                    "UPDATE analysis_jobs SET analysis_id = NULL WHERE analysis_id IN ({within})"
                ),
                format!("UPDATE analyses SET parent_id = NULL WHERE id IN ({within})"),
            ]
        };
        for chunk in ids.chunks(CHUNK) {
            for (i, sql) in hanging(&marks(1, chunk.len())).iter().enumerate() {
                let mut q = sqlx::query(sql);
                for id in chunk {
                    q = q.bind(*id);
                }
                let n = q.execute(&mut *tx).await?.rows_affected();
                match i {
                    0 => commands += n,
                    1 => plans += n,
                    _ => {}
                }
            }
        }
        for chunk in ids.chunks(CHUNK) {
            let sql = format!(
                "DELETE FROM analyses WHERE id IN ({})",
                marks(1, chunk.len())
            );
            let mut q = sqlx::query(&sql);
            for id in chunk {
                q = q.bind(*id);
            }
            q.execute(&mut *tx).await?;
        }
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
