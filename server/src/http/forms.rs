//! Plain HTML forms for the dashboard, so reading, signing in, approving,
//! rejecting and stopping a robot work without JavaScript. Each form is
//! turned into the same API call a script would make — same checks, same
//! audit — with the session cookie and the form's `csrf` field as the
//! `X-CSRF-Token`, and answered with a redirect back to the page (`back`)
//! carrying `notice` or `error`.
//!
//! `POST /ui/{path}` calls `POST /api/v1/{path}` with the other fields as a
//! JSON object (empty fields left out; `*_id` fields as integers).
//! `POST /ui/upload` takes `multipart/form-data` with one or more `photo`
//! files, `profile_id`, and optionally a `depth` PNG with `intrinsics`,
//! `encoding` and `scale`; it stores each photo and analyses it. Asked with
//! `Accept: application/json` it answers `{"analyses": [ids]}` or the API's
//! error instead of redirecting.

use axum::Extension;
use axum::Router;
use axum::body::Body;
use axum::extract::{ConnectInfo, DefaultBodyLimit, Multipart, Path, State};
use axum::http::{HeaderMap, HeaderValue, Request, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::post;
use mars_wire::{Notice, Refusal};
use serde_json::{Map, Value, json};
use std::net::SocketAddr;

/// The largest form, bytes (photos go through `/ui/upload`).
const MAX_FORM_BYTES: usize = 64 * 1024;
/// Photos in one upload.
const MAX_PHOTOS: usize = 20;

/// The routes under `/ui`; `api` is the API router they call in-process.
pub fn routes(api: Router) -> Router {
    let upload_limit = MAX_PHOTOS * mars_perception::image_input::MAX_BYTES + 1024 * 1024;
    let photos = Router::new()
        .route("/ui/upload", post(upload))
        .layer(DefaultBodyLimit::disable())
        .layer(tower_http::limit::RequestBodyLimitLayer::new(upload_limit));
    let forms = Router::new().route("/ui/{*path}", post(forward)).layer(
        tower_http::limit::RequestBodyLimitLayer::new(MAX_FORM_BYTES),
    );
    photos.merge(forms).with_state(api)
}

/// A path on this site to return to, else `/`: it starts with one `/`, and
/// every byte is a printable ASCII character other than `\\` (browsers drop
/// tabs and newlines, so `/<TAB>/evil.example` would become `//evil.example`).
/// Its query and fragment are dropped.
fn local(back: Option<&str>) -> String {
    let path = back.map(|b| b.split(['?', '#']).next().unwrap_or(""));
    match path {
        Some(p)
            if p.starts_with('/')
                && !p.starts_with("//")
                && p.bytes().all(|c| c.is_ascii_graphic() && c != b'\\') =>
        {
            p.to_owned()
        }
        _ => "/".into(),
    }
}

/// A redirect to `to` with the outcome as a code (`?notice=…` or `?error=…`).
fn see_other(to: &str, outcome: Outcome, cookies: Vec<HeaderValue>) -> Response {
    let location = match outcome {
        Outcome::Notice(n) => format!("{to}?notice={n}"),
        Outcome::Refusal(r) => format!("{to}?error={r}"),
    };
    let mut r = (StatusCode::SEE_OTHER, [(header::LOCATION, location)]).into_response();
    for c in cookies {
        r.headers_mut().append(header::SET_COOKIE, c);
    }
    r
}

/// How a form went.
#[derive(Debug, Clone, Copy)]
enum Outcome {
    Notice(Notice),
    Refusal(Refusal),
}

/// What a successful form did.
fn notice(path: &str) -> Notice {
    let last = path.rsplit('/').next().unwrap_or("");
    match last {
        "login" => Notice::SignedIn,
        "logout" => Notice::SignedOut,
        "approve" => Notice::Approved,
        "reject" => Notice::Rejected,
        "cancel" => Notice::Cancelled,
        "stop" => Notice::Stopped,
        "resume" => Notice::Resumed,
        "read" => Notice::AlertRead,
        _ => Notice::Done,
    }
}

/// The API's answer: status, body, cookies it set.
struct Answer {
    status: StatusCode,
    body: Value,
    cookies: Vec<HeaderValue>,
}

impl Answer {
    fn error(&self) -> String {
        self.body
            .get("error")
            .and_then(Value::as_str)
            .map(str::to_owned)
            .unwrap_or_else(|| format!("the server answered {}", self.status))
    }
}

async fn call(
    api: &Router,
    peer: Option<ConnectInfo<SocketAddr>>,
    path: &str,
    headers: &HeaderMap,
    csrf: Option<&str>,
    content_type: &str,
    body: Body,
) -> Answer {
    let mut req = Request::post(path).header(header::CONTENT_TYPE, content_type);
    for c in headers.get_all(header::COOKIE) {
        req = req.header(header::COOKIE, c);
    }
    if let Some(c) = csrf.and_then(|c| HeaderValue::from_str(c).ok()) {
        req = req.header(super::auth::CSRF_HEADER, c);
    }
    if let Some(p) = peer {
        req = req.extension(p);
    }
    let req = match req.body(body) {
        Ok(r) => r,
        Err(e) => {
            return Answer {
                status: StatusCode::BAD_REQUEST,
                body: json!({ "error": format!("bad form: {e}") }),
                cookies: vec![],
            };
        }
    };
    let (head, bytes) = super::call_in_process(api, req).await;
    let cookies = head
        .headers
        .get_all(header::SET_COOKIE)
        .iter()
        .cloned()
        .collect();
    Answer {
        status: head.status,
        body: bytes
            .and_then(|b| serde_json::from_slice(&b).ok())
            .unwrap_or(Value::Null),
        cookies,
    }
}

/// The JSON body of a form's fields.
fn fields_json(fields: &[(String, String)]) -> Value {
    let mut obj = Map::new();
    for (k, v) in fields {
        if k == "csrf" || k == "back" || v.trim().is_empty() {
            continue;
        }
        let value = match v.trim().parse::<i64>() {
            Ok(n) if k.ends_with("_id") => json!(n),
            _ => json!(v),
        };
        obj.insert(k.clone(), value);
    }
    Value::Object(obj)
}

async fn forward(
    State(api): State<Router>,
    Path(path): Path<String>,
    peer: Option<Extension<ConnectInfo<SocketAddr>>>,
    headers: HeaderMap,
    body: axum::body::Bytes,
) -> Response {
    let fields: Vec<(String, String)> = match serde_urlencoded::from_bytes(&body) {
        Ok(f) => f,
        Err(e) => {
            return (StatusCode::BAD_REQUEST, format!("not a form: {e}")).into_response();
        }
    };
    let field = |name: &str| {
        fields
            .iter()
            .find(|(k, _)| k == name)
            .map(|(_, v)| v.as_str())
    };
    let back = local(field("back"));
    if path.starts_with("robot/") || path.split('/').any(|s| s == ".." || s.is_empty()) {
        return see_other(&back, Outcome::Refusal(Refusal::NoSuchForm), vec![]);
    }
    let json = fields_json(&fields);
    let answer = call(
        &api,
        peer.map(|p| p.0),
        &format!("/api/v1/{path}"),
        &headers,
        field("csrf"),
        "application/json",
        Body::from(json.to_string()),
    )
    .await;
    if answer.status.is_success() {
        let to = if path == "auth/login" && back == "/sign-in" {
            "/".to_owned()
        } else {
            back
        };
        see_other(&to, Outcome::Notice(notice(&path)), answer.cookies)
    } else {
        let error = answer.error();
        tracing::info!(path, status = %answer.status, error, "form refused");
        let refusal = Refusal::of(&path, answer.status.as_u16(), &error);
        see_other(&back, Outcome::Refusal(refusal), answer.cookies)
    }
}

/// A file part of the upload.
struct Part {
    name: String,
    content_type: String,
    bytes: axum::body::Bytes,
}

/// Reads the multipart body: its text fields and its files.
async fn parts(mut m: Multipart) -> Result<(Vec<(String, String)>, Vec<Part>), String> {
    let (mut fields, mut files) = (Vec::new(), Vec::new());
    while let Some(f) = m
        .next_field()
        .await
        .map_err(|e| format!("the upload broke off: {e}"))?
    {
        let name = f.name().unwrap_or("").to_owned();
        if f.file_name().is_some() {
            let file = f.file_name().unwrap_or("").to_owned();
            let content_type = f
                .content_type()
                .unwrap_or("application/octet-stream")
                .to_owned();
            let bytes = f
                .bytes()
                .await
                .map_err(|e| format!("reading {file}: {e}"))?;
            if !bytes.is_empty() {
                files.push(Part {
                    name: format!("{name}:{file}"),
                    content_type,
                    bytes,
                });
            }
        } else {
            let text = f
                .text()
                .await
                .map_err(|e| format!("reading field {name}: {e}"))?;
            fields.push((name, text));
        }
    }
    Ok((fields, files))
}

async fn upload(State(api): State<Router>, headers: HeaderMap, m: Multipart) -> Response {
    let wants_json = headers
        .get(header::ACCEPT)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|a| a.contains("application/json"));
    let (status, result) = match analyse_upload(&api, &headers, m).await {
        Ok(ids) => (StatusCode::CREATED, Ok(ids)),
        Err((status, message)) => (status, Err(message)),
    };
    if wants_json {
        let body = match &result {
            Ok(ids) => json!({ "analyses": ids }),
            Err(m) => json!({ "error": m }),
        };
        return (status, axum::Json(body)).into_response();
    }
    match result {
        Ok(ids) if ids.len() == 1 => see_other(
            &format!("/analyses/{}", ids[0]),
            Outcome::Notice(Notice::AnalysisReady),
            vec![],
        ),
        Ok(_) => see_other("/", Outcome::Notice(Notice::AnalysesReady), vec![]),
        Err(m) => {
            tracing::info!(status = %status, error = m, "upload refused");
            let refusal = match status.as_u16() {
                422 if m.starts_with("choose at least one photo") => Refusal::NoPhoto,
                code => Refusal::of("photos", code, &m),
            };
            see_other("/upload", Outcome::Refusal(refusal), vec![])
        }
    }
}

