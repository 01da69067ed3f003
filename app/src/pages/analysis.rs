//! `/analyses/{id}`: the photo with its overlay, the ranked risks with the
//! rule and numbers behind each, the plan's actions with the risk each
//! answers, the evaluation scores, the loop's iterations, and the decision.

use crate::api::{self, ApiResult};
use crate::components::{Back, Csrf, signed_in};
use crate::model::{
    AnalysisAlerts, AnalysisRecord, CommandStatus, PlanStatus, PlanView, RobotInfo, Role,
    RoomDetail, SessionInfo, utc,
};
use crate::overlay::{Overlay, overlay};
use crate::pages::correct::{CorrectCard, CoverageCard, Marks, RoomCard, px};
use crate::pages::home::plan_status_text;
use crate::rows::risk_rows;
use leptos::prelude::*;
use leptos_meta::Title;
use leptos_router::hooks::use_params_map;
use mars_core::evaluation::Dimension;
use mars_core::pipeline::Report;

type Data = (
    AnalysisRecord,
    Option<PlanView>,
    Vec<RobotInfo>,
    Option<RoomDetail>,
    AnalysisAlerts,
);

/// The analysis's alerts, and what left the machine for them.
#[component]
fn AlertsSent(alerts: AnalysisAlerts) -> impl IntoView {
    let total: i64 = alerts.sent.iter().map(|d| d.bytes).sum();
    view! {
        <section class="card sent" aria-labelledby="sent-title">
            <h2 id="sent-title">"Alerts, and what left this machine for them"</h2>
            {if alerts.alerts.is_empty() {
                view! { <p>"This analysis raised no alert."</p> }.into_any()
            } else {
                view! {
                    <ul>
                        {alerts.alerts.into_iter().map(|a| view! {
                            <li><a href=format!("/alerts/{}", a.id)>{format!("{} alert {}", a.level, a.id)}</a> " (" {a.state.as_str()} "): " {a.message}</li>
                        }).collect_view()}
                    </ul>
                }.into_any()
            }}
            {if alerts.sent.is_empty() {
                view! { <p>"Nothing left this machine for them: no notification was sent."</p> }.into_any()
            } else {
                view! {
                    <p>{format!("{} notification tries, {total} bytes in all, no photo:", alerts.sent.len())}</p>
                    <ul>
                        {alerts.sent.into_iter().map(|d| view! {
                            <li>{format!("{} ({}) to {}: {} bytes, {}{}", d.channel, d.kind, d.host, d.bytes, d.status, if d.last_result.is_empty() { String::new() } else { format!(", {}", d.last_result) })}</li>
                        }).collect_view()}
                    </ul>
                }.into_any()
            }}
        </section>
    }
}

/// The analysis page.
#[component]
pub fn AnalysisPage() -> impl IntoView {
    let params = use_params_map();
    let id = move || params.with(|p| p.get("id").unwrap_or_default());
    let data = Resource::new(id, |id| {
        let c = api::client();
        async move {
            let a: AnalysisRecord = c.get(format!("/api/v1/analyses/{id}")).await?;
            // The plan with its commands' states in the queue.
            let plan = match &a.plan {
                Some(p) => Some(c.get(format!("/api/v1/plans/{}", p.id)).await?),
                None => None,
            };
            let robots: Vec<RobotInfo> = c.get("/api/v1/robots".into()).await?;
            let room = match a.room_id {
                Some(r) => Some(c.get(format!("/api/v1/rooms/{r}")).await?),
                None => None,
            };
            let alerts: AnalysisAlerts = c.get(format!("/api/v1/analyses/{id}/alerts")).await?;
            Ok::<Data, _>((a, plan, robots, room, alerts)) as ApiResult<Data>
        }
    });
    view! {
        <Title text="Analysis"/>
        {signed_in(data, |me, (a, plan, robots, room, alerts)| view! {
            <AnalysisView me a plan robots room/>
            <AlertsSent alerts/>
        })}
    }
}

