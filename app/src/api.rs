//! The dashboard is a client of the caregiver API (`/api/v1`, documented at
//! `/api/v1/openapi.json`): on the server it calls the router in-process
//! with the visitor's cookie, in the browser it uses `fetch`. Every role
//! check, validation and audit entry therefore lives in one place, the API.

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::future::Future;

/// A refusal or failure of an API call, as shown to the caregiver.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ApiError {
    /// HTTP status; 0 when the server could not be reached.
    pub status: u16,
    /// The API's `error` text, or what went wrong on the way.
    pub message: String,
}

impl std::fmt::Display for ApiError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

impl ApiError {
    /// Whether signing in would help.
    pub fn needs_sign_in(&self) -> bool {
        self.status == 401
    }
    fn transport(message: impl Into<String>) -> Self {
        ApiError {
            status: 0,
            message: message.into(),
        }
    }
}

/// The result of an API call.
pub type ApiResult<T> = Result<T, ApiError>;

/// Turns a response into `T`, or the API's `{"error": ...}` into an [`ApiError`].
pub fn decode<T: DeserializeOwned>(status: u16, body: &str) -> ApiResult<T> {
    if (200..300).contains(&status) {
        serde_json::from_str(body).map_err(|e| ApiError {
            status,
            message: format!("the server's answer could not be read: {e}"),
        })
    } else {
        #[derive(Deserialize)]
        struct Body {
            error: String,
        }
        let message = serde_json::from_str::<Body>(body)
            .map(|b| b.error)
            .unwrap_or_else(|_| format!("the server answered {status}"));
        Err(ApiError { status, message })
    }
}

#[cfg(feature = "ssr")]
pub use server_side::{Api, ApiFuture};

#[cfg(feature = "ssr")]
mod server_side {
    use std::future::Future;
    use std::pin::Pin;
    use std::sync::Arc;

    /// What an in-process API call returns: status and body text.
    pub type ApiFuture = Pin<Box<dyn Future<Output = (u16, String)> + Send>>;

    /// The caregiver API as a function, provided as context by the server
    /// so server-side rendering calls it without a socket.
    #[derive(Clone)]
    pub struct Api(pub Arc<dyn Fn(http::Request<String>) -> ApiFuture + Send + Sync>);
}

/// A way to call the API from here: on the server the in-process router
/// and the visitor's cookie, read from the reactive context when made (so
/// make it synchronously, in a resource's fetcher); in the browser `fetch`.
#[derive(Clone)]
pub struct Client {
    #[cfg(feature = "ssr")]
    api: Option<Api>,
    #[cfg(feature = "ssr")]
    cookie: Option<String>,
}

/// The client for this context.
pub fn client() -> Client {
    Client {
        #[cfg(feature = "ssr")]
        api: leptos::prelude::use_context::<Api>(),
        #[cfg(feature = "ssr")]
        cookie: leptos::prelude::use_context::<http::request::Parts>().and_then(|p| {
            p.headers
                .get(http::header::COOKIE)
                .and_then(|v| v.to_str().ok())
                .map(str::to_owned)
        }),
    }
}

