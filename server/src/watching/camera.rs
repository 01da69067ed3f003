//! A fixed camera's snapshot: one HTTP(S) GET of a JPEG (Home Assistant's
//! camera proxy, Frigate's latest frame, an IP camera's snapshot URL), with
//! its credentials, a time limit and a size limit read as it streams.

use mars_perception::image_input::MAX_BYTES;
use std::time::Duration;

/// How long a snapshot may take, connection included.
pub const TIMEOUT: Duration = Duration::from_secs(10);

/// How a camera is signed in to.
#[derive(Clone)]
pub enum CameraAuth {
    /// No credentials.
    None,
    /// HTTP basic authentication.
    Basic {
        /// User name.
        username: String,
        /// Password.
        password: String,
    },
    /// A bearer token (Home Assistant's long-lived access token).
    Bearer(String),
}

impl std::fmt::Debug for CameraAuth {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            CameraAuth::None => "None",
            CameraAuth::Basic { .. } => "Basic(***)",
            CameraAuth::Bearer(_) => "Bearer(***)",
        })
    }
}

/// The HTTP client snapshots are fetched with: no redirects (a camera's
/// credentials go to the host the caregiver named, nowhere else).
pub fn client() -> reqwest::Client {
    reqwest::Client::builder()
        .timeout(TIMEOUT)
        .redirect(reqwest::redirect::Policy::none())
        .build()
        .unwrap_or_default()
}

/// The snapshot's bytes, or why there are none, in words for the room's card.
pub async fn snapshot(
    client: &reqwest::Client,
    url: &str,
    auth: &CameraAuth,
) -> Result<Vec<u8>, String> {
    let mut req = client.get(url).header("accept", "image/jpeg, image/*");
    req = match auth {
        CameraAuth::None => req,
        CameraAuth::Basic { username, password } => req.basic_auth(username, Some(password)),
        CameraAuth::Bearer(token) => req.bearer_auth(token),
    };
    let mut resp = req.send().await.map_err(|e| {
        if e.is_timeout() {
            format!("the camera did not answer within {} s", TIMEOUT.as_secs())
        } else {
            format!("the camera could not be reached: {}", without_url(&e))
        }
    })?;
    let status = resp.status();
    if !status.is_success() {
        return Err(format!("the camera answered {status}"));
    }
    if resp.content_length().is_some_and(|n| n > MAX_BYTES as u64) {
        return Err(format!("the snapshot is over {MAX_BYTES} bytes"));
    }
    let mut bytes = Vec::new();
    while let Some(chunk) = resp
        .chunk()
        .await
        .map_err(|e| format!("the snapshot broke off: {}", without_url(&e)))?
    {
        if bytes.len() + chunk.len() > MAX_BYTES {
            return Err(format!("the snapshot is over {MAX_BYTES} bytes"));
        }
        bytes.extend_from_slice(&chunk);
    }
    if bytes.is_empty() {
        return Err("the camera sent an empty snapshot".into());
    }
    Ok(bytes)
}

/// An error's words without the URL (it may carry a token in its query).
fn without_url(e: &reqwest::Error) -> String {
    let mut source: Option<&dyn std::error::Error> = std::error::Error::source(e);
    let mut deepest = None;
    while let Some(s) = source {
        deepest = Some(s.to_string());
        source = s.source();
    }
    deepest.unwrap_or_else(|| "no answer".into())
}
