//! Request bodies: JSON parsed into the handler's type, with every refusal
//! (wrong content type, too large, malformed, wrong fields) as an
//! [`AppError`] whose message says what and where; multipart parts read
//! with a bound.

use crate::error::AppError;
use axum::body::Bytes;
use axum::extract::{FromRequest, Request};
use axum::http::{StatusCode, header};
use serde::de::DeserializeOwned;

/// A JSON body of type `T`.
pub struct ApiJson<T>(pub T);

/// Whether the request says its body is JSON.
fn is_json(req: &Request) -> bool {
    req.headers()
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.split(';').next())
        .is_some_and(|v| {
            let v = v.trim();
            v.eq_ignore_ascii_case("application/json")
        })
}

/// Reads a whole body within the router's limit, as our error.
pub async fn body_bytes<S: Send + Sync>(req: Request, state: &S) -> Result<Bytes, AppError> {
    Bytes::from_request(req, state).await.map_err(|e| {
        if e.status() == axum::http::StatusCode::PAYLOAD_TOO_LARGE {
            AppError::TooLarge(format!("the request body is too large: {}", e.body_text()))
        } else {
            AppError::BadRequest(format!("unreadable request body: {}", e.body_text()))
        }
    })
}

impl<S: Send + Sync, T: DeserializeOwned> FromRequest<S> for ApiJson<T> {
    type Rejection = AppError;

    async fn from_request(req: Request, state: &S) -> Result<Self, AppError> {
        if !is_json(&req) {
            return Err(AppError::UnsupportedType(
                "send the body as JSON with Content-Type: application/json".into(),
            ));
        }
        let bytes = body_bytes(req, state).await?;
        let text = std::str::from_utf8(&bytes)
            .map_err(|_| AppError::BadRequest("the JSON body is not UTF-8".into()))?;
        let de = &mut serde_json::Deserializer::from_str(text);
        match serde_path_to_error::deserialize(de) {
            Ok(v) => Ok(ApiJson(v)),
            Err(e) => {
                let path = e.path().to_string();
                let inner = e.into_inner();
                let at = if path.is_empty() || path == "." {
                    String::new()
                } else {
                    format!(" at {path}")
                };
                if inner.is_data() {
                    Err(AppError::Unprocessable(format!(
                        "invalid request{at}: {inner}"
                    )))
                } else {
                    Err(AppError::BadRequest(format!("malformed JSON: {inner}")))
                }
            }
        }
    }
}

/// A path parameter, refused with a JSON 400 when it does not parse (an id that is not a number).
pub struct ApiPath<T>(pub T);

impl<S: Send + Sync, T: DeserializeOwned + Send> axum::extract::FromRequestParts<S> for ApiPath<T> {
    type Rejection = AppError;

    async fn from_request_parts(
        parts: &mut axum::http::request::Parts,
        state: &S,
    ) -> Result<Self, AppError> {
        axum::extract::Path::<T>::from_request_parts(parts, state)
            .await
            .map(|axum::extract::Path(v)| ApiPath(v))
            .map_err(|e| AppError::BadRequest(format!("bad path: {}", path_problem(&e))))
    }
}

/// Why a path did not parse, naming the parameter and the type it takes
/// but never repeating the text that came (pages show this message).
fn path_problem(e: &axum::extract::rejection::PathRejection) -> String {
    use axum::extract::path::ErrorKind;
    use axum::extract::rejection::PathRejection;
    let what = |t: &str| {
        if ["i64", "i32", "u64", "u32", "usize"].contains(&t) {
            "a whole number".to_owned()
        } else {
            format!("a {t}")
        }
    };
    match e {
        PathRejection::FailedToDeserializePathParams(d) => match d.kind() {
            ErrorKind::ParseErrorAtKey {
                key, expected_type, ..
            } => format!("{key} must be {}", what(expected_type)),
            ErrorKind::ParseError { expected_type, .. }
            | ErrorKind::ParseErrorAtIndex { expected_type, .. } => {
                format!("a part of the path must be {}", what(expected_type))
            }
            _ => "a part of the path cannot be read".to_owned(),
        },
        _ => "the path cannot be read".to_owned(),
    }
}

/// A refusal of a multipart part: the status and the words for it.
pub(super) type Refused = (StatusCode, String);

/// A part's bytes, read chunk by chunk and refused past `max` bytes.
pub(super) async fn bounded_bytes(
    f: &mut axum::extract::multipart::Field<'_>,
    max: usize,
    what: &str,
) -> Result<Vec<u8>, Refused> {
    let mut out = Vec::new();
    while let Some(chunk) = f.chunk().await.map_err(|e| {
        (
            StatusCode::BAD_REQUEST,
            format!("the upload broke off: {e}"),
        )
    })? {
        if out.len() + chunk.len() > max {
            return Err((
                StatusCode::PAYLOAD_TOO_LARGE,
                format!("{what}: larger than {max} bytes"),
            ));
        }
        out.extend_from_slice(&chunk);
    }
    Ok(out)
}
