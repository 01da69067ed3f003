//! A robot's observation, once its parts are read: counted against the
//! robot's rate, checked (its view against the clock and the map, its
//! room, its watch), then for a watch's frame compared with the last one
//! and queued, or else analysed like an upload with the robot's position
//! known and stored with its alerts.

use crate::admission::Reserved;
use crate::analyzer::{DepthSource, PhotoInput, RobotView, Subject};
use crate::error::AppError;
use crate::service::analysis::{
    analyse_admitted, depth_of, image_error, probe, profile_of, room_context, store_analysis,
};
use crate::state::AppState;
use mars_core::viewpoint::Viewpoint;
use mars_perception::camera_input::{PITCH_RANGE_DEG, within};
use mars_storage::plans::NewAnalysis;
use mars_storage::robots::RobotId;
use mars_wire::Actor;
use mars_wire::{Observation, ObservationAnswer, ObservationQueued, ProfileBody, ProfileKind};

/// A capture time this far ahead of the server's clock is still accepted
/// (clocks drift), milliseconds.
pub const CLOCK_SKEW_MS: i64 = 60_000;
/// The window the observation rate is counted over, milliseconds.
const RATE_WINDOW_MS: i64 = 60_000;

/// The parts of an observation, read whole.
pub struct Parts {
    /// The `observation` part.
    pub observation: Observation,
    /// The photo's bytes.
    pub photo: Vec<u8>,
    /// The depth image's bytes, if any.
    pub depth: Option<Vec<u8>>,
}

/// What became of a filed observation.
#[derive(Debug)]
pub enum Filed {
    /// Analysed and stored; its plan waits for approval.
    Analysed(ObservationAnswer),
    /// A watch's frame unchanged since its last: recorded, no model ran.
    Unchanged(ObservationAnswer),
    /// A watch's frame that changed: queued for a worker.
    Queued(ObservationQueued),
}

/// Counts one observation of `robot` at `now` against its rate (the
/// server's `observations_per_min`), before its body is read: stored ones
/// count (other instances file them too), and so does every one this
/// process took, failed or not, so many at once cannot slip under the
/// limit. 429 with when to come back past it.
pub async fn admit(state: &AppState, robot: RobotId, now: i64) -> Result<(), AppError> {
    let limit = i64::from(state.settings.observations_per_min);
    let (stored, first_stored) = state
        .store
        .plans()
        .analyses_since(&Actor::Robot(robot.0), now - RATE_WINDOW_MS)
        .await?;
    let taken = take_slot(state, robot.0, now, limit, stored);
    if let Err(first_taken) = taken {
        let first = first_stored.map_or(first_taken, |f| f.min(first_taken));
        let wait_ms = (first + RATE_WINDOW_MS - now).clamp(1_000, RATE_WINDOW_MS);
        return Err(AppError::TooManyRequests {
            message: format!("at most {limit} observations a minute per robot"),
            retry_after_s: (wait_ms + 999) / 1000,
        });
    }
    Ok(())
}