#[component]
fn AnalysisView(
    me: SessionInfo,
    a: AnalysisRecord,
    plan: Option<PlanView>,
    robots: Vec<RobotInfo>,
    room: Option<RoomDetail>,
) -> impl IntoView {
    let report = a.report.clone();
    let room_card = room.map(|r| view! { <RoomCard me=me.clone() room=r/> });
    let rows = report.risks.as_ref().map(risk_rows).unwrap_or_default();
    let ov = overlay(&report);
    let coverage = report
        .risks
        .as_ref()
        .map(|r| r.coverage.clone())
        .unwrap_or_default();
    let unresolved = coverage.unresolved.clone();
    let can_correct = me.has(Role::Caregiver);
    let room = a.room_id.is_some();
    let marks = Marks::new();
    view! {
        <h1>{format!("Analysis {}", a.id)}</h1>
        <p class="meta">
            {utc(a.created_ms)} " UTC by " {a.created_by.clone()} " · person profile version "
            {a.profile_version_id} " · " {report.scene.room().room_type.to_string()}
            {a.depth_hash.as_ref().map(|_| " · measured with a depth map")}
            {a.parent_id.map(|p| view! { " · corrects " <a href=format!("/analyses/{p}")>{format!("analysis {p}")}</a> })}
        </p>
        {report.scene.viewpoint.as_ref().map(|v| {
            let robot = report.scene.robot.map(|r| {
                let [x, y] = v.to_map(r.position_m);
                format!("; the robot stood at ({x:.2}, {y:.2}) m")
            });
            let widths: Vec<String> = report
                .scene
                .passages
                .iter()
                .filter(|p| p.width_m.source == mars_core::measure::MeasureSource::Depth)
                .map(|p| format!("{} {:.2} m wide (measured in depth)", p.id, p.width_m.get()))
                .collect();
            view! {
                <p class="viewpoint">
                    {format!(
                        "Seen by robot {} at {} UTC: its camera at ({:.2}, {:.2}) m in its {} frame, {:.2} m up{}.",
                        v.robot_id, utc(v.captured_ms), v.origin_m[0], v.origin_m[1], v.frame_id,
                        v.camera_height_m, robot.unwrap_or_default()
                    )}
                    {(!widths.is_empty()).then(|| format!(" Passages: {}.", widths.join(", ")))}
                    " Its commands will be in that frame."
                </p>
            }
        })}
        {(!report.changes.is_empty()).then(|| view! {
            <section class="card changes" aria-labelledby="changes-title">
                <h2 id="changes-title">"What changed (" {report.changes.len()} ")"</h2>
                <ul>{report.changes.iter().map(|c| view! { <li>{c.clone()}</li> }).collect_view()}</ul>
            </section>
        })}
        <div class="analysis">
            {match (a.photo_hash.clone(), ov) {
                (Some(_), _) if a.photo_removed_ms.is_some() => view! {
                    <p class="photo-removed" role="note">
                        {format!("The photo was removed on {} UTC under the retention setting. What MARS saw in it, the risks and the plan stay.", utc(a.photo_removed_ms.unwrap_or_default()))}
                    </p>
                }.into_any(),
                (Some(hash), Some(ov)) => view! { <Photo hash ov marks draw=can_correct/> }.into_any(),
                _ => view! { <p>"This analysis came from a scene description, not a photo."</p> }.into_any(),
            }}
            {a.photo_hash.clone().filter(|_| can_correct && a.photo_removed_ms.is_none()).map(|hash| view! {
                <details class="erase-photo">
                    <summary>"Erase this photo…"</summary>
                    <form method="post" action=format!("/ui/photos/{hash}/erase") class="stack">
                        <Csrf me=me.clone()/>
                        <Back/>
                        <p>"Erasing removes the photo's pixels from MARS now: from this analysis, its other versions and every analysis of the same photo. What MARS saw in it, the risks, the plan and the audit log stay; the audit log records who erased it, never the photo. It cannot be undone; uploading the same photo again stores it again."</p>
                        <label><input type="checkbox" name="confirm" required/>" I understand: erase the photo"</label>
                        <button type="submit">"Erase the photo"</button>
                    </form>
                </details>
            })}
            {can_correct.then(|| view! {
                <details class="erase-analysis">
                    <summary>"Erase this analysis…"</summary>
                    <form method="post" action=format!("/ui/analyses/{}/erase", a.id) class="stack">
                        <Csrf me=me.clone()/>
                        <Back/>
                        <p>"Erasing removes this analysis from MARS now, with every version of it (each correction made one), their plans and the commands of those plans, and its photo unless another analysis uses it. Alerts it raised keep their words but no longer link here. A plan a robot is working on must be cancelled first. The audit log records who erased what, by number, never the content. It cannot be undone."</p>
                        <label><input type="checkbox" name="confirm" required/>" I understand: erase the analysis"</label>
                        <button type="submit">"Erase the analysis"</button>
                    </form>
                </details>
            })}
            <section class="card" aria-labelledby="risks-title">
                <h2 id="risks-title">"Ranked risks (" {rows.len()} ")"</h2>
                <RiskList rows/>
            </section>
        </div>
        <CoverageCard me=me.clone() id=a.id room coverage can_answer=me.may_answer can_correct/>
        <Decision me=me.clone() plan robots unresolved/>
        {can_correct.then(|| view! { <CorrectCard me=me.clone() id=a.id room scene=report.scene.clone() marks/> })}
        {room_card}
        <PlanSection report=report.clone()/>
        <Scores report/>
    }
}

