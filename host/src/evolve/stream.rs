//! Streaming (`[search] stream`, on by default): with a proposer whose samples are separate
//! requests (an LLM endpoint asked without `n`), a candidate's checks, repair rounds and
//! training start as soon as its own reply is in, instead of after all K replies.
//!
//! Two groups of workers of the loop's one pool (`pool.rs`) share one board of work:
//! - askers (the endpoint's `concurrency`) send the requests in the order they were queued: first
//!   the candidates' proposals in candidate order, then each repair request as a check asks for
//!   it;
//! - builders (`jobs`) check a reply that came in (compile it as the candidate stage will) and
//!   either queue its repair request or, once it compiles or its rounds are used up, train it.
//!
//! Each candidate sees what the batch path gives it: the same requests (prompt, reply, repair
//! message), the same files (`reply.md`, `repair_N.*`, `work.json`, `result.json`) and the same
//! result for the same replies; the knowledge base is still updated in candidate order after
//! the whole iteration. Only the time the stages overlap changes.

use std::collections::{BTreeMap, VecDeque};
use std::sync::Arc;
use std::time::Instant;

use super::context::Ctx;
use super::dir::{cand_dir, write_json};
use super::executor::Work;
use super::pool::{Board, run_groups};
use super::propose::Reply;
use super::repair::{Repaired, Thread};
use super::{CandidateResult, EvolveError, Run};
use crate::proposers::{Asker, Message};

/// A request waiting for an asker.
enum Ask {
    /// Candidate `j`'s first reply.
    Propose(u32),
    /// The open repair round of candidate `j`'s conversation.
    Repair(u32, Vec<Message>),
}

/// A candidate whose latest reply is in, waiting for a builder.
enum Built {
    /// A reply without a conversation to repair (a failed proposal, or no repair rounds).
    Plain(u32, Reply),
    /// A conversation whose latest reply is to be checked.
    Talk(Thread),
}

#[derive(Default)]
struct Queues {
    asks: VecDeque<Ask>,
    built: VecDeque<Built>,
    /// Conversations waiting for their repair answer.
    waiting: BTreeMap<u32, Thread>,
    /// Candidates not finished yet.
    open: usize,
    results: Vec<(u32, CandidateResult)>,
    error: Option<EvolveError>,
    /// When the last answer came in, and when the first training started.
    last_answer: Option<Instant>,
    first_training: Option<Instant>,
}

/// When an iteration's stages happened, for its stage times.
pub(super) struct Timing {
    /// Seconds from the start until the last answer (proposal or repair) came in.
    pub(super) answers: f64,
    /// Seconds from the start until the first training started (none if nothing trained).
    pub(super) first_training: Option<f64>,
}

/// What every worker of one streamed iteration reads.
struct Stream<'a> {
    ctx: &'a Ctx<'a>,
    board: Board<Queues>,
    asker: Arc<dyn Asker>,
    /// Repair rounds per candidate, and whether replies are repaired at all.
    rounds: u32,
    repairs: bool,
}

fn fail(q: &mut Queues, e: EvolveError) {
    q.error.get_or_insert(e);
}

fn stopped(q: &Queues) -> bool {
    q.open == 0 || q.error.is_some() || crate::util::stop::requested()
}

impl Run {
    /// Iteration `i`'s candidates listed in `todo`, streamed: returns their results like the
    /// batch path's `execute`.
    pub(super) fn stream_stage(
        &self,
        ctx: &Ctx<'_>,
        asker: Arc<dyn Asker>,
        can_repair: bool,
        todo: &[u32],
    ) -> Result<(Vec<(u32, CandidateResult)>, Timing), EvolveError> {
        let (i, prompt) = (ctx.i, ctx.prompt);
        let start = Instant::now();
        let rounds = self.config.repair_rounds;
        let repairs = can_repair && rounds > 0;
        let mut q = Queues {
            open: todo.len(),
            ..Queues::default()
        };
        for &j in todo {
            match self.saved_reply(i, j)? {
                Some(r) if repairs => q.built.push_back(Built::Talk(Thread::new(j, prompt, r))),
                Some(r) => q.built.push_back(Built::Plain(j, Ok(r))),
                None => q.asks.push_back(Ask::Propose(j)),
            }
        }
        let st = Stream {
            ctx,
            board: Board::new(q),
            asker,
            rounds,
            repairs,
        };
        let askers = st.asker.concurrency().min(todo.len().max(1));
        run_groups(&[
            (askers, &|| self.ask_loop(&st)),
            (self.jobs(todo.len()), &|| self.build_loop(&st)),
        ]);
        let q = st.board.into_inner();
        if let Some(e) = q.error {
            return Err(e);
        }
        if crate::util::stop::requested() {
            return Err(EvolveError::Interrupted);
        }
        let since = |t: Option<Instant>| t.map(|t| t.duration_since(start).as_secs_f64());
        let timing = Timing {
            answers: since(q.last_answer).unwrap_or(0.0),
            first_training: since(q.first_training),
        };
        let mut results = q.results;
        results.sort_by_key(|(j, _)| *j);
        Ok((results, timing))
    }

