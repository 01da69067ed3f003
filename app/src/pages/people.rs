//! `/people` (administrators): every account with its roles and state,
//! disable and enable (plain forms), and the two actions that make a
//! one-time link for an account's owner to choose the password: inviting
//! someone new, and resetting a forgotten password. A link is shown once,
//! on the page that asked for it, and never put in a web address the
//! server sees in a redirect, so these two need JavaScript. And the home's
//! data as one archive, downloaded.

use crate::api;
use crate::components::{Back, Csrf, signed_in};
use crate::model::{Account, Invitation, Role, SessionInfo, utc};
use leptos::prelude::*;
use leptos_meta::Title;

/// The people page.
#[component]
pub fn People() -> impl IntoView {
    let data = Resource::new(|| (), |_| api::get::<Vec<Account>>("/api/v1/users".into()));
    view! {
        <Title text="People"/>
        <h1>"People"</h1>
        {signed_in(data, |me, accounts| {
            // The rows, fetched again once someone is invited, so the new
            // account shows while its link is still on the page.
            let rows = RwSignal::new(accounts);
            let row_me = me.clone();
            view! {
                <p>"Caregivers see everything and approve robot plans; administrators manage people, robots and channels; viewers (family, or the person themselves) see rooms, analyses, alerts and robots, and may take on an alert."</p>
                <table class="people">
                    <caption>{move || match rows.with(Vec::len) { 1 => "1 account".to_owned(), n => format!("{n} accounts") }}</caption>
                    <thead><tr><th scope="col">"Name"</th><th scope="col">"Role"</th><th scope="col">"State"</th><th scope="col">"Last used"</th><th scope="col">"Change"</th></tr></thead>
                    <tbody>
                        <For each=move || rows.get() key=|a| a.id children=move |a| view! { <Row me=row_me.clone() account=a/> }/>
                    </tbody>
                </table>
                <Invite me=me.clone() rows/>
                <section class="card" aria-labelledby="export-title">
                    <h2 id="export-title">"The home's data"</h2>
                    <p>"Everything MARS keeps about this home, for the person it belongs to: rooms, profiles, analyses, alerts, robots (without their tokens), accounts (without their passwords), the audit log, and every photo still kept. One archive (tar), made when you ask; the audit log records who downloaded it."</p>
                    <p><a href="/api/v1/export" download="mars-home.tar" rel="external">"Download the home's data"</a></p>
                </section>
            }
        })}
    }
}

/// What state an account is in, in words.
fn state_words(a: &Account) -> String {
    match (a.disabled_ms, a.invited_until_ms) {
        (Some(t), _) => format!("Disabled since {} UTC", utc(t)),
        (None, Some(t)) => format!(
            "Waiting for its owner to choose a password (link works until {} UTC)",
            utc(t)
        ),
        (None, None) => "Active".to_owned(),
    }
}

fn role_word(role: Role) -> &'static str {
    match role {
        Role::Viewer => "viewer",
        Role::Caregiver => "caregiver",
        Role::Admin => "administrator",
    }
}