impl Client {
    /// Sends a request; the status and body of the answer.
    fn send(
        &self,
        method: &'static str,
        path: String,
        body: Option<String>,
        csrf: Option<String>,
    ) -> impl Future<Output = ApiResult<(u16, String)>> + Send + 'static + use<> {
        #[cfg(feature = "ssr")]
        {
            let (api, cookie) = (self.api.clone(), self.cookie.clone());
            async move {
                let api = api.ok_or_else(|| ApiError::transport("no API in this context"))?;
                let mut req = http::Request::builder()
                    .method(method)
                    .uri(&path)
                    .header(http::header::ACCEPT, "application/json");
                if let Some(c) = cookie {
                    req = req.header(http::header::COOKIE, c);
                }
                if let Some(c) = csrf {
                    req = req.header("x-csrf-token", c);
                }
                if body.is_some() {
                    req = req.header(http::header::CONTENT_TYPE, "application/json");
                }
                let req = req
                    .body(body.unwrap_or_default())
                    .map_err(|e| ApiError::transport(e.to_string()))?;
                Ok((api.0)(req).await)
            }
        }
        #[cfg(all(feature = "hydrate", not(feature = "ssr")))]
        {
            send_wrapper::SendWrapper::new(async move {
                browser::fetch(method, &path, body, csrf)
                    .await
                    .map_err(|e| {
                        ApiError::transport(format!("the server could not be reached: {e}"))
                    })
            })
        }
        #[cfg(not(any(feature = "ssr", feature = "hydrate")))]
        {
            let _ = (method, path, body, csrf);
            async {
                Err(ApiError::transport(
                    "built without a transport (ssr or hydrate)",
                ))
            }
        }
    }

    /// `GET path` into `T`.
    pub fn get<T: DeserializeOwned>(
        &self,
        path: String,
    ) -> impl Future<Output = ApiResult<T>> + Send + 'static + use<T> {
        let call = self.send("GET", path, None, None);
        async move {
            let (status, body) = call.await?;
            decode(status, &body)
        }
    }
}

#[cfg(all(feature = "hydrate", not(feature = "ssr")))]
mod browser {
    use wasm_bindgen::{JsCast, JsValue};
    use wasm_bindgen_futures::JsFuture;

    fn text(e: JsValue) -> String {
        e.as_string()
            .or_else(|| {
                e.dyn_ref::<js_sys::Error>()
                    .map(|e| String::from(e.message()))
            })
            .unwrap_or_else(|| "network error".into())
    }

    /// A form's fields and files as `multipart/form-data`.
    pub async fn post_form(
        path: &str,
        form: &web_sys::HtmlFormElement,
    ) -> Result<(u16, String), String> {
        let data = web_sys::FormData::new_with_form(form).map_err(text)?;
        request("POST", path, None, Some(data.into()), None).await
    }

    /// A JSON body (or none), with the CSRF header when given.
    pub async fn fetch(
        method: &str,
        path: &str,
        body: Option<String>,
        csrf: Option<String>,
    ) -> Result<(u16, String), String> {
        let json = body.map(|b| JsValue::from_str(&b));
        let ct = json.as_ref().map(|_| "application/json");
        request(method, path, ct, json, csrf.as_deref()).await
    }

    async fn request(
        method: &str,
        path: &str,
        content_type: Option<&str>,
        body: Option<JsValue>,
        csrf: Option<&str>,
    ) -> Result<(u16, String), String> {
        let window = web_sys::window().ok_or("no window")?;
        let init = web_sys::RequestInit::new();
        init.set_method(method);
        init.set_credentials(web_sys::RequestCredentials::SameOrigin);
        let headers = web_sys::Headers::new().map_err(text)?;
        headers.set("Accept", "application/json").map_err(text)?;
        if let Some(c) = csrf {
            headers.set("X-CSRF-Token", c).map_err(text)?;
        }
        if let Some(ct) = content_type {
            headers.set("Content-Type", ct).map_err(text)?;
        }
        if let Some(b) = &body {
            init.set_body(b);
        }
        init.set_headers(&headers);
        let req = web_sys::Request::new_with_str_and_init(path, &init).map_err(text)?;
        let resp: web_sys::Response = JsFuture::from(window.fetch_with_request(&req))
            .await
            .map_err(text)?
            .dyn_into()
            .map_err(text)?;
        let body = JsFuture::from(resp.text().map_err(text)?)
            .await
            .map_err(text)?
            .as_string()
            .unwrap_or_default();
        Ok((resp.status(), body))
    }
}

/// `GET path` into `T`, with the client of this context.
pub fn get<T: DeserializeOwned>(
    path: String,
) -> impl Future<Output = ApiResult<T>> + Send + use<T> {
    client().get(path)
}

