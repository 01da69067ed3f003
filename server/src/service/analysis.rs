//! Analyses as the adapters ask for them: a stored photo (with its depth
//! map) or a scene, with the person's and the robot's profiles and the
//! room's facts, admitted into the analysis line, run through the analysis
//! service off the async threads, and stored with the alerts the alerting
//! policy makes of it, the open pages told. Uploads, robots' observations
//! and watches all come through here.

use crate::admission::{Admitted, Asker};
use crate::analyzer::{
    AnalysisError, AnalysisInput, DepthSource, PhotoInput, RoomContext, Subject,
};
use crate::error::AppError;
use crate::state::AppState;
use mars_core::{Ablation, SceneDescription};
use mars_perception::image_input::{self, ImageError};
use mars_storage::plans::NewAnalysis;
use mars_wire::{DepthEncoding, DepthRequest, ProfileBody, ProfileKind, ProfileVersion};

/// The HTTP answer to an image that cannot be taken: 413 when too large,
/// 415 when not an image MARS reads, else 422.
pub fn image_error(e: ImageError) -> AppError {
    match e {
        ImageError::TooManyBytes(_) => AppError::TooLarge(e.to_string()),
        ImageError::Unsupported(_) => AppError::UnsupportedType(e.to_string()),
        _ => AppError::Unprocessable(e.to_string()),
    }
}

/// An image's type and size, read (and the image decoded whole, within
/// the limits) off the async threads.
pub async fn probe(bytes: &[u8]) -> Result<Result<(&'static str, u32, u32), ImageError>, AppError> {
    let checked = bytes.to_vec();
    tokio::task::spawn_blocking(move || image_input::probe(&checked))
        .await
        .map_err(|e| AppError::Internal(e.to_string()))
}

/// The newest version of profile `id`, or of the preset `preset` when
/// none is named, refused when it is not a `kind` profile.
pub async fn profile_of(
    state: &AppState,
    id: Option<i64>,
    kind: ProfileKind,
    preset: &str,
) -> Result<ProfileVersion, AppError> {
    let id = match id {
        Some(id) => id,
        None => state.store.profiles().profile_by_name(kind, preset).await?,
    };
    let v = state.store.profiles().latest_profile(id).await?;
    if v.kind != kind {
        return Err(AppError::Unprocessable(format!(
            "profile {id} is a {:?} profile, not a {kind:?} profile",
            v.kind
        )));
    }
    Ok(v)
}

/// What a stored analysis looks at: a stored photo (by hash, with its
/// depth map) or a scene.
#[derive(Debug, Clone)]
pub enum Looked<'a> {
    /// A photo uploaded to `/api/v1/photos`, with its depth map.
    Photo(&'a str, Option<&'a DepthRequest>),
    /// A scene description (given, or a stored analysis's scene).
    Scene(Box<SceneDescription>),
}

/// An analysis through the service, off the async threads: a stored photo
/// or a scene, the two profiles, the room, and the agents that run.
/// Admitted (a place and a worker's turn) before the photo is read.
pub async fn analyse_stored(
    state: &AppState,
    asker: Asker,
    looked: Looked<'_>,
    person: &ProfileVersion,
    robot: &ProfileVersion,
    room: Option<RoomContext>,
    ablation: Ablation,
) -> Result<mars_core::Report, AppError> {
    let (ProfileBody::Person(profile), ProfileBody::Robot(robot)) =
        (person.body.clone(), robot.body.clone())
    else {
        return Err(AppError::Unprocessable(
            "profile_id must name a person profile and robot_profile_id a robot profile".into(),
        ));
    };
    let admitted = state.analyses.admit(asker).await?;
    let subject = match looked {
        Looked::Scene(s) => Subject::Scene(s),
        Looked::Photo(hash, depth) => Subject::Photo(PhotoInput {
            bytes: stored(state, hash, "photo").await?,
            depth: match depth {
                Some(d) => Some(depth_source(
                    d,
                    stored(state, &d.photo, "depth map").await?,
                )?),
                None => None,
            },
            detections: None,
            view: None,
        }),
    };
    analyse_admitted(state, admitted, subject, *profile, robot, room, ablation).await
}

/// One analysis through the service for `asker`, once admitted (503 or
/// 429 at once when the line is full).
pub async fn analyse(
    state: &AppState,
    asker: Asker,
    subject: Subject,
    profile: mars_core::UserProfile,
    robot: mars_core::RobotProfile,
    room: Option<RoomContext>,
) -> Result<mars_core::Report, AppError> {
    let admitted = state.analyses.admit(asker).await?;
    analyse_admitted(
        state,
        admitted,
        subject,
        profile,
        robot,
        room,
        Ablation::default(),
    )
    .await
}

