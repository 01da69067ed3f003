//! Photos and analyses: `POST /api/v1/photos` (the raw image as the body,
//! stored by content hash), `GET /api/v1/photos/{hash}`, and
//! `POST /api/v1/analyses` (perception, risk, the plan/evaluate loop; stored
//! with every iteration), `GET /api/v1/analyses[/{id}]`,
//! `POST /api/v1/analyses/{id}/rerun` (same photo or scene, other profile
//! versions; the old analysis stays, its draft plan is superseded).

use super::auth::SignedIn;
use super::json::{ApiJson, ApiPath, body_bytes};
use super::openapi::{
    BadRequest, Forbidden, Invalid, NotFound, TooLarge, Unauthorized, Unavailable, WrongType,
    YourShare,
};
use crate::admission::{Admitted, Asker};
use crate::analyzer::{
    AnalysisError, AnalysisInput, DepthSource, PhotoInput, RoomContext, Subject,
};
use crate::error::AppError;
use crate::state::AppState;
use axum::Json;
use axum::extract::{Request, State};
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use mars_core::{Ablation, SceneDescription};
use mars_perception::image_input::{self, ImageError};
use mars_storage::plans::NewAnalysis;
use mars_wire::{
    AnalysisRecord, AnalysisSummary, Corrected, CorrectionsRequest, DepthEncoding, DepthRequest,
    NewAnalysisRequest, PhotoInfo, ProfileBody, ProfileKind, ProfileVersion, RerunRequest, Role,
    VocabularyTerm,
};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

/// The photo routes: their body limit is the image limit, not the JSON one.
pub fn photo_routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(upload))
        .routes(routes!(photo))
}

/// The analysis routes.
pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(list, create))
        .routes(routes!(one))
        .routes(routes!(rerun))
        .routes(routes!(correct))
        .routes(routes!(vocabulary))
}

pub(crate) fn image_error(e: ImageError) -> AppError {
    match e {
        ImageError::TooManyBytes(_) => AppError::TooLarge(e.to_string()),
        ImageError::Unsupported(_) => AppError::UnsupportedType(e.to_string()),
        _ => AppError::Unprocessable(e.to_string()),
    }
}

/// Upload a photo (JPEG, PNG or WebP, at most 32 MiB and 8192 px a side); stored once by SHA-256.
/// The format is read from the bytes whatever Content-Type says; `note` says when they differ.
#[utoipa::path(post, path = "/photos", tag = "caregiver", security(("session" = [], "csrf" = [])),
    request_body(description = "the image's bytes", content(
        (Vec<u8> = "image/jpeg"), (Vec<u8> = "image/png"), (Vec<u8> = "image/webp"))),
    responses((status = 201, description = "stored", body = PhotoInfo),
        (status = 401, response = Unauthorized), (status = 403, response = Forbidden),
        (status = 413, response = TooLarge), (status = 415, response = WrongType),
        (status = 422, response = Invalid), (status = 429, response = YourShare),
        (status = 503, response = Unavailable)))]
async fn upload(
    State(state): State<AppState>,
    who: SignedIn,
    req: Request,
) -> Result<(StatusCode, Json<PhotoInfo>), AppError> {
    let user = who.require(Role::Caregiver, "uploading a photo")?;
    // A place before the body is read: uploads read and checked at once are
    // bounded, in all and per person.
    let place = state.uploads.reserve(Asker::Person(user.id))?;
    let declared = req
        .headers()
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .map(|v| {
            v.split(';')
                .next()
                .unwrap_or("")
                .trim()
                .to_ascii_lowercase()
        })
        .unwrap_or_default();
    // A photo is what its bytes are: a WebP saved as .png is still a photo.
    // Only what is not an image (or over the limits) is refused.
    let bytes = body_bytes(req, &state).await?;
    let turn = place.turn().await;
    let (mime, w, h) = probe(&bytes).await?.map_err(image_error)?;
    drop(turn);
    let mut info = state.store.put_photo(&bytes, mime, w, h).await?;
    let generic = matches!(declared.as_str(), "" | "application/octet-stream");
    if !generic && declared != mime {
        info.note = Some(format!(
            "sent as {declared}, but the file is {mime}: MARS read it by its content"
        ));
    }
    Ok((StatusCode::CREATED, Json(info)))
}

