//! Who may call what: one rule for every route of the API, read by the
//! gate in front of the handlers (`crate::http::gate`) before any body is
//! read, written into the OpenAPI document (each operation's `x-access`),
//! and held to both by the route-role test.
//!
//! Three roles: a caregiver runs analyses, decides plans and tunes
//! profiles; an administrator manages accounts, robots and alert channels;
//! a viewer (family, or the person themselves) sees rooms, analyses, alerts
//! and robots. Every signed-in person may press the emergency stop. A viewer
//! acknowledges alerts and answers coverage questions only where the
//! administrator allows it ([`ViewerRights`]); no viewer approves a plan,
//! resumes a robot or changes a profile, a room or a threshold.

use axum::http::Method;
use mars_core::correction::Correction;
use mars_wire::{Role, User};

/// What the administrator lets viewers do beyond looking (`[viewers]` in
/// the config file).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ViewerRights {
    /// Viewers may acknowledge an alert ("I'm on it"). Default: yes.
    pub acknowledge: bool,
    /// Viewers may answer the coverage questions of an analysis ("is there
    /// a staircase?"), which re-runs it with the answer. Default: no.
    pub answer: bool,
}

impl Default for ViewerRights {
    fn default() -> Self {
        ViewerRights {
            acknowledge: true,
            answer: false,
        }
    }
}

/// A right a viewer has only when the administrator grants it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ViewerRight {
    /// [`ViewerRights::acknowledge`].
    Acknowledge,
    /// [`ViewerRights::answer`].
    Answer,
}

impl ViewerRight {
    /// The config key that grants it.
    pub fn key(self) -> &'static str {
        match self {
            ViewerRight::Acknowledge => "viewers.acknowledge",
            ViewerRight::Answer => "viewers.answer",
        }
    }

    fn granted(self, rights: ViewerRights) -> bool {
        match self {
            ViewerRight::Acknowledge => rights.acknowledge,
            ViewerRight::Answer => rights.answer,
        }
    }
}