/// Files `robot`'s observation `parts` at `now`, holding its `place` in
/// the analysis line: every check first, then stored, so a refused
/// observation keeps nothing.
pub async fn file(
    state: &AppState,
    robot: RobotId,
    place: Reserved,
    parts: Parts,
    now: i64,
) -> Result<Filed, AppError> {
    let actor = format!("robot:{}", robot.0);
    let o = &parts.observation;
    if o.depth.is_some() != parts.depth.is_some() {
        return Err(AppError::Unprocessable(
            "a depth part and observation.depth go together: give both or neither".into(),
        ));
    }
    let (mime, w, h) = probe(&parts.photo).await?.map_err(image_error)?;
    let view = view_of(
        robot.0,
        o,
        now,
        state.settings.max_plan_age_ms,
        (w, h),
        parts.depth.is_some(),
    )?;
    let watch = watch_of(state, robot, o).await?;
    let room = match o.room_id {
        Some(id) if watch.is_none() => Some(room_of(state, robot, id).await?),
        _ => None,
    };
    let person = profile_of(state, None, ProfileKind::Person, "default").await?;
    // Judged with the robot's own capabilities, so its plan can be approved for it.
    let own = state.store.robots().robot_profile_id(robot).await?;
    let robot_profile = profile_of(state, own, ProfileKind::Robot, "assistant").await?;
    let (ProfileBody::Person(profile), ProfileBody::Robot(robot_body)) =
        (person.body.clone(), robot_profile.body.clone())
    else {
        return Err(AppError::Internal(
            "the preset profiles are of the wrong kind".into(),
        ));
    };
    // Every check first, then stored (by content hash, as uploads are),
    // so the analysis can name them and a refused observation keeps nothing.
    let depth = depth_part(&parts).await?;
    if let Some(w) = &watch {
        // A watch's frame: compared with its last analysed one first.
        let framed = crate::watching::frame(
            state,
            w,
            crate::watching::Frame {
                depth_file: match (&depth, &parts.depth) {
                    (Some(((dmime, dw, dh), _, _)), Some(bytes)) => {
                        Some((bytes.clone(), *dmime, *dw, *dh))
                    }
                    _ => None,
                },
                depth: depth.map(|(_, hash, source)| (hash, source)),
                bytes: parts.photo,
                view: Some(Box::new(view)),
                robot_profile: own,
            },
        )
        .await?;
        return Ok(match framed {
            crate::watching::Framed::Unchanged { analysis_id, .. } => {
                Filed::Unchanged(ObservationAnswer {
                    analysis_id: analysis_id.unwrap_or_default(),
                    plan_id: None,
                    risks: 0,
                    high_risks: 0,
                    unresolved: 0,
                    unchanged: true,
                })
            }
            crate::watching::Framed::Queued { job, superseded } => {
                Filed::Queued(ObservationQueued {
                    job_id: job,
                    superseded,
                })
            }
        });
    }
    let photo = state
        .store
        .photos()
        .put_photo(&parts.photo, mime, w, h)
        .await?;
    if let (Some(((dmime, dw, dh), _, _)), Some(bytes)) = (&depth, &parts.depth) {
        state
            .store
            .photos()
            .put_photo(bytes, dmime, *dw, *dh)
            .await?;
    }
    let depth = depth.map(|(_, hash, source)| (hash, source));
    let subject = Subject::Photo(PhotoInput {
        bytes: parts.photo,
        depth: depth.as_ref().map(|(_, s)| s.clone()),
        detections: None,
        view: Some(Box::new(view)),
    });
    let report = analyse_admitted(
        state,
        place.turn().await,
        subject,
        *profile,
        robot_body,
        room,
        mars_core::Ablation::default(),
    )
    .await?;
    let record = store_analysis(
        state,
        &NewAnalysis {
            created_by: &actor,
            parent_id: None,
            photo_hash: Some(&photo.hash),
            depth_hash: depth.as_ref().map(|(h, _)| h.as_str()),
            profile_version_id: person.version_id,
            robot_version_id: robot_profile.version_id,
            report: &report,
            room_id: o.room_id,
        },
    )
    .await?;
    let risks: Vec<_> = report.risks.iter().flat_map(|r| &r.risks).collect();
    tracing::info!(
        robot = robot.0,
        analysis = record.id,
        risks = risks.len(),
        "observation analysed"
    );
    Ok(Filed::Analysed(ObservationAnswer {
        analysis_id: record.id,
        plan_id: record.plan.as_ref().map(|p| p.id.clone()),
        risks: risks.len() as u32,
        high_risks: risks
            .iter()
            .filter(|r| r.level == mars_core::risk::Level::High)
            .count() as u32,
        unresolved: report
            .risks
            .as_ref()
            .map_or(0, |r| r.coverage.unresolved.len() as u32),
        unchanged: false,
    }))
}

/// The watch an observation answers, which must be this robot's and look
/// at the room the observation names, if it names one.
async fn watch_of(
    state: &AppState,
    robot: RobotId,
    o: &Observation,
) -> Result<Option<mars_wire::WatchView>, AppError> {
    let Some(id) = o.watch_id else {
        return Ok(None);
    };
    let w = state
        .store
        .watches()
        .watch(id)
        .await?
        .filter(|w| w.robot_id == Some(robot.0))
        .ok_or_else(|| AppError::NotFound(format!("this robot has no watch {id}")))?;
    if o.room_id.is_some_and(|r| r != w.room_id) {
        return Err(AppError::Unprocessable(format!(
            "watch {id} looks at room {}, not room {}",
            w.room_id,
            o.room_id.unwrap_or_default()
        )));
    }
    Ok(Some(w))
}

/// Room `id` with its facts, refused unless an administrator assigned it
/// to this robot (a watch's room is its own: the watch names the robot).
async fn room_of(
    state: &AppState,
    robot: RobotId,
    id: i64,
) -> Result<crate::analyzer::RoomContext, AppError> {
    let room = room_context(state, id).await?;
    if !state.store.robots().robot_files_into(robot, id).await? {
        return Err(AppError::Forbidden(format!(
            "this robot is not assigned to room {id}: an administrator assigns its rooms on the robots page"
        )));
    }
    Ok(room)
}

