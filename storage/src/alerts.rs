//! Alerts for the caregiver: every High risk, every failed or dead-lettered
//! command and every emergency stop. Stored, listed, marked read.

use super::{Store, StoreError, audit, now_ms};

pub use mars_wire::{AlertLevel, AlertRecord};

pub(crate) async fn insert(
    tx: &mut sqlx::Transaction<'_, sqlx::Any>,
    level: AlertLevel,
    subject: &str,
    message: &str,
) -> Result<(), StoreError> {
    sqlx::query(
        "INSERT INTO alerts (at_ms, level, subject, message, read) VALUES ($1, $2, $3, $4, 0)",
    )
    .bind(now_ms())
    .bind(level.as_str())
    .bind(subject)
    .bind(message)
    .execute(&mut **tx)
    .await?;
    Ok(())
}

impl Store {
    /// Alerts, newest first; only unread ones when `unread_only`.
    #[tracing::instrument(name = "storage.alert_list", level = "debug", skip_all)]
    pub async fn alert_list(&self, unread_only: bool) -> Result<Vec<AlertRecord>, StoreError> {
        let rows: Vec<(i64, i64, String, String, String, i64)> = sqlx::query_as(&format!(
            "SELECT id, at_ms, level, subject, message, read FROM alerts {} ORDER BY id DESC LIMIT 500",
            if unread_only { "WHERE read = 0" } else { "" }
        ))
        .fetch_all(self.pool())
        .await?;
        rows.into_iter()
            .map(|(id, at_ms, level, subject, message, read)| {
                Ok(AlertRecord {
                    id,
                    at_ms,
                    level: super::stored("alert level", &level, AlertLevel::from_name)?,
                    subject,
                    message,
                    read: read != 0,
                })
            })
            .collect()
    }

    /// Marks an alert read; false when there is no such alert.
    #[tracing::instrument(name = "storage.mark_alert_read", level = "debug", skip_all, fields(id = %id, actor))]
    pub async fn mark_alert_read(&self, id: i64, actor: &str) -> Result<bool, StoreError> {
        let _turn = self.write_turn().await;
        let mut tx = self.pool().begin().await?;
        let done = sqlx::query("UPDATE alerts SET read = 1 WHERE id = $1")
            .bind(id)
            .execute(&mut *tx)
            .await?;
        if done.rows_affected() == 0 {
            return Ok(false);
        }
        audit(&mut *tx, actor, "read_alert", &format!("alert:{id}"), "").await?;
        tx.commit().await?;
        Ok(true)
    }
}
