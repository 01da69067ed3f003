//! `/audit`: the audit log, newest first, a page at a time.

use crate::api;
use crate::components::signed_in;
use crate::model::{AuditEntry, utc};
use crate::pages::home::subject_link;
use leptos::prelude::*;
use leptos_meta::Title;
use leptos_router::hooks::use_query_map;

const PAGE: usize = 100;

/// The audit page; `?before=ID` pages back.
#[component]
pub fn Audit() -> impl IntoView {
    let q = use_query_map();
    let before = move || q.with(|q| q.get("before").and_then(|b| b.parse::<i64>().ok()));
    let data = Resource::new(before, |before| {
        api::get::<Vec<AuditEntry>>(match before {
            Some(b) => format!("/api/v1/audit?limit={PAGE}&before={b}"),
            None => format!("/api/v1/audit?limit={PAGE}"),
        })
    });
    view! {
        <Title text="Audit log"/>
        <h1>"Audit log"</h1>
        <p>"Every sign-in, analysis, approval, rejection, command delivery and emergency stop."</p>
        {signed_in(data, |_, entries| {
            let older = (entries.len() == PAGE).then(|| entries.last().map(|e| e.id)).flatten();
            view! {
                <div class="table-wrap">
                    <table class="audit">
                        <thead><tr><th scope="col">"When (UTC)"</th><th scope="col">"Who"</th><th scope="col">"What"</th><th scope="col">"Subject"</th><th scope="col">"Details"</th></tr></thead>
                        <tbody>
                            {entries.into_iter().map(|e| view! {
                                <tr>
                                    <td>{utc(e.at_ms)}</td>
                                    <td>{e.actor.to_string()}</td>
                                    <td>{e.action.replace('_', " ")}</td>
                                    <td>{subject_link(&e.subject)}</td>
                                    <td>{e.detail}</td>
                                </tr>
                            }).collect_view()}
                        </tbody>
                    </table>
                </div>
                {older.map(|id| view! { <p><a href=format!("/audit?before={id}")>"Older entries"</a></p> })}
            }
        })}
    }
}
