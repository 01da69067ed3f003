//! The lab's model-backed parts, the direct-plan baseline and the model
//! judge, against an in-process OpenAI-compatible server answering from a
//! script (a double: `scripts/llm-server.sh` serves a real small model,
//! whose figures are in docs/perception.md). Each case checks what was made
//! of an answer: used, sent back with the reasons, or left to the built-in
//! agents.

use axum::extract::State;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use axum::routing::post;
use mars_core::fallback::Fallback;
use mars_core::semantic::CallOutcome;
use mars_core::{Ablation, RobotProfile, SceneDescription, UserProfile};
use mars_lab::eval::{Floor, Half, LabelledHazard, LabelledPhoto};
use mars_lab::judge::Answer;
use mars_lab::{direct, model_judge};
use mars_llm::client::ModelClient;
use mars_llm::{ApiKey, Endpoint};
use serde_json::{Value, json};
use std::collections::VecDeque;
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// The answers still to give, in order; `None` answers 500.
type Script = Arc<Mutex<VecDeque<Option<Value>>>>;

async fn chat(State(script): State<Script>) -> Response {
    let next = script.lock().expect("lock").pop_front();
    match next {
        Some(Some(v)) => axum::Json(json!({
            "id": "x", "object": "chat.completion", "model": "test-model",
            "choices": [{ "index": 0, "finish_reason": "stop",
                "message": { "role": "assistant", "content": v.to_string() } }],
        }))
        .into_response(),
        Some(None) => (StatusCode::INTERNAL_SERVER_ERROR, "boom").into_response(),
        None => (StatusCode::SERVICE_UNAVAILABLE, "script exhausted").into_response(),
    }
}

/// A client of a server that gives `answers`.
fn serving(answers: Vec<Option<Value>>) -> ModelClient {
    let script: Script = Arc::new(Mutex::new(answers.into()));
    let app = axum::Router::new()
        .route("/v1/chat/completions", post(chat))
        .with_state(script);
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let rt = tokio::runtime::Runtime::new().expect("runtime");
        rt.block_on(async move {
            let l = tokio::net::TcpListener::bind("127.0.0.1:0")
                .await
                .expect("bind");
            tx.send(l.local_addr().expect("addr")).expect("send");
            axum::serve(l, app).await.expect("serve");
        });
    });
    let addr = rx.recv().expect("address");
    let mut ep = Endpoint::new(
        &format!("http://{addr}/v1"),
        "test-model",
        Some(ApiKey::new("sk-test")),
    );
    ep.timeout = Duration::from_secs(5);
    ep.retries = 0;
    ep.max_repairs = 1;
    ModelClient::new(ep)
}

fn doorway() -> SceneDescription {
    let path = format!(
        "{}/../tests/fixtures/doorway-blocked-by-chair.json",
        env!("CARGO_MANIFEST_DIR")
    );
    mars_core::parse_json(&std::fs::read_to_string(path).expect("fixture")).expect("scene")
}

fn direct_answer(answers: &[usize]) -> Value {
    json!({
        "hazards": [{ "category": "obstruction", "subjects": ["door-1", "chair-1"], "severity": 0.9,
            "description": "The chair blocks the doorway", "box_px": null }],
        "actions": [{ "kind": "alert", "target": "chair-1", "answers": answers,
            "message": "Please move the chair out of the doorway" }],
    })
}

fn risk_ids(r: &mars_core::Report) -> Vec<String> {
    r.risks
        .iter()
        .flat_map(|x| &x.risks)
        .map(|r| r.id.to_string())
        .collect()
}

#[test]
fn the_direct_plan_is_one_call_whose_actions_answer_its_own_hazards_with_no_rules() {
    let client = serving(vec![Some(direct_answer(&[0]))]);
    let scene = doorway();
    let (profile, robot) = (UserProfile::default(), RobotProfile::default());
    let r = direct::answer(&scene, &profile, &robot, &client);
    assert_eq!(r.agents.risk.as_deref(), Some("direct"));
    assert_eq!(r.agents.planning.as_deref(), Some("direct"));
    assert!(r.fallbacks.is_empty(), "{:?}", r.fallbacks);
    assert_eq!(
        r.model_calls.len(),
        1,
        "one call, whatever the loop's turns"
    );
    assert_eq!(r.model_calls[0].outcome, CallOutcome::Accepted);
    // Only the model's hazard: the rules' second High (the user's route) is
    // not kept, as it would be under the risk agent's safety floor.
    assert_eq!(risk_ids(&r), vec!["obstruction:door-1"]);
    let rules = mars_core::analyze(&scene, &profile, &robot, Ablation::default());
    assert!(
        risk_ids(&rules).contains(&"navigation:route-user".to_owned()),
        "{:?}",
        risk_ids(&rules)
    );
    let plan = &r.proposed().expect("a proposed plan").plan;
    assert_eq!(plan.actions.len(), 1, "{:?}", plan.actions);
    let alert = &plan.actions[0];
    assert_eq!(
        serde_json::to_value(alert.kind).expect("kind"),
        json!("alert")
    );
    assert_eq!(
        alert.answers.iter().map(|a| a.as_str()).collect::<Vec<_>>(),
        vec!["obstruction:door-1"]
    );
    assert_eq!(
        alert.message.as_deref(),
        Some("Please move the chair out of the doorway")
    );
    assert_eq!(plan.total_distance_m, 0.0, "a direct plan moves nothing");
    assert!(plan.unaddressed.is_empty(), "{:?}", plan.unaddressed);
    assert!(
        r.iterations.iter().all(|i| i.evaluation.is_some()),
        "the built-in evaluator scores every turn"
    );
}

