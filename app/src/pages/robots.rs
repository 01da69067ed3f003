//! `/robots`: each robot with its capabilities, queue and the rooms it files
//! observations into (an administrator chooses them), emergency stop and
//! resume (plain POSTs: stopping must never depend on JavaScript), and
//! for administrators registration and a new token, each shown once, and
//! revoking a token.

use crate::api::{self, ApiResult};
use crate::components::{Back, Csrf, signed_in};
use crate::model::{
    Connection, ProfileKind, ProfileVersion, Registered, RobotInfo, Role, RoomSummary, SessionInfo,
    utc,
};
use leptos::prelude::*;
use leptos_meta::Title;

type Data = (Vec<RobotInfo>, Vec<ProfileVersion>, Vec<RoomSummary>);

/// The robots page.
#[component]
pub fn Robots() -> impl IntoView {
    let data = Resource::new(
        || (),
        |_| {
            let r = api::get::<Vec<RobotInfo>>("/api/v1/robots".into());
            let p = api::get::<Vec<ProfileVersion>>("/api/v1/profiles".into());
            let rooms = api::get::<Vec<RoomSummary>>("/api/v1/rooms".into());
            async move { Ok::<Data, _>((r.await?, p.await?, rooms.await?)) as ApiResult<Data> }
        },
    );
    view! {
        <Title text="Robots"/>
        <h1>"Robots"</h1>
        {signed_in(data, |me, (robots, profiles, rooms)| {
            let rooms: Vec<(i64, String)> = rooms.into_iter().map(|r| (r.room.id, r.room.name)).collect();
            let robot_profiles: Vec<ProfileVersion> = profiles.into_iter().filter(|p| p.kind == ProfileKind::Robot).collect();
            // As rendered, then as the server's change events say.
            let list = RwSignal::new(robots);
            #[cfg(feature = "hydrate")]
            Effect::new(move |_| {
                let refresh = api::coalesced(move || {
                    let call = api::get::<Vec<RobotInfo>>("/api/v1/robots".into());
                    leptos::task::spawn_local(async move {
                        if let Ok(r) = call.await {
                            list.set(r);
                        }
                    });
                });
                let heard = move |c: mars_wire::Change| {
                    if matches!(c, mars_wire::Change::Robot { .. } | mars_wire::Change::Plan { .. } | mars_wire::Change::Resync) {
                        refresh();
                    }
                };
                let stream = send_wrapper::SendWrapper::new(api::changes(heard));
                on_cleanup(move || drop(stream));
            });
            let cards_me = me.clone();
            let cards_profiles = robot_profiles.clone();
            let cards_rooms = rooms.clone();
            view! {
                {move || {
                    let robots = list.get();
                    if robots.is_empty() {
                        view! { <p>"No robots registered yet."</p> }.into_any()
                    } else {
                        view! {
                            <div class="robots">
                                {robots.into_iter().map(|r| {
                                    let profile = r.profile_id.and_then(|id| cards_profiles.iter().find(|p| p.profile_id == id).cloned());
                                    view! { <RobotCard me=cards_me.clone() robot=r profile rooms=cards_rooms.clone()/> }
                                }).collect_view()}
                            </div>
                        }.into_any()
                    }
                }}
                {me.has(Role::Admin).then(|| view! { <Register me=me.clone() profiles=robot_profiles.clone()/> })}
            }
        })}
    }
}

fn capabilities(body: &serde_json::Value) -> Vec<(String, String)> {
    body.as_object()
        .map(|o| {
            o.iter()
                .filter(|(_, v)| v.is_number() || v.is_boolean() || v.is_string())
                .map(|(k, v)| {
                    (
                        k.replace('_', " "),
                        v.to_string().trim_matches('"').to_owned(),
                    )
                })
                .collect()
        })
        .unwrap_or_default()
}

/// In touch or not, with what it last said: "Online: idle, battery 87%,
/// last report 12:00:03 UTC".
fn connection_words(robot: &RobotInfo) -> String {
    let head = match robot.connection {
        Connection::Online => "Online",
        Connection::Offline if robot.seen_ms.is_none() => "Offline: it has never reported",
        Connection::Offline => "Offline: it signed off",
        Connection::ConnectionLost => "Connection lost",
    };
    let mut parts = Vec::new();
    if let Some(m) = robot
        .mode
        .filter(|_| robot.connection == Connection::Online)
    {
        parts.push(m.as_str().to_owned());
    }
    if let Some(b) = robot.battery_pct {
        parts.push(format!("battery {b}%"));
    }
    if let Some(t) = robot.seen_ms {
        parts.push(format!("last report {} UTC", utc(t)));
    }
    if parts.is_empty() {
        head.to_owned()
    } else {
        format!("{head}: {}", parts.join(", "))
    }
}

