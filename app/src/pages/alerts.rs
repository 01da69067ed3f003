//! `/alerts`: open, acknowledged and resolved alerts; `/alerts/{id}`: one
//! alert's timeline (raised, seen again, each notification and its result,
//! acknowledged by, resolved by) with the forms that take it on or end it.

use crate::api;
use crate::components::{Back, Csrf, signed_in};
use crate::model::{AlertDetail, AlertLevel, AlertRecord, AlertState, ChannelsView, utc};
use crate::pages::home::subject_link;
use leptos::prelude::*;
use leptos_meta::Title;
use leptos_router::hooks::use_params_map;

fn level_tag(l: AlertLevel) -> &'static str {
    match l {
        AlertLevel::Critical => "▲ Critical",
        AlertLevel::Warning => "▲ Warning",
        AlertLevel::Info => "● Info",
    }
}

fn rows(alerts: Vec<AlertRecord>) -> impl IntoView {
    view! {
        <div class="table-wrap">
            <table class="alerts-table">
                <thead><tr>
                    <th scope="col">"Level"</th><th scope="col">"Alert"</th><th scope="col">"Raised (UTC)"</th>
                    <th scope="col">"Seen"</th><th scope="col">"Taken on / ended"</th>
                </tr></thead>
                <tbody>
                    {alerts.into_iter().map(|a| {
                        let who = match (&a.acknowledged, &a.resolved) {
                            (_, Some(r)) => format!("resolved by {}: {}", r.by, r.reason),
                            (Some(k), None) => format!("taken on by {}", k.by),
                            _ => "nobody yet".to_owned(),
                        };
                        view! {
                            <tr class:high=a.level != AlertLevel::Info>
                                <td>{level_tag(a.level)}</td>
                                <td><a href=format!("/alerts/{}", a.id)>{a.message.clone()}</a></td>
                                <td>{utc(a.at_ms)}</td>
                                <td>{a.times_seen} "×"</td>
                                <td>{who}</td>
                            </tr>
                        }
                    }).collect_view()}
                </tbody>
            </table>
        </div>
    }
}

/// The alerts page.
#[component]
pub fn Alerts() -> impl IntoView {
    let data = Resource::new(
        || (),
        |_| {
            let active = api::get::<Vec<AlertRecord>>("/api/v1/alerts?active=true".into());
            let done = api::get::<Vec<AlertRecord>>("/api/v1/alerts?state=resolved".into());
            async move {
                Ok::<_, api::ApiError>((active.await?, done.await?))
                    as api::ApiResult<(Vec<AlertRecord>, Vec<AlertRecord>)>
            }
        },
    );
    view! {
        <Title text="Alerts"/>
        <h1>"Alerts"</h1>
        <p><a href="/settings/alerts">"Where alerts are sent (administrators)"</a></p>
        {signed_in(data, |_, (active, done)| {
            let (open, taken): (Vec<_>, Vec<_>) = active.into_iter().partition(|a| a.state == AlertState::Open);
            view! {
                <section aria-labelledby="open-title">
                    <h2 id="open-title">"Open (" {open.len()} ")"</h2>
                    {if open.is_empty() { view! { <p>"Nothing open."</p> }.into_any() } else { rows(open).into_any() }}
                </section>
                <section aria-labelledby="taken-title">
                    <h2 id="taken-title">"Acknowledged (" {taken.len()} ")"</h2>
                    {if taken.is_empty() { view! { <p>"None."</p> }.into_any() } else { rows(taken).into_any() }}
                </section>
                <section aria-labelledby="resolved-title">
                    <h2 id="resolved-title">"Resolved (" {done.len()} ")"</h2>
                    {if done.is_empty() { view! { <p>"None."</p> }.into_any() } else { rows(done).into_any() }}
                </section>
            }
        })}
    }
}

