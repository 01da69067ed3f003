//! Robots from the caregiver's side: `GET /api/v1/robots` (queue state per
//! robot), `POST /api/v1/robots` (admin; the token is in this answer only),
//! `POST /api/v1/robots/{id}/stop` (any signed-in user: stopping must never
//! wait for the right account), `POST /api/v1/robots/{id}/resume` (caregiver)
//! and `POST /api/v1/robots/{id}/rooms` (admin: the rooms it files into).

use super::auth::SignedIn;
use super::json::{ApiJson, ApiPath};
use super::openapi::{BadRequest, Conflict, Forbidden, Invalid, NotFound, Unauthorized, WrongType};
use crate::error::AppError;
use crate::state::AppState;
use axum::Json;
use axum::extract::State;
use axum::http::StatusCode;
use mars_storage::robots::{RobotId, RoomsRefused};
use mars_wire::{
    Change, NewRobot, ProfileKind, Registered, Resumed, Revoked, RobotInfo, RobotRooms, Service,
    Stopped,
};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

/// The routes under `/api/v1/robots`.
pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(list, register))
        .routes(routes!(stop))
        .routes(routes!(resume))
        .routes(routes!(out_of_service))
        .routes(routes!(in_service))
        .routes(routes!(rotate))
        .routes(routes!(revoke))
        .routes(routes!(set_rooms))
}

/// Robots and their queues.
#[utoipa::path(get, path = "", tag = "caregiver", security(("session" = [])),
    responses((status = 200, description = "every robot", body = Vec<RobotInfo>),
        (status = 401, response = Unauthorized)))]
async fn list(
    State(state): State<AppState>,
    _who: SignedIn,
) -> Result<Json<Vec<RobotInfo>>, AppError> {
    Ok(Json(
        state
            .store
            .robots()
            .list(state.settings.heartbeat_limit_ms)
            .await?,
    ))
}

/// Register a robot (admin); the token is in this answer only and stored hashed.
#[utoipa::path(post, path = "", tag = "caregiver", security(("session" = [], "csrf" = [])),
    request_body = NewRobot,
    responses((status = 201, description = "registered", body = Registered),
        (status = 400, response = BadRequest), (status = 401, response = Unauthorized),
        (status = 403, response = Forbidden), (status = 409, response = Conflict),
        (status = 415, response = WrongType), (status = 422, response = Invalid)))]
async fn register(
    State(state): State<AppState>,
    who: SignedIn,
    ApiJson(req): ApiJson<NewRobot>,
) -> Result<(StatusCode, Json<Registered>), AppError> {
    let admin = &who.user;
    let name = req.name.trim();
    if name.is_empty() || name.len() > 100 {
        return Err(AppError::Unprocessable(
            "a robot name is 1-100 characters".into(),
        ));
    }
    if let Some(p) = req.profile_id
        && state.store.profiles().latest_profile(p).await?.kind != ProfileKind::Robot
    {
        return Err(AppError::Unprocessable(format!(
            "profile {p} is not a robot profile"
        )));
    }
    // Names are unique in the table; a taken one is a conflict, not a failure.
    let (id, token) = match state
        .store
        .robots()
        .register_robot_with(name, req.profile_id, &admin.actor())
        .await
    {
        Err(mars_storage::StoreError::Db(sqlx::Error::Database(d))) if d.is_unique_violation() => {
            return Err(AppError::Conflict(format!(
                "a robot named {name:?} exists already"
            )));
        }
        other => other?,
    };
    Ok((
        StatusCode::CREATED,
        Json(Registered {
            id: id.0,
            name: name.into(),
            token: token.expose().into(),
        }),
    ))
}

/// Emergency stop (any signed-in user): cancels its commands, alerts, refuses leases until resumed.
#[utoipa::path(post, path = "/{id}/stop", tag = "caregiver", security(("session" = [], "csrf" = [])),
    params(("id" = i64, Path, description = "the robot")),
    responses((status = 200, description = "stopped", body = Stopped),
        (status = 400, response = BadRequest), (status = 401, response = Unauthorized),
        (status = 403, response = Forbidden), (status = 404, response = NotFound)))]
async fn stop(
    State(state): State<AppState>,
    who: SignedIn,
    ApiPath(id): ApiPath<i64>,
) -> Result<Json<Stopped>, AppError> {
    if !state
        .store
        .robots()
        .emergency_stop(RobotId(id), &who.user.actor())
        .await?
    {
        return Err(AppError::NotFound(format!("robot {id} not found")));
    }
    // Its waiting poll answers 423 now.
    state.wakers.wake(id);
    state.changes.publish(Change::Robot { id });
    state.changes.publish(Change::Alert { alert: None });
    Ok(Json(Stopped { stopped: id }))
}

/// Lift an emergency stop (caregiver).
#[utoipa::path(post, path = "/{id}/resume", tag = "caregiver", security(("session" = [], "csrf" = [])),
    params(("id" = i64, Path, description = "the robot")),
    responses((status = 200, description = "resumed", body = Resumed),
        (status = 400, response = BadRequest), (status = 401, response = Unauthorized),
        (status = 403, response = Forbidden), (status = 404, response = NotFound)))]
async fn resume(
    State(state): State<AppState>,
    who: SignedIn,
    ApiPath(id): ApiPath<i64>,
) -> Result<Json<Resumed>, AppError> {
    let user = &who.user;
    if !state
        .store
        .robots()
        .resume_robot(RobotId(id), &user.actor())
        .await?
    {
        return Err(AppError::NotFound(format!("robot {id} not found")));
    }
    state.wakers.wake(id);
    state.changes.publish(Change::Robot { id });
    Ok(Json(Resumed { resumed: id }))
}

