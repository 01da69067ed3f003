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

use super::json::{Refused, bounded_bytes};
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
        "acknowledge" => Notice::AlertAcknowledged,
        "resolve" => Notice::AlertResolved,
        "remove" if path.starts_with("alerts/channels/") => Notice::ChannelRemoved,
        "remove" if path.starts_with("alerts/contacts/") => Notice::Done,
        "remove" if path.starts_with("watches/") => Notice::WatchEnded,
        "remove" => Notice::FactRemoved,
        "channels" => Notice::ChannelSaved,
        "watches" => Notice::WatchSaved,
        "rooms" if path.starts_with("robots/") => Notice::RobotRoomsSaved,
        "roles" if path.starts_with("users/") => Notice::RolesSet,
        "look" => Notice::Looking,
        "erase" if path.starts_with("analyses/") => Notice::AnalysisErased,
        "erase" if path.starts_with("rooms/") => Notice::RoomErased,
        "erase" => Notice::PhotoErased,
        "me" => Notice::ContactSaved,
        "password" => Notice::PasswordChanged,
        "end" if path.starts_with("auth/sessions/") => Notice::SessionEnded,
        "logout-everywhere" => Notice::SignedOut,
        "accept" if path == "invitations/accept" => Notice::PasswordChosen,
        "disable" => Notice::AccountDisabled,
        "enable" => Notice::AccountEnabled,
        "revoke" => Notice::TokenRevoked,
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
    // A session opened by a form names the browser as one opened by a script.
    if let Some(agent) = headers.get(header::USER_AGENT) {
        req = req.header(header::USER_AGENT, agent);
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
    let (head, bytes) = super::routes::call_in_process(api, req).await;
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

/// Form fields that are checkboxes: `true` when checked, left out (the
/// API's default, false) when not.
const CHECKBOXES: &[&str] = &["thumbnail"];

/// The JSON body of a form's fields: `NAME[]` fields (repeated checkboxes)
/// as an array `NAME`, checkboxes as booleans, `*_id` and `*_s` fields as
/// integers, `OBJECT.FIELD` fields as numbers of a nested object (a
/// viewpoint's `viewpoint.x_m`).
fn fields_json(fields: &[(String, String)]) -> Value {
    let mut obj = Map::new();
    for (k, v) in fields {
        if let Some(list) = k.strip_suffix("[]") {
            let entry = obj.entry(list).or_insert_with(|| json!([]));
            if let Some(a) = entry.as_array_mut()
                && !v.trim().is_empty()
            {
                // A list of ids (`room_ids[]`) is a list of integers.
                match v.trim().parse::<i64>() {
                    Ok(n) if list.ends_with("_ids") => a.push(json!(n)),
                    _ => a.push(json!(v)),
                }
            }
            continue;
        }
        if CHECKBOXES.contains(&k.as_str()) {
            obj.insert(k.clone(), json!(!v.is_empty()));
            continue;
        }
        if k == "csrf" || k == "back" || v.trim().is_empty() {
            continue;
        }
        if let Some((object, inner)) = k.split_once('.') {
            let value = v
                .trim()
                .parse::<f64>()
                .map_or_else(|_| json!(v), |n| json!(n));
            let entry = obj.entry(object).or_insert_with(|| json!({}));
            if let Some(o) = entry.as_object_mut() {
                o.insert(inner.to_owned(), value);
            }
            continue;
        }
        let value = match v.trim().parse::<i64>() {
            Ok(n) if k.ends_with("_id") || k.ends_with("_s") => json!(n),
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
    if let Some(id) = path
        .strip_prefix("analyses/")
        .and_then(|p| p.strip_suffix("/correct"))
    {
        return correct(&api, peer.map(|p| p.0), &headers, id, &fields, &back).await;
    }
    if path == "rooms" {
        return make_room(&api, peer.map(|p| p.0), &headers, &fields, &back).await;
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
        } else if path.starts_with("analyses/") && path.ends_with("/erase") {
            // The analysis's page is gone with it.
            "/".to_owned()
        } else if path == "invitations/accept" {
            // The link works no more; its owner signs in with the password.
            "/sign-in".to_owned()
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

/// The correction one form describes, as the API's JSON: `kind` and its
/// fields (`x0 y0 x1 y1` a box, `x y` a point, `present` yes or no).
fn correction_json(fields: &[(String, String)]) -> Result<Value, String> {
    let field = |name: &str| {
        fields
            .iter()
            .find(|(k, v)| k == name && !v.trim().is_empty())
            .map(|(_, v)| v.trim().to_owned())
    };
    let number = |name: &str| -> Result<f64, String> {
        field(name)
            .ok_or_else(|| format!("{name} is missing"))?
            .parse::<f64>()
            .map_err(|_| format!("{name} is not a number"))
    };
    let kind = field("kind").ok_or("kind is missing")?;
    let mut c = json!({ "kind": kind });
    for k in ["object", "reason", "label", "posture", "what", "family"] {
        if let Some(v) = field(k) {
            c[k] = json!(v);
        }
    }
    if fields.iter().any(|(k, _)| k == "x0") {
        c["box_px"] = json!([number("x0")?, number("y0")?, number("x1")?, number("y1")?]);
    }
    if fields.iter().any(|(k, _)| k == "x") {
        c["at_px"] = json!([number("x")?, number("y")?]);
    }
    if let Some(p) = field("present") {
        c["present"] = json!(p == "yes");
    }
    if let Some(p) = field("child") {
        c["child"] = json!(p == "yes");
    }
    if fields.iter().any(|(k, _)| k == "width_m") {
        c["width_m"] = json!(number("width_m")?);
    }
    Ok(json!({
        "corrections": [c],
        "remember": field("remember").is_some(),
    }))
}

/// `POST /ui/analyses/{id}/correct`: one correction from a form; on success
/// the browser goes to the new version.
async fn correct(
    api: &Router,
    peer: Option<ConnectInfo<SocketAddr>>,
    headers: &HeaderMap,
    id: &str,
    fields: &[(String, String)],
    back: &str,
) -> Response {
    let csrf = fields
        .iter()
        .find(|(k, _)| k == "csrf")
        .map(|(_, v)| v.as_str());
    let path = format!("analyses/{id}/corrections");
    let body = match correction_json(fields) {
        Ok(b) => b,
        Err(e) => {
            tracing::info!(path, error = e, "correction form refused");
            return see_other(back, Outcome::Refusal(Refusal::BadCorrection), vec![]);
        }
    };
    let answer = call(
        api,
        peer,
        &format!("/api/v1/{path}"),
        headers,
        csrf,
        "application/json",
        Body::from(body.to_string()),
    )
    .await;
    match answer.body["analysis"]["id"].as_i64() {
        Some(new) if answer.status.is_success() => see_other(
            &format!("/analyses/{new}"),
            Outcome::Notice(Notice::Corrected),
            answer.cookies,
        ),
        _ => {
            let error = answer.error();
            tracing::info!(path, status = %answer.status, error, "correction refused");
            let refusal = Refusal::of(&path, answer.status.as_u16(), &error);
            see_other(back, Outcome::Refusal(refusal), answer.cookies)
        }
    }
}

/// `POST /ui/rooms`: makes a room and goes back.
async fn make_room(
    api: &Router,
    peer: Option<ConnectInfo<SocketAddr>>,
    headers: &HeaderMap,
    fields: &[(String, String)],
    back: &str,
) -> Response {
    let csrf = fields
        .iter()
        .find(|(k, _)| k == "csrf")
        .map(|(_, v)| v.as_str());
    let answer = call(
        api,
        peer,
        "/api/v1/rooms",
        headers,
        csrf,
        "application/json",
        Body::from(fields_json(fields).to_string()),
    )
    .await;
    if answer.status.is_success() {
        see_other(back, Outcome::Notice(Notice::RoomMade), answer.cookies)
    } else {
        let refusal = Refusal::of("rooms", answer.status.as_u16(), &answer.error());
        see_other(back, Outcome::Refusal(refusal), answer.cookies)
    }
}

async fn upload(State(api): State<Router>, headers: HeaderMap, m: Multipart) -> Response {
    let wants_json = headers
        .get(header::ACCEPT)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|a| a.contains("application/json"));
    let (status, result) = match analyse_upload(&api, &headers, m).await {
        Ok(done) => (StatusCode::CREATED, Ok(done)),
        Err((status, message)) => (status, Err(message)),
    };
    if wants_json {
        let body = match &result {
            Ok((ids, notes)) => json!({ "analyses": ids, "notes": notes }),
            Err(m) => json!({ "error": m }),
        };
        return (status, axum::Json(body)).into_response();
    }
    match result {
        Ok((ids, notes)) if ids.len() == 1 => see_other(
            &format!("/analyses/{}", ids[0]),
            Outcome::Notice(if notes.is_empty() {
                Notice::AnalysisReady
            } else {
                Notice::ReadByContent
            }),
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

/// Uploads read at once; more wait their turn. With one file held at a
/// time, the form adapter holds at most this many photos in memory.
const MAX_PARALLEL_UPLOADS: usize = 4;
/// Longest text field of the upload form, bytes.
const MAX_TEXT_FIELD_BYTES: usize = 4096;
/// Most text fields in one upload.
const MAX_TEXT_FIELDS: usize = 32;

fn uploads() -> &'static tokio::sync::Semaphore {
    static TURNS: tokio::sync::Semaphore = tokio::sync::Semaphore::const_new(MAX_PARALLEL_UPLOADS);
    &TURNS
}

/// The session's CSRF token, asked of the API with the visitor's cookie.
async fn session_csrf(api: &Router, headers: &HeaderMap) -> Option<String> {
    let mut req = Request::get("/api/v1/auth/me");
    for c in headers.get_all(header::COOKIE) {
        req = req.header(header::COOKIE, c);
    }
    // A session opened by a form names the browser as one opened by a script.
    if let Some(agent) = headers.get(header::USER_AGENT) {
        req = req.header(header::USER_AGENT, agent);
    }
    let (head, body) = super::routes::call_in_process(api, req.body(Body::empty()).ok()?).await;
    if !head.status.is_success() {
        return None;
    }
    let me: mars_wire::SessionInfo = serde_json::from_slice(&body?).ok()?;
    Some(me.csrf_token)
}

/// Stores one file through the API; its hash, and the API's note when the
/// file's declared type was not what its bytes are.
async fn store_file(
    api: &Router,
    headers: &HeaderMap,
    csrf: &str,
    file: &str,
    content_type: &str,
    bytes: Vec<u8>,
) -> Result<(String, Option<String>), Refused> {
    let a = call(
        api,
        None,
        "/api/v1/photos",
        headers,
        Some(csrf),
        content_type,
        Body::from(bytes),
    )
    .await;
    if a.status.is_success() {
        let note = a
            .body
            .get("note")
            .and_then(Value::as_str)
            .map(|n| format!("{file}: {n}"));
        a.body
            .get("hash")
            .and_then(Value::as_str)
            .map(|h| (h.to_owned(), note))
            .ok_or((
                StatusCode::INTERNAL_SERVER_ERROR,
                format!("{file}: no hash in the answer"),
            ))
    } else {
        Err((a.status, format!("{file}: {}", a.error())))
    }
}

/// Reads the upload as it arrives. The session and the CSRF token (the
/// form's first field) are checked before any file is read; each file is
/// stored as soon as it is whole, so one file at a time is in memory.
async fn analyse_upload(
    api: &Router,
    headers: &HeaderMap,
    mut m: Multipart,
) -> Result<(Vec<i64>, Vec<String>), Refused> {
    let Some(csrf) = session_csrf(api, headers).await else {
        return Err((StatusCode::UNAUTHORIZED, "sign in first".into()));
    };
    let broke = |e: axum::extract::multipart::MultipartError| {
        (
            StatusCode::BAD_REQUEST,
            format!("the upload broke off: {e}"),
        )
    };
    let first = m.next_field().await.map_err(broke)?;
    let sent = match first {
        Some(mut f) if f.name() == Some("csrf") && f.file_name().is_none() => {
            bounded_bytes(&mut f, MAX_TEXT_FIELD_BYTES, "csrf").await?
        }
        _ => Vec::new(),
    };
    if sent != csrf.as_bytes() {
        return Err((
            StatusCode::FORBIDDEN,
            "missing or wrong CSRF token: the form's first field is the session's csrf token"
                .into(),
        ));
    }
    let _turn = uploads().acquire().await.ok();
    let (mut fields, mut photos, mut depth) = (Vec::new(), Vec::new(), None);
    let mut notes = Vec::new();
    while let Some(mut f) = m.next_field().await.map_err(broke)? {
        let name = f.name().unwrap_or("").to_owned();
        match f.file_name().map(str::to_owned) {
            Some(file) => {
                let ct = f
                    .content_type()
                    .unwrap_or("application/octet-stream")
                    .to_owned();
                let bytes =
                    bounded_bytes(&mut f, mars_perception::image_input::MAX_BYTES, &file).await?;
                if bytes.is_empty() {
                    continue;
                }
                match name.as_str() {
                    "photo" if photos.len() >= MAX_PHOTOS => {
                        return Err((
                            StatusCode::PAYLOAD_TOO_LARGE,
                            format!("at most {MAX_PHOTOS} photos at once"),
                        ));
                    }
                    "photo" => {
                        let (hash, note) =
                            store_file(api, headers, &csrf, &file, &ct, bytes).await?;
                        photos.push(hash);
                        notes.extend(note);
                    }
                    "depth" if depth.is_none() => {
                        let (hash, note) =
                            store_file(api, headers, &csrf, &file, &ct, bytes).await?;
                        depth = Some(hash);
                        notes.extend(note);
                    }
                    _ => {}
                }
            }
            None => {
                if fields.len() >= MAX_TEXT_FIELDS {
                    return Err((StatusCode::PAYLOAD_TOO_LARGE, "too many form fields".into()));
                }
                let text = bounded_bytes(&mut f, MAX_TEXT_FIELD_BYTES, &name).await?;
                fields.push((name, String::from_utf8_lossy(&text).into_owned()));
            }
        }
    }
    let field = |name: &str| {
        fields
            .iter()
            .find(|(k, v)| k == name && !v.trim().is_empty())
            .map(|(_, v)| v.trim().to_owned())
    };
    if photos.is_empty() {
        return Err((
            StatusCode::UNPROCESSABLE_ENTITY,
            "choose at least one photo".into(),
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
    let depth = match depth {
        None => None,
        Some(hash) => {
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
    let room_id = match field("room_id") {
        Some(p) => Some(p.parse::<i64>().map_err(|_| {
            (
                StatusCode::UNPROCESSABLE_ENTITY,
                format!("room_id {p:?} is not a number"),
            )
        })?),
        None => None,
    };
    let mut ids = Vec::new();
    for (k, hash) in photos.into_iter().enumerate() {
        let mut req = json!({ "photo": hash, "profile_id": profile_id, "room_id": room_id });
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
            Some(&csrf),
            "application/json",
            Body::from(req.to_string()),
        )
        .await;
        match a.body.get("id").and_then(Value::as_i64) {
            Some(id) if a.status.is_success() => ids.push(id),
            _ => return Err((a.status, done_so_far(&ids, a.error()))),
        }
    }
    Ok((ids, notes))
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
        let j = fields_json(&[
            f("kind", "robot"),
            f("every_s", "300"),
            f("viewpoint.x_m", "1.5"),
            f("viewpoint.pitch_rad", "0.35"),
        ]);
        assert_eq!(
            j,
            json!({ "kind": "robot", "every_s": 300, "viewpoint": { "x_m": 1.5, "pitch_rad": 0.35 } })
        );
    }
}