/// One admitted analysis with the agents `ablation` leaves on, off the
/// async threads. The worker's turn moves
/// into the blocking task, so it ends when the work does; if this future
/// is dropped first (the client hung up, the request timed out), the work
/// is told and stops at its next stage.
pub async fn analyse_admitted(
    state: &AppState,
    admitted: Admitted,
    subject: Subject,
    profile: mars_core::UserProfile,
    robot: mars_core::RobotProfile,
    room: Option<RoomContext>,
    ablation: Ablation,
) -> Result<mars_core::Report, AppError> {
    let input = AnalysisInput {
        subject,
        profile,
        robot,
        ablation,
        room,
    };
    let analyzer = state.analyzer.clone();
    let cancel = admitted.cancel();
    let gone = cancel.on_drop();
    let analysis = tokio::task::spawn_blocking(move || {
        let _turn = admitted;
        analyzer.analyze_unless(input, &cancel)
    })
    .await;
    gone.disarm();
    let analysis = analysis
        .map_err(|e| AppError::Internal(e.to_string()))?
        .map_err(analysis_error)?;
    Ok(analysis.report)
}

/// Stores an analysis with the alerts the alerting service makes of it
/// (raised, seen again, resolved) and tells the live pages.
pub async fn store_analysis(
    state: &AppState,
    new: &NewAnalysis<'_>,
) -> Result<mars_wire::AnalysisRecord, AppError> {
    store_analysis_for(state, new, None).await
}

/// [`store_analysis`] for an analysis job: stored only while its lease
/// (job id, lease token) holds, and the job marked done with it.
pub async fn store_analysis_for(
    state: &AppState,
    new: &NewAnalysis<'_>,
    job: Option<(i64, &str)>,
) -> Result<mars_wire::AnalysisRecord, AppError> {
    let alerts = crate::alerting::policy::analysis_alerts(new.report);
    let record = match job {
        Some((id, token)) => {
            state
                .store
                .plans()
                .create_analysis_for_job(new, &alerts, id, token)
                .await?
        }
        None => state.store.plans().create_analysis(new, &alerts).await?,
    };
    state
        .changes
        .publish(mars_wire::Change::Analysis { id: record.id });
    if !alerts.seen.is_empty() || !alerts.cleared.is_empty() {
        // Each alert the analysis raised, saw again or resolved, as it is now.
        match state.store.alerts().analysis_alerts(record.id).await {
            Ok((touched, _)) if !touched.is_empty() => {
                for a in &touched {
                    state.changes.publish(mars_wire::Change::Alert {
                        alert: Some(mars_wire::AlertChange::of(a)),
                    });
                }
            }
            _ => state
                .changes
                .publish(mars_wire::Change::Alert { alert: None }),
        }
    }
    Ok(record)
}

/// A room's name and standing facts, for an analysis of a photo of it.
pub async fn room_context(state: &AppState, id: i64) -> Result<RoomContext, AppError> {
    let info = state.store.rooms().room_info(id).await?;
    Ok(RoomContext {
        name: info.name,
        facts: state.store.rooms().room_facts(id).await?,
    })
}

/// The bytes of an uploaded photo or depth map.
async fn stored(state: &AppState, hash: &str, what: &str) -> Result<Vec<u8>, AppError> {
    match state.store.photos().photo_bytes(hash).await? {
        Some((_, bytes)) => Ok(bytes),
        None => Err(super::retention::missing(&state.store, hash, what).await),
    }
}

fn analysis_error(e: AnalysisError) -> AppError {
    match e {
        AnalysisError::NoPerception(_) => AppError::Unavailable(e.to_string()),
        _ => AppError::Unprocessable(e.to_string()),
    }
}

/// The depth map of a request, checked: a 16-bit PNG and a valid camera matrix.
fn depth_source(d: &DepthRequest, bytes: Vec<u8>) -> Result<DepthSource, AppError> {
    depth_of(
        format!("depth {}", d.photo),
        &d.intrinsics,
        d.encoding,
        d.scale,
        bytes,
    )
}

/// A depth map's bytes with its camera matrix, encoding and scale, checked.
pub fn depth_of(
    name: String,
    intrinsics: &[f64; 9],
    encoding: DepthEncoding,
    scale: Option<f64>,
    bytes: Vec<u8>,
) -> Result<DepthSource, AppError> {
    if encoding == DepthEncoding::F32 {
        return Err(AppError::Unprocessable(
            "a depth map sent to the server is a 16-bit PNG (encoding mm or sunrgbd)".into(),
        ));
    }
    if let Some(s) = scale {
        mars_core::perception::depth::check_scale(s)
            .map_err(|e| AppError::Unprocessable(format!("depth scale: {e}")))?;
    }
    let text = intrinsics.map(|v| v.to_string()).join(" ");
    let intrinsics = mars_core::perception::depth::Intrinsics::parse(&text)
        .map_err(|e| AppError::Unprocessable(format!("depth intrinsics: {e}")))?;
    Ok(DepthSource {
        bytes,
        name,
        encoding,
        intrinsics,
        scale,
    })
}
