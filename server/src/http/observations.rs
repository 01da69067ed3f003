//! `POST /api/v1/robot/observations`: a robot files what its camera sees
//! (a photo, optionally a depth image with its camera matrix, the camera's
//! and its own pose in its map). It becomes an analysis through the same
//! service as an upload, with the robot's position known; High risks raise
//! caregiver alerts and the draft plan waits for approval like any other.
//! This module reads the parts; `service::observations` files them.

use super::openapi::{
    BadRequest, Invalid, NotFound, TooLarge, TooOften, Unauthorized, Unavailable,
};
use super::robot_api::AuthRobot;
use crate::admission::Asker;
use crate::error::AppError;
use crate::service::observations::{self as service, Filed, Parts};
use crate::state::AppState;
use axum::Json;
use axum::extract::{Multipart, State};
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use mars_perception::image_input;
use mars_wire::{Observation, ObservationAnswer, ObservationQueued};

/// Longest `observation` part, bytes.
pub const MAX_OBSERVATION_BYTES: usize = 16 * 1024;

/// A part's bytes, at most `max` (the form adapter's reader, its refusals as API errors).
async fn bounded(
    f: &mut axum::extract::multipart::Field<'_>,
    max: usize,
    what: &str,
) -> Result<Vec<u8>, AppError> {
    super::json::bounded_bytes(f, max, what)
        .await
        .map_err(|(status, message)| {
            if status == StatusCode::PAYLOAD_TOO_LARGE {
                AppError::TooLarge(message)
            } else {
                AppError::BadRequest(message)
            }
        })
}

/// Reads the multipart body: `observation` (JSON), `photo`, optional `depth`; nothing else.
async fn read_parts(mut m: Multipart) -> Result<Parts, AppError> {
    let broke = |e: axum::extract::multipart::MultipartError| {
        AppError::BadRequest(format!("the upload broke off: {e}"))
    };
    let (mut observation, mut photo, mut depth) = (None, None, None);
    while let Some(mut f) = m.next_field().await.map_err(broke)? {
        let name = f.name().unwrap_or("").to_owned();
        let slot = match name.as_str() {
            "observation" => &mut observation,
            "photo" => &mut photo,
            "depth" => &mut depth,
            other => {
                return Err(AppError::Unprocessable(format!(
                    "unknown part {other:?}: an observation has the parts observation (JSON), photo and, optionally, depth"
                )));
            }
        };
        if slot.is_some() {
            return Err(AppError::Unprocessable(format!(
                "the part {name:?} is given twice"
            )));
        }
        let max = if name == "observation" {
            MAX_OBSERVATION_BYTES
        } else {
            image_input::MAX_BYTES
        };
        *slot = Some(bounded(&mut f, max, &name).await?);
    }
    let observation = observation.ok_or_else(|| {
        AppError::Unprocessable("the part \"observation\" (JSON) is missing".into())
    })?;
    let text = std::str::from_utf8(&observation)
        .map_err(|_| AppError::Unprocessable("observation: not UTF-8 text".into()))?;
    let observation: Observation = mars_core::parse_json(text)
        .map_err(|e| AppError::Unprocessable(format!("observation: {e}")))?;
    let photo = photo
        .filter(|p| !p.is_empty())
        .ok_or_else(|| AppError::Unprocessable("the part \"photo\" is missing or empty".into()))?;
    Ok(Parts {
        observation,
        photo,
        depth,
    })
}

/// File an observation: multipart parts `observation` (JSON, below),
/// `photo` (JPEG, PNG or WebP) and optionally `depth` (a 16-bit PNG, with
/// `observation.depth` saying its encoding and camera). It is analysed like
/// an upload, with the robot's position and the map frame known: the draft
/// plan's commands come in that frame once approved. A frame answering a
/// watch's `observe` command (`watch_id`) is compared with the watch's
/// last one first: unchanged, it is recorded without the models (201,
/// `unchanged`); changed, it is queued for a worker (202). At most the
/// server's `observations_per_min` a robot (429 past it).
#[utoipa::path(post, path = "/observations", tag = "robot", security(("robotToken" = [])),
    request_body(content = Observation, content_type = "multipart/form-data",
        description = "parts: observation (this JSON), photo, depth (optional)"),
    responses((status = 201, description = "analysed and stored; the plan waits for approval (for a watch's frame unchanged since its last: `unchanged`, no model ran)", body = ObservationAnswer),
        (status = 202, description = "a watch's frame that changed: queued for analysis", body = ObservationQueued),
        (status = 400, response = BadRequest), (status = 401, response = Unauthorized),
        (status = 404, response = NotFound), (status = 413, response = TooLarge),
        (status = 422, response = Invalid), (status = 429, response = TooOften),
        (status = 503, response = Unavailable)))]
pub(super) async fn observe(
    State(state): State<AppState>,
    AuthRobot(robot): AuthRobot,
    m: Multipart,
) -> Result<Response, AppError> {
    let now = mars_storage::now_ms();
    service::admit(&state, robot, now).await?;
    // A place in the analysis line before the body is read: bodies read
    // at once are bounded, in all and per robot.
    let place = state.analyses.reserve(Asker::Robot(robot.0))?;
    let parts = read_parts(m).await?;
    Ok(
        match service::file(&state, robot, place, parts, now).await? {
            Filed::Analysed(a) | Filed::Unchanged(a) => {
                (StatusCode::CREATED, Json(a)).into_response()
            }
            Filed::Queued(q) => (StatusCode::ACCEPTED, Json(q)).into_response(),
        },
    )
}