/// The ranked list: rank, level in words and shape, what, and why.
#[component]
pub fn RiskList(
    /// In rank order.
    rows: Vec<crate::rows::RiskRow>,
) -> impl IntoView {
    if rows.is_empty() {
        return view! { <p>"No risks found."</p> }.into_any();
    }
    view! {
        <ol class="risks">
            {rows.into_iter().map(|r| view! {
                <li class=format!("risk {}", r.class) id=format!("risk-{}", r.id)>
                    <span class="level"><span aria-hidden="true">{r.marker.clone()}</span>" "{r.level.clone()}</span>
                    " " <strong>{r.category.clone()}</strong>
                    " " <span class="priority">"priority " {r.priority.clone()}</span>
                    <p>{r.description.clone()}</p>
                    <p class="why"><span class="rule">{r.rules.join(", ")}</span>": " {r.why.clone()}</p>
                </li>
            }).collect_view()}
        </ol>
    }
    .into_any()
}

#[component]
fn Photo(hash: String, ov: Overlay, marks: Marks, draw: bool) -> impl IntoView {
    let vb = format!("0 0 {} {}", ov.width, ov.height);
    let (w, h) = (f64::from(ov.width), f64::from(ov.height));
    // A press, a drag and a release on the photo, in photo pixels.
    let start = RwSignal::new(None::<(f64, f64)>);
    // Events are delegated to the document, so the element's place comes
    // from a reference to it, not from the event's current target.
    let svg_ref = NodeRef::<leptos::svg::Svg>::new();
    let at = move |ev: &leptos::ev::PointerEvent| -> Option<(f64, f64)> {
        #[cfg(feature = "hydrate")]
        {
            let el = svg_ref.get_untracked()?;
            let r = el.get_bounding_client_rect();
            if r.width() <= 0.0 || r.height() <= 0.0 {
                return None;
            }
            let x = (f64::from(ev.client_x()) - r.left()) / r.width() * w;
            let y = (f64::from(ev.client_y()) - r.top()) / r.height() * h;
            Some((x.clamp(0.0, w), y.clamp(0.0, h)))
        }
        #[cfg(not(feature = "hydrate"))]
        {
            let _ = (ev, w, h, svg_ref);
            None
        }
    };
    let on_down = move |ev: leptos::ev::PointerEvent| {
        if draw && let Some(p) = at(&ev) {
            ev.prevent_default();
            start.set(Some(p));
            if marks.mode.get_untracked() == "point" {
                marks.point[0].set(px(p.0));
                marks.point[1].set(px(p.1));
            }
        }
    };
    let on_move = move |ev: leptos::ev::PointerEvent| {
        if let (Some(s), Some(p)) = (start.get_untracked(), at(&ev))
            && marks.mode.get_untracked() == "box"
        {
            let r = [s.0.min(p.0), s.1.min(p.1), s.0.max(p.0), s.1.max(p.1)];
            for (k, v) in r.into_iter().enumerate() {
                marks.rect[k].set(px(v));
            }
        }
    };
    let on_up = move |ev: leptos::ev::PointerEvent| {
        on_move(ev);
        start.set(None);
    };
    let drawn = move || {
        let v: Vec<f64> = marks
            .rect
            .iter()
            .filter_map(|s| s.get().parse::<f64>().ok())
            .collect();
        (v.len() == 4 && v[0] < v[2] && v[1] < v[3]).then(|| [v[0], v[1], v[2] - v[0], v[3] - v[1]])
    };
    let clicked = move || {
        let x = marks.point[0].get().parse::<f64>().ok()?;
        let y = marks.point[1].get().parse::<f64>().ok()?;
        Some((x, y))
    };
    let sw = (f64::from(ov.width.max(ov.height)) / 320.0).max(1.5);
    let font = format!("{:.0}", sw * 7.0);
    view! {
        <section class="card photo" aria-labelledby="photo-title">
            <h2 id="photo-title">"Photo and hazards"</h2>
            <fieldset class="layers">
                <legend>"Show on the photo"</legend>
                <label><input type="checkbox" id="show-objects" checked/>" Objects (" {ov.objects.len()} ")"</label>
                <label><input type="checkbox" id="show-passages" checked/>" Passages (" {ov.passages.len()} ")"</label>
                <label><input type="checkbox" id="show-risks" checked/>" Risks (" {ov.risks.len()} ")"</label>
                <label><input type="checkbox" id="show-path" checked/>" Planned path" {if ov.path.is_some() { "" } else { " (none)" }}</label>
            </fieldset>
            {draw.then(|| view! {
                <fieldset class="layers pointer">
                    <legend>"A press on the photo (mouse or pen)"</legend>
                    <label><input type="radio" name="photo-mode" value="box" checked on:change=move |_| marks.mode.set("box")/>" draws a hazard's box"</label>
                    <label><input type="radio" name="photo-mode" value="point" on:change=move |_| marks.mode.set("point")/>" places on the floor"</label>
                </fieldset>
            })}
            <figure class="overlay">
                <div class="frame">
                <img src=format!("/api/v1/photos/{hash}") alt="The uploaded photo of the room" width=ov.width height=ov.height/>
                <svg viewBox=vb role="img" aria-labelledby="overlay-desc" preserveAspectRatio="none" style=format!("--sw: {sw:.1}px; font-size: {font}px")
                    class:drawable=draw node_ref=svg_ref on:pointerdown=on_down on:pointermove=on_move on:pointerup=on_up>
                    <desc id="overlay-desc">{format!(
                        "{} objects, {} passages, {} risks{} drawn over the photo",
                        ov.objects.len(), ov.passages.len(), ov.risks.len(),
                        if ov.path.is_some() { " and the planned path" } else { "" }
                    )}</desc>
                    <g class="ov-objects">
                        {ov.objects.into_iter().map(|o| view! {
                            <g>
                                <rect x=o.rect[0] y=o.rect[1] width=o.rect[2] - o.rect[0] height=o.rect[3] - o.rect[1]/>
                                <text x=o.rect[0] + 3.0 y=o.rect[1] - 4.0>{o.label}</text>
                            </g>
                        }).collect_view()}
                    </g>
                    <g class="ov-passages">
                        {ov.passages.into_iter().map(|p| view! {
                            <g>
                                {p.rect.map(|r| view! { <rect x=r[0] y=r[1] width=r[2] - r[0] height=r[3] - r[1]/> })}
                                {p.line.map(|l| view! { <polyline points=l/> })}
                                <text x=p.anchor.0 + 3.0 y=p.anchor.1 + 14.0>{p.label}</text>
                            </g>
                        }).collect_view()}
                    </g>
                    <g class="ov-risks">
                        {ov.risks.into_iter().map(|r| view! {
                            <g class=r.class>
                                {r.rect.map(|b| view! { <rect x=b[0] y=b[1] width=b[2] - b[0] height=b[3] - b[1]/> })}
                                <circle cx=r.at.0 cy=r.at.1 r=sw * 6.0/>
                                <text x=r.at.0 y=r.at.1 text-anchor="middle" dominant-baseline="central" class="rank">{r.rank}</text>
                                <title>{r.label}</title>
                            </g>
                        }).collect_view()}
                    </g>
                    {ov.path.map(|p| view! { <g class="ov-path"><polyline points=p/></g> })}
                    <g class="ov-marks">
                        {move || drawn().map(|r| view! { <rect class="drawn" x=r[0] y=r[1] width=r[2] height=r[3]/> })}
                        {move || clicked().map(|(x, y)| view! { <circle class="clicked" cx=x cy=y r=sw * 4.0/> })}
                    </g>
                </svg>
                </div>
                <figcaption>
                    "Boxes: detected objects (solid) and passages (dashed, with their free width). "
                    "Numbered circles: risks by rank; the list says each one's level in words. "
                    "Line of dots: the robot's planned path. Passages and the path are drawn with the camera perception measured with: "
                    {ov.camera.clone()} "."
                </figcaption>
            </figure>
        </section>
    }
}