    /// An asker: sends the queued requests in order and queues each answer for a builder.
    fn ask_loop(&self, st: &Stream<'_>) {
        let (i, prompt) = (st.ctx.i, st.ctx.prompt);
        while let Some(ask) = st.board.next(stopped, |q| q.asks.pop_front()) {
            let answer = match &ask {
                Ask::Propose(_) => st.asker.ask(&prompt.messages),
                Ask::Repair(_, messages) => st.asker.ask(messages),
            };
            st.board.update(|q| {
                q.last_answer = Some(Instant::now());
                match ask {
                    Ask::Propose(j) => match self.save_proposal(i, j, answer) {
                        Ok(Ok(r)) if st.repairs => {
                            q.built.push_back(Built::Talk(Thread::new(j, prompt, r)))
                        }
                        Ok(r) => q.built.push_back(Built::Plain(j, r)),
                        Err(e) => fail(q, e),
                    },
                    Ask::Repair(j, _) => {
                        let mut t = q.waiting.remove(&j).expect("a waiting conversation");
                        match self.take_answer(i, &mut t, answer) {
                            Ok(()) => q.built.push_back(Built::Talk(t)),
                            Err(e) => fail(q, e),
                        }
                    }
                }
            });
        }
    }

    /// A builder: checks each reply that came in, and either queues its repair request or,
    /// once it compiles or its rounds are used up, trains it.
    fn build_loop(&self, st: &Stream<'_>) {
        while let Some(built) = st.board.next(stopped, |q| q.built.pop_front()) {
            let (j, repaired) = match built {
                Built::Plain(j, reply) => (
                    j,
                    Repaired {
                        reply,
                        repairs: Vec::new(),
                    },
                ),
                Built::Talk(t) => match self.check_talk(st, t) {
                    Some(done) => done,
                    None => continue,
                },
            };
            self.train_streamed(st, j, repaired);
        }
    }

    /// A conversation's latest reply checked: the candidate to train, or `None` when a repair
    /// round was opened (its request queued, or its saved answer queued to be checked again).
    fn check_talk(&self, st: &Stream<'_>, mut t: Thread) -> Option<(u32, Repaired)> {
        let ctx = st.ctx;
        let failing = if t.repairs.len() < st.rounds as usize {
            self.check(&t.reply, ctx.prompt, ctx.target, ctx.tools.compiler)
                .err()
        } else {
            None
        };
        let e = match failing {
            None => return Some((t.j, t.repaired())),
            Some(e) => e,
        };
        let opened = self.open_round(ctx.i, &mut t, e);
        st.board.update(|q| match opened {
            // Answered by an earlier run: checked again.
            Ok(true) => q.built.push_back(Built::Talk(t)),
            Ok(false) => {
                q.asks.push_back(Ask::Repair(t.j, t.messages.clone()));
                q.waiting.insert(t.j, t);
            }
            Err(e) => fail(q, e),
        });
        None
    }

    /// Candidate `j` trained (its work recorded first), its result or error on the board.
    fn train_streamed(&self, st: &Stream<'_>, j: u32, repaired: Repaired) {
        let ctx = st.ctx;
        let work = Work {
            reply: repaired.reply,
            repairs: repaired.repairs,
        };
        let r =
            write_json(&cand_dir(&self.dir, ctx.i, j).join("work.json"), &work).and_then(|()| {
                st.board.update(|q| {
                    q.first_training.get_or_insert_with(Instant::now);
                });
                self.candidate_stage(ctx, j, work, 1)
            });
        st.board.update(|q| match r {
            Ok(res) => {
                q.results.push((j, res));
                q.open -= 1;
            }
            Err(e) => fail(q, e),
        });
    }

    /// Whether the run streams, and with what: a proposer with an [`Asker`], the loop's own
    /// modes (not human, which proposes nothing), the local executor and full budgets.
    pub(super) fn streams(&self, asker: Option<Arc<dyn Asker>>) -> Option<Arc<dyn Asker>> {
        (self.stream_refusal(asker.is_some()).is_none() && self.config.search.stream)
            .then_some(asker)
            .flatten()
    }

    /// Why a run with `stream = true` and a proposer that could stream (`asker`) proposes its
    /// replies in a batch instead, told once at the run's start rather than passed over.
    pub(super) fn stream_refusal(&self, asker: bool) -> Option<String> {
        let cfg = &self.config;
        if !(cfg.search.stream && asker) || cfg.mode.is_baseline() {
            return None;
        }
        let why = if cfg.executor.kind != super::ExecutorKind::Local {
            "the Slurm executor submits an iteration's candidates as jobs"
        } else if cfg.search.schedule != super::Schedule::Full {
            "successive halving ranks all of an iteration's candidates at each rung"
        } else if matches!(
            cfg.search.screen,
            super::ScreenMode::Order | super::ScreenMode::Drop
        ) {
            "search.screen = \"order\" or \"drop\" ranks all of an iteration's candidates \
             before any trains"
        } else {
            return None;
        };
        Some(format!(
            "[search] stream = true, but {why}: this run proposes each iteration's replies \
             before any trains (stream = false says so and silences this)"
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::super::{EvolveConfig, ExecutorKind, Run, Schedule};

    fn run(f: impl FnOnce(&mut EvolveConfig)) -> Run {
        let mut config = EvolveConfig::default();
        f(&mut config);
        Run {
            dir: "unused".into(),
            config,
            lock: None,
            lock_note: None,
        }
    }

    #[test]
    fn streaming_that_cannot_happen_is_told_and_not_passed_over() {
        let halving = run(|c| c.search.schedule = Schedule::Halving);
        let note = halving.stream_refusal(true).expect("told");
        assert!(note.contains("successive halving"), "{note}");
        let slurm = run(|c| c.executor.kind = ExecutorKind::Slurm);
        assert!(slurm.stream_refusal(true).unwrap().contains("Slurm"));
        // Nothing to tell: streaming happens, was turned off, or the proposer cannot stream.
        assert_eq!(run(|_| {}).stream_refusal(true), None);
        assert_eq!(halving.stream_refusal(false), None);
        assert_eq!(
            run(|c| {
                c.search.schedule = Schedule::Halving;
                c.search.stream = false;
            })
            .stream_refusal(true),
            None
        );
    }
}