/// The rooms a robot files into, by name: "Files observations into: hall,
/// kitchen".
fn rooms_words(robot: &RobotInfo, rooms: &[(i64, String)]) -> String {
    let names: Vec<&str> = rooms
        .iter()
        .filter(|(id, _)| robot.room_ids.contains(id))
        .map(|(_, name)| name.as_str())
        .collect();
    if names.is_empty() {
        "Files observations into no room: an observation that names a room is refused.".into()
    } else {
        format!("Files observations into: {}.", names.join(", "))
    }
}

/// An administrator's form choosing the rooms a robot files into.
#[component]
fn RoomsForm(me: SessionInfo, robot: RobotInfo, rooms: Vec<(i64, String)>) -> impl IntoView {
    let f = |room: i64| format!("robot-{}-room-{room}", robot.id);
    view! {
        <details class="rooms">
            <summary>{format!("Rooms {} files into", robot.name)}</summary>
            <form method="post" action=format!("/ui/robots/{}/rooms", robot.id)>
                <Csrf me=me.clone()/>
                <Back/>
                // Always sent, so no box ticked means "no room".
                <input type="hidden" name="room_ids[]" value=""/>
                <fieldset>
                    <legend>{format!("The rooms {} may file observations into", robot.name)}</legend>
                    {if rooms.is_empty() {
                        view! { <p>"No rooms yet: make one on the upload page."</p> }.into_any()
                    } else {
                        rooms.into_iter().map(|(id, name)| view! {
                            <p class="check">
                                <input type="checkbox" id=f(id) name="room_ids[]" value=id.to_string() checked=robot.room_ids.contains(&id)/>
                                <label for=f(id)>{name}</label>
                            </p>
                        }).collect_view().into_any()
                    }}
                </fieldset>
                <button type="submit">{format!("Save the rooms of {}", robot.name)}</button>
            </form>
        </details>
    }
}

#[component]
fn RobotCard(
    me: SessionInfo,
    robot: RobotInfo,
    profile: Option<ProfileVersion>,
    rooms: Vec<(i64, String)>,
) -> impl IntoView {
    let stopped = robot.stopped_ms;
    let caregiver = me.has(Role::Caregiver);
    view! {
        <article class="card robot" class:stopped=stopped.is_some() aria-labelledby=format!("robot-{}", robot.id)>
            <h2 id=format!("robot-{}", robot.id)>{format!("{} (robot {})", robot.name, robot.id)}</h2>
            <p class="state">{match stopped {
                Some(t) => format!("■ Emergency stop since {} UTC", utc(t)),
                None => "● Running".to_owned(),
            }}</p>
            <p class="connection" data-connection=robot.connection.as_str()>{connection_words(&robot)}</p>
            {robot.running.clone().map(|r| view! {
                <p class="running">{format!("Running command {} of {}{}", r.seq, r.plan_id,
                    r.feedback.map(|f| format!(": {}", f.words())).unwrap_or_default())}</p>
            })}
            {robot.out_of_service_ms.map(|t| view! {
                <p class="out-of-service">{format!("Out of service since {} UTC: nothing is dispatched to it; its queue waits.", utc(t))}</p>
            })}
            <p class="rooms">{rooms_words(&robot, &rooms)}</p>
            {me.has(Role::Admin).then(|| view! {
                <RoomsForm me=me.clone() robot=robot.clone() rooms=rooms.clone()/>
                <TokenForms me=me.clone() robot=robot.clone()/>
            })}
            <dl class="queue">
                <dt>"Queued"</dt><dd>{robot.queued}</dd>
                <dt>"Leased now"</dt><dd>{robot.leased}</dd>
                <dt>"Done"</dt><dd>{robot.done}</dd>
                <dt>"Failed"</dt><dd>{robot.failed}</dd>
            </dl>
            {match profile {
                Some(p) => view! {
                    <details>
                        <summary>{format!("Capabilities: {} (version {})", p.name, p.version)}</summary>
                        <dl class="caps">{capabilities(&p.body.to_json()).into_iter().map(|(k, v)| view! { <dt>{k}</dt><dd>{v}</dd> }).collect_view()}</dl>
                    </details>
                }.into_any(),
                None => view! { <p>"No robot profile assigned: plans for any robot profile are accepted."</p> }.into_any(),
            }}
            {caregiver.then(|| match robot.out_of_service_ms {
                None => view! {
                    <form method="post" action=format!("/ui/robots/{}/out-of-service", robot.id)>
                        <Csrf me=me.clone()/>
                        <Back/>
                        <button type="submit">{format!("Take {} out of service", robot.name)}</button>
                    </form>
                }.into_any(),
                Some(_) => view! {
                    <form method="post" action=format!("/ui/robots/{}/in-service", robot.id)>
                        <Csrf me=me.clone()/>
                        <Back/>
                        <button type="submit">{format!("Put {} back in service", robot.name)}</button>
                    </form>
                }.into_any(),
            })}
            {match stopped {
                None => view! {
                    <form method="post" action=format!("/ui/robots/{}/stop", robot.id)>
                        <Csrf me=me.clone()/>
                        <Back/>
                        <button type="submit" class="stop">{format!("Emergency stop {}", robot.name)}</button>
                    </form>
                }.into_any(),
                Some(_) if !caregiver => view! {
                    <p class="hint">"Stopped: a caregiver resumes it."</p>
                }.into_any(),
                Some(_) => view! {
                    <form method="post" action=format!("/ui/robots/{}/resume", robot.id)>
                        <Csrf me=me.clone()/>
                        <Back/>
                        <button type="submit">{format!("Resume {}", robot.name)}</button>
                    </form>
                }.into_any(),
            }}
        </article>
    }
}