type Refused = (StatusCode, String);

async fn analyse_upload(
    api: &Router,
    headers: &HeaderMap,
    m: Multipart,
) -> Result<Vec<i64>, Refused> {
    let (fields, files) = parts(m).await.map_err(|e| (StatusCode::BAD_REQUEST, e))?;
    let field = |name: &str| {
        fields
            .iter()
            .find(|(k, v)| k == name && !v.trim().is_empty())
            .map(|(_, v)| v.trim().to_owned())
    };
    let csrf = field("csrf");
    let csrf = csrf.as_deref();
    let photos: Vec<&Part> = files
        .iter()
        .filter(|p| p.name.starts_with("photo:"))
        .collect();
    let depth = files.iter().find(|p| p.name.starts_with("depth:"));
    if photos.is_empty() {
        return Err((
            StatusCode::UNPROCESSABLE_ENTITY,
            "choose at least one photo".into(),
        ));
    }
    if photos.len() > MAX_PHOTOS {
        return Err((
            StatusCode::PAYLOAD_TOO_LARGE,
            format!("at most {MAX_PHOTOS} photos at once"),
        ));
    }
    let profile_id = match field("profile_id") {
        Some(p) => Some(p.parse::<i64>().map_err(|_| {
            (
                StatusCode::UNPROCESSABLE_ENTITY,
                format!("profile_id {p:?} is not a number"),
            )
        })?),
        None => None,
    };
    let store = |p: &Part| {
        let (name, ct, bytes) = (p.name.clone(), p.content_type.clone(), p.bytes.clone());
        async move {
            let a = call(
                api,
                None,
                "/api/v1/photos",
                headers,
                csrf,
                &ct,
                Body::from(bytes),
            )
            .await;
            let file = name
                .split_once(':')
                .map(|(_, f)| f)
                .unwrap_or(&name)
                .to_owned();
            if a.status.is_success() {
                a.body
                    .get("hash")
                    .and_then(Value::as_str)
                    .map(str::to_owned)
                    .ok_or((
                        StatusCode::INTERNAL_SERVER_ERROR,
                        format!("{file}: no hash in the answer"),
                    ))
            } else {
                Err((a.status, format!("{file}: {}", a.error())))
            }
        }
    };
    let depth = match depth {
        None => None,
        Some(d) => {
            let hash = store(d).await?;
            let intrinsics: Vec<f64> = field("intrinsics")
                .unwrap_or_default()
                .split(|c: char| c.is_whitespace() || c == ',' || c == '/')
                .filter(|s| !s.is_empty())
                .map(str::parse)
                .collect::<Result<_, _>>()
                .map_err(|_| {
                    (
                        StatusCode::UNPROCESSABLE_ENTITY,
                        "the depth camera matrix is 9 numbers".to_owned(),
                    )
                })?;
            let scale = match field("scale") {
                Some(s) => Some(s.parse::<f64>().map_err(|_| {
                    (
                        StatusCode::UNPROCESSABLE_ENTITY,
                        format!("scale {s:?} is not a number"),
                    )
                })?),
                None => None,
            };
            Some(json!({
                "photo": hash,
                "intrinsics": intrinsics,
                "encoding": field("encoding").unwrap_or_else(|| "mm".into()),
                "scale": scale,
            }))
        }
    };
    let mut ids = Vec::new();
    for (k, p) in photos.into_iter().enumerate() {
        let hash = store(p).await.map_err(|(s, e)| (s, done_so_far(&ids, e)))?;
        let mut req = json!({ "photo": hash, "profile_id": profile_id });
        if k == 0
            && let Some(d) = &depth
        {
            req["depth"] = d.clone();
        }
        let a = call(
            api,
            None,
            "/api/v1/analyses",
            headers,
            csrf,
            "application/json",
            Body::from(req.to_string()),
        )
        .await;
        match a.body.get("id").and_then(Value::as_i64) {
            Some(id) if a.status.is_success() => ids.push(id),
            _ => return Err((a.status, done_so_far(&ids, a.error()))),
        }
    }
    Ok(ids)
}

