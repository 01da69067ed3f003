//! `/upload`: one or more photos (dropped or chosen), an optional depth map,
//! the person profile; a plain multipart POST to `/ui/upload`, which with
//! JavaScript is sent by `fetch` so progress and errors show on this page.

use crate::api;
use crate::components::{Back, Csrf, signed_in};
use crate::model::{ProfileVersion, RoomSummary, SessionInfo, person_profiles};
use leptos::html;
use leptos::prelude::*;
use leptos_meta::Title;

/// The upload page.
#[component]
pub fn Upload() -> impl IntoView {
    let data = Resource::new(
        || (),
        |_| {
            let c = api::client();
            async move {
                let profiles: Vec<ProfileVersion> = c.get("/api/v1/profiles".into()).await?;
                let rooms: Vec<RoomSummary> = c.get("/api/v1/rooms".into()).await?;
                Ok::<_, api::ApiError>((profiles, rooms))
            }
        },
    );
    let status = expect_context::<crate::components::Session>().status;
    view! {
        <Title text="Upload"/>
        <h1>"Upload photos of a room"</h1>
        // What perception will look with, and the models' licences.
        <Transition fallback=|| ()>
            {move || Suspend::new(async move {
                match status.await {
                    Ok(s) if !s.models.is_empty() => view! {
                        <p class="models" role="note">"Perception: " {s.models}</p>
                    }
                    .into_any(),
                    _ => ().into_any(),
                }
            })}
        </Transition>
        {signed_in(data, |me, (profiles, rooms)| view! {
            <UploadForm me=me.clone() profiles rooms/>
            <NewRoom me/>
        })}
    }
}

/// A form that makes a named room (a plain POST to `/ui/rooms`, back to this page).
#[component]
pub fn NewRoom(
    /// The signed-in user (for the CSRF token).
    me: SessionInfo,
) -> impl IntoView {
    view! {
        <form class="card new-room" method="post" action="/ui/rooms">
            <Csrf me/>
            <Back/>
            <label for="room-name">"New room (kitchen, hall, Mum's bedroom…)"</label>
            <input id="room-name" name="name" required maxlength="100"/>
            <button type="submit">"Make the room"</button>
        </form>
    }
}

