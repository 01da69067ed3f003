//! `GET /api/v1/export` (administrators): the home's data in one archive,
//! downloaded ([`crate::service::export`] says what it holds).

use super::auth::SignedIn;
use super::openapi::{Forbidden, Unauthorized};
use crate::error::AppError;
use crate::service::export::{self, ExportError};
use crate::state::AppState;
use axum::extract::State;
use axum::http::header;
use axum::response::{IntoResponse, Response};
use tokio::io::AsyncReadExt;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

/// The route.
pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new().routes(routes!(download))
}

/// Bytes read from the archive at a time.
const PIECE_BYTES: usize = 256 * 1024;

/// The home's data for the person it belongs to: `home.json` (rooms,
/// profiles, analyses, alerts, robots without tokens, accounts without
/// passwords, the audit log) and every photo still kept, as one tar.
/// Audited as `export`.
#[utoipa::path(get, path = "/export", tag = "caregiver", security(("session" = [])),
    responses((status = 200, description = "the archive", content((Vec<u8> = "application/x-tar"))),
        (status = 401, response = Unauthorized), (status = 403, response = Forbidden)))]
async fn download(State(state): State<AppState>, who: SignedIn) -> Result<Response, AppError> {
    let name = format!("mars-export-{}-{}.tar", std::process::id(), hex_suffix());
    let path = std::env::temp_dir().join(name);
    let done = export::export(
        &state.store,
        &path,
        state.settings.heartbeat_limit_ms,
        &who.user.actor(),
    )
    .await
    // A new name each time, so never `Exists`: the machine failed.
    .map_err(|e: ExportError| AppError::Internal(e.to_string()))?;
    let file = tokio::fs::File::open(&done.path)
        .await
        .map_err(|e| AppError::Internal(format!("reading the archive: {e}")))?;
    // Open, the bytes stay until the download ends; nothing is left behind.
    let _ = std::fs::remove_file(&done.path);
    let body = futures_util::stream::unfold(file, |mut f| async move {
        let mut buf = vec![0u8; PIECE_BYTES];
        match f.read(&mut buf).await {
            Ok(0) => None,
            Ok(n) => {
                buf.truncate(n);
                Some((Ok::<_, std::io::Error>(buf), f))
            }
            Err(e) => Some((Err(e), f)),
        }
    });
    Ok((
        [
            (header::CONTENT_TYPE, "application/x-tar".to_owned()),
            (header::CONTENT_LENGTH, done.bytes.to_string()),
            (
                header::CONTENT_DISPOSITION,
                "attachment; filename=\"mars-home.tar\"".to_owned(),
            ),
            (header::CACHE_CONTROL, "no-store".to_owned()),
        ],
        axum::body::Body::from_stream(body),
    )
        .into_response())
}

/// 64 random bits, hex: a name nobody else's export has.
fn hex_suffix() -> String {
    hex::encode(rand::random::<[u8; 8]>())
}