/// An administrator's controls of a robot's token: a new one (shown once;
/// the old one stops working) or none (the robot is refused until given one).
#[component]
fn TokenForms(me: SessionInfo, robot: RobotInfo) -> impl IntoView {
    let outcome = RwSignal::new(None::<Result<Registered, String>>);
    let csrf = me.csrf_token.clone();
    let id = robot.id;
    let rotate = move |_| {
        let call = api::send_json::<Registered, _>(
            "POST",
            format!("/api/v1/robots/{id}/token"),
            &serde_json::json!({}),
            csrf.clone(),
        );
        leptos::task::spawn_local(async move {
            outcome.set(Some(call.await.map_err(|e| e.message)));
        });
    };
    view! {
        <details class="token">
            <summary>{format!("Token of {}", robot.name)}</summary>
            <button type="button" on:click=rotate>{format!("Give {} a new token", robot.name)}</button>
            <noscript><p>"A new token needs JavaScript, so it is never put in a web address."</p></noscript>
            <div aria-live="polite">
                {move || outcome.get().map(|o| match o {
                    Ok(r) => view! {
                        <div class="banner notice" role="status">
                            <p>{format!("The new token of {}, shown only this once (the old one works no more):", r.name)}</p>
                            <p><code class="token">{r.token}</code></p>
                        </div>
                    }.into_any(),
                    Err(e) => view! { <p class="banner error" role="alert">{e}</p> }.into_any(),
                })}
            </div>
            <form method="post" action=format!("/ui/robots/{}/revoke", robot.id)>
                <Csrf me=me.clone()/>
                <Back/>
                <button type="submit">{format!("Revoke the token of {}", robot.name)}</button>
            </form>
        </details>
    }
}

#[component]
fn Register(me: SessionInfo, profiles: Vec<ProfileVersion>) -> impl IntoView {
    let name = RwSignal::new(String::new());
    let profile = RwSignal::new(profiles.first().map(|p| p.profile_id));
    let outcome = RwSignal::new(None::<Result<Registered, String>>);
    let csrf = me.csrf_token.clone();
    let submit = move |ev: leptos::ev::SubmitEvent| {
        ev.prevent_default();
        let body = serde_json::json!({ "name": name.get_untracked(), "profile_id": profile.get_untracked() });
        let call =
            api::send_json::<Registered, _>("POST", "/api/v1/robots".into(), &body, csrf.clone());
        leptos::task::spawn_local(async move {
            outcome.set(Some(call.await.map_err(|e| e.message)));
        });
    };
    view! {
        <form class="card register" on:submit=submit aria-labelledby="register-title">
            <h2 id="register-title">"Register a robot"</h2>
            <label for="robot-name">"Name"</label>
            <input id="robot-name" required maxlength="100" prop:value=move || name.get() on:input=move |ev| name.set(event_target_value(&ev))/>
            <label for="robot-profile">"Robot profile (its capabilities)"</label>
            <select id="robot-profile" on:change=move |ev| profile.set(event_target_value(&ev).parse().ok())>
                {profiles.into_iter().map(|p| view! { <option value=p.profile_id.to_string()>{p.name}</option> }).collect_view()}
            </select>
            <button type="submit" class="primary">"Register"</button>
            <noscript><p>"Registering needs JavaScript, so the token is never put in a web address."</p></noscript>
            <div aria-live="polite">
                {move || outcome.get().map(|o| match o {
                    Ok(r) => view! {
                        <div class="banner notice" role="status">
                            <p>{format!("Registered {} as robot {}. Its token, shown only this once:", r.name, r.id)}</p>
                            <p><code class="token">{r.token}</code></p>
                            <p>"Give it to the robot (MARS_ROBOT_TOKEN); only its hash is stored."</p>
                        </div>
                    }.into_any(),
                    Err(e) => view! { <p class="banner error" role="alert">{e}</p> }.into_any(),
                })}
            </div>
        </form>
    }
}
