//! `/alerts`: open, acknowledged and resolved alerts; `/alerts/{id}`: one
//! alert's timeline (raised, seen again, each notification and its result,
//! acknowledged by, resolved by) with the forms that take it on or end it.

use crate::api;
use crate::components::{Back, Csrf, signed_in};
use crate::model::{
    AlertDetail, AlertLevel, AlertRecord, AlertState, ChannelKind, ChannelSettings, ChannelsView,
    ContactView, MyContact, Role, utc,
};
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
        <p><a href="/settings/notifications">"How MARS reaches you"</a> " · " <a href="/settings/alerts">"Where alerts are sent (administrators)"</a></p>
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
                {(open && me.may_acknowledge).then(|| view! {
                    <form method="post" action=format!("/ui/alerts/{}/acknowledge", a.id) class="stack">
                        <Csrf me=me.clone()/>
                        <Back/>
                        <label for="ack-note">"Note (optional)"</label>
                        <input id="ack-note" name="note" type="text" maxlength="500"/>
                        <button type="submit">"Acknowledge: I am taking care of it"</button>
                    </form>
                })}
                {(!ended && (me.has(Role::Caregiver) || me.has(Role::Admin))).then(|| view! {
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

fn contact_words(k: &ContactView) -> String {
    format!(
        "{}: {} and above through {}{}",
        k.name,
        k.min_level,
        k.channels.join(", "),
        k.quiet_hours
            .as_ref()
            .map(|q| format!("; quiet {q}"))
            .unwrap_or_default()
    )
}

/// The form that adds a channel (`c` empty) or changes one set on the
/// dashboard; `id` keeps its fields' ids apart from other forms'.
fn channel_form(
    me: crate::model::SessionInfo,
    c: Option<ChannelSettings>,
    id: String,
) -> impl IntoView {
    let f = |k: &str| format!("{id}-{k}");
    let editing = c.is_some();
    let c = c.unwrap_or(ChannelSettings {
        name: String::new(),
        kind: ChannelKind::Webhook,
        url: String::new(),
        username: None,
        secret: None,
        topic_prefix: None,
        discovery_prefix: None,
        from: None,
        to: None,
        thumbnail: false,
    });
    let kind = c.kind;
    view! {
        <form method="post" action="/ui/alerts/channels" class="channel-form">
            <Csrf me=me/>
            <Back/>
            {if editing {
                view! { <input type="hidden" name="name" value=c.name.clone()/> }.into_any()
            } else {
                view! {
                    <label for=f("name")>"Name (letters, digits, - _ .)"</label>
                    <input id=f("name") name="name" required maxlength="100" pattern="[A-Za-z0-9._-]+" value=c.name.clone()/>
                }.into_any()
            }}
            <label for=f("kind")>"Kind"</label>
            <select id=f("kind") name="kind">
                {ChannelKind::ALL.iter().map(|k| view! {
                    <option value=k.as_str() selected=*k == kind>{k.as_str()}</option>
                }).collect_view()}
            </select>
            <label for=f("url")>"Address: https://… for a webhook or ntfy topic, mqtt://HOST:1883, smtp://, smtps:// or smtp+starttls://HOST:PORT"</label>
            <input id=f("url") name="url" required maxlength="2000" value=c.url.clone()/>
            <label for=f("secret")>{if editing { "Secret (leave empty to keep the one it has)" } else { "Secret: a webhook's signing secret, an ntfy token or a password" }}</label>
            <input id=f("secret") name="secret" type="password" autocomplete="off" maxlength="1000"/>
            <label for=f("username")>"User name (broker or mail server)"</label>
            <input id=f("username") name="username" maxlength="2000" value=c.username.clone().unwrap_or_default()/>
            <label for=f("from")>"E-mail: sender"</label>
            <input id=f("from") name="from" maxlength="2000" value=c.from.clone().unwrap_or_default()/>
            <label for=f("to")>"E-mail: recipient"</label>
            <input id=f("to") name="to" maxlength="2000" value=c.to.clone().unwrap_or_default()/>
            <label for=f("topic")>"MQTT: topic prefix (default mars)"</label>
            <input id=f("topic") name="topic_prefix" maxlength="2000" value=c.topic_prefix.clone().unwrap_or_default()/>
            <label for=f("discovery")>"MQTT: Home Assistant discovery prefix (default homeassistant)"</label>
            <input id=f("discovery") name="discovery_prefix" maxlength="2000" value=c.discovery_prefix.clone().unwrap_or_default()/>
            <p class="check">
                <input id=f("thumbnail") name="thumbnail" type="checkbox" value="true" checked=c.thumbnail/>
                <label for=f("thumbnail")>"Send a small photo with each notification, people pixelated (otherwise no photo leaves this machine)"</label>
            </p>
            <button type="submit">{if editing { "Save changes" } else { "Add the channel" }}</button>
        </form>
    }
}

/// `/settings/alerts` (administrators): each channel with its host, the
/// contacts it reaches, its latest result and a "send a test" button, and
/// for those set here a form to change or remove them; a form to add one;
/// the contacts in order, those set here with buttons to move them; what in
/// the configuration could not be used.
#[component]
pub fn AlertSettings() -> impl IntoView {
    let data = Resource::new(
        || (),
        |_| api::get::<ChannelsView>("/api/v1/alerts/channels".into()),
    );
    view! {
        <Title text="Alert channels"/>
        <h1>"Alert channels"</h1>
        <p>"Where alerts are sent: the channels of the " <code>"[alerts]"</code> " table of the configuration file (their secrets come from environment variables), and those added here (their secrets are kept sealed). No secret is ever shown again."</p>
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
                                        <th scope="col">"Latest"</th><th scope="col">"Test"</th><th scope="col">"Set in"</th>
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
                                                    <td>{c.name.clone()} " (" {c.kind.as_str()} ")" {c.thumbnail.then_some(", with thumbnails")}</td>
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
                                                    <td>
                                                        {match c.page.clone() {
                                                            None => view! { <span>"config file"</span> }.into_any(),
                                                            Some(p) => {
                                                                let name = p.name.clone();
                                                                view! {
                                                                    <details>
                                                                        <summary>{format!("Change {name}")}</summary>
                                                                        {channel_form(me.clone(), Some(p), format!("edit-{name}"))}
                                                                    </details>
                                                                    <form method="post" action=format!("/ui/alerts/channels/{name}/remove") class="inline">
                                                                        <Csrf me=me.clone()/>
                                                                        <Back/>
                                                                        <button type="submit">{format!("Remove {name}")}</button>
                                                                    </form>
                                                                }.into_any()
                                                            }
                                                        }}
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
                <section aria-labelledby="add-title">
                    <h2 id="add-title">"Add a channel"</h2>
                    {channel_form(me.clone(), None, "add".into())}
                </section>
                <section aria-labelledby="contacts-title">
                    <h2 id="contacts-title">"Contacts, in the order they are asked"</h2>
                    <p>"Each caregiver chooses their own channels on " <a href="/settings/notifications">"How MARS reaches you"</a> ". Contacts of the configuration file are asked first."</p>
                    {if v.contacts.is_empty() {
                        view! { <p>"No contacts: nobody is told outside this dashboard."</p> }.into_any()
                    } else {
                        view! {
                            <ol>{v.contacts.into_iter().map(|c| {
                                let words = contact_words(&c);
                                let name = c.name.clone();
                                let moves = c.from_page.then(|| {
                                    ["up", "down"].map(|d| view! {
                                        <form method="post" action=format!("/ui/alerts/contacts/{name}/move") class="inline">
                                            <Csrf me=me.clone()/>
                                            <Back/>
                                            <input type="hidden" name="direction" value=d/>
                                            <button type="submit" aria-label=format!("{} {name}", if d == "up" { "Ask earlier:" } else { "Ask later:" })>{if d == "up" { "Ask earlier" } else { "Ask later" }}</button>
                                        </form>
                                    }).into_iter().collect_view()
                                });
                                view! { <li>{words} {(!c.from_page).then_some(" (config file)")} {moves}</li> }
                            }).collect_view()}</ol>
                        }.into_any()
                    }}
                    <p>{v.ladder}</p>
                </section>
            }
        })}
    }
}

