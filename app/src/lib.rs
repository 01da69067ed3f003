//! The caregiver dashboard: leptos pages rendered on the server (every page
//! reads and approves without JavaScript, through plain forms) and hydrated
//! in the browser by this crate compiled to wasm, where `mars-core` re-ranks
//! risks live while a threshold moves.

// The analysis page's view types nest deeply (photo, overlay, corrections).
#![recursion_limit = "256"]

pub mod api;
pub mod components;
pub mod live;
pub mod model;
pub mod overlay;
pub mod pages;
pub mod rows;
pub mod watch;

use leptos::prelude::*;
use leptos_meta::{MetaTags, Stylesheet, Title, provide_meta_context};
use leptos_router::components::{Route, Router, Routes};
use leptos_router::{SsrMode, path};

pub use rows::{RiskRow, level_style, risk_rows};

/// The HTML document around the app (server side).
pub fn shell(options: LeptosOptions) -> impl IntoView {
    view! {
        <!DOCTYPE html>
        <html lang="en">
            <head>
                <meta charset="utf-8"/>
                <meta name="viewport" content="width=device-width, initial-scale=1"/>
                <meta name="color-scheme" content="light"/>
                <link rel="icon" href="/favicon.svg" type="image/svg+xml"/>
                <AutoReload options=options.clone()/>
                <HydrationScripts options/>
                <MetaTags/>
            </head>
            <body>
                <App/>
            </body>
        </html>
    }
}

/// The dashboard: navigation and the pages.
#[component]
pub fn App() -> impl IntoView {
    provide_meta_context();
    let session = components::provide_session();
    let open = watch::OpenAlerts(ArcRwSignal::new(0));
    provide_context(open.clone());
    view! {
        <Stylesheet id="mars-css" href="/pkg/mars.css"/>
        <Title formatter=move |page: String| watch::titled(&page, open.0.get())/>
        <Router>
            <a class="skip" href="#main" rel="external">"Skip to content"</a>
            <components::Header session/>
            <main id="main" tabindex="-1">
                <components::Banner/>
                <Routes fallback=|| view! { <pages::NotFound/> }>
                    <Route path=path!("") view=pages::home::Home ssr=SsrMode::Async/>
                    <Route path=path!("/sign-in") view=pages::SignInPage ssr=SsrMode::Async/>
                    <Route path=path!("/upload") view=pages::upload::Upload ssr=SsrMode::Async/>
                    <Route path=path!("/analyses/:id") view=pages::analysis::AnalysisPage ssr=SsrMode::Async/>
                    <Route path=path!("/profiles") view=pages::profiles::Profiles ssr=SsrMode::Async/>
                    <Route path=path!("/approvals") view=pages::approvals::Approvals ssr=SsrMode::Async/>
                    <Route path=path!("/robots") view=pages::robots::Robots ssr=SsrMode::Async/>
                    <Route path=path!("/audit") view=pages::audit::Audit ssr=SsrMode::Async/>
                    <Route path=path!("/alerts") view=pages::alerts::Alerts ssr=SsrMode::Async/>
                    <Route path=path!("/alerts/:id") view=pages::alerts::AlertPage ssr=SsrMode::Async/>
                    <Route path=path!("/settings/alerts") view=pages::alerts::AlertSettings ssr=SsrMode::Async/>
                    <Route path=path!("/settings/notifications") view=pages::alerts::MyNotifications ssr=SsrMode::Async/>
                    <Route path=path!("/account") view=pages::account::AccountPage ssr=SsrMode::Async/>
                    <Route path=path!("/people") view=pages::people::People ssr=SsrMode::Async/>
                    <Route path=path!("/invite/:token") view=pages::account::InvitePage ssr=SsrMode::Async/>
                </Routes>
            </main>
        </Router>
    }
}

/// The browser's entry point: hydrates the server-rendered page.
#[cfg(feature = "hydrate")]
#[allow(unsafe_code)] // wasm-bindgen's generated glue
#[wasm_bindgen::prelude::wasm_bindgen]
pub fn hydrate() {
    console_error_panic_hook::set_once();
    leptos::mount::hydrate_body(App);
    // For readers and tests: the page now answers to scripts.
    if let Some(body) = web_sys::window()
        .and_then(|w| w.document())
        .and_then(|d| d.body())
    {
        let _ = body.set_attribute("data-hydrated", "true");
    }
}