#[test]
fn a_direct_plan_naming_a_hazard_it_does_not_list_is_sent_back_and_the_repair_used() {
    let client = serving(vec![Some(direct_answer(&[3])), Some(direct_answer(&[0]))]);
    let r = direct::answer(
        &doorway(),
        &UserProfile::default(),
        &RobotProfile::default(),
        &client,
    );
    assert_eq!(r.model_calls.len(), 2);
    match &r.model_calls[0].outcome {
        CallOutcome::Repair(why) => assert!(
            why.contains(
                "actions[0].answers: 3 is not the index of a hazard of this answer (there are 1)"
            ),
            "{why}"
        ),
        other => panic!("the first answer was not sent back: {other:?}"),
    }
    assert_eq!(r.model_calls[1].outcome, CallOutcome::Accepted);
    assert!(r.fallbacks.is_empty(), "{:?}", r.fallbacks);
    // A move is motion: the schema offers only telling, asking and waiting,
    // and a move that comes anyway is refused by the plan review's checks.
    let moving = json!({ "hazards": [], "actions": [{ "kind": "move", "target": null, "answers": [], "message": "go" }] });
    let client = serving(vec![Some(moving.clone()), Some(moving)]);
    let r = direct::answer(
        &doorway(),
        &UserProfile::default(),
        &RobotProfile::default(),
        &client,
    );
    assert_eq!(r.model_calls.len(), 2, "{:?}", r.model_calls);
    left_to_the_builtin_agents(&r);
}

/// Every step of `r` was the built-in agents': the risk agent once, the
/// planner at every turn.
fn left_to_the_builtin_agents(r: &mars_core::Report) {
    let risk = r
        .fallbacks
        .iter()
        .filter(|f| matches!(f, Fallback::Risk { .. }))
        .count();
    let planner: Vec<&str> = r
        .fallbacks
        .iter()
        .filter_map(|f| match f {
            Fallback::Planner { why, .. } => Some(why.as_str()),
            _ => None,
        })
        .collect();
    assert_eq!(risk, 1, "{:?}", r.fallbacks);
    assert_eq!(planner.len(), r.iterations.len(), "{:?}", r.fallbacks);
    assert!(
        planner
            .iter()
            .all(|w| w.contains("there is no direct plan")),
        "{planner:?}"
    );
    assert_eq!(r.fallbacks.len(), 1 + planner.len(), "{:?}", r.fallbacks);
}

#[test]
fn a_direct_plan_whose_server_fails_is_the_builtin_agents_with_every_fallback_named() {
    let client = serving(vec![None, None, None]);
    let scene = doorway();
    let (profile, robot) = (UserProfile::default(), RobotProfile::default());
    let r = direct::answer(&scene, &profile, &robot, &client);
    left_to_the_builtin_agents(&r);
    let rules = mars_core::analyze(&scene, &profile, &robot, Ablation::default());
    assert_eq!(risk_ids(&r), risk_ids(&rules));
}

fn labels() -> LabelledPhoto {
    LabelledPhoto {
        file: "kitchen.jpg".into(),
        person: "adult".into(),
        what: "a pan on a lit hob".into(),
        hazards: vec![LabelledHazard {
            family: Some(mars_core::hazard::HazardFamily::Fire),
            high: true,
        }],
        floor: Some(Floor::OffFloor),
        half: Half::Reporting,
        posture: None,
        source: None,
        licence: None,
    }
}

#[test]
fn the_model_judge_ranks_answers_listwise_after_a_repair_and_says_why_it_failed() {
    let listing = |order: &[usize], handled: &[bool]| {
        json!({ "safety": order, "efficiency": order, "transparency": order, "ethics": order,
            "high_handled": handled })
    };
    let answers = [Answer::default(), Answer::default()];
    let client = serving(vec![
        Some(listing(&[1, 1], &[true, false])),
        Some(listing(&[1, 0], &[false, true])),
    ]);
    let v = model_judge::ask(&client, &labels(), &answers).expect("a verdict");
    assert_eq!(v.ranks[0], vec![2.0, 1.0]);
    assert_eq!(v.high_handled, vec![false, true]);
    let calls = client.calls();
    assert_eq!(calls.len(), 2);
    match &calls[0].outcome {
        CallOutcome::Repair(why) => assert!(
            why.contains("safety must list each answer index 0..1 exactly once"),
            "{why}"
        ),
        other => panic!("the broken listing was not sent back: {other:?}"),
    }
    // What the model is shown names the labels and each answer's digest.
    let sent = calls[0].request.to_string();
    assert!(sent.contains(r#"\"labelled_high\":[\"fire\"]"#), "{sent}");
    assert!(sent.contains(r#"\"index\":1"#), "{sent}");
    let client = serving(vec![Some(json!({ "safety": [0] })), None]);
    let e = model_judge::ask(&client, &labels(), &answers).expect_err("no verdict");
    assert!(!e.reason.is_empty());
}
