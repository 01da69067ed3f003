//! Rooms: `GET/POST /api/v1/rooms`, `GET /api/v1/rooms/{id}` (the room's
//! standing facts), `POST /api/v1/rooms/{id}/facts` and
//! `POST /api/v1/rooms/{id}/facts/{fact}/remove`, and
//! `POST /api/v1/rooms/{id}/erase`. Photos are uploaded into a
//! room (`room_id` of `POST /analyses`); its facts apply to each new analysis.

use super::auth::SignedIn;
use super::json::{ApiJson, ApiPath};
use super::openapi::{BadRequest, Conflict, Forbidden, Invalid, NotFound, Unauthorized, WrongType};
use crate::error::AppError;
use crate::state::AppState;
use axum::Json;
use axum::extract::State;
use axum::http::StatusCode;
use mars_wire::{NewFactsRequest, NewRoomRequest, RoomDetail, RoomInfo, RoomSummary};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

/// Most facts one request may add.
pub const MAX_FACTS_PER_REQUEST: usize = 100;

/// The routes under `/api/v1`.
pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(list, create))
        .routes(routes!(one))
        .routes(routes!(add_facts))
        .routes(routes!(remove_fact))
        .routes(routes!(erase))
}

/// Every room with its latest analysis and what is still unchecked there.
#[utoipa::path(get, path = "/rooms", tag = "caregiver", security(("session" = [])),
    responses((status = 200, description = "by name", body = Vec<RoomSummary>),
        (status = 401, response = Unauthorized)))]
async fn list(
    State(state): State<AppState>,
    _who: SignedIn,
) -> Result<Json<Vec<RoomSummary>>, AppError> {
    Ok(Json(state.store.rooms().list().await?))
}

/// Make a room.
#[utoipa::path(post, path = "/rooms", tag = "caregiver", security(("session" = [], "csrf" = [])),
    request_body = NewRoomRequest,
    responses((status = 201, description = "made", body = RoomInfo),
        (status = 400, response = BadRequest), (status = 401, response = Unauthorized),
        (status = 403, response = Forbidden), (status = 409, response = Conflict),
        (status = 415, response = WrongType), (status = 422, response = Invalid)))]
async fn create(
    State(state): State<AppState>,
    who: SignedIn,
    ApiJson(req): ApiJson<NewRoomRequest>,
) -> Result<(StatusCode, Json<RoomInfo>), AppError> {
    let user = &who.user;
    Ok((
        StatusCode::CREATED,
        Json(
            state
                .store
                .rooms()
                .create_room(&req.name, &user.actor())
                .await?,
        ),
    ))
}

/// A room and its standing facts in force.
#[utoipa::path(get, path = "/rooms/{id}", tag = "caregiver", security(("session" = [])),
    params(("id" = i64, Path, description = "the room")),
    responses((status = 200, description = "the room", body = RoomDetail),
        (status = 400, response = BadRequest), (status = 401, response = Unauthorized),
        (status = 404, response = NotFound)))]
async fn one(
    State(state): State<AppState>,
    _who: SignedIn,
    ApiPath(id): ApiPath<i64>,
) -> Result<Json<RoomDetail>, AppError> {
    Ok(Json(state.store.rooms().room(id).await?))
}

/// Add standing facts to a room; they apply to its next analyses.
#[utoipa::path(post, path = "/rooms/{id}/facts", tag = "caregiver", security(("session" = [], "csrf" = [])),
    params(("id" = i64, Path, description = "the room")), request_body = NewFactsRequest,
    responses((status = 201, description = "the room with its facts", body = RoomDetail),
        (status = 400, response = BadRequest), (status = 401, response = Unauthorized),
        (status = 403, response = Forbidden), (status = 404, response = NotFound),
        (status = 415, response = WrongType), (status = 422, response = Invalid)))]
async fn add_facts(
    State(state): State<AppState>,
    who: SignedIn,
    ApiPath(id): ApiPath<i64>,
    ApiJson(req): ApiJson<NewFactsRequest>,
) -> Result<(StatusCode, Json<RoomDetail>), AppError> {
    let user = &who.user;
    if req.facts.is_empty() || req.facts.len() > MAX_FACTS_PER_REQUEST {
        return Err(AppError::Unprocessable(format!(
            "between 1 and {MAX_FACTS_PER_REQUEST} facts are accepted, got {}",
            req.facts.len()
        )));
    }
    for (i, f) in req.facts.iter().enumerate() {
        check_fact(f).map_err(|e| AppError::Unprocessable(format!("facts[{i}]: {e}")))?;
    }
    state
        .store
        .rooms()
        .add_facts(id, &req.facts, &user.actor())
        .await?;
    Ok((
        StatusCode::CREATED,
        Json(state.store.rooms().room(id).await?),
    ))
}

