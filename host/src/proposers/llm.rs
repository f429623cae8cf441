//! The LLM proposer: an OpenAI-compatible chat-completions client (reqwest on a private tokio
//! runtime, so sandbox calls never run inside it).
//!
//! Settings come from the run config and the environment: `SDKRE_LLM_BASE_URL` (or
//! `OPENAI_BASE_URL`), `SDKRE_LLM_MODEL`, and the key from the variable named by `api_key_env`
//! (default `SDKRE_LLM_API_KEY`, falling back to `OPENAI_API_KEY`). The key is never written to
//! the run directory. K samples are asked for with `n` in one request, or with concurrent
//! requests when `use_n` is off (for endpoints that ignore `n`). 429 and 5xx replies, timeouts
//! and dropped connections are retried with exponential backoff, honouring `Retry-After`.

use std::time::Duration;

use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use crate::proposers::{Message, Proposal, ProposeError, Proposer, Request, Usage};

/// Endpoint settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LlmConfig {
    /// Base URL, up to and including `/v1` (`/chat/completions` is appended).
    pub base_url: String,
    /// Model name.
    pub model: String,
    /// Name of the environment variable holding the API key.
    pub api_key_env: String,
    /// Sampling temperature.
    pub temperature: f32,
    /// Largest completion, tokens (None: the endpoint's default).
    pub max_tokens: Option<u32>,
    /// Timeout of one request, seconds.
    pub timeout_secs: u64,
    /// Retries of a request after 429, 5xx, timeouts or connection errors.
    pub max_retries: u32,
    /// First backoff, seconds (doubled on every retry, capped by `max_backoff_secs`).
    pub backoff_secs: f64,
    /// Longest wait between retries, seconds (also caps `Retry-After`).
    pub max_backoff_secs: f64,
    /// Ask for K samples with `n` in one request (off: K concurrent requests).
    pub use_n: bool,
    /// Concurrent requests when `use_n` is off.
    pub concurrency: usize,
}

impl Default for LlmConfig {
    fn default() -> LlmConfig {
        LlmConfig {
            base_url: "https://api.openai.com/v1".into(),
            model: "gpt-4o-mini".into(),
            api_key_env: "SDKRE_LLM_API_KEY".into(),
            temperature: 1.0,
            max_tokens: None,
            timeout_secs: 120,
            max_retries: 4,
            backoff_secs: 1.0,
            max_backoff_secs: 60.0,
            use_n: true,
            concurrency: 4,
        }
    }
}

impl LlmConfig {
    /// Applies `SDKRE_LLM_BASE_URL` / `OPENAI_BASE_URL` and `SDKRE_LLM_MODEL` from the environment.
    pub fn from_env(mut self) -> LlmConfig {
        if let Ok(u) =
            std::env::var("SDKRE_LLM_BASE_URL").or_else(|_| std::env::var("OPENAI_BASE_URL"))
        {
            self.base_url = u;
        }
        if let Ok(m) = std::env::var("SDKRE_LLM_MODEL") {
            self.model = m;
        }
        self
    }

    fn key(&self) -> Option<String> {
        std::env::var(&self.api_key_env)
            .ok()
            .or_else(|| std::env::var("OPENAI_API_KEY").ok())
            .filter(|k| !k.is_empty())
    }
}

/// The LLM proposer.
pub struct Llm {
    cfg: LlmConfig,
    key: Option<String>,
    http: reqwest::Client,
    rt: tokio::runtime::Runtime,
    /// Token usage summed over the proposer's life.
    pub usage: Usage,
}

fn err(message: impl Into<String>) -> ProposeError {
    ProposeError::llm(message)
}

impl Llm {
    /// A client for `cfg` (the key is read from the environment now).
    pub fn new(cfg: LlmConfig) -> Result<Llm, ProposeError> {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .map_err(|e| err(format!("cannot start the HTTP runtime: {e}")))?;
        let http = reqwest::Client::builder()
            .timeout(Duration::from_secs(cfg.timeout_secs.max(1)))
            .build()
            .map_err(|e| err(format!("cannot build the HTTP client: {e}")))?;
        let key = cfg.key();
        if key.is_none() && cfg.base_url.contains("api.openai.com") {
            return Err(err(format!(
                "no API key for {}: set {} (or OPENAI_API_KEY), or point SDKRE_LLM_BASE_URL at another endpoint",
                cfg.base_url, cfg.api_key_env
            )));
        }
        Ok(Llm {
            cfg,
            key,
            http,
            rt,
            usage: Usage::default(),
        })
    }

