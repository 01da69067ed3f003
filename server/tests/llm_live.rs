//! Opt-in: the language-model agents against a real OpenAI-compatible
//! server. `scripts/llm-check.sh` starts llama.cpp's server with
//! SmolLM2-135M, sets `MARS_LLM_LIVE_URL` and runs this target (`cargo test
//! --test llm_live`); `cargo test` leaves it out (`test = false`: the
//! server takes ten minutes to build, too long for every run), and without
//! the URL it fails.

use mars_core::messages::Stage;
use mars_core::{Ablation, RobotProfile, SceneDescription, UserProfile};
use mars_llm::client::ModelClient;
use mars_llm::{AgentBackends, Backend, Endpoint};
use mars_server::service::agents::run as analyze;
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
    let url = std::env::var("MARS_LLM_LIVE_URL")
        .expect("MARS_LLM_LIVE_URL names the server (scripts/llm-check.sh starts one and sets it)");
    let mut ep = Endpoint::new(&url, "smollm2-135m", None);
    ep.timeout = Duration::from_secs(120);
    let backends = AgentBackends {
        risk: Backend::Hybrid,
        evaluation: Backend::Hybrid,
        ..AgentBackends::default()
    };
    // A 135M model gets some scenes wrong (the checks send those back and
    // then fall back); across the fixtures both agents must get answers
    // that pass every check, and no answer may cost a rule-based High risk.
    let mut accepted = std::collections::BTreeMap::<Stage, usize>::new();
    for name in [
        "clear-room",
        "cluttered-corridor",
        "doorway-blocked-by-chair",
        "medication-shelf-too-high",
        "person-lying-on-floor",
    ] {
        let scene = fixture(name);
        let client = ModelClient::new(ep.clone());
        let r = analyze(
            &scene,
            &UserProfile::default(),
            &RobotProfile::default(),
            Ablation::default(),
            backends,
            Some(&client),
            None,
        );
        for c in &r.model_calls {
            if c.outcome == mars_core::semantic::CallOutcome::Accepted {
                *accepted.entry(c.agent).or_default() += 1;
                assert!(c.completion_tokens.is_some(), "{name}: tokens not counted");
            }
        }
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
            assert!(ids.contains(&h.id.to_string()), "{name}: {} lost", h.id);
        }
    }
    for agent in [Stage::Risk, Stage::Evaluation] {
        assert!(
            accepted.get(&agent).copied().unwrap_or(0) > 0,
            "no accepted {agent} answer on any fixture: {accepted:?}"
        );
    }
    eprintln!("accepted answers per agent: {accepted:?}");
}
