//! Opt-in: the language-model agents against a real OpenAI-compatible
//! server. `scripts/llm-check.sh` starts llama.cpp's server with
//! SmolLM2-135M and sets `MARS_LLM_LIVE_URL`; without it this test says it
//! skipped (the server takes ten minutes to build, too long for every run).

use mars_core::{Ablation, RobotProfile, SceneDescription, UserProfile};
use mars_server::llm::client::ModelClient;
use mars_server::llm::{AgentBackends, Backend, Endpoint, analyze};
use std::time::Duration;

fn fixture(name: &str) -> SceneDescription {
    let path = format!(
        "{}/../tests/fixtures/{name}.json",
        env!("CARGO_MANIFEST_DIR")
    );
    mars_core::parse_json(&std::fs::read_to_string(path).expect("fixture")).expect("scene")
}

#[test]
fn risk_and_evaluation_agents_get_valid_structured_answers_from_a_real_server() {
    let Ok(url) = std::env::var("MARS_LLM_LIVE_URL") else {
        eprintln!(
            "SKIPPED: set MARS_LLM_LIVE_URL (scripts/llm-check.sh does) to run against a real server"
        );
        return;
    };
    let mut ep = Endpoint::new(&url, "smollm2-135m", None);
    ep.timeout = Duration::from_secs(120);
    let client = ModelClient::new(ep).expect("client");
    let scene = fixture("doorway-blocked-by-chair");
    let backends = AgentBackends {
        risk: Backend::Hybrid,
        evaluation: Backend::Hybrid,
        ..AgentBackends::default()
    };
    let r = analyze(
        &scene,
        &UserProfile::default(),
        &RobotProfile::default(),
        Ablation::default(),
        backends,
        Some(&client),
        None,
    );
    for agent in ["risk", "evaluation"] {
        assert!(
            r.model_calls
                .iter()
                .any(|c| c.agent == agent && c.outcome == "accepted"),
            "no accepted {agent} answer: {:#?}",
            r.model_calls
                .iter()
                .map(|c| (&c.agent, &c.outcome))
                .collect::<Vec<_>>()
        );
    }
    assert!(
        r.model_calls
            .iter()
            .all(|c| c.completion_tokens.is_some() || c.outcome.starts_with("error"))
    );
    // Whatever it said, the rules' High risks are all there.
    let builtin = mars_core::analyze(
        &scene,
        &UserProfile::default(),
        &RobotProfile::default(),
        Ablation::default(),
    );
    let ids: Vec<String> = r
        .risks
        .expect("risks")
        .risks
        .iter()
        .map(|x| x.id.to_string())
        .collect();
    for h in builtin
        .risks
        .expect("risks")
        .risks
        .iter()
        .filter(|x| x.level == mars_core::risk::Level::High)
    {
        assert!(ids.contains(&h.id.to_string()), "{} lost", h.id);
    }
}
