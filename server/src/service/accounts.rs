//! Signing in and changing a password, with the policy that slows down
//! guessing: which counters a try counts against, how many tries each lets
//! through, and how long a try past them waits. Storage keeps the counted
//! tries and the sessions; the rules are here.
//!
//! Failures are counted per user name, whether or not an account has it (so
//! a made-up name is answered as a real one is, and names cannot be found by
//! their throttling), and per source address (when known; the HTTP layer
//! keys IPv6 by its /64) within [`THROTTLE_WINDOW_MS`]. Past
//! [`MAX_FAILURES`] of an account from one address, each further try from
//! there waits a delay that doubles with every failure up to
//! [`MAX_USER_DELAY_S`], so guessing is slow while the owner, signing in
//! from elsewhere, is not held back; past [`MAX_ACCOUNT_FAILURES`] from
//! every address together the delay holds for every address (a browser the
//! owner signed in from before is exempt); past [`MAX_SOURCE_FAILURES`] from
//! one address, for any name, the delay grows up to the whole window.
//! Without a known address the account's own [`MAX_FAILURES`] apply. A try
//! is counted before its password is checked, so parallel guesses cannot
//! all slip under the limit; a throttled try is not checked and not counted.

use crate::error::AppError;
use mars_storage::users::{
    AccountError, NewSession, Role, SetRoles, User, check_new_account, hash_password_off_thread,
    password_matches, valid_name,
};
use mars_storage::{Store, StoreError, now_ms};
use mars_wire::{Actor, Subject};

/// Failed logins of one account within [`THROTTLE_WINDOW_MS`] before each
/// further try waits (1 s, then 2, 4, ... up to [`MAX_USER_DELAY_S`]).
pub const MAX_FAILURES: i64 = 5;
/// The longest wait between tries of one account, seconds.
pub const MAX_USER_DELAY_S: i64 = 60;
/// Failed logins from one address within the window before its tries wait
/// (doubling up to the whole window).
pub const MAX_SOURCE_FAILURES: i64 = 10;
/// Failed logins of one account from every address together within the
/// window before a try from a browser it never signed in from waits, even
/// from an address that has not failed (doubling up to
/// [`MAX_USER_DELAY_S`]). Well above what a few addresses can fail under
/// their own delays, so guessing from them delays only themselves.
pub const MAX_ACCOUNT_FAILURES: i64 = 100;
/// The window failed tries are counted in, milliseconds (15 minutes).
pub const THROTTLE_WINDOW_MS: i64 = 15 * 60 * 1000;

/// A counter a try counts against: its key in storage, the tries it lets
/// through within the window, and its longest wait.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Counter {
    key: String,
    free: i64,
    cap_s: i64,
}

impl Counter {
    fn new(key: String, free: i64, cap_s: i64) -> Self {
        Counter { key, free, cap_s }
    }
}

/// The counters a sign-in as `username` counts against. A try from a
/// browser this account signed in from before (`device`: the id of a device
/// cookie the caller checked was issued for this name) counts against that
/// device alone, with the account's policy, so nobody guessing elsewhere
/// can keep the owner out.
fn login_counters(
    username: &str,
    source: Option<std::net::IpAddr>,
    device: Option<&str>,
) -> Vec<Counter> {
    let valid = valid_name(username);
    match (device.filter(|_| valid), source) {
        (Some(d), _) => vec![Counter::new(
            format!("device:{d}"),
            MAX_FAILURES,
            MAX_USER_DELAY_S,
        )],
        // The account's delay runs per address, so guesses from elsewhere
        // do not hold the owner back; all addresses together have a higher
        // limit of their own.
        (None, Some(ip)) => {
            let mut c = vec![Counter::new(
                format!("addr:{ip}"),
                MAX_SOURCE_FAILURES,
                THROTTLE_WINDOW_MS / 1000,
            )];
            if valid {
                c.push(Counter::new(
                    format!("user:{username}@{ip}"),
                    MAX_FAILURES,
                    MAX_USER_DELAY_S,
                ));
                c.push(Counter::new(
                    format!("user:{username}"),
                    MAX_ACCOUNT_FAILURES,
                    MAX_USER_DELAY_S,
                ));
            }
            c
        }
        (None, None) if valid => vec![Counter::new(
            format!("user:{username}"),
            MAX_FAILURES,
            MAX_USER_DELAY_S,
        )],
        (None, None) => Vec::new(),
    }
}

