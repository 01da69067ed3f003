//! Assisted-person and robot profiles, versioned: a change makes a new
//! version and never edits an old one, so an analysis can name the exact
//! version it used. The presets are seeded as version 1 of each.

use super::{StoreError, audit, now_ms};
use mars_core::{RobotProfile, UserProfile};
use mars_wire::{Actor, Subject};

pub use mars_wire::{ProfileBody, ProfileKind, ProfileVersion};

aggregate! {
    /// The store's person and robot profiles and their versions.
    Profiles, profiles
}

/// A profile request that cannot be honoured.
#[derive(Debug, thiserror::Error)]
pub enum ProfileError {
    /// No such profile or version.
    #[error("{0} not found")]
    NotFound(String),
    /// The name is taken for this kind.
    #[error("a {kind} profile named {name:?} exists already")]
    Exists {
        /// person or robot.
        kind: &'static str,
        /// The name.
        name: String,
    },
    /// The body is not a valid profile of that kind.
    #[error("invalid profile: {0}")]
    Invalid(String),
    /// Storage failed.
    #[error(transparent)]
    Store(#[from] StoreError),
}

impl From<sqlx::Error> for ProfileError {
    fn from(e: sqlx::Error) -> Self {
        ProfileError::Store(StoreError::Db(e))
    }
}

type Row = (i64, i64, String, String, i64, String, i64, String);

const SELECT: &str =
    "SELECT v.id, p.id, p.name, p.kind, v.version, v.created_by, v.created_ms, v.body
     FROM profile_versions v JOIN profiles p ON p.id = v.profile_id";

fn from_row(r: Row) -> Result<ProfileVersion, StoreError> {
    let kind = super::stored("profile kind", &r.3, ProfileKind::from_name)?;
    let value: serde_json::Value = serde_json::from_str(&r.7).map_err(|e| StoreError::Corrupt {
        what: "profile",
        reason: e.to_string(),
    })?;
    let body = ProfileBody::parse(kind, &value).map_err(|reason| StoreError::Corrupt {
        what: "profile",
        reason,
    })?;
    Ok(ProfileVersion {
        version_id: r.0,
        profile_id: r.1,
        name: r.2,
        kind,
        version: r.4,
        created_by: r.5,
        created_ms: r.6,
        body,
    })
}

fn to_text(body: &ProfileBody) -> Result<String, StoreError> {
    serde_json::to_string(body).map_err(|e| StoreError::Corrupt {
        what: "profile",
        reason: e.to_string(),
    })
}

/// Seeds the presets as version 1, inside the migration transaction.
pub(crate) async fn seed(tx: &mut sqlx::Transaction<'_, sqlx::Any>) -> Result<(), StoreError> {
    let (n,): (i64,) = sqlx::query_as("SELECT COUNT(*) FROM profiles")
        .fetch_one(&mut **tx)
        .await?;
    if n > 0 {
        return Ok(());
    }
    let mut bodies = Vec::new();
    for name in mars_core::profile::PRESETS {
        if let Ok(p) = UserProfile::preset(name) {
            bodies.push(((*name).to_owned(), ProfileBody::Person(Box::new(p))));
        }
    }
    for name in mars_core::robot::ROBOT_PRESETS {
        if let Ok(r) = RobotProfile::preset(name) {
            bodies.push(((*name).to_owned(), ProfileBody::Robot(r)));
        }
    }
    for (name, body) in bodies {
        insert(tx, &name, &body, &Actor::Other("system".into())).await?;
    }
    Ok(())
}

async fn insert(
    tx: &mut sqlx::Transaction<'_, sqlx::Any>,
    name: &str,
    body: &ProfileBody,
    actor: &Actor,
) -> Result<i64, StoreError> {
    let now = now_ms();
    let (id,): (i64,) = sqlx::query_as(
        "INSERT INTO profiles (name, kind, created_ms) VALUES ($1, $2, $3) RETURNING id",
    )
    .bind(name)
    .bind(body.kind().as_str())
    .bind(now)
    .fetch_one(&mut **tx)
    .await?;
    let (vid,): (i64,) = sqlx::query_as(
        "INSERT INTO profile_versions (profile_id, version, body, created_ms, created_by) VALUES ($1, 1, $2, $3, $4) RETURNING id",
    )
    .bind(id)
    .bind(to_text(body)?)
    .bind(now)
    .bind(actor.to_string())
    .fetch_one(&mut **tx)
    .await?;
    Ok(vid)
}

impl Profiles<'_> {
    /// Creates a profile as version 1.
    #[tracing::instrument(
        name = "storage.create_profile",
        level = "debug",
        skip_all,
        fields(name, actor)
    )]
    pub async fn create_profile(
        self,
        name: &str,
        body: &ProfileBody,
        actor: &Actor,
    ) -> Result<ProfileVersion, ProfileError> {
        if name.trim().is_empty() || name.len() > 100 {
            return Err(ProfileError::Invalid(
                "a profile name is 1-100 characters".into(),
            ));
        }
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        let vid = match insert(&mut tx, name, body, actor).await {
            Err(StoreError::Db(sqlx::Error::Database(d))) if d.is_unique_violation() => {
                return Err(ProfileError::Exists {
                    kind: body.kind().as_str(),
                    name: name.into(),
                });
            }
            other => other?,
        };
        audit(
            &mut *tx,
            actor,
            "create_profile",
            &Subject::from(format!("profile_version:{vid}")),
            name,
        )
        .await?;
        tx.commit().await?;
        self.profile_version(vid).await
    }

    /// Saves a new version of a profile; the old versions stay.
    #[tracing::instrument(
        name = "storage.update_profile",
        level = "debug",
        skip_all,
        fields(profile_id, actor)
    )]
    pub async fn update_profile(
        self,
        profile_id: i64,
        body: &ProfileBody,
        actor: &Actor,
    ) -> Result<ProfileVersion, ProfileError> {
        let _turn = self.write_turn().await;
        let mut tx = self.begin().await?;
        // Write first (SQLite's lock), then read the kind and the next number.
        let touched = sqlx::query("UPDATE profiles SET created_ms = created_ms WHERE id = $1")
            .bind(profile_id)
            .execute(&mut *tx)
            .await?;
        if touched.rows_affected() == 0 {
            return Err(ProfileError::NotFound(format!("profile {profile_id}")));
        }
        let (kind, next): (String, i64) = sqlx::query_as(
            "SELECT p.kind, COALESCE(MAX(v.version), 0) + 1 FROM profiles p
             LEFT JOIN profile_versions v ON v.profile_id = p.id WHERE p.id = $1 GROUP BY p.kind",
        )
        .bind(profile_id)
        .fetch_one(&mut *tx)
        .await?;
        if super::stored("profile kind", &kind, ProfileKind::from_name)? != body.kind() {
            return Err(ProfileError::Invalid(format!(
                "profile {profile_id} is a {kind} profile"
            )));
        }
        let (vid,): (i64,) = sqlx::query_as(
            "INSERT INTO profile_versions (profile_id, version, body, created_ms, created_by) VALUES ($1, $2, $3, $4, $5) RETURNING id",
        )
        .bind(profile_id)
        .bind(next)
        .bind(to_text(body)?)
        .bind(now_ms())
        .bind(actor.to_string())
        .fetch_one(&mut *tx)
        .await?;
        audit(
            &mut *tx,
            actor,
            "update_profile",
            &Subject::from(format!("profile_version:{vid}")),
            &format!("profile {profile_id} version {next}"),
        )
        .await?;
        tx.commit().await?;
        self.profile_version(vid).await
    }

    /// One version by its id.
    #[tracing::instrument(
        name = "storage.profile_version",
        level = "debug",
        skip_all,
        fields(version_id)
    )]
    pub async fn profile_version(self, version_id: i64) -> Result<ProfileVersion, ProfileError> {
        let row: Option<Row> = sqlx::query_as(&format!("{SELECT} WHERE v.id = $1"))
            .bind(version_id)
            .fetch_optional(self.pool())
            .await?;
        let row =
            row.ok_or_else(|| ProfileError::NotFound(format!("profile version {version_id}")))?;
        Ok(from_row(row)?)
    }

    /// The latest version of a profile.
    #[tracing::instrument(
        name = "storage.latest_profile",
        level = "debug",
        skip_all,
        fields(profile_id)
    )]
    pub async fn latest_profile(self, profile_id: i64) -> Result<ProfileVersion, ProfileError> {
        let row: Option<Row> = sqlx::query_as(&format!(
            "{SELECT} WHERE p.id = $1 ORDER BY v.version DESC LIMIT 1"
        ))
        .bind(profile_id)
        .fetch_optional(self.pool())
        .await?;
        let row = row.ok_or_else(|| ProfileError::NotFound(format!("profile {profile_id}")))?;
        Ok(from_row(row)?)
    }

    /// Every version of a profile, oldest first.
    #[tracing::instrument(
        name = "storage.profile_history",
        level = "debug",
        skip_all,
        fields(profile_id)
    )]
    pub async fn profile_history(
        self,
        profile_id: i64,
    ) -> Result<Vec<ProfileVersion>, ProfileError> {
        let rows: Vec<Row> =
            sqlx::query_as(&format!("{SELECT} WHERE p.id = $1 ORDER BY v.version"))
                .bind(profile_id)
                .fetch_all(self.pool())
                .await?;
        if rows.is_empty() {
            return Err(ProfileError::NotFound(format!("profile {profile_id}")));
        }
        Ok(rows.into_iter().map(from_row).collect::<Result<_, _>>()?)
    }

    /// The latest version of every profile, by kind then name.
    #[tracing::instrument(name = "storage.profiles", level = "debug", skip_all)]
    pub async fn list(self) -> Result<Vec<ProfileVersion>, ProfileError> {
        let rows: Vec<Row> = sqlx::query_as(&format!(
            "{SELECT} WHERE v.version = (SELECT MAX(w.version) FROM profile_versions w WHERE w.profile_id = p.id)
             ORDER BY p.kind, p.name"
        ))
        .fetch_all(self.pool())
        .await?;
        Ok(rows.into_iter().map(from_row).collect::<Result<_, _>>()?)
    }

    /// A profile's id by kind and name.
    #[tracing::instrument(
        name = "storage.profile_by_name",
        level = "debug",
        skip_all,
        fields(name)
    )]
    pub async fn profile_by_name(self, kind: ProfileKind, name: &str) -> Result<i64, ProfileError> {
        let row: Option<(i64,)> =
            sqlx::query_as("SELECT id FROM profiles WHERE kind = $1 AND name = $2")
                .bind(kind.as_str())
                .bind(name)
                .fetch_optional(self.pool())
                .await?;
        row.map(|(id,)| id)
            .ok_or_else(|| ProfileError::NotFound(format!("{} profile {name:?}", kind.as_str())))
    }
}
