//! Photos and analyses: `POST /api/v1/photos` (the raw image as the body,
//! stored by content hash), `GET /api/v1/photos/{hash}`, and
//! `POST /api/v1/analyses` (perception, risk, the plan/evaluate loop; stored
//! with every iteration), `GET /api/v1/analyses[/{id}]`,
//! `POST /api/v1/analyses/{id}/rerun` (same photo or scene, other profile
//! versions; the old analysis stays, its draft plan is superseded), and
//! `POST /api/v1/analyses/trial` (agents switched off; answered, not kept).

use super::auth::SignedIn;
use super::json::{ApiJson, ApiPath, body_bytes};
use super::openapi::{
    BadRequest, Forbidden, Invalid, NotFound, TooLarge, Unauthorized, Unavailable, WrongType,
    YourShare,
};
use crate::admission::Asker;
use crate::analyzer::RoomContext;
use crate::error::AppError;
use crate::service::analysis::{
    Looked, analyse_stored, image_error, probe, profile_of, room_context, store_analysis,
};
use crate::state::AppState;
use axum::Json;
use axum::extract::{Request, State};
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use mars_core::Ablation;
use mars_storage::plans::NewAnalysis;
use mars_wire::{
    AnalysisRecord, AnalysisSummary, Corrected, CorrectionsRequest, NewAnalysisRequest,
    PhotoErased, PhotoInfo, ProfileKind, ProfileVersion, RerunRequest, Subject, TrialRequest,
    VocabularyTerm,
};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

/// The photo routes: their body limit is the image limit, not the JSON one.
pub fn photo_routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(upload))
        .routes(routes!(photo))
        .routes(routes!(erase_photo))
}

/// The analysis routes.
pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(list, create))
        .routes(routes!(trial))
        .routes(routes!(one))
        .routes(routes!(rerun))
        .routes(routes!(correct))
        .routes(routes!(vocabulary))
        .routes(routes!(erase_analysis))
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
    let user = &who.user;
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
    let mut info = state.store.photos().put_photo(&bytes, mime, w, h).await?;
    let generic = matches!(declared.as_str(), "" | "application/octet-stream");
    if !generic && declared != mime {
        info.note = Some(format!(
            "sent as {declared}, but the file is {mime}: MARS read it by its content"
        ));
    }
    Ok((StatusCode::CREATED, Json(info)))
}

/// A stored photo's bytes.
#[utoipa::path(get, path = "/photos/{hash}", tag = "caregiver", security(("session" = [])),
    params(("hash" = String, Path, description = "SHA-256 of the bytes, hex")),
    responses((status = 200, description = "the image", content(
            (Vec<u8> = "image/jpeg"), (Vec<u8> = "image/png"), (Vec<u8> = "image/webp"))),
        (status = 401, response = Unauthorized), (status = 404, response = NotFound),
        (status = 410, response = super::openapi::Gone)))]
async fn photo(
    State(state): State<AppState>,
    _who: SignedIn,
    ApiPath(hash): ApiPath<String>,
) -> Result<Response, AppError> {
    let Some(info) = state.store.photos().photo_info(&hash).await? else {
        return Err(crate::service::retention::missing(&state.store, &hash, "photo").await);
    };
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

/// Erases a photo by hand (caregiver): its bytes go now, as under retention;
/// the analyses that used it keep their scene, risks and plan. Audited with
/// the hash, never the content.
#[utoipa::path(post, path = "/photos/{hash}/erase", tag = "caregiver", security(("session" = [], "csrf" = [])),
    params(("hash" = String, Path, description = "SHA-256 of the bytes, hex")),
    responses((status = 200, description = "erased", body = PhotoErased),
        (status = 401, response = Unauthorized), (status = 403, response = Forbidden),
        (status = 404, response = NotFound), (status = 410, response = super::openapi::Gone)))]
async fn erase_photo(
    State(state): State<AppState>,
    who: SignedIn,
    ApiPath(hash): ApiPath<String>,
) -> Result<Json<PhotoErased>, AppError> {
    Ok(Json(
        crate::service::retention::erase(&state.store, &hash, &who.user.actor()).await?,
    ))
}