/// The depth part checked with its camera: its type and size, content
/// hash and the depth source an analysis reads.
async fn depth_part(
    parts: &Parts,
) -> Result<Option<((&'static str, u32, u32), String, DepthSource)>, AppError> {
    let (Some(bytes), Some(d)) = (&parts.depth, &parts.observation.depth) else {
        return Ok(None);
    };
    let (dmime, dw, dh) = probe(bytes)
        .await?
        .map_err(|e| AppError::Unprocessable(format!("depth: {e}")))?;
    let hash = mars_storage::photos::content_hash(bytes);
    let source = depth_of(
        format!("depth {hash}"),
        &d.intrinsics,
        d.encoding,
        d.scale,
        bytes.clone(),
    )?;
    Ok(Some(((dmime, dw, dh), hash, source)))
}

/// The view an observation describes, checked against the clock: its
/// capture time within the plan age limit, poses on the map, a tilt that
/// sees the floor when there is no depth to find it.
fn view_of(
    robot_id: i64,
    o: &Observation,
    now: i64,
    max_age_ms: i64,
    photo_px: (u32, u32),
    has_depth: bool,
) -> Result<RobotView, AppError> {
    // Any i64 may come: compared without overflow.
    if o.captured_ms < 0 {
        return Err(AppError::Unprocessable(format!(
            "captured_ms {} is before 1970: it is milliseconds since the epoch",
            o.captured_ms
        )));
    }
    if o.captured_ms > now.saturating_add(CLOCK_SKEW_MS) {
        return Err(AppError::Unprocessable(format!(
            "captured_ms {} is {} s ahead of this server's clock",
            o.captured_ms,
            o.captured_ms.saturating_sub(now) / 1000
        )));
    }
    if now.saturating_sub(o.captured_ms) > max_age_ms {
        return Err(AppError::Unprocessable(format!(
            "captured_ms {} is {} s old, past the plan age limit of {} s: a plan on it would be held at once",
            o.captured_ms,
            now.saturating_sub(o.captured_ms) / 1000,
            max_age_ms / 1000
        )));
    }
    let c = o.camera;
    let viewpoint = Viewpoint {
        frame_id: o.frame_id.clone(),
        robot_id,
        captured_ms: o.captured_ms,
        origin_m: [c.x_m, c.y_m],
        heading_rad: c.yaw_rad,
        camera_height_m: c.z_m,
    };
    viewpoint
        .check()
        .map_err(|e| AppError::Unprocessable(format!("camera: {e}")))?;
    let r = o.robot;
    let back = Viewpoint {
        origin_m: [r.x_m, r.y_m],
        heading_rad: r.yaw_rad,
        ..viewpoint.clone()
    };
    back.check()
        .map_err(|e| AppError::Unprocessable(format!("robot: {e}")))?;
    let pitch_deg = c.pitch_rad.to_degrees();
    if !pitch_deg.is_finite() {
        return Err(AppError::Unprocessable(
            "camera: pitch_rad must be finite".into(),
        ));
    }
    if !has_depth {
        within(
            "camera pitch without depth, degrees down",
            pitch_deg,
            PITCH_RANGE_DEG,
        )
        .map_err(|e| AppError::Unprocessable(format!("camera: {e}: the floor must be in view")))?;
    }
    let hfov_deg = match o.intrinsics {
        Some(k) => {
            let text = k.map(|v| v.to_string()).join(" ");
            let k = mars_core::perception::depth::Intrinsics::parse(&text)
                .map_err(|e| AppError::Unprocessable(format!("intrinsics: {e}")))?;
            Some((2.0 * (f64::from(photo_px.0) / 2.0 / k.fx).atan()).to_degrees())
        }
        None => None,
    };
    Ok(RobotView {
        viewpoint,
        pitch_deg,
        hfov_deg,
        robot_m: [r.x_m, r.y_m],
    })
}

/// Takes one of `robot`'s observation slots at `now` unless this process
/// took `limit` in the window, or `stored` (those in the database) reach it;
/// else the oldest taken slot's time.
fn take_slot(state: &AppState, robot: i64, now: i64, limit: i64, stored: i64) -> Result<(), i64> {
    let mut all = state
        .observation_slots
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    // Robots silent for a window leave nothing behind.
    all.retain(|_, q| q.back().is_some_and(|t| *t > now - RATE_WINDOW_MS));
    let q = all.entry(robot).or_default();
    while q.front().is_some_and(|t| *t <= now - RATE_WINDOW_MS) {
        q.pop_front();
    }
    if q.len() as i64 >= limit || stored >= limit {
        return Err(q.front().copied().unwrap_or(now));
    }
    q.push_back(now);
    Ok(())
}