/// An image's type and size, read (and the image decoded whole, within
/// the limits) off the async threads.
pub(crate) async fn probe(
    bytes: &[u8],
) -> Result<Result<(&'static str, u32, u32), ImageError>, AppError> {
    let checked = bytes.to_vec();
    tokio::task::spawn_blocking(move || image_input::probe(&checked))
        .await
        .map_err(|e| AppError::Internal(e.to_string()))
}

/// A stored photo's bytes.
#[utoipa::path(get, path = "/photos/{hash}", tag = "caregiver", security(("session" = [])),
    params(("hash" = String, Path, description = "SHA-256 of the bytes, hex")),
    responses((status = 200, description = "the image", content(
            (Vec<u8> = "image/jpeg"), (Vec<u8> = "image/png"), (Vec<u8> = "image/webp"))),
        (status = 401, response = Unauthorized), (status = 404, response = NotFound)))]
async fn photo(
    State(state): State<AppState>,
    _who: SignedIn,
    ApiPath(hash): ApiPath<String>,
) -> Result<Response, AppError> {
    let info = state
        .store
        .photo_info(&hash)
        .await?
        .ok_or_else(|| AppError::NotFound(format!("photo {hash} not found")))?;
    let size = u32::try_from(info.size_bytes)
        .map_err(|_| AppError::Internal(format!("photo {hash} is over 4 GiB")))?;
    Ok((
        [
            (header::CONTENT_TYPE, info.content_type),
            (header::CACHE_CONTROL, "private, max-age=600".into()),
            (header::CONTENT_LENGTH, size.to_string()),
        ],
        axum::body::Body::from_stream(photo_pieces(state.store.clone(), hash, size)),
    )
        .into_response())
}

/// A download's piece of a photo, bytes: a client that stops reading holds
/// one piece, not the photo. The database reads the whole stored value for
/// each piece, so pieces are not smaller than this (a 32 MiB photo is 32
/// reads).
const PIECE_BYTES: u32 = 1024 * 1024;

/// The `size` bytes of photo `hash`, read a piece at a time as the client
/// takes them. A photo gone mid-way (retention) ends the body with an error,
/// so the client sees a cut download, never a short photo.
fn photo_pieces(
    store: mars_storage::Store,
    hash: String,
    size: u32,
) -> impl futures_util::Stream<Item = Result<axum::body::Bytes, std::io::Error>> {
    futures_util::stream::try_unfold(0u32, move |at| {
        let (store, hash) = (store.clone(), hash.clone());
        async move {
            if at >= size {
                return Ok(None);
            }
            let len = PIECE_BYTES.min(size - at);
            let piece = store
                .photo_piece(&hash, at, len)
                .await
                .map_err(std::io::Error::other)?
                .filter(|p| p.len() == len as usize)
                .ok_or_else(|| std::io::Error::other(format!("photo {hash} changed while sent")))?;
            Ok(Some((axum::body::Bytes::from(piece), at + len)))
        }
    })
}

pub(crate) async fn profile_of(
    state: &AppState,
    id: Option<i64>,
    kind: ProfileKind,
    preset: &str,
) -> Result<ProfileVersion, AppError> {
    let id = match id {
        Some(id) => id,
        None => state.store.profile_by_name(kind, preset).await?,
    };
    let v = state.store.latest_profile(id).await?;
    if v.kind != kind {
        return Err(AppError::Unprocessable(format!(
            "profile {id} is a {:?} profile, not a {kind:?} profile",
            v.kind
        )));
    }
    Ok(v)
}