/// One alert.
#[component]
pub fn AlertPage() -> impl IntoView {
    let params = use_params_map();
    let id = move || params.with(|p| p.get("id").unwrap_or_default());
    let data = Resource::new(id, |id| {
        api::get::<AlertDetail>(format!("/api/v1/alerts/{id}"))
    });
    view! {
        <Title text="Alert"/>
        {signed_in(data, |me, d| {
            let a = d.alert.clone();
            let open = a.state == AlertState::Open;
            let ended = a.state == AlertState::Resolved;
            view! {
                <h1>{level_tag(a.level)} " alert " {a.id}</h1>
                <p class="alert-message">{a.message.clone()}</p>
                <dl class="facts">
                    <dt>"State"</dt><dd>{a.state.as_str()}</dd>
                    <dt>"About"</dt><dd>{a.key.clone()} " · " {subject_link(&a.subject)}</dd>
                    <dt>"Raised"</dt><dd>{utc(a.at_ms)} " UTC"</dd>
                    <dt>"Seen"</dt><dd>{a.times_seen} " times, last " {utc(a.last_seen_ms)} " UTC"</dd>
                    {a.acknowledged.clone().map(|k| view! {
                        <dt>"Taken on by"</dt><dd>{k.by} " at " {utc(k.at_ms)} " UTC" {(!k.note.is_empty()).then(|| format!(": {}", k.note))}</dd>
                    })}
                    {a.resolved.clone().map(|r| view! {
                        <dt>"Resolved by"</dt><dd>{r.by} " at " {utc(r.at_ms)} " UTC: " {r.reason}
                            {r.analysis_id.map(|id| view! { " (" <a href=format!("/analyses/{id}")>{format!("analysis {id}")}</a> ")" })}
                        </dd>
                    })}
                </dl>
                {open.then(|| view! {
                    <form method="post" action=format!("/ui/alerts/{}/acknowledge", a.id) class="stack">
                        <Csrf me=me.clone()/>
                        <Back/>
                        <label for="ack-note">"Note (optional)"</label>
                        <input id="ack-note" name="note" type="text" maxlength="500"/>
                        <button type="submit">"Acknowledge: I am taking care of it"</button>
                    </form>
                })}
                {(!ended).then(|| view! {
                    <form method="post" action=format!("/ui/alerts/{}/resolve", a.id) class="stack">
                        <Csrf me=me.clone()/>
                        <Back/>
                        <label for="resolve-reason">"Why it is over"</label>
                        <input id="resolve-reason" name="reason" type="text" required maxlength="500"/>
                        <button type="submit">"Resolve"</button>
                    </form>
                })}
                <section aria-labelledby="timeline-title">
                    <h2 id="timeline-title">"Timeline"</h2>
                    <ol class="timeline">
                        {d.events.into_iter().map(|e| view! {
                            <li><small>{utc(e.at_ms)} " UTC"</small> " " <strong>{e.kind.as_str().replace('_', " ")}</strong> " (" {e.actor} "): " {e.detail}</li>
                        }).collect_view()}
                    </ol>
                </section>
                <section aria-labelledby="sent-title">
                    <h2 id="sent-title">"What left this machine"</h2>
                    {if d.deliveries.is_empty() {
                        view! { <p>"No notification was sent for this alert."</p> }.into_any()
                    } else {
                        view! {
                            <div class="table-wrap">
                                <table>
                                    <thead><tr><th scope="col">"Channel"</th><th scope="col">"To"</th><th scope="col">"Host"</th><th scope="col">"Bytes"</th><th scope="col">"Tries"</th><th scope="col">"Result"</th></tr></thead>
                                    <tbody>
                                        {d.deliveries.into_iter().map(|n| view! {
                                            <tr>
                                                <td>{n.channel} " (" {n.kind.as_str()} ")"</td>
                                                <td>{if n.contact.is_empty() { "every change".to_owned() } else { n.contact }}</td>
                                                <td>{n.host}</td>
                                                <td>{n.bytes}</td>
                                                <td>{n.attempts}</td>
                                                <td>{n.status.as_str()} {(!n.last_result.is_empty()).then(|| format!(": {}", n.last_result))}</td>
                                            </tr>
                                        }).collect_view()}
                                    </tbody>
                                </table>
                            </div>
                        }.into_any()
                    }}
                </section>
                <p><a href="/alerts">"All alerts"</a></p>
            }
        })}
    }
}

