//! Alerts while a dashboard page is open, on every page: the number of
//! open alerts in the page title, and a system notification (the
//! browser's Notification API) for each new critical or warning alert once
//! the person has allowed it with the button here; never asked on page
//! load. Fed by the server's change events, not by polling.

use leptos::prelude::*;

/// The number of open alerts, for the page title.
/// Not owned by a component: the page title reads it after the component
/// that made it is gone (server-side rendering).
#[derive(Clone)]
pub struct OpenAlerts(pub ArcRwSignal<usize>);

/// The page title with the open alerts counted first: `(2) Home · MARS`.
pub fn titled(page: &str, open: usize) -> String {
    if open == 0 {
        format!("{page} · MARS")
    } else {
        format!("({open}) {page} · MARS")
    }
}

/// The button that asks for notifications, and the watch behind it.
#[component]
pub fn AlertWatch() -> impl IntoView {
    // "" until the browser says: "default", "granted" or "denied".
    let permission = RwSignal::new(String::new());
    #[cfg(feature = "hydrate")]
    {
        let open = use_context::<OpenAlerts>().map(|o| RwSignal::from(o.0));
        Effect::new(move |_| {
            permission.set(browser::permission());
            let stream = send_wrapper::SendWrapper::new(browser::watch(open));
            on_cleanup(move || drop(stream));
        });
    }
    let ask = move |_: leptos::ev::MouseEvent| {
        #[cfg(feature = "hydrate")]
        browser::ask(permission);
    };
    view! {
        <span class="notify">
            {move || match permission.get().as_str() {
                "granted" => view! { <span role="status">"Alerts notify this browser"</span> }.into_any(),
                "denied" => view! { <span role="status">"Notifications are blocked in this browser's settings"</span> }.into_any(),
                _ => view! { <button type="button" on:click=ask>"Notify me of alerts"</button> }.into_any(),
            }}
        </span>
    }
}

#[cfg(feature = "hydrate")]
mod browser {
    use crate::api;
    use leptos::prelude::*;
    use mars_wire::{AlertLevel, AlertRecord, AlertState};
    use std::cell::RefCell;
    use std::collections::HashSet;
    use std::rc::Rc;

    /// The browser's notification permission now.
    pub fn permission() -> String {
        match web_sys::Notification::permission() {
            web_sys::NotificationPermission::Granted => "granted",
            web_sys::NotificationPermission::Denied => "denied",
            _ => "default",
        }
        .to_owned()
    }

    /// Asks for the permission (a click's answer, as browsers require).
    pub fn ask(permission: RwSignal<String>) {
        let Ok(promise) = web_sys::Notification::request_permission() else {
            return;
        };
        leptos::task::spawn_local(async move {
            let _ = wasm_bindgen_futures::JsFuture::from(promise).await;
            permission.set(self::permission());
        });
    }

    fn notify(message: &str, key: &str, level: AlertLevel, family: Option<&str>) {
        if self::permission() != "granted" {
            return;
        }
        let opts = web_sys::NotificationOptions::new();
        opts.set_body(message);
        opts.set_tag(key);
        let title = format!("MARS {level}: {}", family.unwrap_or(key));
        let _ = web_sys::Notification::new_with_options(&title, &opts);
    }

    fn set_title(open: usize) {
        let Some(doc) = web_sys::window().and_then(|w| w.document()) else {
            return;
        };
        let now = doc.title();
        let rest = match now.strip_prefix('(').and_then(|r| r.split_once(") ")) {
            Some((n, rest)) if n.chars().all(|c| c.is_ascii_digit()) => rest.to_owned(),
            _ => now,
        };
        doc.set_title(&if open == 0 {
            rest
        } else {
            format!("({open}) {rest}")
        });
    }

    /// Watches the open alerts: counts them into the title and notifies the
    /// new critical and warning ones (those open when the page loaded are
    /// known, not new).
    pub fn watch(open: Option<RwSignal<usize>>) -> Option<api::Changes> {
        let known: Rc<RefCell<Option<HashSet<i64>>>> = Rc::default();
        let heard = known.clone();
        let check = move || {
            let known = known.clone();
            let call = api::get::<Vec<AlertRecord>>("/api/v1/alerts?state=open".into());
            leptos::task::spawn_local(async move {
                let Ok(list) = call.await else {
                    return;
                };
                let mut k = known.borrow_mut();
                if let Some(seen) = k.as_ref() {
                    for a in list.iter().filter(|a| !seen.contains(&a.id)) {
                        if a.level != AlertLevel::Info {
                            notify(&a.message, &a.key, a.level, a.family.as_deref());
                        }
                    }
                }
                *k = Some(list.iter().map(|a| a.id).collect());
                if let Some(o) = open {
                    o.set(list.len());
                }
                set_title(list.len());
            });
        };
        check();
        let refresh = api::coalesced(check);
        api::changes(move |c| match c {
            // A new open alert is told at once, from the event itself; the
            // count follows from the list.
            mars_wire::Change::Alert { alert } => {
                if let Some(a) = alert
                    && a.state == AlertState::Open
                    && a.level != AlertLevel::Info
                    && let Some(seen) = heard.borrow_mut().as_mut()
                    && seen.insert(a.id)
                {
                    notify(&a.message, &a.key, a.level, a.family.as_deref());
                }
                refresh();
            }
            mars_wire::Change::Resync => refresh(),
            _ => {}
        })
    }
}