    fn url(&self) -> String {
        format!(
            "{}/chat/completions",
            self.cfg.base_url.trim_end_matches('/')
        )
    }

    /// One chat-completions call for `n` samples, with retries.
    pub fn complete(
        &mut self,
        messages: &[Message],
        n: u32,
    ) -> Vec<Result<Proposal, ProposeError>> {
        let fut = chat(
            self.http.clone(),
            self.url(),
            self.key.clone(),
            self.cfg.clone(),
            messages.to_vec(),
            n,
        );
        let out = self.rt.block_on(fut);
        self.tally(&out);
        out
    }

    fn tally(&mut self, out: &[Result<Proposal, ProposeError>]) {
        if let Some(Ok(p)) = out
            .iter()
            .find(|p| p.as_ref().is_ok_and(|p| p.usage.is_some()))
        {
            let u = p.usage.expect("checked");
            self.usage.prompt_tokens += u.prompt_tokens;
            self.usage.completion_tokens += u.completion_tokens;
        }
    }
}

fn retry_after(h: &reqwest::header::HeaderMap) -> Option<f64> {
    h.get(reqwest::header::RETRY_AFTER)?
        .to_str()
        .ok()?
        .trim()
        .parse::<f64>()
        .ok()
        .filter(|s| s.is_finite() && *s >= 0.0)
}

async fn chat(
    http: reqwest::Client,
    url: String,
    key: Option<String>,
    cfg: LlmConfig,
    messages: Vec<Message>,
    n: u32,
) -> Vec<Result<Proposal, ProposeError>> {
    let mut body =
        json!({"model": cfg.model, "messages": messages, "temperature": cfg.temperature, "n": n});
    if let Some(m) = cfg.max_tokens {
        body["max_tokens"] = json!(m);
    }
    let all_err = |e: ProposeError| (0..n).map(|_| Err(e.clone())).collect::<Vec<_>>();
    let mut attempt = 0u32;
    loop {
        let mut req = http.post(&url).json(&body);
        if let Some(k) = &key {
            req = req.bearer_auth(k);
        }
        let wait = match req.send().await {
            Ok(resp) => {
                let status = resp.status();
                let after = retry_after(resp.headers());
                if status.is_success() {
                    let text = match resp.text().await {
                        Ok(t) => t,
                        Err(e) => {
                            return all_err(err(format!("the reply from {url} was cut off: {e}")));
                        }
                    };
                    return parse_reply(&text, n);
                }
                let text = resp.text().await.unwrap_or_default();
                let snippet: String = text.chars().take(300).collect();
                if !(status.as_u16() == 429 || status.is_server_error())
                    || attempt >= cfg.max_retries
                {
                    let tries = if attempt > 0 {
                        format!(" after {} attempt(s)", attempt + 1)
                    } else {
                        String::new()
                    };
                    return all_err(err(format!("{url} answered {status}{tries}: {snippet}")));
                }
                after.unwrap_or(cfg.backoff_secs * 2f64.powi(attempt as i32))
            }
            Err(e) => {
                if attempt >= cfg.max_retries {
                    let what = if e.is_timeout() {
                        "timed out"
                    } else {
                        "failed"
                    };
                    return all_err(err(format!(
                        "the request to {url} {what} after {} attempt(s): {e}",
                        attempt + 1
                    )));
                }
                cfg.backoff_secs * 2f64.powi(attempt as i32)
            }
        };
        tokio::time::sleep(Duration::from_secs_f64(wait.min(cfg.max_backoff_secs))).await;
        attempt += 1;
    }
}