#[component]
fn PlanSection(report: Report) -> impl IntoView {
    let Some(it) = report.proposed().cloned() else {
        return view! { <section class="card"><h2>"Plan"</h2><p>"No plan was made."</p></section> }
            .into_any();
    };
    let plan = it.plan;
    view! {
        <section class="card" aria-labelledby="plan-title">
            <h2 id="plan-title">"Plan: " {plan.actions.len()} " actions (iteration " {plan.iteration} ", " {plan.planner.clone()} ")"</h2>
            <ol class="actions">
                {plan.actions.iter().map(|act| {
                    let answers = act.answers.clone();
                    view! {
                        <li>
                            <strong>{act.kind.to_string()}</strong>
                            {act.target.as_ref().map(|t| format!(" {t}"))}
                            {act.message.as_ref().map(|m| format!(": “{m}”"))}
                            <p class="why">{act.reason.clone()}</p>
                            <p class="answers">
                                {if answers.is_empty() {
                                    view! { "Answers no single risk" }.into_any()
                                } else {
                                    view! {
                                        "Answers: "
                                        {answers.into_iter().map(|r| view! { <a href=format!("#risk-{r}")>{r.to_string()}</a> " " }).collect_view()}
                                    }.into_any()
                                }}
                            </p>
                        </li>
                    }
                }).collect_view()}
            </ol>
            {(!plan.unaddressed.is_empty()).then(|| view! {
                <p class="banner error">"Not answered by any action: " {plan.unaddressed.iter().map(|r| r.to_string()).collect::<Vec<_>>().join(", ")}</p>
            })}
            {plan.path.as_ref().map(|p| view! {
                <p>{format!("Path: {:.1} m, narrowest clearance {:.2} m.", p.length_m, p.min_clearance_m)}</p>
            })}
            {plan.path_problem.clone().map(|p| view! { <p>"No path: " {p}</p> })}
            {(!plan.guidance.is_empty()).then(|| view! {
                <h3>"Guidance for the person"</h3>
                <ul>{plan.guidance.iter().map(|g| view! { <li>{g.clone()}</li> }).collect_view()}</ul>
            })}
        </section>
    }
    .into_any()
}

