//! The LLM proposer: an OpenAI-compatible chat-completions client (reqwest on a private tokio
//! runtime, so sandbox calls never run inside it).
//!
//! Settings come from the run config and the environment: `SDKRE_LLM_BASE_URL` (or
//! `OPENAI_BASE_URL`), `SDKRE_LLM_MODEL`, and the key from the variable named by `api_key_env`
//! (default `SDKRE_LLM_API_KEY`, falling back to `OPENAI_API_KEY`). The key is never written to
//! the run directory. K samples are asked for with `n` in one request; an endpoint that answers
//! with fewer choices (llama.cpp's server ignores `n`) is topped up with one request per missing
//! sample, and asked that way from then on; with `use_n` off every sample is its own request.
//! Requests of their own run `concurrency` at a time. 429 and 5xx replies, timeouts and dropped
//! connections are retried with exponential backoff, honouring `Retry-After`.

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
    /// Largest prompt, in tokens (estimated, then measured from the endpoint's usage): the least
    /// useful parts are left out to fit (None: no limit). 3072 leaves room for a 900-token reply
    /// in a 4096-token context, as local servers often run.
    pub prompt_tokens: Option<u32>,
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
            prompt_tokens: Some(3072),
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
    /// Whether the endpoint answers `n` with `n` choices: unknown until it has been asked;
    /// once it answers with fewer (llama.cpp's server returns one), every sample is its own
    /// request.
    n_honoured: Option<bool>,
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
            n_honoured: None,
        })
    }

    /// The API key, when one is set.
    pub(super) fn key(&self) -> Option<&str> {
        self.key.as_deref()
    }

    /// The runtime requests run on.
    pub(super) fn runtime(&self) -> &tokio::runtime::Runtime {
        &self.rt
    }

    fn url(&self) -> String {
        format!(
            "{}/chat/completions",
            self.cfg.base_url.trim_end_matches('/')
        )
    }

    /// `n` samples of `messages`: one request asking for `n` choices, topped up with one request
    /// per missing sample when the endpoint returns fewer (llama.cpp ignores `n`).
    pub fn complete(
        &mut self,
        messages: &[Message],
        n: u32,
    ) -> Vec<Result<Proposal, ProposeError>> {
        if n == 0 {
            return Vec::new();
        }
        if !self.cfg.use_n || self.n_honoured == Some(false) || n == 1 {
            return self.each(&vec![messages.to_vec(); n as usize]);
        }
        let fut = chat(
            self.http.clone(),
            self.url(),
            self.key.clone(),
            self.cfg.clone(),
            messages.to_vec(),
            n,
        );
        let mut out = match self.rt.block_on(fut) {
            Reply::Choices(c) => c,
            Reply::Failed(e) => return (0..n).map(|_| Err(e.clone())).collect(),
        };
        out.truncate(n as usize);
        self.n_honoured = Some(out.len() == n as usize);
        self.tally(&out);
        if out.len() < n as usize {
            let missing = n as usize - out.len();
            out.extend(self.each(&vec![messages.to_vec(); missing]));
        }
        out
    }

    /// Whether the endpoint honours `n` (None until a request with `n` > 1 was answered).
    pub fn n_honoured(&self) -> Option<bool> {
        self.n_honoured
    }

    /// One single-choice request per conversation, `concurrency` at a time.
    fn each(&mut self, conversations: &[Vec<Message>]) -> Vec<Result<Proposal, ProposeError>> {
        let conc = self.cfg.concurrency.max(1);
        let (http, url, key, cfg) = (
            self.http.clone(),
            self.url(),
            self.key.clone(),
            self.cfg.clone(),
        );
        let convs = conversations.to_vec();
        let out = self.rt.block_on(async move {
            let sem = std::sync::Arc::new(tokio::sync::Semaphore::new(conc));
            let mut set = tokio::task::JoinSet::new();
            for (k, msgs) in convs.into_iter().enumerate() {
                let (http, url, key, cfg, sem) = (
                    http.clone(),
                    url.clone(),
                    key.clone(),
                    cfg.clone(),
                    sem.clone(),
                );
                set.spawn(async move {
                    let _permit = sem.acquire_owned().await;
                    let one = match chat(http, url, key, cfg, msgs, 1).await {
                        Reply::Choices(c) => c
                            .into_iter()
                            .next()
                            .unwrap_or_else(|| Err(err("the endpoint returned no choice"))),
                        Reply::Failed(e) => Err(e),
                    };
                    (k, one)
                });
            }
            let mut out: Vec<Option<Result<Proposal, ProposeError>>> =
                vec![None; conversations.len()];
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

/// What one chat-completions exchange gave: the choices the endpoint returned (as many as it
/// did), or why there were none.
#[derive(Clone, Debug)]
pub enum Reply {
    /// Each returned choice, or why it cannot be used.
    Choices(Vec<Result<Proposal, ProposeError>>),
    /// The exchange failed as a whole.
    Failed(ProposeError),
}

async fn chat(
    http: reqwest::Client,
    url: String,
    key: Option<String>,
    cfg: LlmConfig,
    messages: Vec<Message>,
    n: u32,
) -> Reply {
    let mut body =
        json!({"model": cfg.model, "messages": messages, "temperature": cfg.temperature, "n": n});
    if let Some(m) = cfg.max_tokens {
        body["max_tokens"] = json!(m);
    }
    let all_err = Reply::Failed;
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
                    return parse_reply(&text);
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

/// Parses a chat-completions reply into its choices. A choice cut at the token limit is kept
/// (marked truncated): its code may have closed before the cut.
pub fn parse_reply(text: &str) -> Reply {
    let v: Value = match serde_json::from_str(text) {
        Ok(v) => v,
        Err(e) => {
            let snippet: String = text.chars().take(200).collect();
            return Reply::Failed(err(format!(
                "the endpoint's reply is not JSON ({e}): {snippet}"
            )));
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
        return Reply::Failed(err(format!("the endpoint's reply has no `choices`{msg}")));
    };
    Reply::Choices(
        choices
            .iter()
            .map(|c| {
                let content = c
                    .pointer("/message/content")
                    .and_then(Value::as_str)
                    .ok_or_else(|| err("a choice has no message content"))?;
                if content.trim().is_empty() {
                    return Err(err("the reply is empty"));
                }
                Ok(Proposal {
                    reply: content.to_string(),
                    usage,
                    truncated: c.get("finish_reason").and_then(Value::as_str) == Some("length"),
                })
            })
            .collect(),
    )
}

/// One request at a time from any thread (see [`crate::proposers::Asker`]): each call runs on a
/// runtime and client of its own, so calls from several threads never share a connection pool.
struct LlmAsker {
    cfg: LlmConfig,
    key: Option<String>,
    url: String,
}

impl crate::proposers::Asker for LlmAsker {
    fn ask(&self, messages: &[Message]) -> Result<Proposal, ProposeError> {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .map_err(|e| err(format!("cannot start the HTTP runtime: {e}")))?;
        let http = reqwest::Client::builder()
            .timeout(Duration::from_secs(self.cfg.timeout_secs.max(1)))
            .build()
            .map_err(|e| err(format!("cannot build the HTTP client: {e}")))?;
        let fut = chat(
            http,
            self.url.clone(),
            self.key.clone(),
            self.cfg.clone(),
            messages.to_vec(),
            1,
        );
        match rt.block_on(fut) {
            Reply::Choices(c) => c
                .into_iter()
                .next()
                .unwrap_or_else(|| Err(err("the endpoint returned no choice"))),
            Reply::Failed(e) => Err(e),
        }
    }

    fn concurrency(&self) -> usize {
        self.cfg.concurrency.max(1)
    }
}

impl Proposer for Llm {
    fn describe(&self) -> String {
        format!("LLM `{}` at {}", self.cfg.model, self.cfg.base_url)
    }

    /// Streaming asks one request per sample: with `use_n` off, or once the endpoint has been
    /// seen to ignore `n` (every sample is then its own request anyway).
    fn asker(&self) -> Option<std::sync::Arc<dyn crate::proposers::Asker>> {
        (!self.cfg.use_n || self.n_honoured == Some(false)).then(|| {
            std::sync::Arc::new(LlmAsker {
                cfg: self.cfg.clone(),
                key: self.key.clone(),
                url: self.url(),
            }) as std::sync::Arc<dyn crate::proposers::Asker>
        })
    }

    fn propose(
        &mut self,
        request: &Request,
        indices: &[u32],
    ) -> Vec<Result<Proposal, ProposeError>> {
        self.complete(&request.messages, indices.len() as u32)
    }

    fn can_repair(&self) -> bool {
        true
    }

    fn repair(&mut self, conversations: &[Vec<Message>]) -> Vec<Result<Proposal, ProposeError>> {
        self.each(conversations)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replies_are_parsed_and_bad_ones_explained() {
        let good = r#"{"choices":[{"message":{"content":"a"},"finish_reason":"stop"},{"message":{"content":"b"},"finish_reason":"length"},{"message":{"content":" "}}],"usage":{"prompt_tokens":10,"completion_tokens":5}}"#;
        let Reply::Choices(r) = parse_reply(good) else {
            panic!("choices expected")
        };
        assert_eq!(r.len(), 3);
        let a = r[0].as_ref().unwrap();
        assert_eq!((a.reply.as_str(), a.truncated), ("a", false));
        assert_eq!(
            a.usage,
            Some(Usage {
                prompt_tokens: 10,
                completion_tokens: 5
            })
        );
        let b = r[1].as_ref().unwrap();
        assert_eq!((b.reply.as_str(), b.truncated), ("b", true));
        assert!(r[2].as_ref().unwrap_err().message.contains("empty"));
        let failed = |t: &str| match parse_reply(t) {
            Reply::Failed(e) => e.message,
            Reply::Choices(_) => panic!("failure expected for {t}"),
        };
        assert!(failed("<html>").contains("not JSON"));
        assert!(failed(r#"{"error":{"message":"bad key"}}"#).contains("bad key"));
    }
}
