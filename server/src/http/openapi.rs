//! The OpenAPI 3.1 document served at `/api/v1/openapi.json`. Its examples
//! are made by the real code at first request: the command examples are the
//! commands of the doorway fixture's approved plan, so they cannot drift
//! from the wire format a ROS 2 bridge maps.

use axum::Json;
use serde_json::{Value, json};
use std::sync::OnceLock;

const DOORWAY: &str = include_str!("../../../tests/fixtures/doorway-blocked-by-chair.json");

/// Commands of the doorway fixture's proposed plan (examples).
pub fn example_commands() -> Vec<mars_core::command::Command> {
    let Ok(scene) = mars_core::parse_json::<mars_core::SceneDescription>(DOORWAY) else {
        return Vec::new();
    };
    let report = mars_core::analyze(
        &scene,
        &mars_core::UserProfile::default(),
        &mars_core::RobotProfile::default(),
        mars_core::Ablation::default(),
    );
    let start = scene
        .robot
        .map_or(mars_core::geometry::FloorPoint::new(0.0, 0.0), |r| {
            r.position_m
        });
    report.proposed().map_or_else(Vec::new, |it| {
        mars_core::command::commands_from_plan(&it.plan, &report.scene, start, 1_765_000_000.0)
    })
}

struct Op {
    method: &'static str,
    path: &'static str,
    summary: &'static str,
    auth: &'static str,
    body: Option<Value>,
    ok: (u16, Value),
    errors: &'static [u16],
}

fn error_text(code: u16) -> &'static str {
    match code {
        400 => "malformed JSON or a bad path or query",
        401 => "not signed in, or a missing or wrong robot token",
        403 => "signed in without the needed role, or without the X-CSRF-Token header",
        404 => "no such id (another robot's command is not found either)",
        409 => {
            "conflicts with the current state: plan not a draft, stale lease, contradicting ack, cancelled command"
        }
        413 => "the body is larger than the endpoint accepts",
        415 => "wrong Content-Type",
        422 => "well-formed but invalid content; the message names the field",
        423 => "the robot is under an emergency stop",
        429 => "too many failed logins; see Retry-After",
        503 => "the perception models are not installed",
        _ => "error",
    }
}

fn operation(op: &Op) -> Value {
    let mut responses = serde_json::Map::new();
    responses.insert(
        op.ok.0.to_string(),
        json!({ "description": "success", "content": { "application/json": { "example": op.ok.1 } } }),
    );
    for code in op.errors {
        responses.insert(
            code.to_string(),
            json!({ "description": error_text(*code), "content": { "application/json": {
                "schema": { "$ref": "#/components/schemas/Error" } } } }),
        );
    }
    let security = match op.auth {
        "robot" => json!([{ "robotToken": [] }]),
        "session" => json!([{ "session": [], "csrf": [] }]),
        _ => json!([]),
    };
    let mut v = json!({ "summary": op.summary, "security": security, "responses": responses });
    if let Some(body) = &op.body {
        let content = if op.path == "/api/v1/photos" {
            json!({ "image/jpeg": { "schema": { "type": "string", "format": "binary" } },
                    "image/png": { "schema": { "type": "string", "format": "binary" } },
                    "image/webp": { "schema": { "type": "string", "format": "binary" } } })
        } else {
            json!({ "application/json": { "example": body } })
        };
        v["requestBody"] = json!({ "required": true, "content": content });
    }
    v
}

