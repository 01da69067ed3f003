//! What an export of a home walks through: the ids of every analysis and
//! alert, and every photo with whether its bytes are still kept. The
//! records themselves are read with the aggregates' own calls.

use crate::{Store, StoreError};

/// A stored photo, as an export lists it.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct PhotoEntry {
    /// SHA-256 of its bytes, hex.
    pub hash: String,
    /// Its MIME type.
    pub content_type: String,
    /// Its size, bytes.
    pub bytes: i64,
    /// When its bytes were removed (retention or erasure), ms since the epoch.
    pub removed_ms: Option<i64>,
}

impl Store {
    /// Every analysis's id, oldest first.
    pub async fn analysis_ids(&self) -> Result<Vec<i64>, StoreError> {
        Ok(sqlx::query_scalar("SELECT id FROM analyses ORDER BY id")
            .fetch_all(self.pool())
            .await?)
    }

    /// Every alert's id, oldest first.
    pub async fn alert_ids(&self) -> Result<Vec<i64>, StoreError> {
        Ok(sqlx::query_scalar("SELECT id FROM alerts ORDER BY id")
            .fetch_all(self.pool())
            .await?)
    }

    /// Every photo stored, oldest first.
    pub async fn photo_entries(&self) -> Result<Vec<PhotoEntry>, StoreError> {
        let rows: Vec<(String, String, i64, Option<i64>)> = sqlx::query_as(
            "SELECT hash, content_type, size_bytes, removed_ms FROM photos ORDER BY created_ms, hash",
        )
        .fetch_all(self.pool())
        .await?;
        Ok(rows
            .into_iter()
            .map(|(hash, content_type, bytes, removed_ms)| PhotoEntry {
                hash,
                content_type,
                bytes,
                removed_ms,
            })
            .collect())
    }
}