#[component]
fn UploadForm(
    me: SessionInfo,
    profiles: Vec<ProfileVersion>,
    rooms: Vec<RoomSummary>,
) -> impl IntoView {
    let busy = RwSignal::new(None::<String>);
    let error = RwSignal::new(None::<String>);
    let chosen = RwSignal::new(Vec::<String>::new());
    let input = NodeRef::<html::Input>::new();
    let persons = person_profiles(&profiles);
    #[cfg(feature = "hydrate")]
    let navigate = leptos_router::hooks::use_navigate();
    let names = move || {
        #[cfg(feature = "hydrate")]
        if let Some(files) = input.get_untracked().and_then(|i| i.files()) {
            chosen.set(
                (0..files.length())
                    .filter_map(|k| files.get(k))
                    .map(|f| f.name())
                    .collect(),
            );
        }
    };
    let on_drop = move |ev: leptos::ev::DragEvent| {
        ev.prevent_default();
        #[cfg(feature = "hydrate")]
        if let (Some(files), Some(i)) = (
            ev.data_transfer().and_then(|d| d.files()),
            input.get_untracked(),
        ) {
            i.set_files(Some(&files));
        }
        names();
    };
    let on_submit = move |ev: leptos::ev::SubmitEvent| {
        #[cfg(feature = "hydrate")]
        {
            use wasm_bindgen::JsCast;
            ev.prevent_default();
            let Some(form) = ev
                .target()
                .and_then(|t| t.dyn_into::<web_sys::HtmlFormElement>().ok())
            else {
                return;
            };
            let n = input
                .get_untracked()
                .and_then(|i| i.files())
                .map(|f| f.length())
                .unwrap_or(0);
            error.set(None);
            busy.set(Some(format!(
                "Uploading {n} photo{} and running perception on this machine…",
                if n == 1 { "" } else { "s" }
            )));
            let navigate = navigate.clone();
            leptos::task::spawn_local(async move {
                match api::post_form::<UploadAnswer>("/ui/upload", &form).await {
                    Ok(a) => {
                        busy.set(None);
                        match a.analyses.as_slice() {
                            [one] if !a.notes.is_empty() => navigate(
                                &format!("/analyses/{one}?notice=read_by_content"),
                                Default::default(),
                            ),
                            [one] => navigate(&format!("/analyses/{one}"), Default::default()),
                            _ => navigate("/?notice=analyses_ready", Default::default()),
                        }
                    }
                    Err(e) => {
                        busy.set(None);
                        error.set(Some(e.message));
                    }
                }
            });
        }
        #[cfg(not(feature = "hydrate"))]
        let _ = ev;
    };
    view! {
        <form class="card upload" method="post" action="/ui/upload" enctype="multipart/form-data" on:submit=on_submit>
            <Csrf me/>
            <Back/>
            <label class="drop" for="photos" on:dragover=|ev: leptos::ev::DragEvent| ev.prevent_default() on:drop=on_drop>
                <span class="big">"Drop photos here, or choose them"</span>
                <span>"JPEG, PNG or WebP, up to 32 MiB and 8192 pixels a side."</span>
            </label>
            <input id="photos" name="photo" type="file" accept="image/jpeg,image/png,image/webp" multiple required node_ref=input on:change=move |_| names()/>
            <ul class="chosen" aria-live="polite">{move || chosen.get().into_iter().map(|n| view! { <li>{n}</li> }).collect_view()}</ul>
            <label for="profile">"Person profile"</label>
            <select id="profile" name="profile_id">
                {persons.into_iter().map(|p| view! {
                    <option value=p.profile_id.to_string()>{format!("{} (version {})", p.name, p.version)}</option>
                }).collect_view()}
            </select>
            <label for="room">"Room (what MARS was told about it applies to these photos)"</label>
            <select id="room" name="room_id">
                <option value="">"No room"</option>
                {rooms.into_iter().map(|r| view! {
                    <option value=r.room.id.to_string()>{format!("{} ({} facts)", r.room.name, r.facts)}</option>
                }).collect_view()}
            </select>
            <details>
                <summary>"Depth map (optional, from an RGB-D camera)"</summary>
                <label for="depth">"16-bit PNG depth map of the first photo"</label>
                <input id="depth" name="depth" type="file" accept="image/png"/>
                <label for="intrinsics">"Depth camera matrix: 9 numbers (fx 0 cx 0 fy cy 0 0 1)"</label>
                <input id="intrinsics" name="intrinsics" placeholder="525 0 319.5 0 525 239.5 0 0 1"/>
                <label for="encoding">"Depth encoding"</label>
                <select id="encoding" name="encoding">
                    <option value="mm">"millimetres"</option>
                    <option value="sunrgbd">"SUN RGB-D (millimetres rotated by 3 bits)"</option>
                </select>
                <label for="scale">"Depth pixels per photo pixel (only if the sizes differ)"</label>
                <input id="scale" name="scale" inputmode="decimal"/>
            </details>
            <button type="submit" class="primary" disabled=move || busy.get().is_some()>"Upload and analyse"</button>
            <div aria-live="polite">
                {move || busy.get().map(|m| view! { <p class="busy" role="status"><progress aria-label="Analysing"></progress> " " {m}</p> })}
            </div>
            <div aria-live="assertive">
                {move || error.get().map(|m| view! { <p class="banner error" role="alert">{m}</p> })}
            </div>
        </form>
    }
}

/// `/ui/upload`'s JSON answer.
#[derive(Debug, Clone, serde::Deserialize)]
pub struct UploadAnswer {
    /// The new analyses, one per photo.
    pub analyses: Vec<i64>,
    /// Files whose declared type was not what their bytes are, and what MARS read them as.
    #[serde(default)]
    pub notes: Vec<String>,
}