fn roles_words(roles: &[Role]) -> String {
    roles
        .iter()
        .map(|r| role_word(*r))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The address of a link's `path` on this site, as a browser opens it.
fn address(path: &str) -> String {
    #[cfg(feature = "hydrate")]
    if let Some(origin) = web_sys::window().and_then(|w| w.location().origin().ok()) {
        return format!("{origin}{path}");
    }
    path.to_owned()
}

/// A link made, shown once.
#[component]
fn LinkShown(
    outcome: RwSignal<Option<Result<Invitation, String>>>,
    what: &'static str,
) -> impl IntoView {
    view! {
        <div aria-live="polite">
            {move || outcome.get().map(|o| match o {
                Ok(i) => view! {
                    <div class="banner notice" role="status">
                        <p>{format!("{what} for {}. Give them this link, shown only this once; it works once, until {} UTC:", i.user.username, utc(i.expires_ms))}</p>
                        <p><code class="token invite-link">{address(&i.path)}</code></p>
                    </div>
                }.into_any(),
                Err(e) => view! { <p class="banner error" role="alert">{e}</p> }.into_any(),
            })}
        </div>
    }
}

#[component]
fn Row(me: SessionInfo, account: Account) -> impl IntoView {
    let a = account;
    let yourself = a.username == me.username;
    let outcome = RwSignal::new(None::<Result<Invitation, String>>);
    let csrf = me.csrf_token.clone();
    let id = a.id;
    let reset = move |_| {
        let call = api::send_json::<Invitation, _>(
            "POST",
            format!("/api/v1/users/{id}/reset"),
            &serde_json::json!({}),
            csrf.clone(),
        );
        leptos::task::spawn_local(async move {
            outcome.set(Some(call.await.map_err(|e| e.message)));
        });
    };
    let (toggle, toggle_words) = if a.disabled_ms.is_some() {
        ("enable", format!("Enable {}", a.username))
    } else {
        ("disable", format!("Disable {}", a.username))
    };
    view! {
        <tr data-user=a.username.clone()>
            <th scope="row">{a.username.clone()}{yourself.then_some(" (you)")}</th>
            <td>{roles_words(&a.roles)}</td>
            <td>{state_words(&a)}</td>
            <td>{a.seen_ms.map_or_else(|| "never".to_owned(), |t| format!("{} UTC", utc(t)))}</td>
            <td>
                {(!yourself).then(|| view! {
                    <form method="post" action=format!("/ui/users/{}/{toggle}", a.id)>
                        <Csrf me=me.clone()/>
                        <Back/>
                        <button type="submit">{toggle_words}</button>
                    </form>
                    <RolesForm me=me.clone() account=a.clone()/>
                    <button type="button" on:click=reset>{format!("Reset the password of {}", a.username)}</button>
                    <noscript><p>"Resetting needs JavaScript, so the link is never put in a web address."</p></noscript>
                    <LinkShown outcome what="Password reset"/>
                })}
            </td>
        </tr>
    }
}

/// Which roles an account holds, one box each; the server refuses a
/// viewer with another role, or none, and says why.
#[component]
fn RolesForm(me: SessionInfo, account: Account) -> impl IntoView {
    let a = account;
    view! {
        <form method="post" action=format!("/ui/users/{}/roles", a.id)>
            <Csrf me=me.clone()/>
            <Back/>
            <fieldset>
                <legend>{format!("Roles of {}", a.username)}</legend>
                {[Role::Viewer, Role::Caregiver, Role::Admin].into_iter().map(|r| {
                    let id = format!("roles-{}-{}", a.id, r.as_str());
                    view! {
                        <input type="checkbox" id=id.clone() name="roles[]" value=r.as_str() checked=a.roles.contains(&r)/>
                        <label for=id>{role_word(r)}</label>
                    }
                }).collect_view()}
            </fieldset>
            <button type="submit">{format!("Set the roles of {}", a.username)}</button>
        </form>
    }
}

#[component]
fn Invite(me: SessionInfo, rows: RwSignal<Vec<Account>>) -> impl IntoView {
    let name = RwSignal::new(String::new());
    let role = RwSignal::new(Role::Viewer);
    let outcome = RwSignal::new(None::<Result<Invitation, String>>);
    let csrf = me.csrf_token.clone();
    let submit = move |ev: leptos::ev::SubmitEvent| {
        ev.prevent_default();
        let roles = match role.get_untracked() {
            // An administrator of a home usually also cares for it.
            Role::Admin => vec![Role::Admin, Role::Caregiver],
            r => vec![r],
        };
        let body = serde_json::json!({ "username": name.get_untracked(), "roles": roles });
        let call = api::send_json::<Invitation, _>(
            "POST",
            "/api/v1/invitations".into(),
            &body,
            csrf.clone(),
        );
        leptos::task::spawn_local(async move {
            let made = call.await.map_err(|e| e.message);
            let invited = made.is_ok();
            outcome.set(Some(made));
            if invited && let Ok(list) = api::get::<Vec<Account>>("/api/v1/users".into()).await {
                rows.set(list);
            }
        });
    };
    view! {
        <form class="card invite" on:submit=submit aria-labelledby="invite-title">
            <h2 id="invite-title">"Invite someone"</h2>
            <p>"They get a link to choose their own password; nobody else ever knows it."</p>
            <label for="invite-name">"User name (letters, digits or . _ - @)"</label>
            <input id="invite-name" required maxlength="64" pattern="[A-Za-z0-9._@-]+" prop:value=move || name.get() on:input=move |ev| name.set(event_target_value(&ev))/>
            <fieldset>
                <legend>"Role"</legend>
                {[(Role::Viewer, "Viewer: sees, and may take on an alert"), (Role::Caregiver, "Caregiver: also approves robot plans and changes profiles"), (Role::Admin, "Administrator and caregiver: also manages people, robots and channels")]
                    .into_iter()
                    .map(|(r, words)| {
                        let id = format!("invite-role-{}", r.as_str());
                        view! {
                            <p class="check">
                                <input type="radio" id=id.clone() name="invite-role" value=r.as_str() checked=r == Role::Viewer on:change=move |_| role.set(r)/>
                                <label for=id>{words}</label>
                            </p>
                        }
                    })
                    .collect_view()}
            </fieldset>
            <button type="submit" class="primary">"Invite"</button>
            <noscript><p>"Inviting needs JavaScript, so the link is never put in a web address."</p></noscript>
            <LinkShown outcome what="Invited"/>
        </form>
    }
}