/// An analysis through the service, off the async threads: the stored
/// photo (by hash, with its depth map) or a scene, and the two profiles.
/// Admitted (a place and a worker's turn) before the photo is read.
async fn run(
    state: &AppState,
    asker: Asker,
    photo: Option<(&str, Option<&DepthRequest>)>,
    scene: Option<SceneDescription>,
    person: &ProfileVersion,
    robot: &ProfileVersion,
    room: Option<RoomContext>,
) -> Result<mars_core::Report, AppError> {
    let (ProfileBody::Person(profile), ProfileBody::Robot(robot)) =
        (person.body.clone(), robot.body.clone())
    else {
        return Err(AppError::Unprocessable(
            "profile_id must name a person profile and robot_profile_id a robot profile".into(),
        ));
    };
    let admitted = state.analyses.admit(asker).await?;
    let subject = match (scene, photo) {
        (Some(s), _) => Subject::Scene(Box::new(s)),
        (None, Some((hash, depth))) => Subject::Photo(PhotoInput {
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
        (None, None) => {
            return Err(AppError::Unprocessable(
                "an analysis needs a photo (hash from /api/v1/photos) or a scene".into(),
            ));
        }
    };
    analyse_admitted(state, admitted, subject, *profile, robot, room).await
}

/// One analysis through the service for `asker`, once admitted (503 or
/// 429 at once when the line is full).
pub(crate) async fn analyse(
    state: &AppState,
    asker: Asker,
    subject: Subject,
    profile: mars_core::UserProfile,
    robot: mars_core::RobotProfile,
    room: Option<RoomContext>,
) -> Result<mars_core::Report, AppError> {
    let admitted = state.analyses.admit(asker).await?;
    analyse_admitted(state, admitted, subject, profile, robot, room).await
}

/// One admitted analysis, off the async threads. The worker's turn moves
/// into the blocking task, so it ends when the work does; if this future
/// is dropped first (the client hung up, the request timed out), the work
/// is told and stops at its next stage.
pub(crate) async fn analyse_admitted(
    state: &AppState,
    admitted: Admitted,
    subject: Subject,
    profile: mars_core::UserProfile,
    robot: mars_core::RobotProfile,
    room: Option<RoomContext>,
) -> Result<mars_core::Report, AppError> {
    let input = AnalysisInput {
        subject,
        profile,
        robot,
        ablation: Ablation::default(),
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
pub(crate) async fn store_analysis(
    state: &AppState,
    new: &NewAnalysis<'_>,
) -> Result<mars_wire::AnalysisRecord, AppError> {
    store_analysis_for(state, new, None).await
}

/// [`store_analysis`] for an analysis job: stored only while its lease
/// (job id, lease token) holds, and the job marked done with it.
pub(crate) async fn store_analysis_for(
    state: &AppState,
    new: &NewAnalysis<'_>,
    job: Option<(i64, &str)>,
) -> Result<mars_wire::AnalysisRecord, AppError> {
    let alerts = crate::alerting::policy::analysis_alerts(new.report);
    let record = match job {
        Some((id, token)) => {
            state
                .store
                .create_analysis_for_job(new, &alerts, id, token)
                .await?
        }
        None => state.store.create_analysis(new, &alerts).await?,
    };
    state
        .changes
        .publish(mars_wire::Change::Analysis { id: record.id });
    if !alerts.seen.is_empty() || !alerts.cleared.is_empty() {
        // Each alert the analysis raised, saw again or resolved, as it is now.
        match state.store.analysis_alerts(record.id).await {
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
pub(crate) async fn room_context(state: &AppState, id: i64) -> Result<RoomContext, AppError> {
    let info = state.store.room_info(id).await?;
    Ok(RoomContext {
        name: info.name,
        facts: state.store.room_facts(id).await?,
    })
}

/// The bytes of an uploaded photo or depth map.
async fn stored(state: &AppState, hash: &str, what: &str) -> Result<Vec<u8>, AppError> {
    Ok(state
        .store
        .photo_bytes(hash)
        .await?
        .ok_or_else(|| {
            AppError::NotFound(format!(
                "{what} {hash} not found: upload it to /api/v1/photos first"
            ))
        })?
        .1)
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
pub(super) fn depth_of(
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

/// Analyse a stored photo or a scene: perception, risks, the plan/evaluate loop; stored with every iteration; High risks raise alerts.
#[utoipa::path(post, path = "/analyses", tag = "caregiver", security(("session" = [], "csrf" = [])),
    request_body = NewAnalysisRequest,
    responses((status = 201, description = "analysed and stored", body = AnalysisRecord),
        (status = 400, response = BadRequest), (status = 401, response = Unauthorized),
        (status = 403, response = Forbidden), (status = 404, response = NotFound),
        (status = 415, response = WrongType), (status = 422, response = Invalid),
        (status = 429, response = YourShare), (status = 503, response = Unavailable)))]
async fn create(
    State(state): State<AppState>,
    who: SignedIn,
    ApiJson(req): ApiJson<NewAnalysisRequest>,
) -> Result<(StatusCode, Json<AnalysisRecord>), AppError> {
    let user = who.require(Role::Caregiver, "running an analysis")?;
    if req.photo.is_some() == req.scene.is_some() {
        return Err(AppError::Unprocessable(
            "give exactly one of photo and scene".into(),
        ));
    }
    let scene: Option<SceneDescription> = match &req.scene {
        Some(v) => Some(
            mars_core::parse_json(&v.to_string())
                .map_err(|e| AppError::Unprocessable(format!("invalid scene: {e}")))?,
        ),
        None => None,
    };
    if let Some(hash) = &req.photo
        && state.store.photo_info(hash).await?.is_none()
    {
        return Err(AppError::NotFound(format!(
            "photo {hash} not found: upload it to /api/v1/photos first"
        )));
    }
    let person = profile_of(&state, req.profile_id, ProfileKind::Person, "default").await?;
    let robot = profile_of(
        &state,
        req.robot_profile_id,
        ProfileKind::Robot,
        "assistant",
    )
    .await?;
    if req.depth.is_some() && req.photo.is_none() {
        return Err(AppError::Unprocessable(
            "a depth map goes with a photo, not with a scene".into(),
        ));
    }
    let room = match req.room_id {
        Some(id) => Some(room_context(&state, id).await?),
        None => None,
    };
    let report = run(
        &state,
        Asker::Person(user.id),
        req.photo.as_deref().map(|p| (p, req.depth.as_ref())),
        scene,
        &person,
        &robot,
        room,
    )
    .await?;
    let record = store_analysis(
        &state,
        &NewAnalysis {
            created_by: &user.actor(),
            parent_id: None,
            photo_hash: req.photo.as_deref(),
            depth_hash: req.depth.as_ref().map(|d| d.photo.as_str()),
            profile_version_id: person.version_id,
            robot_version_id: robot.version_id,
            report: &report,
            room_id: req.room_id,
        },
    )
    .await?;
    Ok((StatusCode::CREATED, Json(record)))
}

/// Re-run with other profiles; the old analysis stays and its draft plan becomes superseded.
#[utoipa::path(post, path = "/analyses/{id}/rerun", tag = "caregiver", security(("session" = [], "csrf" = [])),
    params(("id" = i64, Path, description = "the analysis")), request_body = RerunRequest,
    responses((status = 201, description = "the new analysis", body = AnalysisRecord),
        (status = 400, response = BadRequest), (status = 401, response = Unauthorized),
        (status = 403, response = Forbidden), (status = 404, response = NotFound),
        (status = 415, response = WrongType), (status = 422, response = Invalid),
        (status = 429, response = YourShare), (status = 503, response = Unavailable)))]
async fn rerun(
    State(state): State<AppState>,
    who: SignedIn,
    ApiPath(id): ApiPath<i64>,
    ApiJson(req): ApiJson<RerunRequest>,
) -> Result<(StatusCode, Json<AnalysisRecord>), AppError> {
    let user = who.require(Role::Caregiver, "re-running an analysis")?;
    let old = state.store.analysis(id).await?;
    let old_person = state.store.profile_version(old.profile_version_id).await?;
    let old_robot = state.store.profile_version(old.robot_version_id).await?;
    let person = profile_of(
        &state,
        Some(req.profile_id.unwrap_or(old_person.profile_id)),
        ProfileKind::Person,
        "default",
    )
    .await?;
    let robot = profile_of(
        &state,
        Some(req.robot_profile_id.unwrap_or(old_robot.profile_id)),
        ProfileKind::Robot,
        "assistant",
    )
    .await?;
    // The scene perceived before is reused: the same photo gives the same
    // scene, and a re-run only changes what is judged, not what was seen.
    let report = run(
        &state,
        Asker::Person(user.id),
        None,
        Some(old.report.scene.clone()),
        &person,
        &robot,
        None,
    )
    .await?;
    let record = store_analysis(
        &state,
        &NewAnalysis {
            created_by: &user.actor(),
            parent_id: Some(id),
            photo_hash: old.photo_hash.as_deref(),
            depth_hash: old.depth_hash.as_deref(),
            profile_version_id: person.version_id,
            robot_version_id: robot.version_id,
            report: &report,
            room_id: old.room_id,
        },
    )
    .await?;
    Ok((StatusCode::CREATED, Json(record)))
}

/// Correct and complete the scene: confirm, dismiss or relabel detections,
/// add missed hazards, set a posture, place the person, their goal or the
/// robot, give a doorway's width, answer unchecked families. All or none;
/// the analysis is re-run as a new version (the old one stays, its draft
/// plan superseded) and every correction is audited with who and when.
#[utoipa::path(post, path = "/analyses/{id}/corrections", tag = "caregiver", security(("session" = [], "csrf" = [])),
    params(("id" = i64, Path, description = "the analysis: its newest version")), request_body = CorrectionsRequest,
    responses((status = 201, description = "the new version and what changed", body = Corrected),
        (status = 400, response = BadRequest), (status = 401, response = Unauthorized),
        (status = 403, response = Forbidden), (status = 404, response = NotFound),
        (status = 409, description = "a newer version of this analysis exists: correct that one", body = mars_wire::ErrorBody),
        (status = 415, response = WrongType), (status = 422, response = Invalid),
        (status = 429, response = YourShare), (status = 503, response = Unavailable)))]
async fn correct(
    State(state): State<AppState>,
    who: SignedIn,
    ApiPath(id): ApiPath<i64>,
    ApiJson(req): ApiJson<CorrectionsRequest>,
) -> Result<(StatusCode, Json<Corrected>), AppError> {
    let user = who.require(Role::Caregiver, "correcting an analysis")?;
    let (record, changes) = apply_corrections(&state, user, id, &req).await?;
    Ok((
        StatusCode::CREATED,
        Json(Corrected {
            analysis: record,
            changes,
        }),
    ))
}

/// Applies `user`'s corrections to analysis `id`: the new version and what changed.
pub(super) async fn apply_corrections(
    state: &AppState,
    user: &mars_wire::User,
    id: i64,
    req: &CorrectionsRequest,
) -> Result<(AnalysisRecord, Vec<String>), AppError> {
    let actor = &user.actor();
    let old = state.store.analysis(id).await?;
    let newest = state.store.newest_version(old.root_id).await?;
    if newest != id {
        return Err(AppError::Conflict(format!(
            "analysis {id} has a newer version, {newest}: correct that one"
        )));
    }
    let now = mars_storage::now_ms();
    let applied = mars_core::correction::apply(&old.report.scene, &req.corrections, actor, now)
        .map_err(|e| AppError::Unprocessable(e.to_string()))?;
    let person = state.store.profile_version(old.profile_version_id).await?;
    let robot = state.store.profile_version(old.robot_version_id).await?;
    let person = profile_of(
        state,
        Some(person.profile_id),
        ProfileKind::Person,
        "default",
    )
    .await?;
    let robot = profile_of(
        state,
        Some(robot.profile_id),
        ProfileKind::Robot,
        "assistant",
    )
    .await?;
    if req.remember && old.room_id.is_none() {
        return Err(AppError::Unprocessable(
            "this analysis belongs to no room, so nothing can be remembered: upload the photo into a room".into(),
        ));
    }
    let mut report = run(
        state,
        Asker::Person(user.id),
        None,
        Some(applied.scene),
        &person,
        &robot,
        None,
    )
    .await?;
    // Facts first: a room that cannot take them refuses the whole request.
    if req.remember
        && let Some(room) = old.room_id
    {
        let facts = mars_core::room::facts_of(&old.report.scene, &req.corrections);
        if !facts.is_empty() {
            state.store.add_facts(room, &facts, actor).await?;
        }
    }
    let mut changes = applied.changes;
    changes.extend(report.risk_changes(&old.report));
    report.changes = changes.clone();
    let record = store_analysis(
        state,
        &NewAnalysis {
            created_by: actor,
            parent_id: Some(id),
            photo_hash: old.photo_hash.as_deref(),
            depth_hash: old.depth_hash.as_deref(),
            profile_version_id: person.version_id,
            robot_version_id: robot.version_id,
            report: &report,
            room_id: old.room_id,
        },
    )
    .await?;
    Ok((record, changes))
}

/// The hazard vocabulary: the labels a caregiver can draw a missed hazard
/// with or relabel a detection to, each with its category and family.
#[utoipa::path(get, path = "/vocabulary", tag = "caregiver", security(("session" = [])),
    responses((status = 200, description = "every label", body = Vec<VocabularyTerm>),
        (status = 401, response = Unauthorized)))]
async fn vocabulary(_who: SignedIn) -> Json<Vec<VocabularyTerm>> {
    Json(
        mars_core::hazard::VOCABULARY
            .iter()
            .map(|t| VocabularyTerm {
                label: t.label.into(),
                category: serde_json::to_value(t.category)
                    .ok()
                    .and_then(|v| v.as_str().map(str::to_owned))
                    .unwrap_or_default(),
                family: t.family.map(|f| f.slug().to_owned()),
                on_floor: t.on_floor,
            })
            .collect(),
    )
}

/// The newest analyses with their plan's state.
#[utoipa::path(get, path = "/analyses", tag = "caregiver", security(("session" = [])),
    responses((status = 200, description = "newest first, at most 100", body = Vec<AnalysisSummary>),
        (status = 401, response = Unauthorized)))]
async fn list(
    State(state): State<AppState>,
    _who: SignedIn,
) -> Result<Json<Vec<AnalysisSummary>>, AppError> {
    Ok(Json(state.store.analyses(100).await?))
}

/// One analysis: scene, ranked risks with the rule and numbers that fired, every iteration, the plan.
#[utoipa::path(get, path = "/analyses/{id}", tag = "caregiver", security(("session" = [])),
    params(("id" = i64, Path, description = "the analysis")),
    responses((status = 200, description = "the analysis", body = AnalysisRecord),
        (status = 400, response = BadRequest), (status = 401, response = Unauthorized),
        (status = 404, response = NotFound)))]
async fn one(
    State(state): State<AppState>,
    _who: SignedIn,
    ApiPath(id): ApiPath<i64>,
) -> Result<Json<AnalysisRecord>, AppError> {
    Ok(Json(state.store.analysis(id).await?))
}