#[component]
fn Scores(report: Report) -> impl IntoView {
    let chosen = report.outcome.chosen();
    let proposed = report.proposed().and_then(|i| i.evaluation.clone());
    view! {
        <section class="card" aria-labelledby="scores-title">
            <h2 id="scores-title">"Evaluation"</h2>
            {match proposed {
                None => view! { <p>"The plan was not evaluated."</p> }.into_any(),
                Some(ev) => view! {
                    <p>{format!("Mean {:.2} against the acceptance threshold {:.2}: {}.", ev.mean, ev.threshold,
                        if ev.accepted { "accepted" } else { "best effort, not accepted" })}</p>
                    <ul class="bars" aria-label="Scores of the proposed plan, 0 to 10">
                        {Dimension::ALL.iter().zip(ev.scores).map(|(d, v)| view! {
                            <li>
                                <span class="name">{d.to_string()}</span>
                                <span class="bar" style=format!("--v: {:.0}%", v.clamp(0.0, 10.0) * 10.0)>
                                    <span class="threshold" style=format!("--t: {:.0}%", ev.threshold.clamp(0.0, 10.0) * 10.0)></span>
                                </span>
                                <span class="value">{format!("{v:.2}")}</span>
                            </li>
                        }).collect_view()}
                    </ul>
                }.into_any(),
            }}
            <h3>"Iterations of the loop"</h3>
            <div class="table-wrap">
                <table>
                    <thead><tr>
                        <th scope="col">"Iteration"</th>
                        {Dimension::ALL.iter().map(|d| view! { <th scope="col">{d.to_string()}</th> }).collect_view()}
                        <th scope="col">"Mean"</th><th scope="col">"What changed"</th>
                    </tr></thead>
                    <tbody>
                        {report.iterations.iter().map(|it| {
                            let n = it.plan.iteration;
                            let ev = it.evaluation.clone();
                            view! {
                                <tr class:chosen=chosen == Some(n)>
                                    <th scope="row">{n}{(chosen == Some(n)).then_some(" (proposed)")}</th>
                                    {(0..4).map(|k| view! { <td>{ev.as_ref().map(|e| format!("{:.2}", e.scores[k])).unwrap_or_else(|| "–".into())}</td> }).collect_view()}
                                    <td>{ev.as_ref().map(|e| format!("{:.2}", e.mean)).unwrap_or_else(|| "–".into())}</td>
                                    <td>{if it.plan.changes.is_empty() { "first plan".to_owned() } else { it.plan.changes.join("; ") }}</td>
                                </tr>
                            }
                        }).collect_view()}
                    </tbody>
                </table>
            </div>
        </section>
    }
}