/// The counter of wrong current passwords of account `id`, counted as an
/// account's wrong logins are: a session alone cannot guess it.
fn password_counter(id: i64) -> Counter {
    Counter::new(format!("password:{id}"), MAX_FAILURES, MAX_USER_DELAY_S)
}

/// The wait after `over` failures past the free ones: 1 s, doubling, at
/// most `cap_s`.
fn backoff_s(over: i64, cap_s: i64) -> i64 {
    1i64.checked_shl(over.clamp(0, 30) as u32)
        .unwrap_or(i64::MAX)
        .min(cap_s)
}

/// Checks a password and opens a session; every outcome is audited. Names
/// longer than 64 bytes or with other characters than an account may
/// have, and passwords over `MAX_PASSWORD_BYTES`, are refused without
/// being stored. `agent` names the browser or program signing in, for its
/// owner's list of sessions.
#[tracing::instrument(name = "service.login", level = "debug", skip_all)]
pub async fn login(
    store: &Store,
    username: &str,
    password: &str,
    source: Option<std::net::IpAddr>,
    device: Option<&str>,
    agent: &str,
) -> Result<(User, NewSession), AccountError> {
    let now = now_ms();
    let valid = valid_name(username);
    let actor = Actor::user(if valid {
        username
    } else {
        "(not a valid name)"
    });
    let account = if valid {
        store.users().sign_in_account(username).await?
    } else {
        None
    };
    let counters = login_counters(username, source, device);
    count_try(store, &counters, now, &actor, "login_throttled").await?;
    let phc = account.as_ref().map(|a| a.password_hash.as_str());
    let ok = password_matches(password, phc).await;
    let Some(account) = account.filter(|_| ok) else {
        store
            .audit(&actor, "login_failed", &Subject::from("session"), "")
            .await?;
        return Err(AccountError::BadCredentials);
    };
    let forget: Vec<String> = counters.into_iter().map(|c| c.key).collect();
    Ok(store
        .users()
        .open_session(&account, agent, &forget, now, now - THROTTLE_WINDOW_MS)
        .await?)
}

/// Changes `user`'s password after checking the current one; every other
/// session of theirs but `keep` ends. How many ended.
#[tracing::instrument(name = "service.change_password", level = "debug", skip_all)]
pub async fn change_password(
    store: &Store,
    user: &User,
    current: &str,
    new: &str,
    keep: &str,
) -> Result<u64, AccountError> {
    check_new_account(&user.username, new)?;
    let counter = password_counter(user.id);
    count_try(
        store,
        std::slice::from_ref(&counter),
        now_ms(),
        &user.actor(),
        "change_password_throttled",
    )
    .await?;
    let phc = store.users().password_hash(user.id).await?;
    if !password_matches(current, Some(&phc)).await {
        store
            .audit(
                &user.actor(),
                "change_password_failed",
                &Subject::from("session"),
                "",
            )
            .await?;
        return Err(AccountError::BadCredentials);
    }
    let hashed = hash_password_off_thread(new).await?;
    Ok(store
        .users()
        .set_password_hash(user, &hashed, &counter.key, keep)
        .await?)
}

/// Sets the roles of account `id` for the administrator `admin`: 422 for
/// their own account (another administrator changes it, so nobody locks
/// themselves out), for roles an account cannot hold together, or none;
/// 404 for no such account; 409 for the last enabled administrator.
pub async fn set_roles(
    store: &Store,
    admin: &User,
    id: i64,
    roles: &[Role],
) -> Result<(), AppError> {
    if admin.id == id {
        return Err(AppError::Unprocessable(
            "an administrator's own roles are changed by another administrator".into(),
        ));
    }
    match store.users().set_roles(id, roles, &admin.actor()).await? {
        SetRoles::Done => Ok(()),
        SetRoles::NoSuchAccount => Err(AppError::NotFound(format!("user {id} not found"))),
        SetRoles::LastAdmin => Err(AppError::Conflict(format!(
            "user {id} is the last enabled administrator: make another one first"
        ))),
    }
}

/// Forgets the counted wrong passwords of user `name` (its sign-ins and
/// password changes, from every address), or with `None` of every name and
/// address, so the next try is checked at once; audited. The tries forgotten.
pub async fn unlock(store: &Store, name: Option<&str>, actor: &Actor) -> Result<u64, StoreError> {
    let Some(name) = name else {
        return store.users().forget_tries(None, "everyone", actor).await;
    };
    let mut keys = vec![format!("user:{name}")];
    if let Some(id) = store.users().user_id(name).await? {
        keys.push(password_counter(id).key);
    }
    let prefixes = [format!("user:{name}@")];
    store
        .users()
        .forget_tries(Some((&keys, &prefixes)), &format!("user:{name}"), actor)
        .await
}

