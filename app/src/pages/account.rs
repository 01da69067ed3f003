//! `/account`: your password, your sessions (the browser each was opened
//! from, when last used) with sign-out one by one or everywhere, and a link
//! to your notification choices. `/invite/{token}`: the page of a one-time
//! link, where the owner of an invited or reset account chooses the
//! password. Plain forms throughout, so all of it works without JavaScript.

use crate::api;
use crate::components::{Back, Csrf, signed_in};
use crate::model::{SessionEntry, utc};
use leptos::prelude::*;
use leptos_meta::Title;
use leptos_router::hooks::use_params_map;

/// The account page.
#[component]
pub fn AccountPage() -> impl IntoView {
    let data = Resource::new(
        || (),
        |_| api::get::<Vec<SessionEntry>>("/api/v1/auth/sessions".into()),
    );
    view! {
        <Title text="Your account"/>
        <h1>"Your account"</h1>
        {signed_in(data, |me, sessions| {
            let roles = me.roles.iter().map(|r| r.as_str()).collect::<Vec<_>>().join(", ");
            let others = sessions.iter().filter(|s| !s.current).count();
            view! {
                <p>{format!("Signed in as {} ({roles}).", me.username)} " "
                    <a href="/settings/notifications">"How MARS reaches you"</a>
                    " sets the channels, level and quiet hours of your alerts."</p>
                <section class="card" aria-labelledby="password-title">
                    <h2 id="password-title">"Change your password"</h2>
                    <p>"Every other session of yours is signed out when it changes."</p>
                    <form method="post" action="/ui/auth/password">
                        <Csrf me=me.clone()/>
                        <Back/>
                        <label for="current-password">"Current password"</label>
                        <input id="current-password" name="current_password" type="password" autocomplete="current-password" required/>
                        <label for="new-password">"New password (at least 10 characters)"</label>
                        <input id="new-password" name="new_password" type="password" autocomplete="new-password" minlength="10" required/>
                        <button type="submit" class="primary">"Change password"</button>
                    </form>
                </section>
                <section class="card" aria-labelledby="sessions-title">
                    <h2 id="sessions-title">"Where you are signed in"</h2>
                    <table class="sessions">
                        <caption>{match others {
                            0 => "Only this session.".to_owned(),
                            1 => "This session and one other.".to_owned(),
                            n => format!("This session and {n} others."),
                        }}</caption>
                        <thead><tr><th scope="col">"Browser"</th><th scope="col">"Signed in"</th><th scope="col">"Last used"</th><th scope="col">"Sign out"</th></tr></thead>
                        <tbody>
                            {sessions.into_iter().map(|s| {
                                let device = if s.device.is_empty() { "A browser that did not say".to_owned() } else { s.device.clone() };
                                let opened = if s.created_ms > 0 { format!("{} UTC", utc(s.created_ms)) } else { "not recorded".to_owned() };
                                // The visible words first, so a voice command finds the button.
                                let label = if s.current { "Sign out (this session)".to_owned() } else { format!("Sign out there ({device})") };
                                let action = if s.current { "/ui/auth/logout".to_owned() } else { format!("/ui/auth/sessions/{}/end", s.id) };
                                view! {
                                    <tr data-session=s.id.clone()>
                                        <td>{device}{s.current.then(|| view! { " " <strong>"(this one)"</strong> })}</td>
                                        <td>{opened}</td>
                                        <td>{format!("{} UTC", utc(s.seen_ms))}</td>
                                        <td>
                                            <form method="post" action=action>
                                                <Csrf me=me.clone()/>
                                                {if s.current {
                                                    view! { <input type="hidden" name="back" value="/sign-in"/> }.into_any()
                                                } else {
                                                    view! { <Back/> }.into_any()
                                                }}
                                                <button type="submit" aria-label=label>{if s.current { "Sign out" } else { "Sign out there" }}</button>
                                            </form>
                                        </td>
                                    </tr>
                                }
                            }).collect_view()}
                        </tbody>
                    </table>
                    <form method="post" action="/ui/auth/logout-everywhere">
                        <Csrf me=me.clone()/>
                        <input type="hidden" name="back" value="/sign-in"/>
                        <button type="submit">"Sign out everywhere, here too"</button>
                    </form>
                </section>
            }
        })}
    }
}

/// The page of an invitation or reset link.
#[component]
pub fn InvitePage() -> impl IntoView {
    let params = use_params_map();
    let token = move || params.read().get("token").unwrap_or_default();
    view! {
        <Title text="Choose your password"/>
        <section class="card sign-in" aria-labelledby="invite-title">
            <h1 id="invite-title">"Choose your password"</h1>
            <p>"An administrator made this link for your MARS account. It works once: choose your password here, then sign in with it."</p>
            <form method="post" action="/ui/invitations/accept">
                <input type="hidden" name="token" value=token/>
                <Back/>
                <label for="new-password">"Password (at least 10 characters)"</label>
                <input id="new-password" name="password" type="password" autocomplete="new-password" minlength="10" required/>
                <button type="submit" class="primary">"Choose this password"</button>
            </form>
        </section>
    }
}
