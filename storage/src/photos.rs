//! Photos stored by content hash (SHA-256 of the bytes) in the database, so
//! every server instance sharing it sees them. The same photo uploaded
//! twice is stored once. Only whole, decodable JPEG, PNG and WebP files
//! within the limits of `perception::image_input` get here.

use super::{StoreError, audit, now_ms};
use mars_wire::{Actor, Subject};
use sha2::{Digest, Sha256};

pub use mars_wire::PhotoInfo;

aggregate! {
    /// The store's photos and depth maps, stored once by content.
    Photos, photos
}

/// The content hash of some bytes.
pub fn content_hash(bytes: &[u8]) -> String {
    hex::encode(Sha256::digest(bytes))
}

impl Photos<'_> {
    /// Stores a checked photo; returns its info (the existing one when the same bytes were stored before).
    #[tracing::instrument(name = "storage.put_photo", level = "debug", skip_all)]
    pub async fn put_photo(
        self,
        bytes: &[u8],
        content_type: &str,
        width_px: u32,
        height_px: u32,
    ) -> Result<PhotoInfo, StoreError> {
        let hash = content_hash(bytes);
        sqlx::query(
            // The same bytes again bring back a photo retention removed.
            "INSERT INTO photos (hash, content_type, width_px, height_px, size_bytes, bytes, created_ms)
             VALUES ($1, $2, $3, $4, $5, $6, $7)
             ON CONFLICT (hash) DO UPDATE SET bytes = excluded.bytes, created_ms = excluded.created_ms, removed_ms = NULL
             WHERE photos.removed_ms IS NOT NULL",
        )
        .bind(&hash)
        .bind(content_type)
        .bind(i64::from(width_px))
        .bind(i64::from(height_px))
        .bind(bytes.len() as i64)
        .bind(bytes.to_vec())
        .bind(now_ms())
        .execute(self.pool())
        .await?;
        Ok(PhotoInfo {
            hash,
            content_type: content_type.into(),
            width_px,
            height_px,
            size_bytes: bytes.len() as u64,
            note: None,
        })
    }

    /// A stored photo's info, if the hash is known.
    #[tracing::instrument(name = "storage.photo_info", level = "debug", skip_all, fields(photo = hash))]
    pub async fn photo_info(self, hash: &str) -> Result<Option<PhotoInfo>, StoreError> {
        let row: Option<(String, i64, i64, i64)> = sqlx::query_as(
            "SELECT content_type, width_px, height_px, size_bytes FROM photos WHERE hash = $1 AND removed_ms IS NULL",
        )
        .bind(hash)
        .fetch_optional(self.pool())
        .await?;
        Ok(row.map(|(content_type, w, h, n)| PhotoInfo {
            hash: hash.into(),
            content_type,
            width_px: w as u32,
            height_px: h as u32,
            size_bytes: n as u64,
            note: None,
        }))
    }

    /// `len` bytes of a stored photo from byte `offset` on (fewer at its
    /// end), so a download holds one piece at a time; `None` when the hash
    /// is not known.
    #[tracing::instrument(name = "storage.photo_piece", level = "trace", skip_all, fields(photo = hash))]
    pub async fn photo_piece(
        self,
        hash: &str,
        offset: u32,
        len: u32,
    ) -> Result<Option<Vec<u8>>, StoreError> {
        // SQL counts from 1; both engines take a blob's substr.
        let row: Option<(Vec<u8>,)> = sqlx::query_as(
            "SELECT substr(bytes, CAST($2 AS INTEGER), CAST($3 AS INTEGER)) FROM photos WHERE hash = $1 AND removed_ms IS NULL",
        )
        .bind(hash)
        .bind(i64::from(offset) + 1)
        .bind(i64::from(len))
        .fetch_optional(self.pool())
        .await?;
        Ok(row.map(|(b,)| b))
    }

    /// A stored photo's bytes and type.
    #[tracing::instrument(name = "storage.photo_bytes", level = "debug", skip_all, fields(photo = hash))]
    pub async fn photo_bytes(self, hash: &str) -> Result<Option<(String, Vec<u8>)>, StoreError> {
        Ok(sqlx::query_as(
            "SELECT content_type, bytes FROM photos WHERE hash = $1 AND removed_ms IS NULL",
        )
        .bind(hash)
        .fetch_optional(self.pool())
        .await?)
    }

    /// When retention removed the photo `hash`, if it did.
    #[tracing::instrument(name = "storage.photo_removed", level = "debug", skip_all, fields(photo = hash))]
    pub async fn removed_ms(self, hash: &str) -> Result<Option<i64>, StoreError> {
        let row: Option<(Option<i64>,)> =
            sqlx::query_as("SELECT removed_ms FROM photos WHERE hash = $1")
                .bind(hash)
                .fetch_optional(self.pool())
                .await?;
        Ok(row.and_then(|(at,)| at))
    }

    /// Removes the bytes of every photo and depth map stored before
    /// `before_ms`, at `now_ms`, keeping their rows, and audits what went
    /// (how many, their hashes, never their content) as `actor` under
    /// `why`. Returns the hashes removed, oldest first.
    #[tracing::instrument(name = "storage.remove_photos_before", level = "debug", skip_all)]
    pub async fn remove_photos_before(
        self,
        before_ms: i64,
        now_ms: i64,
        actor: &Actor,
        why: &str,
    ) -> Result<Vec<String>, StoreError> {
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        let mut gone: Vec<(i64, String)> = sqlx::query_as(
            "UPDATE photos SET bytes = $1, removed_ms = $2 WHERE removed_ms IS NULL AND created_ms < $3
             RETURNING created_ms, hash",
        )
        .bind(Vec::<u8>::new())
        .bind(now_ms)
        .bind(before_ms)
        .fetch_all(&mut *tx)
        .await?;
        if gone.is_empty() {
            return Ok(Vec::new());
        }
        gone.sort();
        let gone: Vec<String> = gone.into_iter().map(|(_, h)| h).collect();
        audit(
            &mut *tx,
            actor,
            "photos_removed",
            &Subject::Other("photos".into()),
            &format!("{} photo(s) {why}: {}", gone.len(), gone.join(", ")),
        )
        .await?;
        tx.commit().await?;
        Ok(gone)
    }

    /// Erases the photo or depth map `hash` by hand, as `actor`, at
    /// `now_ms`: its bytes go and its row stays, as under retention, with
    /// one audit row naming the hash and how many analyses used it (never
    /// its content). The number of those analyses, which keep their scene,
    /// risks and plan; `None` when no stored photo has the hash or it was
    /// removed already.
    #[tracing::instrument(name = "storage.erase_photo", level = "debug", skip_all, fields(photo = hash))]
    pub async fn erase_photo(
        self,
        hash: &str,
        now_ms: i64,
        actor: &Actor,
    ) -> Result<Option<i64>, StoreError> {
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        let erased = sqlx::query(
            "UPDATE photos SET bytes = $1, removed_ms = $2 WHERE hash = $3 AND removed_ms IS NULL",
        )
        .bind(Vec::<u8>::new())
        .bind(now_ms)
        .bind(hash)
        .execute(&mut *tx)
        .await?
        .rows_affected();
        if erased == 0 {
            return Ok(None);
        }
        let (used,): (i64,) = sqlx::query_as(
            "SELECT COUNT(*) FROM analyses WHERE photo_hash = $1 OR depth_hash = $1",
        )
        .bind(hash)
        .fetch_one(&mut *tx)
        .await?;
        audit(
            &mut *tx,
            actor,
            "photo_erased",
            &Subject::Other(format!("photo:{hash}")),
            &format!("erased by hand; {used} analysis(es) keep their scene, risks and plan"),
        )
        .await?;
        tx.commit().await?;
        Ok(Some(used))
    }
}
