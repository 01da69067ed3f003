//! Caregiver sign-in: a session cookie (`HttpOnly`, `SameSite=Strict`,
//! `Secure` unless configured off for plain-HTTP development) and a
//! per-session CSRF token that every state-changing request must echo in
//! the `X-CSRF-Token` header. A cross-site page can neither read the token
//! nor, with `SameSite=Strict`, send the cookie; login itself takes only
//! `application/json`, which a cross-site form cannot send.

use super::json::{ApiJson, ApiPath};
use super::openapi::{BadRequest, Forbidden, Invalid, NotFound, TooMany, Unauthorized, WrongType};
pub use super::openapi::{COOKIE, CSRF_HEADER};
use crate::error::AppError;
use crate::service::access;
use crate::state::AppState;
use axum::Json;
use axum::extract::{FromRequestParts, State};
use axum::http::request::Parts;
use axum::http::{HeaderMap, HeaderValue, Method, header};
use axum::response::{IntoResponse, Response};
use mars_storage::users::{SESSION_MS, User};
use mars_wire::{
    LoginRequest, PasswordChange, SessionEntry, SessionInfo, SessionsEnded, SignedOut,
};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

/// The routes under `/api/v1/auth`.
pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(login))
        .routes(routes!(logout))
        .routes(routes!(me))
        .routes(routes!(password))
        .routes(routes!(logout_everywhere))
        .routes(routes!(sessions))
        .routes(routes!(end_session))
}

/// The session token in the request's cookies.
fn session_token(headers: &HeaderMap) -> Option<&str> {
    cookie_value(headers, COOKIE)
}

/// The value of the cookie `name` among the request's cookies.
pub(super) fn cookie_value<'h>(headers: &'h HeaderMap, name: &str) -> Option<&'h str> {
    headers
        .get_all(header::COOKIE)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(';'))
        .filter_map(|kv| kv.trim().split_once('='))
        .find(|(k, _)| *k == name)
        .map(|(_, v)| v)
}

/// The address the request came from, when the server knows it (a socket
/// peer; the form adapters pass theirs on), as limits count it: an IPv6
/// address by its /64, the block one household or host is given, so that
/// moving within it does not make a new address. Behind a reverse proxy
/// this is the proxy's.
pub struct ClientAddr(pub Option<std::net::IpAddr>);

impl<S: Send + Sync> FromRequestParts<S> for ClientAddr {
    type Rejection = std::convert::Infallible;

    async fn from_request_parts(parts: &mut Parts, _: &S) -> Result<Self, Self::Rejection> {
        Ok(ClientAddr(
            parts
                .extensions
                .get::<axum::extract::ConnectInfo<std::net::SocketAddr>>()
                .map(|c| crate::http::listen::address_key(c.0.ip())),
        ))
    }
}

/// Whether the request carries a live session (for answers that say more
/// to a signed-in user).
pub async fn has_session(state: &AppState, headers: &HeaderMap) -> bool {
    match session_token(headers) {
        Some(t) => matches!(state.store.users().session(t).await, Ok(Some(_))),
        None => false,
    }
}

/// Compares without stopping at the first difference.
fn same(a: &str, b: &str) -> bool {
    a.len() == b.len()
        && a.bytes()
            .zip(b.bytes())
            .fold(0u8, |acc, (x, y)| acc | (x ^ y))
            == 0
}

/// A signed-in user. On POST, PUT, PATCH and DELETE the CSRF header must
/// match the session's token, or the request is refused with 403. The
/// gate ([`super::gate`]) reads it once per request, before the body, and
/// hands it to the handler.
#[derive(Clone)]
pub struct SignedIn {
    /// Who.
    pub user: User,
    /// The session's CSRF token.
    pub csrf: String,
    token: String,
}

impl SignedIn {
    /// The session's token (to check later that it is still in force).
    pub fn token(&self) -> &str {
        &self.token
    }