/// Take a robot out of service (caregiver): nothing is dispatched to it,
/// its queue waits, it is not deleted.
#[utoipa::path(post, path = "/{id}/out-of-service", tag = "caregiver", security(("session" = [], "csrf" = [])),
    params(("id" = i64, Path, description = "the robot")),
    responses((status = 200, description = "out of service", body = Service),
        (status = 400, response = BadRequest), (status = 401, response = Unauthorized),
        (status = 403, response = Forbidden), (status = 404, response = NotFound)))]
async fn out_of_service(
    State(state): State<AppState>,
    who: SignedIn,
    ApiPath(id): ApiPath<i64>,
) -> Result<Json<Service>, AppError> {
    set_service(&state, &who, id, false).await
}

/// Put a robot back in service (caregiver): its waiting commands are dispatched again.
#[utoipa::path(post, path = "/{id}/in-service", tag = "caregiver", security(("session" = [], "csrf" = [])),
    params(("id" = i64, Path, description = "the robot")),
    responses((status = 200, description = "in service", body = Service),
        (status = 400, response = BadRequest), (status = 401, response = Unauthorized),
        (status = 403, response = Forbidden), (status = 404, response = NotFound)))]
async fn in_service(
    State(state): State<AppState>,
    who: SignedIn,
    ApiPath(id): ApiPath<i64>,
) -> Result<Json<Service>, AppError> {
    set_service(&state, &who, id, true).await
}

async fn set_service(
    state: &AppState,
    who: &SignedIn,
    id: i64,
    in_service: bool,
) -> Result<Json<Service>, AppError> {
    let user = &who.user;
    if !state
        .store
        .robots()
        .set_in_service(RobotId(id), in_service, &user.actor())
        .await?
    {
        return Err(AppError::NotFound(format!("robot {id} not found")));
    }
    state.wakers.wake(id);
    state.changes.publish(Change::Robot { id });
    Ok(Json(Service {
        robot: id,
        in_service,
    }))
}

/// Give a robot a new token (admin); the old one stops working at once.
#[utoipa::path(post, path = "/{id}/token", tag = "caregiver", security(("session" = [], "csrf" = [])),
    params(("id" = i64, Path, description = "the robot")),
    responses((status = 200, description = "the new token, shown this once", body = Registered),
        (status = 400, response = BadRequest), (status = 401, response = Unauthorized),
        (status = 403, response = Forbidden), (status = 404, response = NotFound)))]
async fn rotate(
    State(state): State<AppState>,
    who: SignedIn,
    ApiPath(id): ApiPath<i64>,
) -> Result<Json<Registered>, AppError> {
    let admin = &who.user;
    let (name, token) = state
        .store
        .robots()
        .rotate_robot_token(RobotId(id), &admin.actor())
        .await?
        .ok_or_else(|| AppError::NotFound(format!("robot {id} not found")))?;
    Ok(Json(Registered {
        id,
        name,
        token: token.expose().into(),
    }))
}

/// Revoke a robot's token (admin): it cannot reach the robot API until given a new one.
#[utoipa::path(post, path = "/{id}/revoke", tag = "caregiver", security(("session" = [], "csrf" = [])),
    params(("id" = i64, Path, description = "the robot")),
    responses((status = 200, description = "revoked", body = Revoked),
        (status = 400, response = BadRequest), (status = 401, response = Unauthorized),
        (status = 403, response = Forbidden), (status = 404, response = NotFound)))]
async fn revoke(
    State(state): State<AppState>,
    who: SignedIn,
    ApiPath(id): ApiPath<i64>,
) -> Result<Json<Revoked>, AppError> {
    let admin = &who.user;
    if !state
        .store
        .robots()
        .revoke_robot_token(RobotId(id), &admin.actor())
        .await?
    {
        return Err(AppError::NotFound(format!("robot {id} not found")));
    }
    Ok(Json(Revoked { revoked: id }))
}

/// Set the rooms a robot may file observations into (admin), replacing the
/// ones it had: an observation into any other room is refused (403).
#[utoipa::path(post, path = "/{id}/rooms", tag = "caregiver", security(("session" = [], "csrf" = [])),
    params(("id" = i64, Path, description = "the robot")),
    request_body = RobotRooms,
    responses((status = 200, description = "the rooms it files into now", body = RobotRooms),
        (status = 400, response = BadRequest), (status = 401, response = Unauthorized),
        (status = 403, response = Forbidden), (status = 404, response = NotFound),
        (status = 415, response = WrongType), (status = 422, response = Invalid)))]
async fn set_rooms(
    State(state): State<AppState>,
    who: SignedIn,
    ApiPath(id): ApiPath<i64>,
    ApiJson(req): ApiJson<RobotRooms>,
) -> Result<Json<RobotRooms>, AppError> {
    let admin = &who.user;
    let rooms = match state
        .store
        .robots()
        .set_robot_rooms(RobotId(id), &req.room_ids, &admin.actor())
        .await?
    {
        Ok(rooms) => rooms,
        Err(RoomsRefused::NoRobot) => {
            return Err(AppError::NotFound(format!("robot {id} not found")));
        }
        Err(RoomsRefused::NoRoom(room)) => {
            return Err(AppError::Unprocessable(format!(
                "room {room} does not exist"
            )));
        }
    };
    state.changes.publish(Change::Robot { id });
    Ok(Json(RobotRooms { room_ids: rooms }))
}