/// Parses a chat-completions reply into `n` proposals (missing choices are errors).
pub fn parse_reply(text: &str, n: u32) -> Vec<Result<Proposal, ProposeError>> {
    let v: Value = match serde_json::from_str(text) {
        Ok(v) => v,
        Err(e) => {
            let snippet: String = text.chars().take(200).collect();
            return (0..n)
                .map(|_| {
                    Err(err(format!(
                        "the endpoint's reply is not JSON ({e}): {snippet}"
                    )))
                })
                .collect();
        }
    };
    let usage = v.get("usage").map(|u| Usage {
        prompt_tokens: u.get("prompt_tokens").and_then(Value::as_u64).unwrap_or(0),
        completion_tokens: u
            .get("completion_tokens")
            .and_then(Value::as_u64)
            .unwrap_or(0),
    });
    let Some(choices) = v.get("choices").and_then(Value::as_array) else {
        let msg = v
            .pointer("/error/message")
            .and_then(Value::as_str)
            .map(|m| format!(": {m}"))
            .unwrap_or_default();
        return (0..n)
            .map(|_| Err(err(format!("the endpoint's reply has no `choices`{msg}"))))
            .collect();
    };
    (0..n as usize)
        .map(|i| {
            let c = choices.get(i).ok_or_else(|| err(format!("the endpoint returned {} choice(s) for n = {n}", choices.len())))?;
            let content = c.pointer("/message/content").and_then(Value::as_str).ok_or_else(|| err("a choice has no message content"))?;
            if c.get("finish_reason").and_then(Value::as_str) == Some("length") {
                return Err(err(format!("the reply was truncated at the token limit ({} characters received); ask for a shorter reward or raise max_tokens", content.len())));
            }
            if content.trim().is_empty() {
                return Err(err("the reply is empty"));
            }
            Ok(Proposal { reply: content.to_string(), usage })
        })
        .collect()
}

impl Proposer for Llm {
    fn describe(&self) -> String {
        format!("LLM `{}` at {}", self.cfg.model, self.cfg.base_url)
    }

    fn propose(
        &mut self,
        request: &Request,
        indices: &[u32],
    ) -> Vec<Result<Proposal, ProposeError>> {
        if indices.is_empty() {
            return Vec::new();
        }
        if self.cfg.use_n {
            return self.complete(&request.messages, indices.len() as u32);
        }
        let conc = self.cfg.concurrency.max(1);
        let (http, url, key, cfg) = (
            self.http.clone(),
            self.url(),
            self.key.clone(),
            self.cfg.clone(),
        );
        let msgs = request.messages.clone();
        let out = self.rt.block_on(async move {
            let sem = std::sync::Arc::new(tokio::sync::Semaphore::new(conc));
            let mut set = tokio::task::JoinSet::new();
            for (k, _) in indices.iter().enumerate() {
                let (http, url, key, cfg, msgs, sem) = (
                    http.clone(),
                    url.clone(),
                    key.clone(),
                    cfg.clone(),
                    msgs.clone(),
                    sem.clone(),
                );
                set.spawn(async move {
                    let _permit = sem.acquire_owned().await;
                    (
                        k,
                        chat(http, url, key, cfg, msgs, 1)
                            .await
                            .pop()
                            .expect("one result"),
                    )
                });
            }
            let mut out: Vec<Option<Result<Proposal, ProposeError>>> = vec![None; indices.len()];
            while let Some(r) = set.join_next().await {
                if let Ok((k, p)) = r {
                    out[k] = Some(p);
                }
            }
            out.into_iter()
                .map(|p| p.unwrap_or_else(|| Err(err("the request task failed"))))
                .collect::<Vec<_>>()
        });
        self.tally(&out);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replies_are_parsed_and_bad_ones_explained() {
        let good = r#"{"choices":[{"message":{"content":"a"},"finish_reason":"stop"},{"message":{"content":"b"},"finish_reason":"length"}],"usage":{"prompt_tokens":10,"completion_tokens":5}}"#;
        let r = parse_reply(good, 3);
        assert_eq!(r[0].as_ref().unwrap().reply, "a");
        assert_eq!(
            r[0].as_ref().unwrap().usage,
            Some(Usage {
                prompt_tokens: 10,
                completion_tokens: 5
            })
        );
        assert!(r[1].as_ref().unwrap_err().message.contains("truncated"));
        assert!(
            r[2].as_ref().unwrap_err().message.contains("1 choice")
                || r[2].as_ref().unwrap_err().message.contains("2 choice")
        );
        assert!(
            parse_reply("<html>", 1)[0]
                .as_ref()
                .unwrap_err()
                .message
                .contains("not JSON")
        );
        assert!(
            parse_reply(r#"{"error":{"message":"bad key"}}"#, 1)[0]
                .as_ref()
                .unwrap_err()
                .message
                .contains("bad key")
        );
    }
}
