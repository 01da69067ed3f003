//! Making and ending watches: a request checked into a row (a camera's
//! URL and credentials, or a robot and a viewpoint it can stand at; the
//! schedule), the camera's secret sealed under the installation's key.

use crate::alerting::sealed::SecretKey;
use crate::watching::camera::CameraAuth;
use mars_core::clock::DailyHours;
use mars_core::watch::Schedule;
use mars_storage::Store;
use mars_storage::watches::NewWatchRow;
use mars_wire::Actor;
use mars_wire::{NewWatch, WatchKind, WatchView};

/// Why a watch was not made.
#[derive(Debug, thiserror::Error)]
pub enum WatchError {
    /// The request is not a watch that can run.
    #[error("{0}")]
    Invalid(String),
    /// The room or robot is not there.
    #[error("{0}")]
    NotFound(String),
    /// A camera secret came but this server has no key to seal it.
    #[error("this server has no key to seal a camera's secret (see MARS_SECRET_KEY)")]
    NoKey,
    /// Storage failed.
    #[error(transparent)]
    Store(#[from] mars_storage::StoreError),
}

/// Longest URL, user name or secret, characters.
const MAX_TEXT: usize = 2048;

/// What a camera watch's secret is bound to when sealed.
pub fn seal_name(room_id: i64, url: &str) -> String {
    format!("watch:{room_id}:{url}")
}

/// The schedule of a watch as stored.
pub fn schedule(w: &WatchView) -> Schedule {
    let night = match (
        w.night_every_s,
        w.night_hours.as_deref().map(DailyHours::parse),
    ) {
        (Some(s), Some(Ok(h))) => Some((s, h)),
        _ => None,
    };
    Schedule::new(w.every_s, night).unwrap_or(Schedule {
        every_s: w.every_s.max(mars_core::watch::MIN_EVERY_S),
        night: None,
    })
}

/// The camera's credentials of a watch, opened with `key`.
pub fn camera_auth(
    w: &WatchView,
    sealed: Option<&[u8]>,
    key: Option<&SecretKey>,
) -> Result<CameraAuth, String> {
    let Some(sealed) = sealed else {
        return Ok(CameraAuth::None);
    };
    let url = w.url.as_deref().unwrap_or("");
    let secret = key
        .and_then(|k| k.open(&seal_name(w.room_id, url), sealed))
        .ok_or("the camera's secret cannot be opened with this server's key")?;
    Ok(match &w.username {
        Some(u) => CameraAuth::Basic {
            username: u.clone(),
            password: secret,
        },
        None => CameraAuth::Bearer(secret),
    })
}

/// Checks `req` for room `room_id` and stores it, due at once.
pub async fn add(
    store: &Store,
    key: Option<&SecretKey>,
    room_id: i64,
    req: &NewWatch,
    by: &Actor,
) -> Result<WatchView, WatchError> {
    let invalid = |m: String| WatchError::Invalid(m);
    store
        .rooms()
        .room_info(room_id)
        .await
        .map_err(|_| WatchError::NotFound(format!("room {room_id} not found")))?;
    let night = match (&req.night_every_s, &req.night_hours) {
        (Some(s), Some(h)) => Some((
            *s,
            DailyHours::parse(h).map_err(|e| invalid(format!("night_hours: {e}")))?,
        )),
        (None, None) => None,
        _ => {
            return Err(invalid(
                "night_every_s and night_hours go together: give both or neither".into(),
            ));
        }
    };
    Schedule::new(req.every_s, night).map_err(|e| invalid(e.to_string()))?;
    for (what, v) in [
        ("url", &req.url),
        ("username", &req.username),
        ("secret", &req.secret),
    ] {
        if v.as_ref().is_some_and(|v| v.chars().count() > MAX_TEXT) {
            return Err(invalid(format!("{what} is over {MAX_TEXT} characters")));
        }
    }
    let mut row = NewWatchRow {
        room_id,
        kind: req.kind,
        url: None,
        username: None,
        sealed_secret: None,
        robot_id: None,
        viewpoint: None,
        every_s: req.every_s,
        night_every_s: req.night_every_s,
        night_hours: night.map(|(_, h)| h.to_string()),
    };
    match req.kind {
        WatchKind::Camera => {
            if req.robot_id.is_some() || req.viewpoint.is_some() {
                return Err(invalid(
                    "a camera watch has a url, not a robot_id or viewpoint".into(),
                ));
            }
            let url = req
                .url
                .as_deref()
                .ok_or_else(|| invalid("a camera watch needs the snapshot's url".into()))?;
            let parsed = reqwest::Url::parse(url).map_err(|e| invalid(format!("url: {e}")))?;
            if !matches!(parsed.scheme(), "http" | "https") || parsed.host().is_none() {
                return Err(invalid(
                    "url: a snapshot is fetched over http or https from a host".into(),
                ));
            }
            if !parsed.username().is_empty() || parsed.password().is_some() {
                return Err(invalid(
                    "url: give the camera's user name and secret in their own fields, not in the url (it is shown on the page)".into(),
                ));
            }
            if req.username.is_some() && req.secret.is_none() {
                return Err(invalid("a username needs its secret (the password)".into()));
            }
            if let Some(secret) = req.secret.as_deref().filter(|s| !s.is_empty()) {
                let key = key.ok_or(WatchError::NoKey)?;
                row.sealed_secret = Some(key.seal(&seal_name(room_id, url), secret));
            }
            row.url = Some(url.to_owned());
            row.username = req.username.clone().filter(|u| !u.is_empty());
        }
        WatchKind::Robot => {
            if req.url.is_some() || req.username.is_some() || req.secret.is_some() {
                return Err(invalid(
                    "a robot watch has a robot_id and viewpoint, not a url or credentials".into(),
                ));
            }
            let robot = req
                .robot_id
                .ok_or_else(|| invalid("a robot watch needs its robot_id".into()))?;
            store
                .watches()
                .robot_ready(robot)
                .await?
                .ok_or_else(|| WatchError::NotFound(format!("robot {robot} not found")))?;
            let v = req
                .viewpoint
                .ok_or_else(|| invalid("a robot watch needs the viewpoint to look from".into()))?;
            let view = mars_core::viewpoint::Viewpoint {
                frame_id: "map".into(),
                robot_id: robot,
                captured_ms: 0,
                origin_m: [v.x_m, v.y_m],
                heading_rad: v.yaw_rad,
                camera_height_m: v.z_m,
            };
            view.check()
                .map_err(|e| invalid(format!("viewpoint: {e}")))?;
            if !v.pitch_rad.is_finite() {
                return Err(invalid("viewpoint: pitch_rad must be finite".into()));
            }
            row.robot_id = Some(robot);
            row.viewpoint = Some(v);
        }
    }
    Ok(store.watches().add_watch(&row, by).await?)
}
