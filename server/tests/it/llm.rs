//! The language-model agents against an in-process OpenAI-compatible server
//! (a test double: the cloud models cannot be reached from here; see
//! `scripts/llm-check.sh` for the same client against a real llama.cpp
//! server). The server answers from a script: well-formed, malformed,
//! truncated, hallucinating, slow, failing; each case checks what the agent
//! made of it and what the report says.

use axum::extract::State;
use axum::http::{HeaderMap, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::routing::post;
use mars_core::semantic::{CallOutcome, Retry};
use mars_core::{Ablation, RobotProfile, SceneDescription, UserProfile};
use mars_llm::client::ModelClient;
use mars_llm::{AgentBackends, ApiKey, Backend, Endpoint};
use mars_server::service::agents::run as analyze;
use mars_wire::Actor;
use serde_json::{Value, json};
use std::collections::VecDeque;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use crate::common;

/// What the fake server does with the next request.
#[derive(Clone)]
enum Answer {
    Json(Value),
    Text(&'static str),
    Truncated(&'static str),
    Slow(Duration, Value),
    Status(u16),
    RefuseSchema,
    /// A text-only server: 500 on image parts (as llama.cpp's chat templates), else this answer.
    RefuseImages(Value),
}

#[derive(Clone, Default)]
struct Fake {
    script: Arc<Mutex<VecDeque<Answer>>>,
    seen: Arc<Mutex<Vec<(HeaderMap, Value)>>>,
}

fn completion(content: &str, finish: &str) -> Response {
    axum::Json(json!({
        "id": "x", "object": "chat.completion", "model": "test-model",
        "choices": [{ "index": 0, "finish_reason": finish,
            "message": { "role": "assistant", "content": content } }],
        "usage": { "prompt_tokens": 120, "completion_tokens": 30, "total_tokens": 150 }
    }))
    .into_response()
}

async fn chat(
    State(f): State<Fake>,
    headers: HeaderMap,
    axum::Json(body): axum::Json<Value>,
) -> Response {
    let has_format = body.get("response_format").is_some();
    let has_parts = body["messages"]
        .as_array()
        .is_some_and(|m| m.iter().any(|m| m["content"].is_array()));
    f.seen.lock().expect("lock").push((headers, body));
    let next = f.script.lock().expect("lock").pop_front();
    match next {
        None => (StatusCode::SERVICE_UNAVAILABLE, "script exhausted").into_response(),
        Some(Answer::Json(v)) => completion(&v.to_string(), "stop"),
        Some(Answer::Text(t)) => completion(t, "stop"),
        Some(Answer::Truncated(t)) => completion(t, "length"),
        Some(Answer::Slow(d, v)) => {
            tokio::time::sleep(d).await;
            completion(&v.to_string(), "stop")
        }
        Some(Answer::Status(s)) => {
            (StatusCode::from_u16(s).expect("status"), "boom").into_response()
        }
        Some(Answer::RefuseSchema) if has_format => (
            StatusCode::BAD_REQUEST,
            axum::Json(
                json!({ "error": { "message": "response_format json_schema is not supported" } }),
            ),
        )
            .into_response(),
        Some(Answer::RefuseSchema) => completion("{}", "stop"),
        Some(Answer::RefuseImages(v)) if has_parts => {
            f.script
                .lock()
                .expect("lock")
                .push_front(Answer::RefuseImages(v));
            (
                StatusCode::INTERNAL_SERVER_ERROR,
                "can only concatenate str (not \"list\") to str",
            )
                .into_response()
        }
        Some(Answer::RefuseImages(v)) => completion(&v.to_string(), "stop"),
    }
}

/// Starts the fake server; returns it and its base URL.
fn fake(script: Vec<Answer>) -> (Fake, String) {
    let f = Fake::default();
    f.script.lock().expect("lock").extend(script);
    let app = axum::Router::new()
        .route("/v1/chat/completions", post(chat))
        .with_state(f.clone());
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
    (f, format!("http://{addr}/v1"))
}

fn client(url: &str) -> ModelClient {
    let mut ep = Endpoint::new(url, "test-model", Some(ApiKey::new("sk-test-secret")));
    ep.timeout = Duration::from_millis(800);
    ModelClient::new(ep)
}

fn fixture(name: &str) -> SceneDescription {
    let path = format!(
        "{}/../tests/fixtures/{name}.json",
        env!("CARGO_MANIFEST_DIR")
    );
    mars_core::parse_json(&std::fs::read_to_string(path).expect("fixture")).expect("scene")
}

fn risk_only(b: Backend) -> AgentBackends {
    AgentBackends {
        risk: b,
        ..AgentBackends::default()
    }
}

fn run(scene: &SceneDescription, backends: AgentBackends, c: &ModelClient) -> mars_core::Report {
    analyze(
        scene,
        &UserProfile::default(),
        &RobotProfile::default(),
        Ablation::default(),
        backends,
        Some(c),
        None,
    )
}

fn builtin(scene: &SceneDescription) -> mars_core::Report {
    mars_core::analyze(
        scene,
        &UserProfile::default(),
        &RobotProfile::default(),
        Ablation::default(),
    )
}

fn risk_ids(r: &mars_core::Report) -> Vec<String> {
    r.risks.as_ref().map_or_else(Vec::new, |x| {
        x.risks.iter().map(|r| r.id.to_string()).collect()
    })
}

fn wet_floor() -> Value {
    json!({ "hazards": [{ "category": "user_safety", "subjects": ["chair-1"], "severity": 0.6,
        "description": "The chair's legs trail a cable across the doorway", "box_px": null }] })
}

/// The text the agent sent in the last user message of request `i`.
fn last_user_text(f: &Fake, i: usize) -> String {
    let seen = f.seen.lock().expect("lock");
    let msgs = seen[i].1["messages"].as_array().expect("messages");
    let m = msgs
        .iter()
        .rev()
        .find(|m| m["role"] == "user")
        .expect("user");
    match &m["content"] {
        Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

#[test]
fn a_well_formed_answer_is_merged_with_its_source_and_recorded() {
    let (f, url) = fake(vec![Answer::Json(wet_floor())]);
    let c = client(&url);
    let scene = fixture("doorway-blocked-by-chair");
    let r = run(&scene, risk_only(Backend::Hybrid), &c);
    assert_eq!(r.agents.risk.as_deref(), Some("hybrid"));
    assert!(r.fallbacks.is_empty(), "{:?}", r.fallbacks);
    let ids = risk_ids(&r);
    for id in risk_ids(&builtin(&scene)) {
        assert!(ids.contains(&id), "hybrid lost rule risk {id}");
    }
    let judged = r
        .risks
        .as_ref()
        .expect("risks")
        .risks
        .iter()
        .find(|x| x.id.as_str() == "safety:chair-1")
        .expect("the model's hazard is a risk");
    assert_eq!(
        judged.findings[0].source.as_deref(),
        Some("mllm:test-model")
    );
    assert_eq!(
        judged.findings[0].rule,
        mars_core::risk::RuleId::ModelJudgement
    );
    assert_eq!(r.model_calls.len(), 1);
    let call = &r.model_calls[0];
    assert_eq!(call.outcome, CallOutcome::Accepted);
    assert_eq!(
        (call.prompt_tokens, call.completion_tokens),
        (Some(120), Some(30))
    );
    assert!(call.latency_ms > 0.0);
    // Structured output was asked for, with the scene's ids as the only subjects.
    let seen = f.seen.lock().expect("lock");
    let (headers, body) = &seen[0];
    assert_eq!(body["response_format"]["type"], "json_schema");
    let subjects = &body["response_format"]["json_schema"]["schema"]["properties"]["hazards"]["items"]
        ["properties"]["subjects"]["items"]["enum"];
    assert_eq!(subjects, &json!(["chair-1", "door-1"]));
    // The key goes in the header and nowhere else.
    assert_eq!(headers["authorization"], "Bearer sk-test-secret");
    assert!(
        !serde_json::to_string(&r)
            .expect("json")
            .contains("sk-test-secret")
    );
}

#[test]
fn a_malformed_answer_is_sent_back_and_the_repair_is_used() {
    let (f, url) = fake(vec![
        Answer::Text("Sure! hazards: chair, {oops"),
        Answer::Json(wet_floor()),
    ]);
    let c = client(&url);
    let r = run(
        &fixture("doorway-blocked-by-chair"),
        risk_only(Backend::Mllm),
        &c,
    );
    assert!(r.fallbacks.is_empty(), "{:?}", r.fallbacks);
    assert_eq!(r.model_calls.len(), 2);
    assert!(
        matches!(r.model_calls[0].outcome, CallOutcome::Repair(_)),
        "{}",
        r.model_calls[0].outcome
    );
    assert_eq!(r.model_calls[1].outcome, CallOutcome::Accepted);
    let repair = last_user_text(&f, 1);
    assert!(repair.contains("Your answer was rejected"), "{repair}");
    assert!(repair.contains("JSON"), "{repair}");
    assert!(risk_ids(&r).contains(&"safety:chair-1".to_string()));
}

#[test]
fn a_truncated_answer_is_asked_again_shorter() {
    let (f, url) = fake(vec![
        Answer::Truncated("{\"hazards\": [{\"category\": \"user_saf"),
        Answer::Json(wet_floor()),
    ]);
    let c = client(&url);
    let r = run(
        &fixture("doorway-blocked-by-chair"),
        risk_only(Backend::Hybrid),
        &c,
    );
    assert!(r.fallbacks.is_empty());
    assert!(last_user_text(&f, 1).contains("cut off"));
}

#[test]
fn a_hallucinating_model_is_corrected_then_replaced_by_the_rules() {
    let bad = json!({ "hazards": [{ "category": "user_safety", "subjects": ["unicorn-7"],
        "severity": 1.7, "description": "A unicorn blocks the door", "box_px": [10, 10, 9000, 20] }] });
    let (f, url) = fake(vec![
        Answer::Json(bad.clone()),
        Answer::Json(bad.clone()),
        Answer::Json(bad),
    ]);
    let c = client(&url);
    let scene = fixture("doorway-blocked-by-chair");
    let r = run(&scene, risk_only(Backend::Mllm), &c);
    // Two repairs (the default budget), then the built-in agent.
    assert_eq!(r.model_calls.len(), 3);
    assert_eq!(r.fallbacks.len(), 1, "{:?}", r.fallbacks);
    assert!(
        r.fallbacks[0]
            .to_string()
            .contains("no acceptable answer after 2 repair(s)")
            && r.fallbacks[0]
                .to_string()
                .contains("the built-in risk agent was used"),
        "{}",
        r.fallbacks[0]
    );
    assert_eq!(risk_ids(&r), risk_ids(&builtin(&scene)));
    let repair = last_user_text(&f, 1);
    for reason in [
        "\"unicorn-7\" is not an object or passage of the scene",
        "severity 1.7 is outside [0, 1]",
        "is not a box inside the 640x480 image",
    ] {
        assert!(repair.contains(reason), "{reason} missing from {repair}");
    }
}

#[test]
fn a_slow_model_times_out_and_the_rules_take_over() {
    let (_f, url) = fake(vec![Answer::Slow(Duration::from_secs(3), wet_floor())]);
    let c = client(&url);
    let scene = fixture("doorway-blocked-by-chair");
    let r = run(&scene, risk_only(Backend::Hybrid), &c);
    assert_eq!(r.fallbacks.len(), 1);
    assert!(
        r.fallbacks[0].to_string().contains("no answer within"),
        "{}",
        r.fallbacks[0]
    );
    assert_eq!(risk_ids(&r), risk_ids(&builtin(&scene)));
    assert!(matches!(
        r.model_calls[0].outcome,
        CallOutcome::Failed { .. }
    ));
}

#[test]
fn an_absent_server_is_a_fallback_not_a_failure() {
    let c = client("http://127.0.0.1:9/v1");
    let scene = fixture("doorway-blocked-by-chair");
    let r = run(&scene, risk_only(Backend::Mllm), &c);
    assert_eq!(r.fallbacks.len(), 1);
    assert!(
        r.fallbacks[0].to_string().contains("cannot reach"),
        "{}",
        r.fallbacks[0]
    );
    // One retry (the default budget), then the fallback.
    assert_eq!(r.model_calls.len(), 2);
    assert_eq!(risk_ids(&r), risk_ids(&builtin(&scene)));
}

#[test]
fn a_server_error_is_retried() {
    let (_f, url) = fake(vec![Answer::Status(500), Answer::Json(wet_floor())]);
    let c = client(&url);
    let r = run(
        &fixture("doorway-blocked-by-chair"),
        risk_only(Backend::Hybrid),
        &c,
    );
    assert!(r.fallbacks.is_empty(), "{:?}", r.fallbacks);
    assert!(matches!(
        r.model_calls[0].outcome,
        CallOutcome::Failed {
            next: Some(Retry::Again),
            ..
        }
    ));
}

#[test]
fn a_server_without_structured_output_gets_the_schema_in_the_prompt() {
    // First json_schema (OpenAI), then json_object with a schema (llama.cpp),
    // then only the schema in the prompt.
    let (f, url) = fake(vec![
        Answer::RefuseSchema,
        Answer::RefuseSchema,
        Answer::Json(wet_floor()),
    ]);
    let c = client(&url);
    let r = run(
        &fixture("doorway-blocked-by-chair"),
        risk_only(Backend::Hybrid),
        &c,
    );
    assert!(r.fallbacks.is_empty(), "{:?}", r.fallbacks);
    let seen = f.seen.lock().expect("lock");
    assert_eq!(seen[0].1["response_format"]["type"], "json_schema");
    assert_eq!(seen[1].1["response_format"]["type"], "json_object");
    // The grammar form carries bounds so a small model cannot ramble.
    assert_eq!(
        seen[1].1["response_format"]["schema"]["properties"]["hazards"]["maxItems"],
        4
    );
    assert!(seen[2].1.get("response_format").is_none());
    let system = seen[2].1["messages"][0]["content"]
        .as_str()
        .expect("system");
    assert!(system.contains("JSON schema") && system.contains("\"hazards\""));
    assert_eq!(r.model_calls.len(), 3);
}

#[test]
fn the_model_cannot_remove_a_rule_based_high_risk() {
    let scene = fixture("person-lying-on-floor");
    let highs: Vec<String> = builtin(&scene)
        .risks
        .expect("risks")
        .risks
        .iter()
        .filter(|r| r.level == mars_core::risk::Level::High)
        .map(|r| r.id.to_string())
        .collect();
    assert!(!highs.is_empty());
    for mode in [Backend::Hybrid, Backend::Mllm] {
        let (_f, url) = fake(vec![Answer::Json(json!({ "hazards": [] }))]);
        let c = client(&url);
        let r = run(&scene, risk_only(mode), &c);
        assert!(r.fallbacks.is_empty());
        let report = r.risks.expect("risks");
        for id in &highs {
            let kept = report
                .risks
                .iter()
                .find(|x| x.id.as_str() == id)
                .expect("kept");
            assert_eq!(kept.level, mars_core::risk::Level::High, "{mode}: {id}");
        }
        if mode == Backend::Mllm {
            assert!(
                report.notes.iter().any(|n| n.contains("safety floor")),
                "{:?}",
                report.notes
            );
        }
    }
}

fn scores(v: [f64; 4]) -> Value {
    json!({ "assistance_ux": v[0], "task_efficiency": v[1], "transparency": v[2], "ethics": v[3],
        "reasons": ["clear steps"], "suggestions": [] })
}

#[test]
fn evaluation_scores_outside_0_to_10_are_rejected_and_hybrid_takes_the_lower() {
    let scene = fixture("doorway-blocked-by-chair");
    let eval_only = |b| AgentBackends {
        evaluation: b,
        ..AgentBackends::default()
    };
    // Out of range three times: the built-in evaluator scores every plan.
    let bad = scores([11.0, 9.0, -1.0, 9.0]);
    let (f, url) = fake(vec![
        Answer::Json(bad.clone()),
        Answer::Json(bad.clone()),
        Answer::Json(bad),
    ]);
    let r = run(&scene, eval_only(Backend::Mllm), &client(&url));
    assert!(
        r.fallbacks[0]
            .to_string()
            .contains("the built-in evaluator scored plan 1"),
        "{:?}",
        r.fallbacks
    );
    let repair = last_user_text(&f, 1);
    assert!(
        repair.contains("assistance_ux 11 is outside [0, 10]")
            && repair.contains("transparency -1"),
        "{repair}"
    );

    // In range: the model's scores are used, and hybrid keeps the lower per dimension.
    let builtin_scores = builtin(&scene).iterations[0]
        .evaluation
        .as_ref()
        .expect("eval")
        .scores;
    let (_f, url) = fake(vec![Answer::Json(scores([10.0, 10.0, 10.0, 0.5])); 4]);
    let r = run(&scene, eval_only(Backend::Hybrid), &client(&url));
    assert!(r.fallbacks.is_empty(), "{:?}", r.fallbacks);
    let e = r.iterations[0].evaluation.as_ref().expect("eval");
    assert!(e.evaluator.starts_with("hybrid("), "{}", e.evaluator);
    assert_eq!(e.scores[3], 0.5);
    assert_eq!(e.scores[0], builtin_scores[0].min(10.0));
    assert!(
        !e.accepted,
        "the model's low ethics score blocks acceptance"
    );
    assert!(
        e.deductions
            .iter()
            .any(|d| d.reason.contains("mllm:test-model: clear steps"))
    );
}

#[test]
fn planner_proposals_outside_the_library_or_infeasible_are_rejected() {
    let scene = fixture("doorway-blocked-by-chair");
    let plan_only = AgentBackends {
        planning: Backend::Mllm,
        ..AgentBackends::default()
    };
    let bad = json!({ "revisions": [{ "kind": "dance", "risk": null, "action": null }],
        "add_actions": [
            { "kind": "teleport", "target": null, "answers": [], "message": null },
            { "kind": "lift", "target": "chair-1", "answers": ["obstruction:door-1"], "message": null },
            { "kind": "alert", "target": null, "answers": ["no-such-risk"], "message": "hi" }
        ] });
    let good = json!({ "revisions": [{ "kind": "announce_intent", "risk": null, "action": null }],
        "add_actions": [{ "kind": "alert", "target": null, "answers": ["obstruction:door-1"],
            "message": "Please keep the doorway clear of the chair" }] });
    let mut script = vec![Answer::Json(bad), Answer::Json(good)];
    // Later iterations and the evaluation's revisions get the same good review.
    script.extend(std::iter::repeat_n(
        Answer::Json(json!({ "revisions": [], "add_actions": [] })),
        8,
    ));
    let (f, url) = fake(script);
    let r = run(&scene, plan_only, &client(&url));
    assert!(r.fallbacks.is_empty(), "{:?}", r.fallbacks);
    let repair = last_user_text(&f, 1);
    for reason in [
        "\"dance\" is not a revision of the library",
        "\"teleport\" is not an action of the library",
        "infeasible: the chair (chair-1) weighs 6.0 kg, more than the robot can lift (2.0 kg)",
        "\"no-such-risk\" is not a risk of the report",
    ] {
        assert!(repair.contains(reason), "{reason} missing from {repair}");
    }
    let plan = &r.iterations[0].plan;
    let added = plan
        .actions
        .iter()
        .find(|a| a.id.0.starts_with("model/"))
        .expect("the alert was added");
    assert_eq!(
        added.message.as_deref(),
        Some("Please keep the doorway clear of the chair")
    );
    assert_eq!(added.answers[0].as_str(), "obstruction:door-1");
    assert!(
        plan.planner.starts_with("mllm:test-model"),
        "{}",
        plan.planner
    );
    // The plan still passes the feasibility checks of the core.
    for a in &plan.actions {
        assert!(
            mars_core::planning::planner::feasible(&scene, &RobotProfile::default(), a).is_ok(),
            "{:?}",
            a.id
        );
    }
}

#[test]
fn perception_boxes_outside_the_photo_are_rejected_and_the_photo_is_sent_redacted_in_the_record() {
    let photo = image::RgbImage::from_pixel(320, 240, image::Rgb([90, 90, 90]));
    let part = mars_llm::image::prepare(&photo, "abc123", &[[10.0, 10.0, 100.0, 200.0]], true)
        .expect("prepared");
    let bad =
        json!({ "objects": [{ "label": "chair", "confidence": 0.9, "box_px": [0, 0, 400, 100] }] });
    let good = json!({ "objects": [{ "label": "Chair", "confidence": 0.9, "box_px": [10, 20, 110, 220] }] });
    let (f, url) = fake(vec![Answer::Json(bad), Answer::Json(good)]);
    let c = client(&url);
    let dets = mars_llm::agents::perceive(&c, &part, 320, 240).expect("detections");
    assert_eq!(dets.len(), 1);
    assert_eq!(dets[0].label, "chair");
    assert!(last_user_text(&f, 1).contains("is not a box inside the 320x240 image"));
    let seen = f.seen.lock().expect("lock");
    let sent = seen[0].1["messages"][1]["content"][1]["image_url"]["url"]
        .as_str()
        .expect("url");
    assert!(sent.starts_with("data:image/jpeg;base64,"));
    let calls = c.calls();
    let recorded = calls[0].request.to_string();
    assert!(
        recorded.contains("<image sha256=abc123 320x240, people pixelated>"),
        "{recorded}"
    );
    assert!(!recorded.contains("base64,"));
    assert_eq!(
        calls[0].photo.as_ref().map(|p| p.people_blurred),
        Some(true)
    );
}

#[tokio::test(flavor = "multi_thread")]
async fn the_server_keeps_every_model_call_with_the_analysis_and_says_where_data_goes() {
    use axum::body::Body;
    use http_body_util::BodyExt;
    use mars_llm::LlmSettings;
    use mars_server::analyzer::Analyzer;
    use mars_server::http::router;
    use mars_server::state::{AppState, Settings};
    use tower::ServiceExt;
    let (_f, url) = fake(vec![Answer::Json(wet_floor())]);
    let file = std::env::temp_dir().join(format!("mars-llm-{}.db", std::process::id()));
    let _ = std::fs::remove_file(&file);
    let store = mars_storage::Store::connect(&format!("sqlite://{}", file.display()))
        .await
        .expect("store");
    store
        .users()
        .create_user(
            "carol",
            "correct horse battery",
            &[mars_storage::users::Role::Caregiver],
            &Actor::from("t"),
        )
        .await
        .expect("user");
    let state = |store, url: &str| {
        let llm = LlmSettings {
            endpoint: Endpoint::new(url, "test-model", None),
            backends: risk_only(Backend::Hybrid),
        };
        AppState::with_analyzer(
            store,
            Settings::default(),
            std::sync::Arc::new(Analyzer::without_models(Some(llm))),
        )
    };
    let app = router(state(store.clone(), &url));
    let call = |req: axum::http::Request<Body>| {
        let app = app.clone();
        async move {
            let res = app.oneshot(req).await.expect("response");
            let headers = res.headers().clone();
            let bytes = res.into_body().collect().await.expect("body").to_bytes();
            (
                headers,
                serde_json::from_slice::<Value>(&bytes).unwrap_or(Value::Null),
            )
        }
    };
    let (cookie, csrf) = crate::common::sign_in(&app, "carol", "correct horse battery").await;
    let scene: Value = serde_json::from_str(
        &std::fs::read_to_string(format!(
            "{}/../tests/fixtures/doorway-blocked-by-chair.json",
            env!("CARGO_MANIFEST_DIR")
        ))
        .expect("fixture"),
    )
    .expect("json");
    let (_, a) = call(
        axum::http::Request::post("/api/v1/analyses")
            .header("content-type", "application/json")
            .header("cookie", &cookie)
            .header("x-csrf-token", &csrf)
            .body(Body::from(json!({ "scene": scene }).to_string()))
            .expect("req"),
    )
    .await;
    let calls = a["report"]["model_calls"]
        .as_array()
        .expect("calls stored with the analysis");
    assert_eq!(calls.len(), 1, "{a}");
    assert_eq!(calls[0]["endpoint"], url.as_str());
    assert_eq!(calls[0]["outcome"], "accepted");
    let stored = store
        .plans()
        .analysis(a["id"].as_i64().expect("id"))
        .await
        .expect("stored");
    assert_eq!(stored.report.model_calls.len(), 1);
    let (_, status) = call(
        axum::http::Request::get("/api/v1/status")
            .header("cookie", &cookie)
            .body(Body::empty())
            .expect("req"),
    )
    .await;
    assert_eq!(status["privacy"], "nothing leaves this machine");
    assert_eq!(status["llm"]["local"], true);
    assert_eq!(status["llm"]["endpoint"], url.as_str());
    // Without a session: whether data leaves, but no endpoint or paths.
    let (_, anonymous) = call(
        axum::http::Request::get("/api/v1/status")
            .body(Body::empty())
            .expect("req"),
    )
    .await;
    assert_eq!(anonymous["privacy"], "nothing leaves this machine");
    assert!(anonymous["llm"].is_null(), "{anonymous}");
    assert_eq!(anonymous["models"], "", "{anonymous}");
    // A remote endpoint is named to a signed-in user, with what happens to
    // people in photos; to anyone else only that photos leave.
    let remote = router(state(store, "https://models.example.org/v1"));
    let status_of = |cookie: Option<String>| {
        let remote = remote.clone();
        async move {
            let mut req = axum::http::Request::get("/api/v1/status");
            if let Some(c) = cookie {
                req = req.header("cookie", c);
            }
            let res = remote
                .oneshot(req.body(Body::empty()).expect("req"))
                .await
                .expect("response");
            let bytes = res.into_body().collect().await.expect("body").to_bytes();
            serde_json::from_slice::<Value>(&bytes).expect("json")
        }
    };
    let status = status_of(Some(cookie.clone())).await;
    assert_eq!(
        status["privacy"],
        "scene data and photos are sent to https://models.example.org/v1 (people pixelated first)"
    );
    let anonymous = status_of(None).await;
    assert_eq!(
        anonymous["privacy"],
        "scene data and photos are sent to a model service outside this machine (people pixelated first)"
    );
    assert!(
        !anonymous.to_string().contains("models.example.org"),
        "{anonymous}"
    );
}

#[test]
fn mars_analyze_merges_the_models_objects_with_the_detectors_and_blurs_people_when_asked() {
    let photo = std::path::Path::new("/usr/share/darknet/data/person.jpg");
    let Some(models) = crate::serve::models_and(photo, false) else {
        return;
    };
    // Hybrid merges the detector's objects with the model's; model-only
    // perception still runs the detector to find the people to pixelate.
    for agent in ["hybrid", "mllm"] {
        let cat =
            json!({ "objects": [{ "label": "Cat", "confidence": 0.9, "box_px": [5, 5, 60, 60] }] });
        let (f, url) = fake(vec![Answer::Json(cat)]);
        let (r, out) = analyze_blurred(photo, &models, &["--perception-agent", agent], &url);
        let labels: Vec<&str> = r["scene"]["objects"]
            .as_array()
            .expect("objects")
            .iter()
            .filter_map(|o| o["label"].as_str())
            .collect();
        assert!(labels.contains(&"cat"), "{agent}: {labels:?}");
        if agent == "hybrid" {
            assert!(labels.contains(&"person"), "{labels:?}");
        }
        let call = &r["model_calls"][0];
        assert_eq!(call["agent"], "perception");
        assert_eq!(call["photo"]["people_blurred"], true, "{agent}");
        assert!(call["request"].to_string().contains("people pixelated"));
        let seen = f.seen.lock().expect("lock");
        assert_eq!(seen[0].0["authorization"], "Bearer sk-from-env");
        assert!(!String::from_utf8_lossy(&out.stdout).contains("sk-from-env"));
        assert!(!String::from_utf8_lossy(&out.stderr).contains("sk-from-env"));
    }
}

#[test]
fn a_text_only_server_is_asked_again_without_the_photo() {
    let (f, url) = fake(vec![Answer::RefuseImages(wet_floor())]);
    let c = client(&url);
    let photo = image::RgbImage::from_pixel(640, 480, image::Rgb([90, 90, 90]));
    let part = mars_llm::image::prepare(&photo, "h", &[], false).expect("prepared");
    let r = analyze(
        &fixture("doorway-blocked-by-chair"),
        &UserProfile::default(),
        &RobotProfile::default(),
        Ablation::default(),
        risk_only(Backend::Hybrid),
        Some(&c),
        Some(part),
    );
    assert!(r.fallbacks.is_empty(), "{:?}", r.fallbacks);
    assert_eq!(r.model_calls.len(), 2);
    assert!(matches!(
        r.model_calls[0].outcome,
        CallOutcome::Failed {
            next: Some(Retry::WithoutPhoto),
            ..
        }
    ));
    assert!(r.model_calls[0].photo.is_some());
    assert!(
        r.model_calls[1].photo.is_none(),
        "the record says the model never saw the photo"
    );
    assert_eq!(r.model_calls[1].outcome, CallOutcome::Accepted);
    assert!(f.seen.lock().expect("lock")[1].1["messages"][1]["content"].is_string());
}

#[tokio::test(flavor = "multi_thread")]
async fn the_server_records_the_perception_calls_with_the_analysis_too() {
    use axum::body::Body;
    use http_body_util::BodyExt;
    use mars_llm::LlmSettings;
    use mars_server::analyzer::{Analyzer, PerceptionSettings};
    use mars_server::http::router;
    use mars_server::state::{AppState, Settings};
    use tower::ServiceExt;
    let models = common::models_dir();
    let photo = std::path::Path::new("/usr/share/darknet/data/person.jpg");
    let perception = match mars_perception::Perception::load(&models) {
        Ok(p) if photo.is_file() => p,
        _ => {
            crate::skip::skip_unless_required(
                "MARS_REQUIRE_MODELS",
                &format!(
                    "no models in {} or no {}",
                    models.display(),
                    photo.display()
                ),
            );
            return;
        }
    };
    let cat =
        json!({ "objects": [{ "label": "cat", "confidence": 0.9, "box_px": [5, 5, 60, 60] }] });
    let dog = json!({ "hazards": [{ "category": "user_safety", "subjects": ["dog-1"], "severity": 0.4,
        "description": "A dog at the person's feet can trip them", "box_px": null }] });
    let (_f, url) = fake(vec![Answer::Json(cat), Answer::Json(dog)]);
    let file = std::env::temp_dir().join(format!("mars-llm-p-{}.db", std::process::id()));
    let _ = std::fs::remove_file(&file);
    let store = mars_storage::Store::connect(&format!("sqlite://{}", file.display()))
        .await
        .expect("store");
    store
        .users()
        .create_user(
            "carol",
            "correct horse battery",
            &[mars_storage::users::Role::Caregiver],
            &Actor::from("t"),
        )
        .await
        .expect("user");
    let llm = LlmSettings {
        endpoint: Endpoint::new(&url, "test-model", None),
        backends: AgentBackends {
            perception: Backend::Hybrid,
            risk: Backend::Hybrid,
            ..AgentBackends::default()
        },
    };
    let analyzer = Analyzer::with_perception(
        PerceptionSettings {
            models,
            ..PerceptionSettings::default()
        },
        perception,
        Some(llm),
    );
    let app = router(AppState::with_analyzer(
        store,
        Settings::default(),
        std::sync::Arc::new(analyzer),
    ));
    let send = |req: axum::http::Request<Body>| {
        let app = app.clone();
        async move {
            let res = app.oneshot(req).await.expect("response");
            let headers = res.headers().clone();
            let bytes = res.into_body().collect().await.expect("body").to_bytes();
            (
                headers,
                serde_json::from_slice::<Value>(&bytes).unwrap_or(Value::Null),
            )
        }
    };
    let (h, me) = send(
        axum::http::Request::post("/api/v1/auth/login")
            .header("content-type", "application/json")
            .body(Body::from(
                json!({ "username": "carol", "password": "correct horse battery" }).to_string(),
            ))
            .expect("req"),
    )
    .await;
    let cookie = h["set-cookie"]
        .to_str()
        .expect("cookie")
        .split(';')
        .next()
        .expect("pair")
        .to_owned();
    let csrf = me["csrf_token"].as_str().expect("csrf").to_owned();
    let (_, up) = send(
        axum::http::Request::post("/api/v1/photos")
            .header("content-type", "image/jpeg")
            .header("cookie", &cookie)
            .header("x-csrf-token", &csrf)
            .body(Body::from(std::fs::read(photo).expect("photo")))
            .expect("req"),
    )
    .await;
    let (_, a) = send(
        axum::http::Request::post("/api/v1/analyses")
            .header("content-type", "application/json")
            .header("cookie", &cookie)
            .header("x-csrf-token", &csrf)
            .body(Body::from(json!({ "photo": up["hash"] }).to_string()))
            .expect("req"),
    )
    .await;
    let agents: Vec<&str> = a["report"]["model_calls"]
        .as_array()
        .expect("calls")
        .iter()
        .filter_map(|c| c["agent"].as_str())
        .collect();
    assert_eq!(agents, ["perception", "risk"], "{a}");
    assert!(
        a["report"]["model_calls"][1]["photo"]["hash"] == up["hash"],
        "the risk agent saw the photo"
    );
}

/// `mars-lab compare` runs each column through the analysis service: the
/// built-in risk agent asks nothing, the mllm and hybrid columns one
/// question each, and the model's extra hazard shows in their counts.
#[test]
fn mars_compare_puts_the_three_risk_agents_side_by_side() {
    let (f, url) = fake(vec![Answer::Json(wet_floor()), Answer::Json(wet_floor())]);
    let fixture = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../tests/fixtures/doorway-blocked-by-chair.json");
    use clap::Parser;
    let cli = mars_lab::cli::Cli::try_parse_from([
        "mars-lab".as_ref(),
        "compare".as_ref(),
        fixture.as_os_str(),
        "--llm-url".as_ref(),
        url.as_ref(),
        "--llm-model".as_ref(),
        "test-model".as_ref(),
    ])
    .expect("the flags parse");
    let mars_lab::cli::Command::Compare(args) = cli.command else {
        panic!("not compare: {:?}", cli.command);
    };
    let mut out = Vec::new();
    mars_lab::compare::run(&args, &mut out).expect("mars-lab compare runs");
    let text = String::from_utf8_lossy(&out);
    // | input | agent | risks (H/M/L) | only this agent | calls | repairs | fallbacks | time |
    let rows: Vec<Vec<String>> = text
        .lines()
        .filter(|l| l.starts_with("| doorway"))
        .map(|l| l.split('|').map(|c| c.trim().to_owned()).collect())
        .collect();
    let agents: Vec<&str> = rows.iter().map(|r| r[2].as_str()).collect();
    assert_eq!(agents, ["builtin", "mllm", "hybrid"], "{text}");
    let calls: Vec<&str> = rows.iter().map(|r| r[5].as_str()).collect();
    assert_eq!(calls, ["0", "1", "1"], "{text}");
    let fallbacks: Vec<&str> = rows.iter().map(|r| r[7].as_str()).collect();
    assert_eq!(fallbacks, ["0", "0", "0"], "{text}");
    let count = |r: &Vec<String>| -> usize {
        r[3].split_whitespace()
            .next()
            .and_then(|n| n.parse().ok())
            .expect("risk count")
    };
    assert!(count(&rows[2]) > count(&rows[0]), "{text}");
    assert_eq!(f.seen.lock().expect("lock").len(), 2);
}

/// The image part of request `i` the fake server saw (its data URL).
fn sent_image(f: &Fake, i: usize) -> Option<String> {
    let seen = f.seen.lock().expect("lock");
    seen[i].1["messages"]
        .as_array()?
        .iter()
        .filter_map(|m| m["content"].as_array())
        .flatten()
        .find(|p| p["type"] == "image_url")
        .and_then(|p| p["image_url"]["url"].as_str())
        .map(str::to_owned)
}

/// `mars analyze PHOTO --models MODELS ARGS` against the fake endpoint at
/// `url`, people pixelated, its key from the environment: the report, and
/// the process's output (it must succeed).
fn analyze_blurred(
    photo: &std::path::Path,
    models: &std::path::Path,
    args: &[&str],
    url: &str,
) -> (Value, std::process::Output) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_mars"))
        .arg("analyze")
        .arg(photo)
        .arg("--models")
        .arg(models)
        .args(args)
        .args([
            "--llm-url",
            url,
            "--llm-model",
            "test-model",
            "--llm-blur-people",
        ])
        .env("MARS_LLM_KEY", "sk-from-env")
        .output()
        .expect("run mars");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r = serde_json::from_slice(&out.stdout).expect("report");
    (r, out)
}

#[test]
fn people_a_model_or_a_robot_did_not_list_are_still_pixelated_for_the_risk_model() {
    let photo = std::path::Path::new("/usr/share/darknet/data/person.jpg");
    let Some(models) = crate::serve::models_and(photo, false) else {
        return;
    };
    // A robot's own detector that saw only the horse.
    let detections =
        std::env::temp_dir().join(format!("mars-robot-detections-{}.json", std::process::id()));
    std::fs::write(
        &detections,
        json!([{ "label": "horse", "confidence": 0.9, "box_px": [400, 100, 600, 380] }])
            .to_string(),
    )
    .expect("write");
    let hazards = json!({ "hazards": [] });
    // Model-only perception that lists a cat and no person; then the
    // robot's detections. Either way the risk model gets the photo.
    for perceived_by in ["model", "robot"] {
        let mut script = vec![Answer::Json(hazards.clone())];
        let mut args = vec!["--risk-agent".to_owned(), "mllm".to_owned()];
        if perceived_by == "model" {
            let cat = json!({ "objects": [{ "label": "Cat", "confidence": 0.9, "box_px": [5, 5, 60, 60] }] });
            script.insert(0, Answer::Json(cat));
            args.extend(["--perception-agent".into(), "mllm".into()]);
        } else {
            args.extend(["--detections".into(), detections.to_string_lossy().into()]);
        }
        let (f, url) = fake(script);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let (r, _) = analyze_blurred(photo, &models, &args, &url);
        let people = r["scene"]["objects"]
            .as_array()
            .expect("objects")
            .iter()
            .filter(|o| o["label"] == "person")
            .count();
        assert_eq!(people, 0, "{perceived_by}: the scene lists no person");
        let calls = r["model_calls"].as_array().expect("calls");
        let risk = calls
            .iter()
            .find(|c| c["agent"] == "risk")
            .expect("a risk call");
        assert_eq!(
            risk["photo"]["people_blurred"], true,
            "{perceived_by}: the person the detector found is pixelated"
        );
        let risk_image = sent_image(&f, calls.len() - 1).expect("risk request has the photo");
        if perceived_by == "model" {
            // The same people pixelated in both: the same pixels left twice.
            assert_eq!(sent_image(&f, 0).expect("perception photo"), risk_image);
        } else {
            let original = image::open(photo).expect("photo").to_rgb8();
            let b64 = risk_image
                .strip_prefix("data:image/jpeg;base64,")
                .expect("jpeg");
            let sent = image::load_from_memory(
                &base64::Engine::decode(&base64::engine::general_purpose::STANDARD, b64)
                    .expect("base64"),
            )
            .expect("decoded")
            .to_rgb8();
            // The detector finds the person at about x 187-276, y 104-381:
            // in what left, the middle of that box is changed, while the
            // sky above the horse is the photo's (but for the JPEG).
            let change = |x0: u32, y0: u32| {
                let mut sum = 0u32;
                for y in y0..y0 + 40 {
                    for x in x0..x0 + 40 {
                        let (a, b) = (sent.get_pixel(x, y).0, original.get_pixel(x, y).0);
                        sum += (0..3).map(|c| u32::from(a[c].abs_diff(b[c]))).sum::<u32>();
                    }
                }
                f64::from(sum) / (40.0 * 40.0 * 3.0)
            };
            let (person, sky) = (change(210, 200), change(480, 30));
            assert!(
                person > 4.0 * sky.max(1.0),
                "the person's pixels left as they are: mean change {person:.1} there, {sky:.1} in the sky"
            );
        }
    }
    // Without a detector to find the people, the photo does not leave.
    let (f, url) = fake(vec![Answer::Json(hazards)]);
    let detections_arg = detections.to_string_lossy().into_owned();
    let (r, _) = analyze_blurred(
        photo,
        std::path::Path::new("/nonexistent"),
        &["--risk-agent", "mllm", "--detections", &detections_arg],
        &url,
    );
    assert_eq!(sent_image(&f, 0), None, "no photo left");
    assert!(
        r["fallbacks"]
            .to_string()
            .contains("the photo was not sent to the risk model"),
        "{}",
        r["fallbacks"]
    );
}
