//! `/profiles`: every threshold of a person profile as a slider and a
//! number, the risks of a chosen analysis re-ranked live in the browser by
//! `mars-core` (wasm) while they move, and saving as a new version.

use crate::api::{self, ApiResult};
use crate::components::signed_in;
use crate::live::{THRESHOLDS, rerank, threshold, with_threshold};
use crate::model::{
    AnalysisRecord, AnalysisSummary, ProfileKind, ProfileVersion, SessionInfo, person_profiles,
};
use crate::pages::analysis::RiskList;
use leptos::prelude::*;
use leptos_meta::Title;
use leptos_router::hooks::use_query_map;

type Data = (
    Vec<ProfileVersion>,
    Vec<AnalysisSummary>,
    Option<AnalysisRecord>,
);

/// The profiles page; `?profile=ID&analysis=ID` choose what is shown.
#[component]
pub fn Profiles() -> impl IntoView {
    let q = use_query_map();
    let chosen = move || q.with(|q| q.get("analysis").and_then(|a| a.parse::<i64>().ok()));
    let data = Resource::new(chosen, |chosen| {
        let c = api::client();
        async move {
            let profiles: Vec<ProfileVersion> = c.get("/api/v1/profiles".into()).await?;
            let analyses: Vec<AnalysisSummary> = c.get("/api/v1/analyses".into()).await?;
            let pick = chosen.or_else(|| analyses.first().map(|a| a.id));
            let analysis = match pick {
                Some(id) => Some(
                    c.get::<AnalysisRecord>(format!("/api/v1/analyses/{id}"))
                        .await?,
                ),
                None => None,
            };
            Ok::<Data, _>((profiles, analyses, analysis)) as ApiResult<Data>
        }
    });
    let profile = move || q.with(|q| q.get("profile").and_then(|a| a.parse::<i64>().ok()));
    view! {
        <Title text="Profiles"/>
        <h1>"Profiles and thresholds"</h1>
        {signed_in(data, move |me, (profiles, analyses, analysis)| {
            let persons = person_profiles(&profiles);
            let robots: Vec<ProfileVersion> = profiles.into_iter().filter(|p| p.kind == ProfileKind::Robot).collect();
            let pick = profile().and_then(|id| persons.iter().find(|p| p.profile_id == id).cloned())
                .or_else(|| persons.first().cloned());
            view! {
                <form class="card choose" method="get" action="/profiles">
                    <label for="pick-profile">"Person profile"</label>
                    <select id="pick-profile" name="profile">
                        {persons.iter().map(|p| view! {
                            <option value=p.profile_id.to_string() selected=pick.as_ref().is_some_and(|k| k.profile_id == p.profile_id)>
                                {format!("{} (version {})", p.name, p.version)}
                            </option>
                        }).collect_view()}
                    </select>
                    <label for="pick-analysis">"Re-rank the risks of"</label>
                    <select id="pick-analysis" name="analysis">
                        {analyses.iter().map(|a| view! {
                            <option value=a.id.to_string() selected=analysis.as_ref().is_some_and(|x| x.id == a.id)>
                                {format!("Analysis {} ({})", a.id, a.room)}
                            </option>
                        }).collect_view()}
                    </select>
                    <button type="submit">"Show"</button>
                </form>
                {match pick {
                    Some(p) => view! { <Editor me profile=p analysis/> }.into_any(),
                    None => view! { <p>"No person profiles."</p> }.into_any(),
                }}
                <section class="card" aria-labelledby="robot-profiles">
                    <h2 id="robot-profiles">"Robot profiles"</h2>
                    <ul>{robots.into_iter().map(|r| view! {
                        <li>{format!("{} (profile {}, version {})", r.name, r.profile_id, r.version)}</li>
                    }).collect_view()}</ul>
                </section>
            }
        })}
    }
}