/// Who may call a route.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Access {
    /// Anyone, signed in or not: sign-in, the status line, this document.
    Public,
    /// A robot with its token; the robot API checks the token itself.
    Robot,
    /// Every signed-in person, whatever their roles.
    SignedIn,
    /// A signed-in person holding one of these roles.
    Roles(&'static [Role]),
    /// One of these roles, or a viewer granted the right.
    RolesOrViewer(&'static [Role], ViewerRight),
}

const CAREGIVER: &[Role] = &[Role::Caregiver];
const ADMIN: &[Role] = &[Role::Admin];
const STAFF: &[Role] = &[Role::Caregiver, Role::Admin];

impl Access {
    /// Whether a person holding `roles` passes, under `rights`. Robots and
    /// the public are not people: `Robot` lets no session through.
    pub fn allows(self, roles: &[Role], rights: ViewerRights) -> bool {
        let holds = |needed: &[Role]| needed.iter().any(|r| roles.contains(r));
        match self {
            Access::Public | Access::SignedIn => true,
            Access::Robot => false,
            Access::Roles(needed) => holds(needed),
            Access::RolesOrViewer(needed, right) => {
                holds(needed) || (roles.contains(&Role::Viewer) && right.granted(rights))
            }
        }
    }

    /// Whether the route needs a session at all.
    pub fn needs_session(self) -> bool {
        !matches!(self, Access::Public | Access::Robot)
    }

    /// In words, for the OpenAPI document and refusals: "caregiver",
    /// "caregiver or admin; viewer where viewers.answer allows".
    pub fn describe(self) -> String {
        match self {
            Access::Public => "anyone".into(),
            Access::Robot => "a robot, with its token".into(),
            Access::SignedIn => "every signed-in person".into(),
            Access::Roles(roles) => role_names(roles),
            Access::RolesOrViewer(roles, right) => {
                format!("{}; viewer where {} allows", role_names(roles), right.key())
            }
        }
    }
}

/// "caregiver or admin".
fn role_names(roles: &[Role]) -> String {
    roles
        .iter()
        .map(|r| r.to_string())
        .collect::<Vec<_>>()
        .join(" or ")
}

/// The rule of one route.
#[derive(Debug, Clone, Copy)]
pub struct Rule {
    /// `GET`, `POST`, `PUT`.
    pub method: &'static str,
    /// The route as routed and documented, `/api/v1/plans/{id}/approve`.
    pub path: &'static str,
    /// Who may.
    pub access: Access,
    /// What the route does, as a refusal says it ("approving a plan").
    pub doing: &'static str,
}

macro_rules! rules {
    ($($method:ident $path:literal => $access:expr, $doing:literal;)+) => {
        /// Every route of the API and who may call it.
        pub const RULES: &[Rule] = &[
            $(Rule { method: stringify!($method), path: concat!("/api/v1", $path), access: $access, doing: $doing },)+
        ];
    };
}

use Access::{Public, Robot, Roles, RolesOrViewer, SignedIn};

rules! {
    GET "/status" => Public, "reading the status";
    GET "/openapi.json" => Public, "reading the API document";
    POST "/auth/login" => Public, "signing in";
    POST "/auth/logout" => SignedIn, "signing out";
    GET "/auth/me" => SignedIn, "reading your session";
    POST "/auth/password" => SignedIn, "changing your password";
    POST "/auth/logout-everywhere" => SignedIn, "signing out everywhere";
    GET "/auth/sessions" => SignedIn, "seeing your sessions";
    POST "/auth/sessions/{id}/end" => SignedIn, "signing out a session";
    GET "/events" => SignedIn, "following live changes";

    GET "/users" => Roles(ADMIN), "seeing the accounts";
    POST "/users" => Roles(ADMIN), "creating accounts";
    POST "/users/{id}/reset" => Roles(ADMIN), "resetting a password";
    POST "/users/{id}/roles" => Roles(ADMIN), "changing an account's roles";
    POST "/invitations" => Roles(ADMIN), "inviting someone";
    POST "/invitations/accept" => Public, "choosing a password through a link";
    POST "/users/{id}/disable" => Roles(ADMIN), "disabling or enabling accounts";
    POST "/users/{id}/enable" => Roles(ADMIN), "disabling or enabling accounts";

    GET "/robots" => SignedIn, "seeing the robots";
    POST "/robots" => Roles(ADMIN), "registering a robot";
    POST "/robots/{id}/stop" => SignedIn, "stopping a robot";
    POST "/robots/{id}/resume" => Roles(CAREGIVER), "resuming a robot";
    POST "/robots/{id}/out-of-service" => Roles(CAREGIVER), "changing a robot's service";
    POST "/robots/{id}/in-service" => Roles(CAREGIVER), "changing a robot's service";
    POST "/robots/{id}/token" => Roles(ADMIN), "rotating a robot's token";
    POST "/robots/{id}/revoke" => Roles(ADMIN), "revoking a robot's token";
    POST "/robots/{id}/rooms" => Roles(ADMIN), "assigning a robot's rooms";

    GET "/plans/{id}" => SignedIn, "seeing a plan";
    POST "/plans/{id}/approve" => Roles(CAREGIVER), "approving a plan";
    POST "/plans/{id}/reject" => Roles(CAREGIVER), "rejecting a plan";
    POST "/plans/{id}/cancel" => Roles(CAREGIVER), "cancelling a plan";
    POST "/plans/{id}/retry" => Roles(CAREGIVER), "retrying a failed command";
    POST "/plans/{id}/skip" => Roles(CAREGIVER), "skipping a failed command";

    GET "/profiles" => SignedIn, "seeing the profiles";
    POST "/profiles" => Roles(CAREGIVER), "creating a profile";
    GET "/profiles/{id}" => SignedIn, "seeing a profile";
    PUT "/profiles/{id}" => Roles(CAREGIVER), "changing a profile";
    GET "/profile-versions/{id}" => SignedIn, "seeing a profile version";

    POST "/photos" => Roles(CAREGIVER), "uploading a photo";
    GET "/photos/{hash}" => SignedIn, "seeing a photo";
    POST "/photos/{hash}/erase" => Roles(CAREGIVER), "erasing a photo";
    GET "/vocabulary" => SignedIn, "reading the hazard vocabulary";
    GET "/analyses" => SignedIn, "seeing the analyses";
    POST "/analyses" => Roles(CAREGIVER), "running an analysis";
    POST "/analyses/trial" => Roles(CAREGIVER), "running an analysis with agents switched off";
    GET "/analyses/{id}" => SignedIn, "seeing an analysis";
    POST "/analyses/{id}/rerun" => Roles(CAREGIVER), "re-running an analysis";
    POST "/analyses/{id}/corrections" => RolesOrViewer(CAREGIVER, ViewerRight::Answer), "correcting an analysis";
    GET "/analyses/{id}/alerts" => SignedIn, "seeing an analysis's alerts";
    POST "/analyses/{id}/erase" => Roles(CAREGIVER), "erasing an analysis";

    GET "/rooms" => SignedIn, "seeing the rooms";
    POST "/rooms" => Roles(CAREGIVER), "making a room";
    GET "/rooms/{id}" => SignedIn, "seeing a room";
    POST "/rooms/{id}/facts" => Roles(CAREGIVER), "adding room facts";
    POST "/rooms/{id}/facts/{fact}/remove" => Roles(CAREGIVER), "removing a room fact";
    POST "/rooms/{id}/erase" => Roles(CAREGIVER), "erasing a room";

    GET "/watches" => SignedIn, "seeing the watches";
    GET "/rooms/{id}/watches" => SignedIn, "seeing a room's watches";
    POST "/rooms/{id}/watches" => Roles(CAREGIVER), "watching a room";
    POST "/watches/{id}/look" => Roles(CAREGIVER), "asking a watch to look";
    POST "/watches/{id}/remove" => Roles(CAREGIVER), "ending a watch";

    GET "/alerts" => SignedIn, "seeing the alerts";
    GET "/alerts/{id}" => SignedIn, "seeing an alert";
    POST "/alerts/{id}/acknowledge" => RolesOrViewer(STAFF, ViewerRight::Acknowledge), "acknowledging an alert";
    POST "/alerts/{id}/resolve" => Roles(STAFF), "resolving an alert";
    GET "/alerts/channels" => Roles(ADMIN), "seeing the alert channels";
    POST "/alerts/channels" => Roles(ADMIN), "setting an alert channel";
    POST "/alerts/channels/{name}/remove" => Roles(ADMIN), "removing an alert channel";
    POST "/alerts/channels/{name}/test" => Roles(ADMIN), "testing an alert channel";
    GET "/alerts/contacts/me" => SignedIn, "seeing your alert contact";
    POST "/alerts/contacts/me" => SignedIn, "setting your alert contact";
    POST "/alerts/contacts/me/remove" => SignedIn, "removing your alert contact";
    POST "/alerts/contacts/{name}/move" => Roles(ADMIN), "ordering the contacts";
    GET "/audit" => Roles(STAFF), "reading the audit log";
    GET "/export" => Roles(ADMIN), "exporting the home's data";

    POST "/robot/state" => Robot, "reporting a robot's state";
    POST "/robot/lease" => Robot, "leasing a command";
    POST "/robot/commands/{id}/heartbeat" => Robot, "extending a lease";
    POST "/robot/commands/{id}/ack" => Robot, "acknowledging a command";
    POST "/robot/observations" => Robot, "filing an observation";
}

/// The rule of the route `path` (as routed, with `{placeholders}`) for
/// `method`; `None` for a route without one, which the gate refuses.
pub fn rule(method: &Method, path: &str) -> Option<&'static Rule> {
    RULES
        .iter()
        .find(|r| r.path == path && r.method == method.as_str())
}

