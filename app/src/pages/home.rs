//! `/`: rooms seen lately, recent analyses, alerts waiting, robots at a glance.

use crate::api::{self, ApiResult};
use crate::components::{Back, Csrf, signed_in};
use crate::model::{
    AlertLevel, AlertRecord, AlertState, AnalysisSummary, PlanStatus, RobotInfo, Role, RoomHolds,
    RoomSummary, Subject, utc,
};
use leptos::prelude::*;
use leptos_meta::Title;

use super::watches::RoomWatches;

type HomeData = (
    Vec<AnalysisSummary>,
    Vec<AlertRecord>,
    Vec<RobotInfo>,
    Vec<RoomSummary>,
    Vec<mars_wire::WatchView>,
);

/// The home page.
#[component]
pub fn Home() -> impl IntoView {
    let data = Resource::new(
        || (),
        |_| {
            let a = api::get::<Vec<AnalysisSummary>>("/api/v1/analyses".into());
            let b = api::get::<Vec<AlertRecord>>("/api/v1/alerts?active=true".into());
            let c = api::get::<Vec<RobotInfo>>("/api/v1/robots".into());
            let d = api::get::<Vec<RoomSummary>>("/api/v1/rooms".into());
            let e = api::get::<Vec<mars_wire::WatchView>>("/api/v1/watches".into());
            async move {
                Ok::<HomeData, _>((a.await?, b.await?, c.await?, d.await?, e.await?))
                    as ApiResult<HomeData>
            }
        },
    );
    view! {
        <Title text="Home"/>
        <h1>"Home"</h1>
        {signed_in(data, |me, (analyses, alerts, robots, rooms, watches)| {
            let stopped = robots.iter().filter(|r| r.stopped_ms.is_some()).count();
            view! {
                <div class="grid">
                    <section class="card" aria-labelledby="alerts-title">
                        <h2 id="alerts-title">"Alerts open (" {alerts.len()} ")"</h2>
                        {if alerts.is_empty() {
                            view! { <p>"No open alerts."</p> }.into_any()
                        } else {
                            view! {
                                <ul class="alerts">
                                    {alerts.into_iter().map(|a| {
                                        let urgent = a.level != AlertLevel::Info;
                                        let tag = match a.level {
                                            AlertLevel::Critical => "▲ Critical",
                                            AlertLevel::Warning => "▲ Warning",
                                            AlertLevel::Info => "● Info",
                                        };
                                        let taken = a.acknowledged.as_ref().map(|k| format!(" · taken on by {}", k.by));
                                        let watched = a.watched.as_ref().map(|w| format!(" · watched: {w}"));
                                        let open = a.state == AlertState::Open;
                                        view! {
                                            <li class:high=urgent>
                                                <span class="tag">{tag}</span>
                                                " " {a.message} " "
                                                <small>
                                                    {utc(a.at_ms)} " · " {subject_link(&a.subject)}
                                                    {(a.times_seen > 1).then(|| format!(" · seen {} times", a.times_seen))}
                                                    {taken}
                                                    {watched}
                                                </small>
                                                {open.then(|| view! {
                                                    <form method="post" action=format!("/ui/alerts/{}/acknowledge", a.id) class="inline">
                                                        <Csrf me=me.clone()/>
                                                        <Back/>
                                                        <button type="submit">"Acknowledge"</button>
                                                    </form>
                                                })}
                                            </li>
                                        }
                                    }).collect_view()}
                                </ul>
                            }.into_any()
                        }}
                    </section>
                    <section class="card" aria-labelledby="rooms-title">
                        <h2 id="rooms-title">"Rooms"</h2>
                        {if rooms.is_empty() {
                            view! { <p>"No rooms yet. Make one and " <a href="/upload">"upload its photos"</a> "."</p> }.into_any()
                        } else {
                            view! {
                                <ul class="rooms">
                                    {rooms.into_iter().map(|r| {
                                        let theirs: Vec<_> = watches.iter().filter(|w| w.room_id == r.room.id).cloned().collect();
                                        let room_id = r.room.id;
                                        let (me, robots) = (me.clone(), robots.clone());
                                        view! {
                                        <li>
                                            <strong>{r.room.name.clone()}</strong>
                                            " — " {r.facts} {if r.facts == 1 { " fact kept" } else { " facts kept" }} ". "
                                            {match r.latest_analysis {
                                                Some(id) => view! {
                                                    <a href=format!("/analyses/{id}")>{format!("Latest analysis {id}")}</a>
                                                    {if r.unresolved > 0 {
                                                        format!(": {} unresolved", r.unresolved)
                                                    } else {
                                                        ": nothing unresolved".to_owned()
                                                    }}
                                                    {(!r.unchecked.is_empty()).then(|| format!(
                                                        "; not checked: {}",
                                                        r.unchecked.iter().map(|f| family_name(f)).collect::<Vec<_>>().join(", ")
                                                    ))}
                                                }.into_any(),
                                                None => view! { "No photo yet." }.into_any(),
                                            }}
                                            <RoomWatches room_id watches=theirs robots me=me.clone()/>
                                            {me.has(Role::Caregiver).then(|| view! { <EraseRoom me=me.clone() room=r.clone()/> })}
                                        </li>
                                    }}).collect_view()}
                                </ul>
                            }.into_any()
                        }}
                    </section>
                    <section class="card" aria-labelledby="robots-title">
                        <h2 id="robots-title">"Robots"</h2>
                        <p>
                            {robots.len()} " registered, " {stopped} " under emergency stop. "
                            <a href="/robots">"Robots and their queues"</a>
                        </p>
                    </section>
                </div>
                <section aria-labelledby="recent-title">
                    <h2 id="recent-title">"Recent analyses"</h2>
                    <AnalysisTable analyses/>
                </section>
            }
        })}
    }
}

