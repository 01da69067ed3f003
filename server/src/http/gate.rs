//! The gate in front of every API handler: it finds the route's rule in
//! [`crate::service::access`] and, for a route that needs a person, reads
//! the session (401 without one, 403 on a state change without its CSRF
//! token) and refuses a person whose roles the rule does not allow (403),
//! all before the body is read. The session it read goes on to the
//! handler. A route without a rule is refused (500), so no route is open
//! by being forgotten.

use super::auth::SignedIn;
use crate::error::AppError;
use crate::service::access;
use crate::state::AppState;
use axum::extract::{MatchedPath, Request, State};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};

/// The middleware (`axum::middleware::from_fn_with_state`).
pub async fn gate(State(state): State<AppState>, req: Request, next: Next) -> Response {
    match admit(&state, req).await {
        Ok(req) => next.run(req).await,
        Err(e) => e.into_response(),
    }
}

async fn admit(state: &AppState, req: Request) -> Result<Request, AppError> {
    let path = req
        .extensions()
        .get::<MatchedPath>()
        .map(|m| m.as_str().to_owned())
        .unwrap_or_default();
    let Some(rule) = access::rule(req.method(), &path) else {
        tracing::error!(method = %req.method(), path, "a route without an access rule was refused");
        return Err(AppError::Internal(format!(
            "{} {path} has no access rule, so nobody may call it",
            req.method()
        )));
    };
    if !rule.access.needs_session() {
        return Ok(req);
    }
    let (mut parts, body) = req.into_parts();
    let who = SignedIn::of(&parts, state).await?;
    if let Some(why) = access::refusal(rule, &who.user, state.settings.viewers) {
        return Err(AppError::Forbidden(why));
    }
    parts.extensions.insert(who);
    Ok(Request::from_parts(parts, body))
}