/// Counts one try against each of `counters` before it is checked. Past a
/// counter's free tries within [`THROTTLE_WINDOW_MS`] a try must wait a
/// delay that doubles with each failure, from the latest one, and is
/// refused as [`AccountError::Throttled`]. A try that must wait writes no
/// row, so a flood of refused tries adds nothing to anyone's count; one
/// that may go on writes its row before the check and looks again, so
/// parallel tries see each other and cannot all slip under the limit (the
/// rows of one that is then refused are taken back). A refusal is audited
/// as `action` once per window and limiting counter, not once per try.
async fn count_try(
    store: &Store,
    counters: &[Counter],
    now: i64,
    actor: &Actor,
    action: &str,
) -> Result<(), AccountError> {
    let since = now - THROTTLE_WINDOW_MS;
    let mut limiting = waits(store, counters, now, &[]).await?;
    if limiting.is_empty() {
        let mut reserved = Vec::new();
        for c in counters {
            reserved.push(store.users().count_failed_try(&c.key, now).await?);
        }
        limiting = waits(store, counters, now, &reserved).await?;
        if limiting.is_empty() {
            return Ok(());
        }
        for id in reserved {
            store.users().forget_failed_try(id).await?;
        }
    }
    let wait_s = limiting.iter().map(|(_, w)| *w).max().unwrap_or(1);
    let mut first = false;
    for (key, _) in limiting {
        first |= store.users().first_refusal(key, since, now).await?;
    }
    if first {
        store
            .audit(
                actor,
                action,
                &Subject::from("session"),
                "further refusals within 15 minutes are not logged one by one",
            )
            .await?;
    }
    Err(AccountError::Throttled {
        retry_after_s: wait_s,
    })
}

/// The counters whose tries must wait at `now`, with the wait in seconds;
/// the rows `mine` (this try's own, one per counter) are not counted.
async fn waits<'c>(
    store: &Store,
    counters: &'c [Counter],
    now: i64,
    mine: &[i64],
) -> Result<Vec<(&'c str, i64)>, AccountError> {
    let mut waits = Vec::new();
    for (i, c) in counters.iter().enumerate() {
        let (before, latest) = store
            .users()
            .failed_tries(&c.key, now - THROTTLE_WINDOW_MS, mine.get(i).copied())
            .await?;
        if before >= c.free {
            let delay_ms = 1000 * backoff_s(before - c.free, c.cap_s);
            let elapsed = (now - latest.unwrap_or(now)).max(0);
            if elapsed < delay_ms {
                waits.push((c.key.as_str(), (delay_ms - elapsed + 999) / 1000));
            }
        }
    }
    Ok(waits)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_try_counts_against_its_device_else_its_address_and_account() {
        let ip: std::net::IpAddr = "192.0.2.7".parse().expect("ip");
        let keys = |c: Vec<Counter>| -> Vec<(String, i64)> {
            c.into_iter().map(|c| (c.key, c.free)).collect()
        };
        assert_eq!(
            keys(login_counters("ana", Some(ip), Some("d1"))),
            [("device:d1".to_owned(), MAX_FAILURES)]
        );
        assert_eq!(
            keys(login_counters("ana", Some(ip), None)),
            [
                ("addr:192.0.2.7".to_owned(), MAX_SOURCE_FAILURES),
                ("user:ana@192.0.2.7".to_owned(), MAX_FAILURES),
                ("user:ana".to_owned(), MAX_ACCOUNT_FAILURES),
            ]
        );
        assert_eq!(
            keys(login_counters("ana", None, None)),
            [("user:ana".to_owned(), MAX_FAILURES)]
        );
        // A name no account may have counts against its address alone (a
        // device cookie is not believed for it).
        assert_eq!(
            keys(login_counters("no such name!", Some(ip), Some("d1"))),
            [("addr:192.0.2.7".to_owned(), MAX_SOURCE_FAILURES)]
        );
        assert!(login_counters("no such name!", None, None).is_empty());
    }

    #[test]
    fn the_wait_doubles_from_one_second_up_to_its_cap() {
        let waits: Vec<i64> = (0..8).map(|over| backoff_s(over, 60)).collect();
        assert_eq!(waits, [1, 2, 4, 8, 16, 32, 60, 60]);
        assert_eq!(backoff_s(1_000, 900), 900);
    }
}