/// Whether a person holding `roles` may call `method path` under `rights`,
/// for pages to show only the controls that will be accepted.
pub fn may(roles: &[Role], rights: ViewerRights, method: &Method, path: &str) -> bool {
    rule(method, path).is_some_and(|r| r.access.allows(roles, rights))
}

/// Why `user` may not do what `rule` guards, if they may not.
pub fn refusal(rule: &Rule, user: &User, rights: ViewerRights) -> Option<String> {
    if rule.access.allows(&user.roles, rights) {
        return None;
    }
    let why = match rule.access {
        Access::RolesOrViewer(_, right) if user.has(Role::Viewer) => {
            format!(", and {} does not let viewers", right.key())
        }
        _ => String::new(),
    };
    Some(format!(
        "{} needs the {} role, which {} does not have{why}",
        rule.doing,
        match rule.access {
            Access::Roles(r) | Access::RolesOrViewer(r, _) => role_names(r),
            _ => rule.access.describe(),
        },
        user.username
    ))
}

/// What a viewer's corrections may hold: answers to coverage questions, not
/// kept as room facts. A caregiver may correct anything.
pub fn corrections_refusal(
    user: &User,
    corrections: &[Correction],
    remember: bool,
) -> Option<String> {
    if user.has(Role::Caregiver) {
        return None;
    }
    if let Some(other) = corrections
        .iter()
        .find(|c| !matches!(c, Correction::Answer { .. }))
    {
        return Some(format!(
            "a viewer may only answer coverage questions (kind \"answer\"); a \"{}\" correction needs the caregiver role",
            other.kind()
        ));
    }
    remember.then(|| {
        "a viewer's answers hold for this analysis only: keeping them as room facts needs the caregiver role".into()
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn user(roles: &[Role]) -> User {
        User {
            id: 1,
            username: "dana".into(),
            roles: roles.to_vec(),
        }
    }

    #[test]
    fn every_route_has_one_rule() {
        let mut seen = std::collections::HashSet::new();
        for r in RULES {
            assert!(
                seen.insert((r.method, r.path)),
                "{} {} twice",
                r.method,
                r.path
            );
        }
    }

    #[test]
    fn a_viewer_looks_stops_and_does_what_the_administrator_grants() {
        let viewer = user(&[Role::Viewer]);
        let at = |m: Method, p: &str| rule(&m, p).expect("rule");
        let none = ViewerRights {
            acknowledge: false,
            answer: false,
        };
        let all = ViewerRights {
            acknowledge: true,
            answer: true,
        };
        for rights in [none, all] {
            for (m, p) in [
                (Method::GET, "/api/v1/analyses/{id}"),
                (Method::GET, "/api/v1/alerts"),
                (Method::POST, "/api/v1/robots/{id}/stop"),
            ] {
                assert_eq!(refusal(at(m, p), &viewer, rights), None, "{p}");
            }
            for p in [
                "/api/v1/plans/{id}/approve",
                "/api/v1/robots/{id}/resume",
                "/api/v1/alerts/{id}/resolve",
            ] {
                assert!(
                    refusal(at(Method::POST, p), &viewer, rights).is_some(),
                    "{p}"
                );
            }
            assert!(refusal(at(Method::PUT, "/api/v1/profiles/{id}"), &viewer, rights).is_some());
        }
        let ack = at(Method::POST, "/api/v1/alerts/{id}/acknowledge");
        assert_eq!(refusal(ack, &viewer, all), None);
        assert_eq!(
            refusal(ack, &viewer, none).as_deref(),
            Some(
                "acknowledging an alert needs the caregiver or admin role, which dana does not have, and viewers.acknowledge does not let viewers"
            )
        );
        assert_eq!(
            refusal(at(Method::POST, "/api/v1/plans/{id}/approve"), &viewer, all).as_deref(),
            Some("approving a plan needs the caregiver role, which dana does not have")
        );
    }

    #[test]
    fn a_viewer_answers_questions_and_corrects_nothing_else() {
        let viewer = user(&[Role::Viewer]);
        let answer: Correction =
            serde_json::from_str(r#"{"kind": "answer", "family": "stairs", "present": true}"#)
                .expect("answer");
        let dismiss: Correction =
            serde_json::from_str(r#"{"kind": "dismiss", "object": "knife-1", "reason": "rails"}"#)
                .expect("dismiss");
        assert_eq!(
            corrections_refusal(&viewer, std::slice::from_ref(&answer), false),
            None
        );
        assert!(
            corrections_refusal(&viewer, &[answer.clone(), dismiss.clone()], false)
                .expect("refused")
                .contains("\"dismiss\"")
        );
        assert!(corrections_refusal(&viewer, &[answer], true).is_some());
        assert_eq!(
            corrections_refusal(&user(&[Role::Caregiver]), &[dismiss], true),
            None
        );
    }
}