/// `method path` with a JSON body and the session's CSRF token, into `T`.
pub fn send_json<T: DeserializeOwned, B: Serialize>(
    method: &'static str,
    path: String,
    body: &B,
    csrf: String,
) -> impl Future<Output = ApiResult<T>> + Send + use<T, B> {
    let body = serde_json::to_string(body).ok();
    let call = client().send(method, path, body, Some(csrf));
    async move {
        let (status, body) = call.await?;
        decode(status, &body)
    }
}

/// Posts a form as `multipart/form-data` (files included) and reads the JSON answer.
#[cfg(all(feature = "hydrate", not(feature = "ssr")))]
pub async fn post_form<T: DeserializeOwned>(
    path: &str,
    form: &web_sys::HtmlFormElement,
) -> ApiResult<T> {
    let (status, body) = browser::post_form(path, form)
        .await
        .map_err(|e| ApiError::transport(format!("the server could not be reached: {e}")))?;
    decode(status, &body)
}

/// The live changes (`GET /api/v1/events`, server-sent events), heard
/// while the returned handle lives: `seen` gets each change, and a
/// `Resync` when the stream opens again after a break (changes may have
/// been missed). The browser reconnects by itself; nothing polls.
#[cfg(all(feature = "hydrate", not(feature = "ssr")))]
pub fn changes(seen: impl Fn(mars_wire::Change) + 'static) -> Option<Changes> {
    use wasm_bindgen::JsCast;
    use wasm_bindgen::closure::Closure;
    let source = web_sys::EventSource::new("/api/v1/events").ok()?;
    let seen = std::rc::Rc::new(seen);
    let on_change = {
        let seen = seen.clone();
        Closure::<dyn Fn(web_sys::MessageEvent)>::new(move |e: web_sys::MessageEvent| {
            let change = e
                .data()
                .as_string()
                .and_then(|d| serde_json::from_str::<mars_wire::Change>(&d).ok())
                .unwrap_or(mars_wire::Change::Resync);
            seen(change);
        })
    };
    let opened = std::cell::Cell::new(false);
    let on_open = Closure::<dyn Fn(web_sys::Event)>::new(move |_| {
        if opened.replace(true) {
            seen(mars_wire::Change::Resync);
        }
    });
    source
        .add_event_listener_with_callback("change", on_change.as_ref().unchecked_ref())
        .ok()?;
    source.set_onopen(Some(on_open.as_ref().unchecked_ref()));
    Some(Changes {
        source,
        _callbacks: (on_change, on_open),
    })
}

/// The stream's listeners, kept alive with it.
#[cfg(all(feature = "hydrate", not(feature = "ssr")))]
type Listeners = (
    wasm_bindgen::closure::Closure<dyn Fn(web_sys::MessageEvent)>,
    wasm_bindgen::closure::Closure<dyn Fn(web_sys::Event)>,
);

/// An open change stream; closed when dropped.
#[cfg(all(feature = "hydrate", not(feature = "ssr")))]
pub struct Changes {
    source: web_sys::EventSource,
    _callbacks: Listeners,
}

#[cfg(all(feature = "hydrate", not(feature = "ssr")))]
impl Drop for Changes {
    fn drop(&mut self) {
        self.source.close();
    }
}

/// Fetches at most this often when changes come in bursts (a fleet's
/// heartbeats), milliseconds: the first change schedules one fetch, the
/// changes until it runs ride along.
#[cfg(all(feature = "hydrate", not(feature = "ssr")))]
pub const REFRESH_MS: u64 = 250;

/// `refresh` run once for a burst of calls: [`REFRESH_MS`] after the first.
#[cfg(all(feature = "hydrate", not(feature = "ssr")))]
pub fn coalesced(refresh: impl Fn() + Clone + 'static) -> impl Fn() + Clone + 'static {
    let due = std::rc::Rc::new(std::cell::Cell::new(false));
    move || {
        if due.replace(true) {
            return;
        }
        let (due, refresh) = (due.clone(), refresh.clone());
        leptos::prelude::set_timeout(
            move || {
                due.set(false);
                refresh();
            },
            std::time::Duration::from_millis(REFRESH_MS),
        );
    }
}