/// The plan's state and, for a draft, the approve and reject forms (plain
/// POSTs). With JavaScript the queue's progress follows the server's change events.
#[component]
pub fn Decision(
    /// The signed-in user.
    me: SessionInfo,
    /// The plan with its queue, if the analysis made one.
    plan: Option<PlanView>,
    /// Robots to offer.
    robots: Vec<RobotInfo>,
    /// What the plan rests on that nobody checked.
    #[prop(optional)]
    unresolved: Vec<mars_core::coverage::Unresolved>,
) -> impl IntoView {
    let Some(plan) = plan else {
        return ().into_any();
    };
    let id = plan.record.id.clone();
    let live = RwSignal::new(plan.clone());
    #[cfg(feature = "hydrate")]
    {
        let id = id.clone();
        Effect::new(move |_| {
            let id = id.clone();
            // The page arrived with the current state; the server says when
            // the plan or its robot moves, and the plan is fetched then.
            let refresh = {
                let id = id.clone();
                api::coalesced(move || {
                    let call = api::get::<PlanView>(format!("/api/v1/plans/{id}"));
                    leptos::task::spawn_local(async move {
                        if let Ok(p) = call.await {
                            live.set(p);
                        }
                    });
                })
            };
            let heard = move |c: mars_wire::Change| {
                let robot = live.with_untracked(|p| p.record.robot_id);
                let ours = match &c {
                    mars_wire::Change::Plan { id: p } => *p == id,
                    mars_wire::Change::Robot { id: r } => Some(*r) == robot,
                    mars_wire::Change::Resync => true,
                    _ => false,
                };
                if ours {
                    refresh();
                }
            };
            // Closed when the page goes (client-side navigation included).
            let stream = send_wrapper::SendWrapper::new(api::changes(heard));
            on_cleanup(move || drop(stream));
        });
    }
    let can_decide = me.has(Role::Caregiver);
    view! {
        <section class="card decision" aria-labelledby="decision-title">
            <h2 id="decision-title">"Decision"</h2>
            <p aria-live="polite">
                {format!("Plan {id}: ")}
                <strong class="plan-status" data-status=move || live.with(|p| p.record.status.as_str())>
                    {move || live.with(|p| plan_status_text(p.record.status))}
                </strong>
                {move || live.with(|p| p.record.decided_by.clone().map(|d| format!(" (by {d}{})", p.record.comment.as_ref().map(|c| format!(": {c}")).unwrap_or_default())))}
            </p>
            {move || {
                let cmds = live.with(|p| p.commands.clone());
                (!cmds.is_empty()).then(|| view! {
                    <ol class="commands" start="0" aria-label="Commands in the robot's queue">
                        {cmds.into_iter().map(|c| view! {
                            <li data-status=c.status.as_str()>{format!("Command {}: {} (deliveries: {})", c.seq, c.status, c.attempts)}
                                {c.feedback.filter(|_| c.status == CommandStatus::Leased).map(|f| view! {
                                    <span class="feedback">{format!(": {}{}", f.words(), c.feedback_ms.map(|t| format!(" (reported {} UTC)", utc(t))).unwrap_or_default())}</span>
                                })}
                            </li>
                        }).collect_view()}
                    </ol>
                })
            }}
            {(!unresolved.is_empty()).then(|| view! {
                <div class="unresolved" role="note" aria-labelledby="unresolved-title">
                    <h3 id="unresolved-title">{format!("Unresolved ({}): MARS could not check these, so the plan was not accepted", unresolved.len())}</h3>
                    <ul>{unresolved.iter().map(|u| view! { <li data-item=u.id.to_string()>{u.text.clone()}</li> }).collect_view()}</ul>
                    <p>"Answer them under “What MARS checked” or correct the scene below; approving now means a person takes these on."</p>
                </div>
            })}
            {(plan.record.status == PlanStatus::Failed && can_decide).then(|| view! {
                <div class="forms failed-choice" role="group" aria-label="A command failed: what now">
                    <p>"A command failed; the rest of the plan waits for you."</p>
                    <form method="post" action=format!("/ui/plans/{id}/retry")>
                        <Csrf me=me.clone()/>
                        <Back/>
                        <button type="submit" class="primary">"Retry the failed command"</button>
                    </form>
                    <form method="post" action=format!("/ui/plans/{id}/skip")>
                        <Csrf me=me.clone()/>
                        <Back/>
                        <button type="submit">"Skip it and go on"</button>
                    </form>
                    <form method="post" action=format!("/ui/plans/{id}/cancel")>
                        <Csrf me=me.clone()/>
                        <Back/>
                        <button type="submit">"Cancel the rest"</button>
                    </form>
                </div>
            })}
            {(plan.record.status.is_running() && can_decide).then(|| view! {
                <form method="post" action=format!("/ui/plans/{id}/cancel") class="cancel">
                    <Csrf me=me.clone()/>
                    <Back/>
                    <button type="submit">"Cancel the plan"</button>
                </form>
            })}
            {(plan.record.status.is_open() && can_decide).then(|| {
                let robots = robots.clone();
                let checks: Vec<(String, String)> = plan
                    .record
                    .plan
                    .checks()
                    .map(|a| (a.id.0.clone(), a.message.clone().unwrap_or_else(|| a.reason.clone())))
                    .collect();
                let asked: Vec<String> = plan
                    .record
                    .plan
                    .actions
                    .iter()
                    .filter(|a| a.kind == mars_core::planning::action::ActionKind::AskCaregiver)
                    .map(|a| a.message.clone().unwrap_or_else(|| a.reason.clone()))
                    .collect();
                view! {
                    <div class="forms">
                        <form method="post" action=format!("/ui/plans/{id}/approve") class="approve">
                            <Csrf me=me.clone()/>
                            <Back/>
                            <label for="approve-robot">"Robot to carry it out"</label>
                            <select id="approve-robot" name="robot_id" required>
                                {robots.into_iter().map(|r| view! {
                                    <option value=r.id.to_string()>{format!("{} (robot {}){}", r.name, r.id, if r.stopped_ms.is_some() { ", stopped" } else { "" })}</option>
                                }).collect_view()}
                            </select>
                            {(!checks.is_empty()).then(|| view! {
                                <fieldset class="checks">
                                    <legend>"Checks for someone in the room: the robot asks the person there to make the ticked ones"</legend>
                                    // Sent even when nothing is ticked, so "none" is a choice.
                                    <input type="hidden" name="checks[]" value=""/>
                                    {checks.iter().map(|(id, text)| view! {
                                        <label class="check">
                                            <input type="checkbox" name="checks[]" value=id.clone() checked/>
                                            {text.clone()}
                                        </label>
                                    }).collect_view()}
                                </fieldset>
                            })}
                            {(!asked.is_empty()).then(|| view! {
                                <div class="asked" role="note">
                                    <p>"Questions for you, never sent to a robot: answer them on this page."</p>
                                    <ul>{asked.iter().map(|t| view! { <li>{t.clone()}</li> }).collect_view()}</ul>
                                </div>
                            })}
                            <label for="approve-comment">"Comment (optional)"</label>
                            <input id="approve-comment" name="comment"/>
                            <button type="submit" class="primary">"Approve and send to the robot"</button>
                        </form>
                        <form method="post" action=format!("/ui/plans/{id}/reject") class="reject">
                            <Csrf me=me.clone()/>
                            <Back/>
                            <label for="reject-comment">"Why reject (required)"</label>
                            <input id="reject-comment" name="comment" required/>
                            <button type="submit">"Reject"</button>
                        </form>
                    </div>
                }
            })}
        </section>
    }
    .into_any()
}