/// `/settings/notifications`: how MARS reaches the signed-in caregiver:
/// which channels, from which level, and quiet hours that hold back
/// warnings and info (never a critical alert).
#[component]
pub fn MyNotifications() -> impl IntoView {
    let data = Resource::new(
        || (),
        |_| api::get::<MyContact>("/api/v1/alerts/contacts/me".into()),
    );
    view! {
        <Title text="How MARS reaches you"/>
        <h1>"How MARS reaches you"</h1>
        {signed_in(data, |me, v| {
            let now = v.contact.clone();
            let chosen = now.as_ref().map(|c| c.channels.clone()).unwrap_or_default();
            let level = now.as_ref().map_or(AlertLevel::Warning, |c| c.min_level);
            let quiet = now.as_ref().and_then(|c| c.quiet_hours.clone()).unwrap_or_default();
            let from_file = now.as_ref().is_some_and(|c| !c.from_page);
            view! {
                <p>{match (&now, v.position) {
                    (Some(c), Some(p)) => format!("You are told of {} alerts and above through {}; you are asked {} of {}.", c.min_level, c.channels.join(", "), p, v.contacts),
                    _ => "You are not told outside this dashboard yet.".to_owned(),
                }}</p>
                <p>{v.ladder.clone()}</p>
                {if from_file {
                    view! { <p>"Your choices are set in the configuration file: an administrator changes them there."</p> }.into_any()
                } else if v.channels.is_empty() {
                    view! { <p>"No channel is set up yet: an administrator adds them on " <a href="/settings/alerts">"Alert channels"</a> "."</p> }.into_any()
                } else {
                    view! {
                        <form method="post" action="/ui/alerts/contacts/me">
                            <Csrf me=me.clone()/>
                            <Back/>
                            <input type="hidden" name="channels[]" value=""/>
                            <fieldset>
                                <legend>"Channels that reach you"</legend>
                                {v.channels.iter().map(|c| {
                                    let id = format!("ch-{}", c.name);
                                    view! {
                                        <p class="check">
                                            <input type="checkbox" id=id.clone() name="channels[]" value=c.name.clone() checked=chosen.contains(&c.name)/>
                                            <label for=id>{c.name.clone()} " (" {c.kind.as_str()} ")"</label>
                                        </p>
                                    }
                                }).collect_view()}
                            </fieldset>
                            <label for="min-level">"Tell me of"</label>
                            <select id="min-level" name="min_level">
                                {AlertLevel::ALL.iter().map(|l| view! {
                                    <option value=l.as_str() selected=*l == level>{l.as_str()} " and above"</option>
                                }).collect_view()}
                            </select>
                            <label for="quiet">"Quiet hours, local time (HH:MM-HH:MM; warnings and info wait, critical alerts do not)"</label>
                            <input id="quiet" name="quiet_hours" placeholder="22:00-07:00" maxlength="11" value=quiet/>
                            <button type="submit">"Save"</button>
                        </form>
                        {now.is_some().then(|| view! {
                            <form method="post" action="/ui/alerts/contacts/me/remove">
                                <Csrf me=me.clone()/>
                                <Back/>
                                <button type="submit">"Stop telling me outside the dashboard"</button>
                            </form>
                        })}
                    }.into_any()
                }}
            }
        })}
    }
}
