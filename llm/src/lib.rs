//! Language-model agents over any OpenAI-compatible chat-completions API
//! (GPT-4o, vLLM, Ollama, llama.cpp's server). Each agent can run built-in,
//! on the model alone, or in hybrid with the rules. Whatever the model says
//! is parsed and checked by `mars_core::semantic` before it is used; a
//! rejected answer goes back to the model with the reasons for a bounded
//! number of repairs; a timeout, an unreachable server or an exhausted
//! budget hands the step to the built-in agent, and the report says so.
//! The crate provides the agents; the server's analysis service chooses
//! which of them run.
//! Every request and answer is kept with the analysis, image data replaced
//! by its hash; the key is read from the environment and never logged.

pub mod agents;
pub mod client;
pub mod image;

use serde::{Deserialize, Serialize};
use std::fmt;
use std::time::Duration;

pub use mars_wire::{AgentBackends, Backend};

/// A configured language model and the agents that use it.
#[derive(Debug, Clone)]
pub struct LlmSettings {
    /// Where it is.
    pub endpoint: Endpoint,
    /// Which agents use it.
    pub backends: AgentBackends,
}

impl LlmSettings {
    /// Whether scene data (and photos, for perception and risk) leave this machine.
    pub fn sends_away(&self) -> bool {
        self.backends.uses_model() && !self.endpoint.is_local()
    }
}

/// A secret that never prints.
#[derive(Clone, PartialEq, Eq)]
pub struct ApiKey(String);

impl ApiKey {
    /// The key from environment variable `name`, if set and not empty.
    pub fn from_env(name: &str) -> Option<Self> {
        std::env::var(name)
            .ok()
            .filter(|k| !k.trim().is_empty())
            .map(|k| ApiKey(k.trim().to_owned()))
    }
    /// A key given directly (tests).
    pub fn new(k: impl Into<String>) -> Self {
        ApiKey(k.into())
    }
    pub(crate) fn expose(&self) -> &str {
        &self.0
    }
}

impl fmt::Debug for ApiKey {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("ApiKey(<redacted>)")
    }
}

/// Whether the server is asked for structured output.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Structured {
    /// `response_format: json_schema`, falling back to the schema in the
    /// prompt when the server refuses it.
    #[default]
    Auto,
    /// Only the schema in the prompt.
    Prompt,
}

/// Where the model is and how patient to be with it.
#[derive(Debug, Clone)]
pub struct Endpoint {
    /// Base URL up to `/v1`, e.g. `http://127.0.0.1:8091/v1`.
    pub base_url: String,
    /// The model name the server knows.
    pub model: String,
    /// Bearer key, when the server needs one.
    pub api_key: Option<ApiKey>,
    /// Longest wait for one answer.
    pub timeout: Duration,
    /// Answers rejected by the checks that are sent back for a repair, per step.
    pub max_repairs: u32,
    /// Retries after a connection error or a 5xx, per step.
    pub retries: u32,
    /// Structured output.
    pub structured: Structured,
    /// Pixelate people before a photo leaves the machine (default: on for remote endpoints).
    pub blur_people: bool,
    /// Largest answer, tokens.
    pub max_tokens: u32,
}

impl Endpoint {
    /// An endpoint with the defaults: 30 s timeout, 2 repairs, 1 retry,
    /// people blurred unless the host is this machine.
    pub fn new(base_url: &str, model: &str, api_key: Option<ApiKey>) -> Self {
        let base_url = base_url.trim_end_matches('/').to_owned();
        let blur_people = !is_local(&base_url);
        Endpoint {
            base_url,
            model: model.to_owned(),
            api_key,
            timeout: Duration::from_secs(30),
            max_repairs: 2,
            retries: 1,
            structured: Structured::Auto,
            blur_people,
            max_tokens: 1024,
        }
    }

    /// Whether the endpoint is on this machine (photos do not leave it).
    pub fn is_local(&self) -> bool {
        is_local(&self.base_url)
    }
}

/// Whether a URL's host is this machine: parsed as a URL, so
/// `http://127.0.0.1:80@evil.example/` (user info before the host) is
/// evil.example, not this machine. Anything that does not parse is remote.
pub fn is_local(url: &str) -> bool {
    let Some(parsed) = reqwest::Url::parse(url).ok() else {
        return false;
    };
    let host = parsed.host_str().unwrap_or("");
    let host = host.trim_start_matches('[').trim_end_matches(']');
    host.eq_ignore_ascii_case("localhost")
        || host
            .parse::<std::net::IpAddr>()
            .is_ok_and(|ip| ip.is_loopback())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_this_machine_counts_as_local() {
        for u in [
            "http://127.0.0.1:8091/v1",
            "http://localhost:11434/v1",
            "http://[::1]:8000/v1",
        ] {
            assert!(is_local(u), "{u}");
        }
        for u in [
            "https://api.openai.com/v1",
            "http://192.168.1.20:8000/v1",
            "http://127.0.0.1.example.com/v1",
            // User info before the host: the host is evil.example.
            "http://127.0.0.1:80@evil.example/v1",
            "http://localhost@evil.example/v1",
            "not a url",
        ] {
            assert!(!is_local(u), "{u}");
        }
        assert!(Endpoint::new("https://api.openai.com/v1", "gpt-4o", None).blur_people);
        assert!(!Endpoint::new("http://127.0.0.1:8091/v1", "m", None).blur_people);
    }

    #[test]
    fn a_key_never_prints() {
        let k = ApiKey::new("sk-secret");
        assert_eq!(format!("{k:?}"), "ApiKey(<redacted>)");
    }
}