/// What a fact needs to be applicable: finite, ordered boxes, a known label, a width, a reason.
fn check_fact(f: &mars_core::room::Fact) -> Result<(), String> {
    use mars_core::room::Fact;
    let finite_box = |b: &[f64; 4]| {
        b.iter()
            .all(|x| x.is_finite() && *x >= 0.0 && *x <= 100_000.0)
            && b[0] < b[2]
            && b[1] < b[3]
    };
    let known = |l: &str| {
        mars_core::hazard::term_of(l).is_some()
            || mars_core::coco::category_of(&l.trim().to_ascii_lowercase()).0
                != mars_core::scene::Category::Unknown
    };
    match f {
        Fact::Hazard { label, box_px } => {
            if !known(label) {
                return Err(format!(
                    "{label:?} is not a known label (GET /api/v1/vocabulary)"
                ));
            }
            if !finite_box(box_px) {
                return Err(format!("box_px {box_px:?} is not a box in pixels"));
            }
        }
        Fact::Doorway { box_px, width_m } => {
            if !finite_box(box_px) {
                return Err(format!("box_px {box_px:?} is not a box in pixels"));
            }
            if !(0.2..=5.0).contains(width_m) {
                return Err(format!(
                    "width_m must be between 0.2 and 5 m, got {width_m}"
                ));
            }
        }
        Fact::DismissedRegion {
            label,
            box_px,
            reason,
        } => {
            if label.trim().is_empty() || label.chars().count() > 100 {
                return Err("label must be 1 to 100 characters".into());
            }
            if !finite_box(box_px) {
                return Err(format!("box_px {box_px:?} is not a box in pixels"));
            }
            let n = reason.trim().chars().count();
            if n == 0 || n > mars_core::correction::MAX_REASON_CHARS {
                return Err(format!(
                    "a dismissed region needs a reason of 1 to {} characters",
                    mars_core::correction::MAX_REASON_CHARS
                ));
            }
        }
        Fact::PersonPlace { at_px } => {
            if !at_px
                .iter()
                .all(|x| x.is_finite() && *x >= 0.0 && *x <= 100_000.0)
            {
                return Err(format!("at_px {at_px:?} is not a point in pixels"));
            }
        }
        Fact::Answer { .. } => {}
    }
    Ok(())
}

/// Remove a fact: it stops applying (the row is kept, with who removed it).
#[utoipa::path(post, path = "/rooms/{id}/facts/{fact}/remove", tag = "caregiver", security(("session" = [], "csrf" = [])),
    params(("id" = i64, Path, description = "the room"), ("fact" = i64, Path, description = "the fact")),
    responses((status = 200, description = "the room with its facts", body = RoomDetail),
        (status = 400, response = BadRequest), (status = 401, response = Unauthorized),
        (status = 403, response = Forbidden), (status = 404, response = NotFound)))]
async fn remove_fact(
    State(state): State<AppState>,
    who: SignedIn,
    ApiPath((id, fact)): ApiPath<(i64, i64)>,
) -> Result<Json<RoomDetail>, AppError> {
    let user = &who.user;
    state
        .store
        .rooms()
        .remove_fact(id, fact, &user.actor())
        .await?;
    Ok(Json(state.store.rooms().room(id).await?))
}

/// Erase a room (caregiver) with everything MARS keeps of it: its analyses
/// with their plans and commands, its alerts with their timelines, its
/// watches, facts and robot assignments, and its photos unless something
/// kept uses them. Refused while an alert about it is not resolved or a
/// robot works on a plan made there. Audited with ids and counts.
#[utoipa::path(post, path = "/rooms/{id}/erase", tag = "caregiver", security(("session" = [], "csrf" = [])),
    params(("id" = i64, Path, description = "the room")),
    responses((status = 200, description = "erased", body = mars_wire::RoomErased),
        (status = 400, response = BadRequest), (status = 401, response = Unauthorized),
        (status = 403, response = Forbidden), (status = 404, response = NotFound),
        (status = 409, response = Conflict)))]
async fn erase(
    State(state): State<AppState>,
    who: SignedIn,
    ApiPath(id): ApiPath<i64>,
) -> Result<Json<mars_wire::RoomErased>, AppError> {
    let done = crate::service::retention::erase_room(&state.store, id, &who.user.actor()).await?;
    state.changes.publish(mars_wire::Change::Resync);
    Ok(Json(done))
}