fn build() -> Value {
    let commands = example_commands();
    let first = commands.first().cloned();
    let lease = json!({ "id": 17, "plan_id": "plan-3", "attempt": 1,
        "lease_token": "9f2c4e0b6a1d3f5e7c9b0a2d4f6e8c1a", "lease_until_ms": 1765000030000_i64,
        "command": first });
    let session = json!({ "username": "ana", "roles": ["caregiver"], "csrf_token": "5d1e...a0" });
    let plan = json!({ "id": "plan-3", "analysis_id": 3, "status": "queued", "robot_id": 1,
        "decided_by": "user:ana", "comment": "go ahead", "guidance": ["Please wait while the robot clears the doorway."],
        "commands": [{ "seq": 0, "status": "queued", "attempts": 0 }] });
    let ops = [
        Op {
            method: "post",
            path: "/api/v1/auth/login",
            summary: "Sign in; sets the HttpOnly session cookie and returns the CSRF token",
            auth: "none",
            body: Some(json!({ "username": "ana", "password": "correct horse battery" })),
            ok: (200, session.clone()),
            errors: &[400, 401, 415, 422, 429],
        },
        Op {
            method: "post",
            path: "/api/v1/auth/logout",
            summary: "Sign out",
            auth: "session",
            body: None,
            ok: (200, json!({ "signed_out": true })),
            errors: &[401, 403],
        },
        Op {
            method: "get",
            path: "/api/v1/auth/me",
            summary: "Who is signed in, and the CSRF token",
            auth: "session",
            body: None,
            ok: (200, session),
            errors: &[401],
        },
        Op {
            method: "post",
            path: "/api/v1/users",
            summary: "Create an account (admin)",
            auth: "session",
            body: Some(
                json!({ "username": "ben", "password": "at least ten characters", "roles": ["caregiver"] }),
            ),
            ok: (
                201,
                json!({ "id": 2, "username": "ben", "roles": ["caregiver"] }),
            ),
            errors: &[400, 401, 403, 409, 415, 422],
        },
        Op {
            method: "get",
            path: "/api/v1/profiles",
            summary: "The latest version of every person and robot profile",
            auth: "session",
            body: None,
            ok: (
                200,
                json!([{ "version_id": 1, "profile_id": 1, "name": "default", "kind": "person", "version": 1, "body": { "name": "default" } }]),
            ),
            errors: &[401],
        },
        Op {
            method: "post",
            path: "/api/v1/profiles",
            summary: "Create a profile (version 1); person bodies take SPEC defaults for missing fields",
            auth: "session",
            body: Some(
                json!({ "name": "grandma", "kind": "person", "body": { "name": "grandma", "mobility": "walker", "thresholds": { "passage_width_m": 0.75 } } }),
            ),
            ok: (
                201,
                json!({ "version_id": 8, "profile_id": 8, "name": "grandma", "kind": "person", "version": 1 }),
            ),
            errors: &[400, 401, 403, 409, 415, 422],
        },
        Op {
            method: "get",
            path: "/api/v1/profiles/{id}",
            summary: "Every version of a profile",
            auth: "session",
            body: None,
            ok: (200, json!([])),
            errors: &[400, 401, 404],
        },
        Op {
            method: "put",
            path: "/api/v1/profiles/{id}",
            summary: "Save a new version; old versions and the analyses that used them stay",
            auth: "session",
            body: Some(
                json!({ "body": { "name": "grandma", "thresholds": { "passage_width_m": 0.8 } } }),
            ),
            ok: (200, json!({ "version": 2 })),
            errors: &[400, 401, 403, 404, 415, 422],
        },
        Op {
            method: "get",
            path: "/api/v1/profile-versions/{id}",
            summary: "One exact profile version",
            auth: "session",
            body: None,
            ok: (200, json!({ "version": 1 })),
            errors: &[400, 401, 404],
        },
        Op {
            method: "post",
            path: "/api/v1/photos",
            summary: "Upload a photo (JPEG, PNG or WebP, at most 32 MiB and 8192 px a side); stored once by SHA-256",
            auth: "session",
            body: Some(json!("<image bytes>")),
            ok: (
                201,
                json!({ "hash": "3f7a...c2", "content_type": "image/jpeg", "width_px": 640, "height_px": 480, "size_bytes": 81234 }),
            ),
            errors: &[401, 403, 413, 415, 422],
        },
        Op {
            method: "get",
            path: "/api/v1/photos/{hash}",
            summary: "A stored photo's bytes",
            auth: "session",
            body: None,
            ok: (200, json!("<image bytes>")),
            errors: &[401, 404],
        },
        Op {
            method: "get",
            path: "/api/v1/analyses",
            summary: "The newest analyses with their plan's state",
            auth: "session",
            body: None,
            ok: (
                200,
                json!([{ "id": 3, "created_ms": 1765000000000_i64, "photo_hash": "3f7a...c2", "plan": ["plan-3", "draft"] }]),
            ),
            errors: &[401],
        },
        Op {
            method: "post",
            path: "/api/v1/analyses",
            summary: "Analyse a stored photo or a scene: perception, risks, the plan/evaluate loop; stored with every iteration; High risks raise alerts",
            auth: "session",
            body: Some(json!({ "photo": "3f7a...c2", "profile_id": 1, "robot_profile_id": 6 })),
            ok: (
                201,
                json!({ "id": 3, "profile_version_id": 1, "robot_version_id": 6, "report": { "risks": {}, "iterations": [], "outcome": { "status": "accepted", "iteration": 2, "mean": 9.6 } }, "plan": plan.clone() }),
            ),
            errors: &[400, 401, 403, 404, 415, 422, 503],
        },
        Op {
            method: "get",
            path: "/api/v1/analyses/{id}",
            summary: "One analysis: scene, ranked risks with the rule and numbers that fired, every iteration, the plan",
            auth: "session",
            body: None,
            ok: (200, json!({ "id": 3 })),
            errors: &[400, 401, 404],
        },
        Op {
            method: "post",
            path: "/api/v1/analyses/{id}/rerun",
            summary: "Re-run with other profiles; the old analysis stays and its draft plan becomes superseded",
            auth: "session",
            body: Some(json!({ "profile_id": 2 })),
            ok: (201, json!({ "id": 4, "parent_id": 3 })),
            errors: &[400, 401, 403, 404, 415, 422],
        },
        Op {
            method: "get",
            path: "/api/v1/plans/{id}",
            summary: "A plan, its decision and its commands' states",
            auth: "session",
            body: None,
            ok: (200, plan.clone()),
            errors: &[401, 404],
        },
        Op {
            method: "post",
            path: "/api/v1/plans/{id}/approve",
            summary: "Approve a draft plan for a robot (caregiver); queues its commands in the same transaction",
            auth: "session",
            body: Some(json!({ "robot_id": 1, "comment": "go ahead" })),
            ok: (200, plan.clone()),
            errors: &[400, 401, 403, 404, 409, 415, 422],
        },
        Op {
            method: "post",
            path: "/api/v1/plans/{id}/reject",
            summary: "Reject a draft plan with a comment (caregiver); nothing reaches a robot",
            auth: "session",
            body: Some(json!({ "comment": "the chair is grandma's: do not move it" })),
            ok: (200, json!({ "id": "plan-3", "status": "rejected" })),
            errors: &[400, 401, 403, 404, 409, 415, 422],
        },
        Op {
            method: "post",
            path: "/api/v1/plans/{id}/cancel",
            summary: "Cancel a queued or running plan (caregiver)",
            auth: "session",
            body: None,
            ok: (200, json!({ "id": "plan-3", "status": "cancelled" })),
            errors: &[401, 403, 404, 409],
        },
        Op {
            method: "get",
            path: "/api/v1/robots",
            summary: "Robots and their queues",
            auth: "session",
            body: None,
            ok: (
                200,
                json!([{ "id": 1, "name": "kitchen-bot", "profile_id": 6, "stopped_ms": null, "queued": 2, "leased": 1, "done": 5, "failed": 0 }]),
            ),
            errors: &[401],
        },
        Op {
            method: "post",
            path: "/api/v1/robots",
            summary: "Register a robot (admin); the token is in this answer only and stored hashed",
            auth: "session",
            body: Some(json!({ "name": "kitchen-bot", "profile_id": 6 })),
            ok: (
                201,
                json!({ "id": 1, "name": "kitchen-bot", "token": "mars_..." }),
            ),
            errors: &[400, 401, 403, 409, 415, 422],
        },
        Op {
            method: "post",
            path: "/api/v1/robots/{id}/stop",
            summary: "Emergency stop (any signed-in user): cancels its commands, alerts, refuses leases until resumed",
            auth: "session",
            body: None,
            ok: (200, json!({ "stopped": 1 })),
            errors: &[400, 401, 403, 404],
        },
        Op {
            method: "post",
            path: "/api/v1/robots/{id}/resume",
            summary: "Lift an emergency stop (caregiver)",
            auth: "session",
            body: None,
            ok: (200, json!({ "resumed": 1 })),
            errors: &[400, 401, 403, 404],
        },
        Op {
            method: "get",
            path: "/api/v1/alerts",
            summary: "Alerts, newest first (?unread=true for unread only)",
            auth: "session",
            body: None,
            ok: (
                200,
                json!([{ "id": 4, "at_ms": 1765000000000_i64, "level": "high", "subject": "analysis:3", "message": "High risk ...", "read": false }]),
            ),
            errors: &[400, 401],
        },
        Op {
            method: "post",
            path: "/api/v1/alerts/{id}/read",
            summary: "Mark an alert read",
            auth: "session",
            body: None,
            ok: (200, json!({ "read": 4 })),
            errors: &[400, 401, 403, 404],
        },
        Op {
            method: "get",
            path: "/api/v1/audit",
            summary: "The audit log, newest first (?before=ID&limit=N): logins, approvals, rejections, leases, acks, stops",
            auth: "session",
            body: None,
            ok: (
                200,
                json!([{ "id": 9, "at_ms": 1765000000000_i64, "actor": "user:ana", "action": "approve", "subject": "plan:plan-3", "detail": "robot:1; 4 commands" }]),
            ),
            errors: &[400, 401],
        },
        Op {
            method: "post",
            path: "/api/v1/robot/lease",
            summary: "Long-poll (?wait_s=0..30) for this robot's next command; 204 when none came in time",
            auth: "robot",
            body: None,
            ok: (200, lease),
            errors: &[400, 401, 423],
        },
        Op {
            method: "post",
            path: "/api/v1/robot/commands/{id}/heartbeat",
            summary: "Extend a live lease",
            auth: "robot",
            body: Some(json!({ "lease_token": "9f2c4e0b6a1d3f5e7c9b0a2d4f6e8c1a" })),
            ok: (200, json!({ "lease_until_ms": 1765000060000_i64 })),
            errors: &[400, 401, 404, 409, 413, 415, 422],
        },
        Op {
            method: "post",
            path: "/api/v1/robot/commands/{id}/ack",
            summary: "Report success or failure (with a reason); repeating the same ack changes nothing",
            auth: "robot",
            body: Some(
                json!({ "lease_token": "9f2c4e0b6a1d3f5e7c9b0a2d4f6e8c1a", "outcome": "failed", "reason": "the chair is too heavy" }),
            ),
            ok: (200, json!({ "recorded": "now" })),
            errors: &[400, 401, 404, 409, 413, 415, 422],
        },
        Op {
            method: "get",
            path: "/api/v1/openapi.json",
            summary: "This document",
            auth: "none",
            body: None,
            ok: (200, json!({})),
            errors: &[],
        },
    ];
    let mut paths = serde_json::Map::new();
    for op in &ops {
        let entry = paths.entry(op.path).or_insert_with(|| json!({}));
        entry[op.method] = operation(op);
    }
    json!({
        "openapi": "3.1.0",
        "info": { "title": "MARS API", "version": "1",
            "description": "The caregiver API (session cookie + X-CSRF-Token on every POST/PUT) and the robot API (bearer token). Errors are {\"error\": \"...\"}. Robot commands use frame \"mars_floor\" (metres, x/y on the floor, yaw in radians): paths have the shape of nav_msgs/Path (header.frame_id, header.stamp_s, poses), zones the polygons Nav2's keepout and speed filters take, targets the class/score/box of a vision_msgs detection." },
        "paths": paths,
        "components": {
            "securitySchemes": {
                "robotToken": { "type": "http", "scheme": "bearer", "description": "the token shown once at registration" },
                "session": { "type": "apiKey", "in": "cookie", "name": super::auth::COOKIE },
                "csrf": { "type": "apiKey", "in": "header", "name": "X-CSRF-Token", "description": "required on POST, PUT and DELETE" }
            },
            "schemas": {
                "Error": { "type": "object", "required": ["error"], "properties": { "error": { "type": "string" } } },
                "Command": { "description": "One robot command; every example below is real output of the planner.", "examples": commands }
            }
        }
    })
}

/// The document, built once.
pub fn spec() -> &'static Value {
    static DOC: OnceLock<Value> = OnceLock::new();
    DOC.get_or_init(build)
}

/// `GET /api/v1/openapi.json`.
pub async fn document() -> Json<Value> {
    Json(spec().clone())
}
