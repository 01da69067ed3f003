//! `/approvals`: every plan waiting for a caregiver, with approve and
//! reject forms (plain POSTs, so they work without JavaScript).

use crate::api::{self, ApiResult};
use crate::components::signed_in;
use crate::model::{AnalysisRecord, AnalysisSummary, PlanView, RobotInfo};
use crate::pages::analysis::Decision;
use leptos::prelude::*;
use leptos_meta::Title;

type Data = (Vec<AnalysisRecord>, Vec<RobotInfo>);

/// The approvals page.
#[component]
pub fn Approvals() -> impl IntoView {
    let data = Resource::new(
        || (),
        |_| {
            let c = api::client();
            async move {
                let list: Vec<AnalysisSummary> = c.get("/api/v1/analyses".into()).await?;
                let mut drafts = Vec::new();
                for a in list
                    .iter()
                    .filter(|a| a.plan.as_ref().is_some_and(|(_, s)| s.is_open()))
                {
                    drafts.push(
                        c.get::<AnalysisRecord>(format!("/api/v1/analyses/{}", a.id))
                            .await?,
                    );
                }
                let robots: Vec<RobotInfo> = c.get("/api/v1/robots".into()).await?;
                Ok::<Data, _>((drafts, robots)) as ApiResult<Data>
            }
        },
    );
    view! {
        <Title text="Approvals"/>
        <h1>"Plans waiting for approval"</h1>
        {signed_in(data, |me, (drafts, robots)| {
            if drafts.is_empty() {
                return view! { <p>"Nothing is waiting. Plans appear here when an analysis proposes one."</p> }.into_any();
            }
            drafts.into_iter().map(|a| {
                let risks = a.report.risks.as_ref().map(|r| r.risks.len()).unwrap_or(0);
                let high = a.report.risks.as_ref().map(|r| r.risks.iter().filter(|k| k.level == mars_core::risk::Level::High).count()).unwrap_or(0);
                let actions = a.plan.as_ref().map(|p| p.plan.actions.len()).unwrap_or(0);
                view! {
                    <article class="card">
                        <h2><a href=format!("/analyses/{}", a.id)>{format!("Analysis {}", a.id)}</a></h2>
                        <p>{format!("{risks} risks ({high} high), {actions} actions proposed. ")}
                           <a href=format!("/analyses/{}", a.id)>"See the photo, the risks and the plan"</a></p>
                        <Decision me=me.clone() plan=a.plan.map(PlanView::from) robots=robots.clone()/>
                    </article>
                }
            }).collect_view().into_any()
        })}
    }
}