/// A hazard family's wire name in words ("wet_floor" -> "wet floors and spills").
pub fn family_name(slug: &str) -> String {
    mars_core::hazard::HazardFamily::from_slug(slug)
        .map_or_else(|| slug.replace('_', " "), |f| f.to_string())
}

/// A subject as a link where there is a page for it: an analysis, the
/// analysis a plan was made from, the robots.
pub fn subject_link(subject: &Subject) -> AnyView {
    let text = subject.to_string();
    match (subject, subject.analysis()) {
        (Subject::Analysis(id), _) => {
            view! { <a href=format!("/analyses/{id}")>{format!("analysis {id}")}</a> }.into_any()
        }
        (Subject::Plan(id), Some(a)) => {
            view! { <a href=format!("/analyses/{a}")>{id.clone()}</a> }.into_any()
        }
        (Subject::Robot(_), _) => view! { <a href="/robots">{text}</a> }.into_any(),
        _ => text.into_any(),
    }
}

/// Status words for a plan status.
pub fn plan_status_text(s: PlanStatus) -> &'static str {
    match s {
        PlanStatus::Draft => "waiting for approval",
        PlanStatus::Rejected => "rejected",
        PlanStatus::Superseded => "superseded",
        PlanStatus::Queued => "approved, queued",
        PlanStatus::InProgress => "in progress",
        PlanStatus::Done => "done",
        PlanStatus::Failed => "a command failed: retry it, skip it or cancel the rest",
        PlanStatus::Cancelled => "cancelled",
        PlanStatus::Held => "held before delivery: approve it again",
    }
}

/// Analyses as a table.
#[component]
pub fn AnalysisTable(
    /// Newest first.
    analyses: Vec<AnalysisSummary>,
) -> impl IntoView {
    if analyses.is_empty() {
        return view! { <p>"None yet. " <a href="/upload">"Upload a photo"</a> "."</p> }.into_any();
    }
    view! {
        <div class="table-wrap">
            <table>
                <thead><tr><th scope="col">"Analysis"</th><th scope="col">"When (UTC)"</th><th scope="col">"Room"</th><th scope="col">"Plan"</th></tr></thead>
                <tbody>
                    {analyses.into_iter().map(|a| view! {
                        <tr>
                            <td><a href=format!("/analyses/{}", a.id)>{format!("Analysis {}", a.id)}</a></td>
                            <td>{utc(a.created_ms)}</td>
                            <td>{a.room}</td>
                            <td>{a.plan.map(|(id, s)| format!("{id}: {}", plan_status_text(s))).unwrap_or_else(|| "no plan".into())}</td>
                        </tr>
                    }).collect_view()}
                </tbody>
            </table>
        </div>
    }
    .into_any()
}

/// `n` of `one`, or of its plural `many`: "1 watch", "2 watches".
fn count(n: u64, one: &str, many: &str) -> String {
    format!("{n} {}", if n == 1 { one } else { many })
}

/// What erasing a room takes along, in words.
fn holds_words(h: &RoomHolds, facts: usize) -> String {
    [
        count(
            h.analyses,
            "analysis (every version, its plan and its commands)",
            "analyses (every version, their plans and their commands)",
        ),
        count(h.photos, "photo", "photos"),
        count(
            h.alerts,
            "alert with its timeline",
            "alerts with their timelines",
        ),
        count(h.watches, "watch", "watches"),
        count(facts as u64, "standing fact", "standing facts"),
        count(h.robots, "robot assignment", "robot assignments"),
    ]
    .join(", ")
}

/// "Erase this room…": what it takes along, spelled out, and a confirmation.
#[component]
fn EraseRoom(me: crate::model::SessionInfo, room: RoomSummary) -> impl IntoView {
    let name = room.room.name.clone();
    let holds = room.holds;
    let blocked = (holds.open_alerts > 0).then(|| {
        format!(
            "{} about this room {} not resolved: MARS erases it once {} resolved, so nobody loses a call for help.",
            count(holds.open_alerts, "alert", "alerts"),
            if holds.open_alerts == 1 { "is" } else { "are" },
            if holds.open_alerts == 1 { "it is" } else { "they are" },
        )
    });
    view! {
        <details class="erase-room">
            <summary>{format!("Erase {name}…")}</summary>
            <form method="post" action=format!("/ui/rooms/{}/erase", room.room.id) class="stack">
                <Csrf me=me/>
                <Back/>
                <p>{format!(
                    "Erasing removes {name} from MARS now with everything kept of it: {}. Photos another room's analysis uses stay. A plan a robot is working on must be cancelled first. The audit log records who erased what, by number, never the content. It cannot be undone.",
                    holds_words(&holds, room.facts)
                )}</p>
                {blocked.map(|b| view! { <p class="banner warning" role="note">{b}</p> })}
                <label><input type="checkbox" name="confirm" required/>{format!(" I understand: erase {name}")}</label>
                <button type="submit">{format!("Erase {name}")}</button>
            </form>
        </details>
    }
}
