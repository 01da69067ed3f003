//! One module per page.

pub mod account;
pub mod alerts;
pub mod analysis;
pub mod approvals;
pub mod audit;
pub mod correct;
pub mod home;
pub mod people;
pub mod profiles;
pub mod robots;
pub mod upload;
pub mod watches;

use crate::components::{Session, SignInForm};
use leptos::prelude::*;
use leptos_meta::Title;

/// `/sign-in`.
#[component]
pub fn SignInPage() -> impl IntoView {
    let me = expect_context::<Session>().me;
    view! {
        <Title text="Sign in"/>
        <Suspense fallback=|| ()>
            {move || Suspend::new(async move {
                match me.await {
                    Ok(me) => view! {
                        <h1>"Signed in"</h1>
                        <p>"You are signed in as " {me.username} ". " <a href="/">"Go to the home page"</a> "."</p>
                    }
                    .into_any(),
                    Err(_) => view! { <SignInForm/> }.into_any(),
                }
            })}
        </Suspense>
    }
}

/// Any other path (the server answers it with 404).
#[component]
pub fn NotFound() -> impl IntoView {
    view! {
        <Title text="Not found"/>
        <h1>"Not found"</h1>
        <p>"There is no page here. " <a href="/">"Go to the home page"</a> "."</p>
    }
}
