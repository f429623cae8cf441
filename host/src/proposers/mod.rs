//! Proposers: where candidate rewards come from. One trait, [`Proposer`], and two kinds: the
//! deterministic offline proposer ([`offline`], no network, no key) and the client of an
//! OpenAI-compatible chat endpoint ([`llm`]); [`prompt`] builds what they are asked.

pub mod llm;
pub mod llm_check;
pub mod offline;
pub mod prompt;

use serde::{Deserialize, Serialize};

pub use offline::Offline;

/// A chat message.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Message {
    /// `system`, `user` or `assistant`.
    pub role: String,
    /// The text.
    pub content: String,
}

/// A unit shown to the proposer.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct UnitRef {
    /// Unit name.
    pub name: String,
    /// Standalone snippet.
    pub snippet: String,
    /// Mean score S.
    pub score: f64,
}

/// What a proposer is asked for: the prompt, and the same information as data for proposers
/// that do not read prose.
#[derive(Clone, Debug)]
pub struct Request {
    /// Task identifier.
    pub task: String,
    /// SD-KRE iteration, from 1.
    pub iteration: u32,
    /// The chat messages.
    pub messages: Vec<Message>,
    /// KB units the prompt shows (SD-KRE mode).
    pub units: Vec<UnitRef>,
    /// The best reward so far (Eureka mode).
    pub best_source: Option<String>,
}

/// Token counts reported by an LLM endpoint.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Usage {
    /// Prompt tokens.
    pub prompt_tokens: u64,
    /// Completion tokens.
    pub completion_tokens: u64,
}

/// One proposed candidate.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Proposal {
    /// The reply text (code in a fenced block).
    pub reply: String,
    /// Token usage, when the proposer reports it (shared by the samples of one request).
    pub usage: Option<Usage>,
    /// The reply stopped at the token limit; its code is still used when its block closed.
    #[serde(default)]
    pub truncated: bool,
}

/// Why a proposal failed.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{message}")]
pub struct ProposeError {
    /// The `error[CATEGORY]` name: `llm` for an endpoint's failures, `propose` for the offline
    /// proposer's.
    pub category: String,
    /// What happened.
    pub message: String,
}

impl ProposeError {
    /// A failure of an LLM endpoint (category `llm`).
    pub fn llm(message: impl Into<String>) -> ProposeError {
        ProposeError {
            category: "llm".into(),
            message: message.into(),
        }
    }

    /// A failure of the offline proposer (category `propose`).
    pub fn offline(message: impl Into<String>) -> ProposeError {
        ProposeError {
            category: "propose".into(),
            message: message.into(),
        }
    }
}

/// Asks for one reply at a time, from any thread: what streaming needs of a proposer whose
/// samples are separate requests (an LLM endpoint asked without `n`), so each candidate's
/// repair and training can start as soon as its own reply is in.
pub trait Asker: Send + Sync {
    /// One reply to `messages` (a prompt, or a conversation ending in a repair request).
    fn ask(&self, messages: &[Message]) -> Result<Proposal, ProposeError>;
    /// Requests in flight at once.
    fn concurrency(&self) -> usize;
}

/// A source of candidate rewards.
pub trait Proposer: Send {
    /// An [`Asker`] for streaming, when this proposer's samples are separate requests (none by
    /// default: the proposer answers whole batches).
    fn asker(&self) -> Option<std::sync::Arc<dyn Asker>> {
        None
    }

    /// A one-line description for logs and summaries.
    fn describe(&self) -> String;
    /// Proposes the candidates numbered `indices` for `request`.
    fn propose(
        &mut self,
        request: &Request,
        indices: &[u32],
    ) -> Vec<Result<Proposal, ProposeError>>;

    /// Whether [`Proposer::repair`] can answer a follow-up turn (a language model can; the
    /// offline proposer cannot).
    fn can_repair(&self) -> bool {
        false
    }

    /// One reply to each conversation: a candidate's prompt, its reply and a message with its
    /// errors, asking for a corrected reward.
    fn repair(&mut self, conversations: &[Vec<Message>]) -> Vec<Result<Proposal, ProposeError>> {
        conversations
            .iter()
            .map(|_| {
                Err(ProposeError::offline(
                    "this proposer cannot repair a candidate",
                ))
            })
            .collect()
    }
}