    /// The session of a request's head: 401 without a live one, 403 when
    /// it changes state without the session's CSRF token.
    pub async fn of(parts: &Parts, state: &AppState) -> Result<Self, AppError> {
        let token = session_token(&parts.headers)
            .ok_or_else(|| AppError::Unauthorized("sign in first".into()))?
            .to_owned();
        let (user, csrf) =
            state.store.users().session(&token).await?.ok_or_else(|| {
                AppError::Unauthorized("the session has ended: sign in again".into())
            })?;
        let changes_state = !matches!(parts.method, Method::GET | Method::HEAD | Method::OPTIONS);
        if changes_state {
            let sent = parts
                .headers
                .get(CSRF_HEADER)
                .and_then(|v| v.to_str().ok())
                .unwrap_or("");
            if !same(sent, &csrf) {
                return Err(AppError::Forbidden(
                    "missing or wrong CSRF token: send the session's csrf_token in X-CSRF-Token"
                        .into(),
                ));
            }
        }
        Ok(SignedIn { user, csrf, token })
    }
}

impl FromRequestParts<AppState> for SignedIn {
    type Rejection = AppError;

    async fn from_request_parts(parts: &mut Parts, state: &AppState) -> Result<Self, AppError> {
        match parts.extensions.remove::<SignedIn>() {
            Some(who) => Ok(who),
            None => SignedIn::of(parts, state).await,
        }
    }
}

fn cookie(state: &AppState, value: &str, max_age_s: i64) -> Result<HeaderValue, AppError> {
    named_cookie(state, COOKIE, value, max_age_s)
}

/// An HttpOnly, same-site cookie `name` for the whole site.
fn named_cookie(
    state: &AppState,
    name: &str,
    value: &str,
    max_age_s: i64,
) -> Result<HeaderValue, AppError> {
    let secure = if state.settings.secure_cookies {
        "; Secure"
    } else {
        ""
    };
    HeaderValue::from_str(&format!(
        "{name}={value}; HttpOnly; SameSite=Strict; Path=/; Max-Age={max_age_s}{secure}"
    ))
    .map_err(|e| AppError::Internal(e.to_string()))
}

/// Sign in; sets the HttpOnly session cookie and returns the CSRF token.
#[utoipa::path(post, path = "/login", tag = "caregiver", security(()), request_body = LoginRequest,
    responses((status = 200, description = "signed in", body = SessionInfo),
        (status = 400, response = BadRequest), (status = 401, response = Unauthorized),
        (status = 415, response = WrongType), (status = 422, response = Invalid),
        (status = 429, response = TooMany)))]
async fn login(
    State(state): State<AppState>,
    ClientAddr(source): ClientAddr,
    headers: axum::http::HeaderMap,
    ApiJson(body): ApiJson<LoginRequest>,
) -> Result<Response, AppError> {
    // A browser this account signed in from before has its own count.
    let device = cookie_value(&headers, super::device::COOKIE)
        .and_then(|v| state.device_key.check(&body.username, v));
    let (user, session) = crate::service::accounts::login(
        &state.store,
        &body.username,
        &body.password,
        source,
        device.as_deref(),
        headers
            .get(header::USER_AGENT)
            .and_then(|v| v.to_str().ok())
            .unwrap_or(""),
    )
    .await?;
    let device_cookie = state.device_key.issue(&user.username);
    let mut res = Json(session_info(&state, user, session.csrf)).into_response();
    res.headers_mut().insert(
        header::SET_COOKIE,
        cookie(&state, &session.token, SESSION_MS / 1000)?,
    );
    res.headers_mut().append(
        header::SET_COOKIE,
        named_cookie(
            &state,
            super::device::COOKIE,
            &device_cookie,
            super::device::MAX_AGE_S,
        )?,
    );
    Ok(res)
}

/// Sign out.
#[utoipa::path(post, path = "/logout", tag = "caregiver", security(("session" = [], "csrf" = [])),
    responses((status = 200, description = "signed out", body = SignedOut),
        (status = 401, response = Unauthorized), (status = 403, response = Forbidden)))]
async fn logout(State(state): State<AppState>, who: SignedIn) -> Result<Response, AppError> {
    state.store.users().logout(&who.token, &who.user).await?;
    state
        .changes
        .publish(mars_wire::Change::SessionsEnded { user: who.user.id });
    let mut res = Json(SignedOut { signed_out: true }).into_response();
    res.headers_mut()
        .insert(header::SET_COOKIE, cookie(&state, "", 0)?);
    Ok(res)
}

/// Who is signed in, and the CSRF token.
#[utoipa::path(get, path = "/me", tag = "caregiver", security(("session" = [])),
    responses((status = 200, description = "the session", body = SessionInfo),
        (status = 401, response = Unauthorized)))]
