//! Pieces every page uses: the session, the header with navigation, the
//! notice banner, the sign-in form and the loading/error frame.

use crate::api::{self, ApiResult};
use crate::model::{SessionInfo, Status};
use leptos::prelude::*;
use leptos_router::components::A;
use leptos_router::hooks::{use_location, use_query_map};
use mars_wire::{Notice, Refusal};
use serde::Serialize;
use serde::de::DeserializeOwned;

/// Who is signed in and what the server can do, loaded once per page load.
#[derive(Clone, Copy)]
pub struct Session {
    /// `GET /api/v1/auth/me`.
    pub me: Resource<ApiResult<SessionInfo>>,
    /// `GET /api/v1/status`.
    pub status: Resource<ApiResult<Status>>,
}

/// Loads the session and provides it to every page.
pub fn provide_session() -> Session {
    let s = Session {
        me: Resource::new(|| (), |_| api::get::<SessionInfo>("/api/v1/auth/me".into())),
        status: Resource::new(|| (), |_| api::get::<Status>("/api/v1/status".into())),
    };
    provide_context(s);
    s
}

/// The session's CSRF token as the hidden field every form sends.
#[component]
pub fn Csrf(
    /// The signed-in user.
    me: SessionInfo,
) -> impl IntoView {
    view! { <input type="hidden" name="csrf" value=me.csrf_token/> }
}

/// The page to return to after a form: this one.
#[component]
pub fn Back() -> impl IntoView {
    let here = use_location();
    view! { <input type="hidden" name="back" value=move || here.pathname.get()/> }
}

/// The site header: name, navigation, who is signed in, where photos go.
#[component]
pub fn Header(
    /// The session.
    session: Session,
) -> impl IntoView {
    let links = [
        ("/", "Home"),
        ("/upload", "Upload"),
        ("/approvals", "Approvals"),
        ("/profiles", "Profiles"),
        ("/robots", "Robots"),
        ("/alerts", "Alerts"),
        ("/audit", "Audit log"),
    ];
    view! {
        <header class="site">
            <a class="brand" href="/">"MARS"</a>
            <nav aria-label="Main">
                <ul>
                    {links
                        .into_iter()
                        .map(|(href, text)| view! { <li><A href=href>{text}</A></li> })
                        .collect_view()}
                </ul>
            </nav>
            <Transition fallback=|| ()>
                {move || Suspend::new(async move {
                    match session.me.await {
                        Ok(me) => view! {
                            <form class="who" method="post" action="/ui/auth/logout">
                                <span>"Signed in as " <a href="/account" title="Your account"><strong>{me.username.clone()}</strong></a></span>
                                {me.has(crate::model::Role::Admin).then(|| view! { <a href="/people">"People"</a> })}
                                <Csrf me/>
                                <input type="hidden" name="back" value="/sign-in"/>
                                <button type="submit">"Sign out"</button>
                            </form>
                            <crate::watch::AlertWatch/>
                        }
                        .into_any(),
                        Err(_) => view! { <a class="who" href="/sign-in">"Sign in"</a> }.into_any(),
                    }
                })}
            </Transition>
        </header>
        <Transition fallback=|| ()>
            {move || Suspend::new(async move {
                match session.status.await {
                    Ok(s) if s.leaves_machine() => view! {
                        <p class="privacy cloud" role="note">
                            <strong>"Photos leave this machine: "</strong>{s.privacy}
                        </p>
                    }
                    .into_any(),
                    Ok(s) => view! {
                        <p class="privacy local" role="note">"Local: " {s.privacy} "."</p>
                    }
                    .into_any(),
                    Err(_) => ().into_any(),
                }
            })}
        </Transition>
    }
}

/// The outcome of the last form, from the `notice` or `error` query
/// parameter: a code with fixed words, so a link cannot put its own text in
/// the banner. An unknown code shows nothing.
#[component]
pub fn Banner() -> impl IntoView {
    let q = use_query_map();
    move || {
        let q = q.get();
        let refusal = q.get("error").and_then(|e| Refusal::from_name(&e));
        let notice = q.get("notice").and_then(|n| Notice::from_name(&n));
        match (refusal, notice) {
            (Some(r), _) => {
                view! { <p class="banner error" role="alert" data-code=r.as_str()>{r.text()}</p> }
                    .into_any()
            }
            (None, Some(n)) => {
                view! { <p class="banner notice" role="status" data-code=n.as_str()>{n.text()}</p> }
                    .into_any()
            }
            (None, None) => ().into_any(),
        }
    }
}

/// The sign-in form; a plain POST, so it works without JavaScript.
#[component]
pub fn SignInForm() -> impl IntoView {
    view! {
        <section class="card sign-in" aria-labelledby="sign-in-title">
            <h1 id="sign-in-title">"Sign in"</h1>
            <form method="post" action="/ui/auth/login">
                <label for="username">"User name"</label>
                <input id="username" name="username" autocomplete="username" required/>
                <label for="password">"Password"</label>
                <input id="password" name="password" type="password" autocomplete="current-password" required/>
                <Back/>
                <button type="submit" class="primary">"Sign in"</button>
            </form>
        </section>
    }
}

/// Shows `data` once loaded, through `body`; the sign-in form when the
/// session has ended, and the API's words when the call failed.
pub fn signed_in<T, V, F>(data: Resource<ApiResult<T>>, body: F) -> impl IntoView
where
    T: Clone + Send + Sync + Serialize + DeserializeOwned + 'static,
    F: Fn(SessionInfo, T) -> V + Clone + Send + Sync + 'static,
    V: IntoView + 'static,
{
    let session = expect_context::<Session>().me;
    view! {
        <Suspense fallback=|| view! { <p class="loading" role="status">"Loading…"</p> }>
            {move || {
                let body = body.clone();
                Suspend::new(async move {
                    match (session.await, data.await) {
                        (Err(e), _) | (_, Err(e)) if e.needs_sign_in() => {
                            view! { <SignInForm/> }.into_any()
                        }
                        (Err(e), _) | (_, Err(e)) => {
                            view! { <p class="banner error" role="alert">{e.message}</p> }.into_any()
                        }
                        (Ok(me), Ok(d)) => body(me, d).into_any(),
                    }
                })
            }}
        </Suspense>
    }
}