/// Erases an analysis by hand (caregiver): every version of it, their
/// plans and those plans' commands, and its photos unless another analysis
/// uses them; alerts that named it keep their words. Refused while a robot
/// works on one of its plans. Audited with the ids and counts.
#[utoipa::path(post, path = "/analyses/{id}/erase", tag = "caregiver", security(("session" = [], "csrf" = [])),
    params(("id" = i64, Path, description = "the analysis (any version)")),
    responses((status = 200, description = "erased", body = mars_wire::AnalysisErased),
        (status = 400, response = BadRequest), (status = 401, response = Unauthorized),
        (status = 403, response = Forbidden), (status = 404, response = NotFound),
        (status = 409, response = super::openapi::Conflict)))]
async fn erase_analysis(
    State(state): State<AppState>,
    who: SignedIn,
    ApiPath(id): ApiPath<i64>,
) -> Result<Json<mars_wire::AnalysisErased>, AppError> {
    let done =
        crate::service::retention::erase_analysis(&state.store, id, &who.user.actor()).await?;
    state.changes.publish(mars_wire::Change::Resync);
    Ok(Json(done))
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
                .photos()
                .photo_piece(&hash, at, len)
                .await
                .map_err(std::io::Error::other)?
                .filter(|p| p.len() == len as usize)
                .ok_or_else(|| std::io::Error::other(format!("photo {hash} changed while sent")))?;
            Ok(Some((axum::body::Bytes::from(piece), at + len)))
        }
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
    let user = &who.user;
    let asked = asked(&state, &req).await?;
    let report = analyse_stored(
        &state,
        Asker::Person(user.id),
        asked.looked,
        &asked.person,
        &asked.robot,
        asked.room,
        Ablation::default(),
    )
    .await?;
    let record = store_analysis(
        &state,
        &NewAnalysis {
            created_by: &user.actor().to_string(),
            parent_id: None,
            photo_hash: req.photo.as_deref(),
            depth_hash: req.depth.as_ref().map(|d| d.photo.as_str()),
            profile_version_id: asked.person.version_id,
            robot_version_id: asked.robot.version_id,
            report: &report,
            room_id: req.room_id,
        },
    )
    .await?;
    Ok((StatusCode::CREATED, Json(record)))
}

/// What an analysis request asks for, checked: exactly one of a stored
/// photo and a parsed scene, a depth map only with a photo, the profiles'
/// newest versions, and the room's facts.
struct Asked<'a> {
    looked: Looked<'a>,
    person: ProfileVersion,
    robot: ProfileVersion,
    room: Option<RoomContext>,
}

async fn asked<'a>(state: &AppState, req: &'a NewAnalysisRequest) -> Result<Asked<'a>, AppError> {
    let looked = match (&req.photo, &req.scene) {
        (Some(hash), None) => {
            if state.store.photos().photo_info(hash).await?.is_none() {
                return Err(crate::service::retention::missing(&state.store, hash, "photo").await);
            }
            Looked::Photo(hash, req.depth.as_ref())
        }
        (None, Some(v)) => {
            if req.depth.is_some() {
                return Err(AppError::Unprocessable(
                    "a depth map goes with a photo, not with a scene".into(),
                ));
            }
            Looked::Scene(Box::new(mars_core::parse_json(&v.to_string()).map_err(
                |e| AppError::Unprocessable(format!("invalid scene: {e}")),
            )?))
        }
        _ => {
            return Err(AppError::Unprocessable(
                "give exactly one of photo and scene".into(),
            ));
        }
    };
    let person = profile_of(state, req.profile_id, ProfileKind::Person, "default").await?;
    let robot = profile_of(state, req.robot_profile_id, ProfileKind::Robot, "assistant").await?;
    let room = match req.room_id {
        Some(id) => Some(room_context(state, id).await?),
        None => None,
    };
    Ok(Asked {
        looked,
        person,
        robot,
        room,
    })
}