#[component]
fn Editor(
    me: SessionInfo,
    profile: ProfileVersion,
    analysis: Option<AnalysisRecord>,
) -> impl IntoView {
    let saved = profile.body.to_json();
    let body = RwSignal::new(profile.body.to_json());
    let message = RwSignal::new(None::<Result<String, String>>);
    let pid = profile.profile_id;
    let csrf = me.csrf_token.clone();
    let scene = analysis
        .as_ref()
        .map(|a| (a.id, a.report.scene.clone(), a.report.robot.clone()));
    // The browser re-ranks with the rules; say so when the analysis was judged otherwise.
    let judged_by = analysis
        .as_ref()
        .and_then(|a| a.report.agents.risk.clone())
        .filter(|r| r != "builtin");
    let before = scene
        .as_ref()
        .and_then(|(_, s, r)| rerank(s, &saved, r).ok())
        .unwrap_or_default();
    let scene_for_memo = scene.clone();
    let ranked = Memo::new(move |_| {
        let b = body.get();
        scene_for_memo.as_ref().map(|(_, s, r)| rerank(s, &b, r))
    });
    let saved_body = RwSignal::new(saved.clone());
    let changed = move || body.with(|b| saved_body.with(|s| b != s));
    let save = move |ev: leptos::ev::SubmitEvent| {
        ev.prevent_default();
        let sent = body.get_untracked();
        let call = api::send_json::<ProfileVersion, _>(
            "PUT",
            format!("/api/v1/profiles/{pid}"),
            &serde_json::json!({ "body": sent.clone() }),
            csrf.clone(),
        );
        leptos::task::spawn_local(async move {
            message.set(Some(match call.await {
                Ok(v) => {
                    saved_body.set(sent);
                    Ok(format!("Saved as version {} of {}.", v.version, v.name))
                }
                Err(e) => Err(e.message),
            }));
        });
    };
    view! {
        <div class="profiles">
            <form class="card sliders" on:submit=save aria-labelledby="thresholds-title">
                <h2 id="thresholds-title">{format!("Thresholds of {} (version {})", profile.name, profile.version)}</h2>
                <p class="hint">"Moving a slider re-ranks the risks on the right at once, in this browser; nothing is saved until you save."</p>
                {THRESHOLDS.iter().map(|s| {
                    let key = s.key;
                    let id = format!("t-{key}");
                    let value = move || body.with(|b| threshold(b, key).unwrap_or(s.min));
                    let set = move |ev: leptos::ev::Event| {
                        if let Ok(v) = event_target_value(&ev).parse::<f64>() {
                            body.update(|b| *b = with_threshold(b, key, v));
                        }
                    };
                    view! {
                        <div class="slider">
                            <label for=id.clone()>{s.label} " " <code>{key}</code></label>
                            <input type="range" id=id.clone() name=key min=s.min max=s.max step=s.step
                                prop:value=move || value().to_string() on:input=set/>
                            <input type="number" aria-label=format!("{} ({})", s.label, if s.unit.is_empty() { "ratio" } else { s.unit })
                                min=s.min max=s.max step=s.step prop:value=move || value().to_string() on:change=set/>
                            <span class="unit">{s.unit}</span>
                        </div>
                    }
                }).collect_view()}
                <button type="submit" class="primary" disabled=move || !changed()>"Save as a new version"</button>
                <div aria-live="polite">
                    {move || message.get().map(|m| match m {
                        Ok(t) => view! { <p class="banner notice" role="status">{t}</p> }.into_any(),
                        Err(t) => view! { <p class="banner error" role="alert">{t}</p> }.into_any(),
                    })}
                </div>
            </form>
            <section class="card live" aria-labelledby="live-title">
                {match scene {
                    None => view! { <h2 id="live-title">"No analysis to re-rank"</h2> }.into_any(),
                    Some((id, _, _)) => view! {
                        <h2 id="live-title">{format!("Risks of analysis {id}, with these thresholds")}</h2>
                        <p class="hint" aria-live="polite">{move || if changed() {
                            format!("Re-ranked with unsaved thresholds; {} before.", before.len())
                        } else {
                            "With the saved thresholds.".to_owned()
                        }}</p>
                        {judged_by.clone().map(|r| view! {
                            <p class="hint">{format!("The analysis was judged by {r}; this list is the built-in rules' judgement of the same scene.")}</p>
                        })}
                        <div class="ranked" aria-live="polite">
                            {move || match ranked.get() {
                                Some(Ok(rows)) => view! { <RiskList rows/> }.into_any(),
                                Some(Err(e)) => view! { <p class="banner error" role="alert">{e}</p> }.into_any(),
                                None => ().into_any(),
                            }}
                        </div>
                    }.into_any(),
                }}
            </section>
        </div>
    }
}
