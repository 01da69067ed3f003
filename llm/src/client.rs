//! The chat-completions client: one JSON answer per step, checked, repaired
//! a bounded number of times, every attempt recorded.

use super::{Endpoint, Structured};
use mars_core::messages::Stage;
use mars_core::pipeline::AgentError;
use mars_core::semantic::{CallOutcome, ModelCall, PhotoSent, Retry};
use serde::de::DeserializeOwned;
use serde_json::{Value, json};
use std::sync::atomic::{AtomicU8, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

/// A photo prepared for a model: a data URL and what it says about privacy.
#[derive(Debug, Clone)]
pub struct ImagePart {
    /// `data:image/jpeg;base64,...`.
    pub data_url: String,
    /// The photo's hash and whether people were blurred.
    pub sent: PhotoSent,
    /// Width and height of what is sent, pixels.
    pub size_px: (u32, u32),
}

/// A client of one endpoint, shared by the agents of one analysis.
#[derive(Debug, Clone)]
pub struct ModelClient {
    endpoint: Endpoint,
    calls: Arc<Mutex<Vec<ModelCall>>>,
    /// How structured output is asked for: 0 `json_schema` (OpenAI), 1
    /// `json_object` with a `schema` (llama.cpp's servers), 2 the schema in
    /// the prompt only. A server that refuses one is asked the next way.
    format: Arc<AtomicU8>,
}

/// Why one request did not give text.
enum Failure {
    /// Worth another try (connection refused, 5xx).
    Transient(String),
    /// Not worth one (timeout, 4xx).
    Fatal(String),
    /// The server does not take `response_format`.
    SchemaRefused(String),
    /// The server answered with an error status.
    Status {
        /// 5xx.
        transient: bool,
        /// What it said.
        why: String,
    },
}

impl ModelClient {
    /// A client; each request times out after the endpoint's timeout.
    pub fn new(endpoint: Endpoint) -> Self {
        let format = match endpoint.structured {
            Structured::Auto => 0,
            Structured::Prompt => 2,
        };
        ModelClient {
            endpoint,
            calls: Arc::new(Mutex::new(Vec::new())),
            format: Arc::new(AtomicU8::new(format)),
        }
    }

    /// The endpoint.
    pub fn endpoint(&self) -> &Endpoint {
        &self.endpoint
    }

    /// `mllm:MODEL`, written on what the model found.
    pub fn source(&self) -> String {
        format!("mllm:{}", self.endpoint.model)
    }

    /// Every request so far, in order.
    pub fn calls(&self) -> Vec<ModelCall> {
        self.calls.lock().map(|c| c.clone()).unwrap_or_default()
    }

    fn record(&self, call: ModelCall) {
        if let Ok(mut c) = self.calls.lock() {
            c.push(call);
        }
    }

    /// Asks for a JSON answer of type `T` and checks it with `check`. A
    /// malformed, truncated or rejected answer is sent back with the reasons,
    /// at most `max_repairs` times; then, or on a timeout, the step fails.
    pub fn ask<T: DeserializeOwned, R>(
        &self,
        agent: Stage,
        system: &str,
        user: &str,
        image: Option<&ImagePart>,
        schema: &Value,
        check: impl Fn(&T) -> Result<R, Vec<String>>,
    ) -> Result<R, AgentError> {
        let fail = |reason: String| AgentError { agent, reason };
        let schema_text = serde_json::to_string(schema).unwrap_or_default();
        let system = format!(
            "{system}\nAnswer with one JSON object only, no prose, matching this JSON schema:\n{schema_text}"
        );
        // Text alone goes as a plain string: text-only chat templates (llama.cpp's) take no parts.
        let content = match image {
            None => Value::String(user.to_owned()),
            Some(img) => json!([
                { "type": "text", "text": user },
                { "type": "image_url", "image_url": { "url": img.data_url } },
            ]),
        };
        let mut messages = vec![
            json!({ "role": "system", "content": system }),
            json!({ "role": "user", "content": content }),
        ];
        let mut retries_left = self.endpoint.retries;
        let mut repairs_left = self.endpoint.max_repairs;
        let mut attempt = 0;
        let mut image = image;
        loop {
            attempt += 1;
            let started = Instant::now();
            let sent = self.send(agent, &messages, schema);
            let latency_ms = started.elapsed().as_secs_f64() * 1e3;
            let mut call = ModelCall {
                agent,
                endpoint: self.endpoint.base_url.clone(),
                model: self.endpoint.model.clone(),
                attempt,
                request: redact_images(&messages, image),
                response: String::new(),
                prompt_tokens: None,
                completion_tokens: None,
                latency_ms,
                outcome: CallOutcome::Accepted,
                photo: image.map(|i| i.sent.clone()),
            };
            let (text, truncated, usage) = match sent {
                Ok(v) => v,
                Err(Failure::SchemaRefused(why)) => {
                    let next = self.format.fetch_add(1, Ordering::Relaxed) + 1;
                    call.outcome = CallOutcome::Failed {
                        why: format!("structured output refused ({why})"),
                        next: Some(if next == 1 {
                            Retry::JsonObject
                        } else {
                            Retry::SchemaInPrompt
                        }),
                    };
                    self.record(call);
                    continue;
                }
                Err(Failure::Status { why, .. })
                    if image.is_some() && agent != Stage::Perception =>
                {
                    // A text-only model (its chat template takes no image
                    // parts): the scene description is enough for this step.
                    call.outcome = CallOutcome::Failed {
                        why,
                        next: Some(Retry::WithoutPhoto),
                    };
                    self.record(call);
                    image = None;
                    messages[1]["content"] = Value::String(user.to_owned());
                    continue;
                }
                Err(Failure::Status {
                    transient: true,
                    why,
                }) if retries_left > 0 => {
                    retries_left -= 1;
                    call.outcome = CallOutcome::Failed {
                        why,
                        next: Some(Retry::Again),
                    };
                    self.record(call);
                    continue;
                }
                Err(Failure::Status { why, .. }) => {
                    call.outcome = CallOutcome::Failed {
                        why: why.clone(),
                        next: None,
                    };
                    self.record(call);
                    return Err(fail(why));
                }
                Err(Failure::Transient(why)) if retries_left > 0 => {
                    retries_left -= 1;
                    call.outcome = CallOutcome::Failed {
                        why,
                        next: Some(Retry::Again),
                    };
                    self.record(call);
                    continue;
                }
                Err(Failure::Transient(why) | Failure::Fatal(why)) => {
                    call.outcome = CallOutcome::Failed {
                        why: why.clone(),
                        next: None,
                    };
                    self.record(call);
                    return Err(fail(why));
                }
            };
            call.response = text.clone();
            call.prompt_tokens = usage.0;
            call.completion_tokens = usage.1;
            let problems = if truncated {
                vec![
                    "the answer was cut off before the JSON ended: answer again, shorter"
                        .to_owned(),
                ]
            } else {
                match parse::<T>(&text) {
                    Err(p) => vec![p],
                    Ok(v) => match check(&v) {
                        Ok(r) => {
                            call.outcome = CallOutcome::Accepted;
                            self.record(call);
                            return Ok(r);
                        }
                        Err(p) => p,
                    },
                }
            };
            call.outcome = CallOutcome::Repair(problems.join("; "));
            self.record(call);
            if repairs_left == 0 {
                return Err(fail(format!(
                    "no acceptable answer after {} repair(s): {}",
                    self.endpoint.max_repairs,
                    problems.join("; ")
                )));
            }
            repairs_left -= 1;
            messages.push(json!({ "role": "assistant", "content": text }));
            messages.push(json!({ "role": "user", "content": format!(
                "Your answer was rejected:\n- {}\nAnswer again with the corrected JSON object only.",
                problems.join("\n- ")
            )}));
        }
    }

    /// One request: the answer's text, whether it was cut off, and token counts.
    #[allow(clippy::type_complexity)]
    fn send(
        &self,
        agent: Stage,
        messages: &[Value],
        schema: &Value,
    ) -> Result<(String, bool, (Option<u64>, Option<u64>)), Failure> {
        let mut body = json!({
            "model": self.endpoint.model,
            "messages": messages,
            "temperature": 0,
            "max_tokens": self.endpoint.max_tokens,
        });
        let format = self.format.load(Ordering::Relaxed);
        let use_schema = format < 2;
        if format == 0 {
            body["response_format"] = json!({
                "type": "json_schema",
                "json_schema": { "name": agent, "schema": shape(schema, false), "strict": true }
            });
        } else if format == 1 {
            body["response_format"] =
                json!({ "type": "json_object", "schema": shape(schema, true) });
        }
        // A blocking client per request: it lives and dies on the calling
        // (blocking) thread, so dropping it never lands on an async runtime;
        // its cost is nothing beside a model's answer.
        let http = reqwest::blocking::Client::builder()
            .timeout(self.endpoint.timeout)
            .build()
            .map_err(|e| Failure::Fatal(format!("building the HTTP client: {e}")))?;
        let mut req = http
            .post(format!("{}/chat/completions", self.endpoint.base_url))
            .json(&body);
        if let Some(k) = &self.endpoint.api_key {
            req = req.bearer_auth(k.expose());
        }
        let res = req.send().map_err(|e| {
            if e.is_timeout() {
                Failure::Fatal(format!(
                    "no answer within {:.0} s",
                    self.endpoint.timeout.as_secs_f64()
                ))
            } else {
                Failure::Transient(format!("cannot reach {}: {e}", self.endpoint.base_url))
            }
        })?;
        let status = res.status();
        let text = res.text().map_err(|e| {
            if e.is_timeout() {
                Failure::Fatal("the answer did not finish in time".into())
            } else {
                Failure::Transient(e.to_string())
            }
        })?;
        if !status.is_success() {
            // Servers refuse an unknown response_format with 400, 422 or
            // (llama-cpp-python) 500 naming the field.
            let lower = text.to_ascii_lowercase();
            if use_schema && (lower.contains("response_format") || lower.contains("json_schema")) {
                return Err(Failure::SchemaRefused(format!("{status}")));
            }
            return Err(Failure::Status {
                transient: status.is_server_error(),
                why: if status.is_server_error() {
                    format!("server error {status}: {}", clip(&text))
                } else {
                    format!("refused with {status}: {}", clip(&text))
                },
            });
        }
        let v: Value = serde_json::from_str(&text)
            .map_err(|e| Failure::Fatal(format!("the server's reply is not JSON: {e}")))?;
        let choice = &v["choices"][0];
        let content = choice["message"]["content"]
            .as_str()
            .ok_or_else(|| Failure::Fatal("the reply has no choices[0].message.content".into()))?
            .to_owned();
        let truncated = choice["finish_reason"] == "length";
        let usage = (
            v["usage"]["prompt_tokens"].as_u64(),
            v["usage"]["completion_tokens"].as_u64(),
        );
        Ok((content, truncated, usage))
    }
}

/// Longest list a grammar lets a model write, items.
const GRAMMAR_MAX_ITEMS: u64 = 4;
/// Longest free text a grammar lets a model write, characters.
const GRAMMAR_MAX_CHARS: u64 = 200;

/// The schema as a server takes it. OpenAI's strict mode (`bounded` false)
/// knows no length limits, so `x-mars-len` (exact length) and `x-mars-min`
/// (fewest items) are dropped; for llama.cpp's
/// grammars (`bounded` true) it becomes minItems/maxItems, and every other
/// list and free text gets a bound, so a small model cannot ramble past
/// the token limit.
pub fn shape(schema: &Value, bounded: bool) -> Value {
    match schema {
        Value::Object(m) => {
            let mut out = serde_json::Map::new();
            for (k, v) in m {
                if k == "x-mars-len" {
                    if bounded {
                        out.insert("minItems".into(), v.clone());
                        out.insert("maxItems".into(), v.clone());
                    }
                } else if k == "x-mars-min" {
                    if bounded {
                        out.insert("minItems".into(), v.clone());
                    }
                } else {
                    out.insert(k.clone(), shape(v, bounded));
                }
            }
            if bounded {
                let ty = out.get("type").and_then(Value::as_str).map(str::to_owned);
                if ty.as_deref() == Some("array") && !out.contains_key("maxItems") {
                    out.insert("maxItems".into(), json!(GRAMMAR_MAX_ITEMS));
                }
                if ty.as_deref() == Some("string")
                    && !out.contains_key("enum")
                    && !out.contains_key("maxLength")
                {
                    out.insert("maxLength".into(), json!(GRAMMAR_MAX_CHARS));
                }
            }
            Value::Object(out)
        }
        Value::Array(a) => Value::Array(a.iter().map(|v| shape(v, bounded)).collect()),
        other => other.clone(),
    }
}

fn clip(s: &str) -> String {
    s.chars().take(300).collect()
}

/// The JSON object in an answer (code fences and prose around it are
/// tolerated), parsed into `T`; the error names the path.
pub fn parse<T: DeserializeOwned>(text: &str) -> Result<T, String> {
    let start = text.find('{');
    let end = text.rfind('}');
    let Some((s, e)) = start.zip(end).filter(|(s, e)| s < e) else {
        return Err("the answer holds no JSON object".into());
    };
    let json = &text[s..=e];
    let de = &mut serde_json::Deserializer::from_str(json);
    serde_path_to_error::deserialize(de).map_err(|err| {
        let path = err.path().to_string();
        let inner = err.into_inner();
        if inner.is_syntax() || inner.is_eof() {
            format!("the answer is not valid JSON: {inner}")
        } else {
            format!("at {path}: {inner}")
        }
    })
}

/// The messages with image data replaced by a note, for the record.
fn redact_images(messages: &[Value], image: Option<&ImagePart>) -> Value {
    let note = image.map_or_else(String::new, |i| {
        format!(
            "<image sha256={} {}x{}{}>",
            i.sent.hash,
            i.size_px.0,
            i.size_px.1,
            if i.sent.people_blurred {
                ", people pixelated"
            } else {
                ""
            }
        )
    });
    let mut out = messages.to_vec();
    for m in &mut out {
        if let Some(parts) = m["content"].as_array_mut() {
            for p in parts {
                if p["type"] == "image_url" {
                    p["image_url"]["url"] = Value::String(note.clone());
                }
            }
        }
    }
    Value::Array(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grammars_get_bounds_and_strict_mode_gets_none() {
        let s = json!({ "type": "object", "properties": {
            "xs": { "type": "array", "items": { "type": "string" } },
            "b": { "type": "array", "items": { "type": "number" }, "x-mars-len": 4 },
            "k": { "type": "string", "enum": ["a"] } } });
        let g = shape(&s, true);
        assert_eq!(g["properties"]["xs"]["maxItems"], 4);
        assert_eq!(g["properties"]["xs"]["items"]["maxLength"], 200);
        assert_eq!(g["properties"]["b"]["minItems"], 4);
        assert!(g["properties"]["k"].get("maxLength").is_none());
        let o = shape(&s, false);
        assert!(o["properties"]["b"].get("x-mars-len").is_none());
        assert!(o["properties"]["xs"].get("maxItems").is_none());
    }

    #[test]
    fn fences_and_prose_around_the_json_are_tolerated() {
        let v: Value = parse("Sure!\n```json\n{\"a\": 1}\n```").expect("parsed");
        assert_eq!(v["a"], 1);
        assert!(parse::<Value>("no json here").is_err());
        let e = parse::<Value>("{\"a\": ").expect_err("cut");
        assert!(
            e.contains("no JSON object") || e.contains("not valid JSON"),
            "{e}"
        );
    }
}