async fn me(State(state): State<AppState>, who: SignedIn) -> Json<SessionInfo> {
    Json(session_info(&state, who.user, who.csrf))
}

/// The session as the pages read it: who, their roles, the CSRF token, and
/// the rights that depend on the viewers' settings.
fn session_info(state: &AppState, user: User, csrf_token: String) -> SessionInfo {
    let rights = state.settings.viewers;
    let may = |path| access::may(&user.roles, rights, &Method::POST, path);
    SessionInfo {
        may_acknowledge: may("/api/v1/alerts/{id}/acknowledge"),
        may_answer: may("/api/v1/analyses/{id}/corrections"),
        username: user.username,
        roles: user.roles,
        csrf_token,
    }
}

/// Change the password (the current one is checked); every other session ends.
#[utoipa::path(post, path = "/password", tag = "caregiver", security(("session" = [], "csrf" = [])),
    request_body = PasswordChange,
    responses((status = 200, description = "changed; other sessions ended", body = SessionsEnded),
        (status = 400, response = BadRequest), (status = 401, response = Unauthorized),
        (status = 403, response = Forbidden), (status = 415, response = WrongType),
        (status = 422, response = Invalid), (status = 429, response = TooMany)))]
async fn password(
    State(state): State<AppState>,
    who: SignedIn,
    ApiJson(body): ApiJson<PasswordChange>,
) -> Result<Json<SessionsEnded>, AppError> {
    let ended = crate::service::accounts::change_password(
        &state.store,
        &who.user,
        &body.current_password,
        &body.new_password,
        &who.token,
    )
    .await
    .map_err(|e| match e {
        mars_storage::users::AccountError::BadCredentials => {
            AppError::Unauthorized("the current password is wrong".into())
        }
        other => other.into(),
    })?;
    state
        .changes
        .publish(mars_wire::Change::SessionsEnded { user: who.user.id });
    Ok(Json(SessionsEnded { ended }))
}

/// Sign out everywhere: every session of this account ends, this one too.
#[utoipa::path(post, path = "/logout-everywhere", tag = "caregiver", security(("session" = [], "csrf" = [])),
    responses((status = 200, description = "every session ended", body = SessionsEnded),
        (status = 401, response = Unauthorized), (status = 403, response = Forbidden)))]
async fn logout_everywhere(
    State(state): State<AppState>,
    who: SignedIn,
) -> Result<Response, AppError> {
    let ended = state.store.users().end_sessions(&who.user, None).await?;
    state
        .changes
        .publish(mars_wire::Change::SessionsEnded { user: who.user.id });
    let mut res = Json(SessionsEnded { ended }).into_response();
    res.headers_mut()
        .insert(header::SET_COOKIE, cookie(&state, "", 0)?);
    Ok(res)
}

/// Your sessions still in force, the last used first: where each was opened
/// and when it was last used.
#[utoipa::path(get, path = "/sessions", tag = "caregiver", security(("session" = [])),
    responses((status = 200, description = "your sessions", body = [SessionEntry]),
        (status = 401, response = Unauthorized)))]
async fn sessions(
    State(state): State<AppState>,
    who: SignedIn,
) -> Result<Json<Vec<SessionEntry>>, AppError> {
    Ok(Json(
        state
            .store
            .users()
            .sessions_of(&who.user, &who.token)
            .await?,
    ))
}

/// Sign out one of your sessions (another device, or this one).
#[utoipa::path(post, path = "/sessions/{id}/end", tag = "caregiver", security(("session" = [], "csrf" = [])),
    params(("id" = String, Path, description = "the session, as the list names it")),
    responses((status = 200, description = "signed out", body = SessionsEnded),
        (status = 401, response = Unauthorized), (status = 403, response = Forbidden),
        (status = 404, response = NotFound)))]
async fn end_session(
    State(state): State<AppState>,
    who: SignedIn,
    ApiPath(id): ApiPath<String>,
) -> Result<Json<SessionsEnded>, AppError> {
    if !state.store.users().end_session(&who.user, &id).await? {
        return Err(AppError::NotFound(format!(
            "you have no session {id}: it was signed out or ran out already"
        )));
    }
    state
        .changes
        .publish(mars_wire::Change::SessionsEnded { user: who.user.id });
    Ok(Json(SessionsEnded { ended: 1 }))
}