/// `/settings/alerts` (administrators): each channel with its host, the
/// contacts it reaches, its latest result and a "send a test" button; the
/// contacts in order; what in the configuration could not be used.
#[component]
pub fn AlertSettings() -> impl IntoView {
    let data = Resource::new(
        || (),
        |_| api::get::<ChannelsView>("/api/v1/alerts/channels".into()),
    );
    view! {
        <Title text="Alert channels"/>
        <h1>"Alert channels"</h1>
        <p>"Where alerts are sent, set in the " <code>"[alerts]"</code> " table of the configuration file. Secrets come from environment variables and are never shown."</p>
        {signed_in(data, |me, v| {
            view! {
                {(!v.problems.is_empty()).then(|| view! {
                    <section class="card problems" aria-labelledby="problems-title">
                        <h2 id="problems-title">"Not in use"</h2>
                        <ul>{v.problems.into_iter().map(|p| view! { <li>{p}</li> }).collect_view()}</ul>
                    </section>
                })}
                <section aria-labelledby="channels-title">
                    <h2 id="channels-title">"Channels"</h2>
                    {if v.channels.is_empty() {
                        view! { <p>"No channel is configured: alerts show on this dashboard only."</p> }.into_any()
                    } else {
                        view! {
                            <div class="table-wrap">
                                <table class="channels">
                                    <thead><tr>
                                        <th scope="col">"Channel"</th><th scope="col">"Goes to"</th><th scope="col">"For"</th>
                                        <th scope="col">"Latest"</th><th scope="col">"Test"</th>
                                    </tr></thead>
                                    <tbody>
                                        {v.channels.into_iter().map(|c| {
                                            let latest = match (&c.last, c.connected) {
                                                (_, Some(false)) => format!("not connected: {}", c.connection_error),
                                                (Some(d), _) => format!("{}{}", d.status.as_str(), if d.last_result.is_empty() { String::new() } else { format!(": {}", d.last_result) }),
                                                (None, _) => "nothing sent yet".to_owned(),
                                            };
                                            let test = c.test.clone().map(|t| format!(
                                                "{} at {} UTC: {} ({} bytes to {})",
                                                if t.ok { "worked" } else { "failed" }, utc(t.at_ms), t.result, t.bytes, t.host
                                            ));
                                            view! {
                                                <tr class:high=c.failing>
                                                    <td>{c.name.clone()} " (" {c.kind.as_str()} ")"</td>
                                                    <td>{c.host.clone()}</td>
                                                    <td>{if c.contacts.is_empty() { "every alert change".to_owned() } else { c.contacts.join(", ") }}</td>
                                                    <td>{if c.failing { format!("failing: {latest}") } else { latest }}</td>
                                                    <td>
                                                        <form method="post" action=format!("/ui/alerts/channels/{}/test", c.name) class="inline">
                                                            <Csrf me=me.clone()/>
                                                            <Back/>
                                                            <button type="submit">"Send a test"</button>
                                                        </form>
                                                        {test.map(|t| view! { <p class="test-result">{t}</p> })}
                                                    </td>
                                                </tr>
                                            }
                                        }).collect_view()}
                                    </tbody>
                                </table>
                            </div>
                        }.into_any()
                    }}
                </section>
                <section aria-labelledby="contacts-title">
                    <h2 id="contacts-title">"Contacts, in the order they are asked"</h2>
                    {if v.contacts.is_empty() {
                        view! { <p>"No contacts: nobody is told outside this dashboard."</p> }.into_any()
                    } else {
                        view! { <ol>{v.contacts.into_iter().map(|c| view! { <li>{c}</li> }).collect_view()}</ol> }.into_any()
                    }}
                    <p>{v.ladder}</p>
                </section>
            }
        })}
    }
}
