//! Photos stored by content hash (SHA-256 of the bytes) in the database, so
//! every server instance sharing it sees them. The same photo uploaded
//! twice is stored once. Only whole, decodable JPEG, PNG and WebP files
//! within the limits of `perception::image_input` get here.

use super::{StoreError, now_ms};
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
            "INSERT INTO photos (hash, content_type, width_px, height_px, size_bytes, bytes, created_ms)
             VALUES ($1, $2, $3, $4, $5, $6, $7) ON CONFLICT (hash) DO NOTHING",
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
            "SELECT content_type, width_px, height_px, size_bytes FROM photos WHERE hash = $1",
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
            "SELECT substr(bytes, CAST($2 AS INTEGER), CAST($3 AS INTEGER)) FROM photos WHERE hash = $1",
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
        Ok(
            sqlx::query_as("SELECT content_type, bytes FROM photos WHERE hash = $1")
                .bind(hash)
                .fetch_optional(self.pool())
                .await?,
        )
    }
}
