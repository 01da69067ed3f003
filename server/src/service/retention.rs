//! How long photos, analyses and alerts are kept, and the sweep that
//! removes older ones. A removed photo's bytes go; its row (hash, type,
//! size) stays, so every analysis that used it keeps its scene, risks and
//! plan and says the photo was removed. An analysis goes with every version
//! of it, its plans and their commands, once its newest version is past its
//! days, unless a robot works on its plan or a kept alert names it as its
//! evidence; an alert goes once resolved for its days, with its timeline,
//! and the analyses it named may go with that sweep.
//! The audit log is never swept.

use crate::error::AppError;
use mars_storage::Store;
use mars_storage::StoreError;
use mars_wire::{Actor, PhotoErased};
use std::time::Duration;

/// How long each kind is kept (`[retention]` in the config file); `None`
/// keeps that kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Retention {
    /// Days a photo or depth map is kept after it was stored. Default: 30.
    pub photos_days: Option<u32>,
    /// Days an analysis is kept after its newest version. Default: 365.
    pub analyses_days: Option<u32>,
    /// Days an alert is kept after it was resolved. Default: 365.
    pub alerts_days: Option<u32>,
}

impl Default for Retention {
    fn default() -> Self {
        Retention {
            photos_days: Some(DEFAULT_PHOTOS_DAYS),
            analyses_days: Some(DEFAULT_RECORDS_DAYS),
            alerts_days: Some(DEFAULT_RECORDS_DAYS),
        }
    }
}

/// Days photos are kept unless the config file says otherwise.
pub const DEFAULT_PHOTOS_DAYS: u32 = 30;
/// Days analyses and resolved alerts are kept unless the config file says
/// otherwise.
pub const DEFAULT_RECORDS_DAYS: u32 = 365;

/// How often the sweep runs: a record outlives its days by at most this.
pub const SWEEP_EVERY: Duration = Duration::from_secs(3600);

const DAY_MS: i64 = 86_400_000;

/// What a sweep removed.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Swept {
    /// The photos' hashes, oldest first.
    pub photos: Vec<String>,
    /// The analyses' ids, oldest first.
    pub analyses: Vec<i64>,
    /// The alerts' ids, oldest first.
    pub alerts: Vec<i64>,
}

impl Swept {
    /// Whether nothing went.
    pub fn is_empty(&self) -> bool {
        self.photos.is_empty() && self.analyses.is_empty() && self.alerts.is_empty()
    }
}

/// Removes what `retention` no longer keeps as of `now_ms` (ms since the
/// epoch), each kind with one audit row saying how many went and why.
pub async fn sweep(store: &Store, retention: Retention, now_ms: i64) -> Result<Swept, StoreError> {
    let system = Actor::from("system");
    let before = |days: u32| now_ms - i64::from(days) * DAY_MS;
    let mut swept = Swept::default();
    if let Some(days) = retention.photos_days {
        swept.photos = store
            .photos()
            .remove_photos_before(
                before(days),
                now_ms,
                &system,
                &format!(
                    "stored more than {days} days ago, past the retention setting (photos: {days} days)"
                ),
            )
            .await?;
    }
    if let Some(days) = retention.alerts_days {
        swept.alerts = store
            .remove_alerts_resolved_before(
                before(days),
                &system,
                &format!(
                    "resolved more than {days} days ago, past the retention setting (alerts: {days} days)"
                ),
            )
            .await?;
    }
    if let Some(days) = retention.analyses_days {
        swept.analyses = store
            .remove_analyses_before(
                before(days),
                &system,
                &format!(
                    "last made more than {days} days ago, past the retention setting (analyses: {days} days)"
                ),
            )
            .await?;
    }
    Ok(swept)
}

/// Sweeps every [`SWEEP_EVERY`], the first time at once; a failed sweep is
/// logged and tried again at the next.
pub async fn run(store: Store, retention: Retention) {
    let mut tick = tokio::time::interval(SWEEP_EVERY);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        tick.tick().await;
        match sweep(&store, retention, mars_storage::now_ms()).await {
            Ok(gone) if gone.is_empty() => {}
            Ok(gone) => tracing::info!(
                photos = gone.photos.len(),
                analyses = gone.analyses.len(),
                alerts = gone.alerts.len(),
                "retention removed records"
            ),
            Err(e) => tracing::warn!(error = %e, "the retention sweep failed; trying again"),
        }
    }
}

/// The error for a photo (`what`: "photo", "depth map") that is not there:
/// 410 when retention removed it, 404 when it never was.
pub async fn missing(store: &Store, hash: &str, what: &str) -> AppError {
    match store.photos().removed_ms(hash).await {
        Ok(Some(_)) => AppError::Gone(format!(
            "{what} {hash} was removed under the retention setting; the analyses that used it keep their scene and risks"
        )),
        Ok(None) => AppError::NotFound(format!(
            "{what} {hash} not found: upload it to /api/v1/photos first"
        )),
        Err(e) => e.into(),
    }
}

/// Erases the photo `hash` by hand for `actor`: its bytes go now, the
/// analyses that used it keep their scene, risks and plan.
pub async fn erase(store: &Store, hash: &str, actor: &Actor) -> Result<PhotoErased, AppError> {
    match store
        .photos()
        .erase_photo(hash, mars_storage::now_ms(), actor)
        .await?
    {
        Some(analyses) => Ok(PhotoErased {
            hash: hash.to_owned(),
            analyses,
        }),
        None => Err(missing(store, hash, "photo").await),
    }
}

/// Erases the analysis `id` by hand with every version of it, their plans
/// and commands, and the photos no other analysis uses: 404 when there is
/// none, 409 while a robot works on one of its plans.
pub async fn erase_analysis(
    store: &Store,
    id: i64,
    actor: &Actor,
) -> Result<mars_wire::AnalysisErased, AppError> {
    use mars_storage::retention::Erased;
    match store
        .erase_analysis(id, mars_storage::now_ms(), actor)
        .await?
    {
        Erased::Done(done) => Ok(done),
        Erased::NoSuchAnalysis => Err(AppError::NotFound(format!("analysis {id} not found"))),
        Erased::RobotWorking(plan) => Err(AppError::Conflict(format!(
            "a robot is working on {plan} of this analysis: cancel the plan first, then erase"
        ))),
    }
}

/// Erases the room `id` by hand with everything MARS keeps of it: 404 when
/// there is none, 409 while an alert about it is not resolved or a robot
/// works on a plan made there.
pub async fn erase_room(
    store: &Store,
    id: i64,
    actor: &Actor,
) -> Result<mars_wire::RoomErased, AppError> {
    use mars_storage::retention::RoomErasure;
    match store.erase_room(id, mars_storage::now_ms(), actor).await? {
        RoomErasure::Done(done) => Ok(done),
        RoomErasure::NoSuchRoom => Err(AppError::NotFound(format!("room {id} not found"))),
        RoomErasure::AlertOpen(alert) => Err(AppError::Conflict(format!(
            "alert {alert} about this room is not resolved: resolve it first, then erase"
        ))),
        RoomErasure::RobotWorking(plan) => Err(AppError::Conflict(format!(
            "a robot is working on {plan} made in this room: cancel the plan first, then erase"
        ))),
    }
}