/// Analyse with agents switched off, to see what each adds: the report is answered and kept nowhere, so it raises and resolves no alert and leaves no plan to approve. Audited as `trial` with the agents that were off.
#[utoipa::path(post, path = "/analyses/trial", tag = "caregiver", security(("session" = [], "csrf" = [])),
    request_body = TrialRequest,
    responses((status = 200, description = "the report, not stored", body = Object),
        (status = 400, response = BadRequest), (status = 401, response = Unauthorized),
        (status = 403, response = Forbidden), (status = 404, response = NotFound),
        (status = 415, response = WrongType), (status = 422, response = Invalid),
        (status = 429, response = YourShare), (status = 503, response = Unavailable)))]
async fn trial(
    State(state): State<AppState>,
    who: SignedIn,
    ApiJson(req): ApiJson<TrialRequest>,
) -> Result<Json<mars_core::Report>, AppError> {
    let user = &who.user;
    let asked = asked(&state, &req.analysis).await?;
    let subject = match &asked.looked {
        Looked::Photo(hash, _) => format!("photo:{hash}"),
        Looked::Scene(_) => "scene".to_owned(),
    };
    let report = analyse_stored(
        &state,
        Asker::Person(user.id),
        asked.looked,
        &asked.person,
        &asked.robot,
        asked.room,
        req.agents,
    )
    .await?;
    let off: Vec<String> = req.agents.off().iter().map(|s| s.to_string()).collect();
    let detail = if off.is_empty() {
        "every agent on".to_owned()
    } else {
        format!("off: {}", off.join(", "))
    };
    state
        .store
        .audit(&user.actor(), "trial", &Subject::from(subject), &detail)
        .await?;
    Ok(Json(report))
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
    let user = &who.user;
    let old = state.store.plans().analysis(id).await?;
    let old_person = state
        .store
        .profiles()
        .profile_version(old.profile_version_id)
        .await?;
    let old_robot = state
        .store
        .profiles()
        .profile_version(old.robot_version_id)
        .await?;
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
    let report = analyse_stored(
        &state,
        Asker::Person(user.id),
        Looked::Scene(Box::new(old.report.scene.clone())),
        &person,
        &robot,
        None,
        Ablation::default(),
    )
    .await?;
    let record = store_analysis(
        &state,
        &NewAnalysis {
            created_by: &user.actor().to_string(),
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
    let user = &who.user;
    if let Some(why) =
        crate::service::access::corrections_refusal(user, &req.corrections, req.remember)
    {
        return Err(AppError::Forbidden(why));
    }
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
    let actor = &user.actor().to_string();
    let old = state.store.plans().analysis(id).await?;
    let newest = state.store.plans().newest_version(old.root_id).await?;
    if newest != id {
        return Err(AppError::Conflict(format!(
            "analysis {id} has a newer version, {newest}: correct that one"
        )));
    }
    let now = mars_storage::now_ms();
    let applied = mars_core::correction::apply(&old.report.scene, &req.corrections, actor, now)
        .map_err(|e| AppError::Unprocessable(e.to_string()))?;
    let person = state
        .store
        .profiles()
        .profile_version(old.profile_version_id)
        .await?;
    let robot = state
        .store
        .profiles()
        .profile_version(old.robot_version_id)
        .await?;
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
    let mut report = analyse_stored(
        state,
        Asker::Person(user.id),
        Looked::Scene(Box::new(applied.scene)),
        &person,
        &robot,
        None,
        Ablation::default(),
    )
    .await?;
    // Facts first: a room that cannot take them refuses the whole request.
    if req.remember
        && let Some(room) = old.room_id
    {
        let facts = mars_core::room::facts_of(&old.report.scene, &req.corrections);
        if !facts.is_empty() {
            state
                .store
                .rooms()
                .add_facts(room, &facts, &user.actor())
                .await?;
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
    Ok(Json(state.store.plans().analyses(100).await?))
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
    Ok(Json(state.store.plans().analysis(id).await?))
}