fn done_so_far(ids: &[i64], e: String) -> String {
    if ids.is_empty() {
        e
    } else {
        format!("{e} (analyses {ids:?} were made before this)")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn back_is_a_local_path_only() {
        assert_eq!(local(Some("/analyses/3")), "/analyses/3");
        assert_eq!(local(Some("/analyses/3?error=x")), "/analyses/3");
        assert_eq!(local(Some("//evil.example/")), "/");
        assert_eq!(local(Some("https://evil.example/")), "/");
        assert_eq!(local(Some("/\\evil")), "/");
        // Browsers drop tabs and newlines: these would become //evil.example.
        assert_eq!(local(Some("/\t/evil.example")), "/");
        assert_eq!(local(Some("/\n/evil.example")), "/");
        assert_eq!(local(Some("/\r/evil.example")), "/");
        assert_eq!(local(Some("/ /evil.example")), "/");
        assert_eq!(local(Some("/caf\u{e9}")), "/");
        assert_eq!(local(None), "/");
    }

    #[test]
    fn form_fields_become_the_api_json() {
        let f = |k: &str, v: &str| (k.to_owned(), v.to_owned());
        let j = fields_json(&[
            f("csrf", "t"),
            f("back", "/"),
            f("robot_id", "7"),
            f("comment", ""),
            f("name", "12"),
        ]);
        assert_eq!(j, json!({ "robot_id": 7, "name": "12" }));
    }
}
