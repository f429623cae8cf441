//! Stage 2b of an iteration: repair rounds. Every reply is taken through what the candidate
//! stage will do before training (extract, normalise, validate, compile); one that fails goes
//! back to the model in the same conversation with its errors, and the corrected reply
//! (`repair_N.md`, with the message that asked for it in `repair_N.request.md`) replaces it. Up
//! to `repair_rounds` rounds; only proposers that can answer a follow-up turn take part.

use super::candidate::build_reply;
use super::dir::{cand_dir, read_json, read_text, write_bytes, write_json};
use super::propose::{Reply, ReplyText, meta_of};
use super::{CandidateError, EvolveError, PromptFile, ReplyMeta, Run};
use crate::compiler::{Compiler, Target};
use crate::proposers::{Message, Proposal, ProposeError, Proposer};

/// A reply after its repair rounds, with the errors each round was asked to fix.
pub(super) struct Repaired {
    /// The reply to build the candidate from.
    pub(super) reply: Reply,
    /// The errors the rounds addressed, in order.
    pub(super) repairs: Vec<CandidateError>,
}

/// One candidate's conversation so far.
pub(super) struct Thread {
    pub(super) j: u32,
    pub(super) messages: Vec<Message>,
    pub(super) reply: ReplyText,
    pub(super) repairs: Vec<CandidateError>,
    /// Still failing, with this error.
    failing: Option<CandidateError>,
}

impl Thread {
    /// Candidate `j`'s conversation: the prompt and its first reply.
    pub(super) fn new(j: u32, prompt: &PromptFile, reply: ReplyText) -> Thread {
        let mut messages = prompt.messages.clone();
        messages.push(Message {
            role: "assistant".into(),
            content: reply.text.clone(),
        });
        Thread {
            j,
            messages,
            reply,
            repairs: Vec::new(),
            failing: None,
        }
    }

    /// The thread as the candidate stage takes it.
    pub(super) fn repaired(self) -> Repaired {
        Repaired {
            reply: Ok(self.reply),
            repairs: self.repairs,
        }
    }
}

impl Run {
    /// Runs the repair rounds over `replies` (a candidate whose proposal failed is passed on).
    pub(super) fn repair_stage(
        &self,
        proposer: &mut dyn Proposer,
        i: u32,
        prompt: &PromptFile,
        replies: Vec<(u32, Reply)>,
        target: &Target,
        compiler: &Compiler,
    ) -> Result<Vec<(u32, Repaired)>, EvolveError> {
        let rounds = self.config.repair_rounds;
        let mut out: Vec<(u32, Repaired)> = Vec::new();
        let mut threads: Vec<Thread> = Vec::new();
        for (j, reply) in replies {
            match reply {
                Ok(r) if rounds > 0 && proposer.can_repair() => {
                    threads.push(Thread::new(j, prompt, r));
                }
                other => out.push((
                    j,
                    Repaired {
                        reply: other,
                        repairs: Vec::new(),
                    },
                )),
            }
        }
        for _round in 1..=rounds {
            for t in &mut threads {
                t.failing = self.check(&t.reply, prompt, target, compiler).err();
            }
            let asking: Vec<usize> = (0..threads.len())
                .filter(|&k| threads[k].failing.is_some())
                .collect();
            if asking.is_empty() {
                break;
            }
            // Replies saved by an earlier, interrupted run are used as they are.
            let mut to_ask = Vec::new();
            for &k in &asking {
                let t = &mut threads[k];
                let e = t.failing.clone().expect("failing");
                if !self.open_round(i, t, e)? {
                    to_ask.push(k);
                }
            }
            if to_ask.is_empty() {
                continue;
            }
            let conversations: Vec<Vec<Message>> = to_ask
                .iter()
                .map(|&k| threads[k].messages.clone())
                .collect();
            let answers = proposer.repair(&conversations);
            for (&k, answer) in to_ask.iter().zip(answers) {
                self.take_answer(i, &mut threads[k], answer)?;
            }
        }
        out.extend(threads.into_iter().map(|t| (t.j, t.repaired())));
        out.sort_by_key(|(j, _)| *j);
        Ok(out)
    }

    /// Opens the next repair round of a thread failing with `e`: the request is written and
    /// added to the conversation. True when an earlier, interrupted run saved the answer, which
    /// is then taken in as it is; false when it must be asked.
    pub(super) fn open_round(
        &self,
        i: u32,
        t: &mut Thread,
        e: CandidateError,
    ) -> Result<bool, EvolveError> {
        let round = t.repairs.len() + 1;
        let cdir = cand_dir(&self.dir, i, t.j);
        let request = crate::proposers::prompt::repair(&e.category, &e.message);
        write_bytes(
            &cdir.join(format!("repair_{round}.request.md")),
            request.as_bytes(),
        )?;
        t.messages.push(Message {
            role: "user".into(),
            content: request,
        });
        t.repairs.push(e);
        let Some(text) = read_text(&cdir.join(format!("repair_{round}.md")))? else {
            return Ok(false);
        };
        let meta: ReplyMeta =
            read_json(&cdir.join(format!("repair_{round}.usage.json")))?.unwrap_or_default();
        t.reply = ReplyText {
            text,
            truncated: meta.truncated,
        };
        t.messages.push(Message {
            role: "assistant".into(),
            content: t.reply.text.clone(),
        });
        Ok(true)
    }

    /// Takes the answer to a thread's open repair round in (saved as `repair_N.md`).
    pub(super) fn take_answer(
        &self,
        i: u32,
        t: &mut Thread,
        answer: Result<Proposal, ProposeError>,
    ) -> Result<(), EvolveError> {
        let round = t.repairs.len();
        let cdir = cand_dir(&self.dir, i, t.j);
        match answer {
            Ok(p) => {
                write_bytes(&cdir.join(format!("repair_{round}.md")), p.reply.as_bytes())?;
                write_json(
                    &cdir.join(format!("repair_{round}.usage.json")),
                    &meta_of(&p),
                )?;
                t.messages.push(Message {
                    role: "assistant".into(),
                    content: p.reply.clone(),
                });
                t.reply = ReplyText {
                    text: p.reply,
                    truncated: p.truncated,
                };
            }
            // The endpoint failed to answer: the candidate keeps its last reply and its error,
            // and says why it was not repaired.
            Err(e) => {
                let last = t.repairs.pop().expect("a round is open");
                let mut kept = last.clone();
                kept.message = format!(
                    "{}\n(the repair request failed: {})",
                    last.message, e.message
                );
                t.repairs.push(kept);
                t.messages.pop();
            }
        }
        Ok(())
    }

    /// What the candidate stage would say of a reply before training: nothing when it compiles.
    pub(super) fn check(
        &self,
        reply: &ReplyText,
        prompt: &PromptFile,
        target: &Target,
        compiler: &Compiler,
    ) -> Result<(), CandidateError> {
        build_reply(reply, &prompt.units, target, compiler)?
            .result
            .map(|_| ())
    }
}
