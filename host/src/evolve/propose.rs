//! Stage 2 of an iteration: proposing the candidates that have neither a result nor a saved
//! reply. Replies are saved as they come (`reply.md`, `usage.json`), so a resumed run never asks
//! twice; in human mode the "reply" is the baseline reward itself.

use super::dir::{cand_dir, read_json, read_text, write_bytes, write_json};
use super::{CandidateError, EvolveError, Mode, PromptFile, ReplyMeta, Run, Stage};
use crate::proposers::{Proposal, ProposeError, Proposer, Request};

/// A reply as the candidate stages see it.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct ReplyText {
    /// The text, as the proposer wrote it.
    pub text: String,
    /// It stopped at the token limit.
    pub truncated: bool,
}

/// A candidate's reply, or why proposing it failed.
pub(super) type Reply = Result<ReplyText, CandidateError>;

impl Run {
    /// The replies of the candidates listed in `todo` (those without a result), proposing the
    /// ones that have no saved reply.
    pub(super) fn propose_stage(
        &self,
        proposer: &mut dyn Proposer,
        i: u32,
        prompt: &PromptFile,
        todo: &[u32],
    ) -> Result<Vec<(u32, Reply)>, EvolveError> {
        let cfg = &self.config;
        let mut replies = Vec::new();
        let mut missing = Vec::new();
        for &j in todo {
            match self.saved_reply(i, j)? {
                Some(r) => replies.push((j, Ok(r))),
                None => missing.push(j),
            }
        }
        if missing.is_empty() {
            return Ok(replies);
        }
        let proposals: Vec<Result<Proposal, ProposeError>> = if cfg.mode.is_baseline() {
            let reply = self.baseline_reply()?;
            missing
                .iter()
                .map(|_| {
                    Ok(Proposal {
                        reply: reply.clone(),
                        usage: None,
                        truncated: false,
                    })
                })
                .collect()
        } else {
            let req = Request {
                task: cfg.task.clone(),
                iteration: i,
                messages: prompt.messages.clone(),
                units: prompt.units.clone(),
                best_source: prompt.best_source.clone(),
            };
            proposer.propose(&req, &missing)
        };
        for (&j, p) in missing.iter().zip(proposals) {
            replies.push((j, self.save_proposal(i, j, p)?));
        }
        replies.sort_by_key(|(j, _)| *j);
        Ok(replies)
    }

    /// Candidate `j`'s reply saved by an earlier run, if any.
    pub(super) fn saved_reply(&self, i: u32, j: u32) -> Result<Option<ReplyText>, EvolveError> {
        let cdir = cand_dir(&self.dir, i, j);
        let Some(text) = read_text(&cdir.join("reply.md"))? else {
            return Ok(None);
        };
        let meta: ReplyMeta = read_json(&cdir.join("usage.json"))?.unwrap_or_default();
        Ok(Some(ReplyText {
            text,
            truncated: meta.truncated,
        }))
    }

    /// Saves a proposal as candidate `j`'s reply (`reply.md`, `usage.json`), or turns its
    /// failure into the candidate's `propose` error.
    pub(super) fn save_proposal(
        &self,
        i: u32,
        j: u32,
        p: Result<Proposal, ProposeError>,
    ) -> Result<Reply, EvolveError> {
        let cdir = cand_dir(&self.dir, i, j);
        Ok(match p {
            Ok(p) => {
                write_bytes(&cdir.join("reply.md"), p.reply.as_bytes())?;
                if p.usage.is_some() || p.truncated {
                    write_json(&cdir.join("usage.json"), &meta_of(&p))?;
                }
                Ok(ReplyText {
                    text: p.reply,
                    truncated: p.truncated,
                })
            }
            Err(e) => Err(CandidateError {
                stage: Stage::Propose,
                category: e.category.clone(),
                message: e.message,
            }),
        })
    }

    /// What human mode trains, as a reply: the baseline's source, or a note naming the
    /// component or composition (which has no source).
    fn baseline_reply(&self) -> Result<String, EvolveError> {
        let cfg = &self.config;
        Ok(match &cfg.baseline {
            Some(p) if p.extension().is_some_and(|e| e == "rs") => {
                let src = std::fs::read_to_string(p).map_err(|e| super::dir::io(e, p))?;
                format!(
                    "The baseline reward {}.\n\n```rust\n{src}```\n",
                    p.display()
                )
            }
            Some(p) => format!(
                "The baseline reward {} (a component or composition; no source).\n",
                p.display()
            ),
            None if cfg.mode == Mode::Sparse => {
                let src = super::compare::sparse::source(&cfg.task).ok_or_else(|| {
                    EvolveError::Config(format!("no sparse reward for {}", cfg.task))
                })?;
                format!(
                    "The task's own performance signal as the reward (sparse).\n\n```rust\n{src}```\n"
                )
            }
            None => {
                let (_, src) =
                    crate::compiler::native::human::for_task(&cfg.task).ok_or_else(|| {
                        EvolveError::Config(format!("no human reward for {}", cfg.task))
                    })?;
                format!("The task's human-designed reward.\n\n```rust\n{src}```\n")
            }
        })
    }
}

/// What `usage.json` records of a proposal.
pub(super) fn meta_of(p: &Proposal) -> ReplyMeta {
    ReplyMeta {
        prompt_tokens: p.usage.map(|u| u.prompt_tokens),
        completion_tokens: p.usage.map(|u| u.completion_tokens),
        truncated: p.truncated,
    }
}
