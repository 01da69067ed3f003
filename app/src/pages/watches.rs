//! A room's watches on its card: each watch, its last and next look and
//! what it saw, and the forms that make one (a camera's snapshot address,
//! or a robot and its viewpoint) or end it.

use crate::components::{Back, Csrf};
use crate::model::{RobotInfo, SessionInfo, utc};
use leptos::prelude::*;
use mars_wire::{WatchKind, WatchView};

/// The intervals offered, seconds, with their words.
const EVERY: [(u32, &str); 6] = [
    (60, "every minute"),
    (300, "every 5 minutes"),
    (900, "every 15 minutes"),
    (1800, "every 30 minutes"),
    (3600, "every hour"),
    (10, "every 10 seconds"),
];

fn every_words(s: u32) -> String {
    EVERY
        .iter()
        .find(|(v, _)| *v == s)
        .map_or_else(|| format!("every {s} s"), |(_, w)| (*w).to_owned())
}

/// The watches of one room, and the forms to add one.
#[component]
pub fn RoomWatches(
    /// The room.
    room_id: i64,
    /// Its watches.
    watches: Vec<WatchView>,
    /// The robots a watch may send.
    robots: Vec<RobotInfo>,
    /// Who is signed in.
    me: SessionInfo,
) -> impl IntoView {
    let list = watches
        .into_iter()
        .map(|w| watch_line(w, me.clone(), &robots))
        .collect_view();
    let robot_options = robots
        .iter()
        .map(|r| view! { <option value=r.id.to_string()>{r.name.clone()}</option> })
        .collect_view();
    let every = || {
        EVERY
            .iter()
            .map(|(s, w)| view! { <option value=s.to_string()>{*w}</option> })
            .collect_view()
    };
    let camera_id = format!("watch-camera-{room_id}");
    let robot_id = format!("watch-robot-{room_id}");
    let (camera_for, robot_for) = (camera_id.clone(), robot_id.clone());
    view! {
        <ul class="watches">{list}</ul>
        <details>
            <summary>"Watch this room"</summary>
            <form method="post" action=format!("/ui/rooms/{room_id}/watches") aria-labelledby=camera_for>
                <h3 id=camera_id>"By a camera's snapshot"</h3>
                <Csrf me=me.clone()/>
                <Back/>
                <input type="hidden" name="kind" value="camera"/>
                <label>"Snapshot address (http or https: Home Assistant's camera proxy, Frigate's latest.jpg, an IP camera)"
                    <input type="url" name="url" required/></label>
                <label>"User name (leave empty for a token)" <input type="text" name="username" autocomplete="off"/></label>
                <label>"Password or token (kept sealed, never shown again)" <input type="password" name="secret" autocomplete="new-password"/></label>
                <label>"Look" <select name="every_s">{every()}</select></label>
                <button type="submit">"Watch by this camera"</button>
            </form>
            <form method="post" action=format!("/ui/rooms/{room_id}/watches") aria-labelledby=robot_for>
                <h3 id=robot_id>"By a robot"</h3>
                <p>"Making this watch approves the robot's route to the viewpoint once: its look commands are queued without another approval. A robot under an emergency stop or out of service is sent none."</p>
                <Csrf me=me.clone()/>
                <Back/>
                <input type="hidden" name="kind" value="robot"/>
                <label>"Robot" <select name="robot_id" required>{robot_options}</select></label>
                <fieldset>
                    <legend>"Viewpoint in the robot's map"</legend>
                    <label>"x, m" <input type="number" step="0.01" name="viewpoint.x_m" required/></label>
                    <label>"y, m" <input type="number" step="0.01" name="viewpoint.y_m" required/></label>
                    <label>"camera height, m" <input type="number" step="0.01" name="viewpoint.z_m" value="1.0" required/></label>
                    <label>"heading, rad" <input type="number" step="0.01" name="viewpoint.yaw_rad" value="0" required/></label>
                    <label>"tilt down, rad" <input type="number" step="0.01" name="viewpoint.pitch_rad" value="0.35" required/></label>
                </fieldset>
                <label>"Look" <select name="every_s">{every()}</select></label>
                <button type="submit">"Watch by this robot"</button>
            </form>
        </details>
    }
}

fn watch_line(w: WatchView, me: SessionInfo, robots: &[RobotInfo]) -> impl IntoView + use<> {
    let by = match w.kind {
        WatchKind::Camera => format!("camera {}", w.url.clone().unwrap_or_default()),
        WatchKind::Robot => {
            let name = robots
                .iter()
                .find(|r| Some(r.id) == w.robot_id)
                .map_or_else(
                    || format!("robot {}", w.robot_id.unwrap_or_default()),
                    |r| r.name.clone(),
                );
            format!("{name} (route approved by {})", w.created_by)
        }
    };
    let last = w.last_run_ms.map_or_else(|| "not yet".to_owned(), utc);
    let failing = w.failures > 0;
    let counts = format!(
        "{} frames: {} analysed, {} unchanged (no model ran), {} superseded",
        w.frames, w.analysed, w.unchanged, w.superseded
    );
    view! {
        <li class:high=failing>
            <strong>{format!("Watched by {by}, {}", every_words(w.every_s))}</strong>
            <br/>
            {format!("Last look {last} UTC: {}", if w.last_result.is_empty() { "-" } else { &w.last_result })}
            {w.last_analysis_id.map(|a| view! { " " <a href=format!("/analyses/{a}")>{format!("analysis {a}")}</a> })}
            <br/>
            <small>{format!("Next look {} UTC · {counts}", utc(w.next_run_ms))}
                {failing.then(|| format!(" · {} failed in a row", w.failures))}</small>
            {w.person.map(|p| view! { <br/><strong>{format!("The person: {p}")}</strong> })}
            <form method="post" action=format!("/ui/watches/{}/look", w.id) class="inline">
                <Csrf me=me.clone()/>
                <Back/>
                <button type="submit">"Look now"</button>
            </form>
            <form method="post" action=format!("/ui/watches/{}/remove", w.id) class="inline">
                <Csrf me=me/>
                <Back/>
                <button type="submit">"End this watch"</button>
            </form>
        </li>
    }
}
