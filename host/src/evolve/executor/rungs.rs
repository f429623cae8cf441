//! Every schedule of the local executor: the candidates train through a plan of rungs
//! ([`crate::evolve::SearchConfig::plan`]). The full schedule is one rung at the whole budget;
//! successive halving (`[search] schedule = "halving"`) is several.
//!
//! A worker of the pool takes one candidate through one rung: at its first rung it decouples,
//! compiles and loads the reward and starts (or resumes) the training, then advances it to the
//! rung's iterations; at the last rung it scores the candidate and writes its `result.json` as
//! soon as it is done. Between rungs, the best `keep` fraction by the task's TPS goes on and the
//! rest stop and are scored on what they trained (`stopped_at_rung` in their `result.json`).
//! Trainings are [`crate::trainer::Session`]s kept in memory between rungs; a session advanced to
//! a rung and then further gives the rows of one trained there at once. A task file's own
//! `[trainer]` command is a one-rung plan's training: one process over the whole budget.
//!
//! With more than one rung, each rung's outcome is written as the iteration's `rungs.json` (the
//! rungs done and the candidates still going), and every training is resumable (`state.json` at
//! each rung), so a run stopped or killed mid-iteration resumes at the rung it was at: the
//! candidates that stopped keep their results, the ones going on continue from their checkpoints
//! (with fresh episodes, as any resumed training). With one rung, a candidate stopped part way
//! trains again on resume (no optimiser state is kept).

use std::path::PathBuf;
use std::time::Instant;

use super::Work;
use super::ranking::{Rungs, split_rung};
use crate::core::score::LogRow;
use crate::evolve::candidate::{Ready, error};
use crate::evolve::context::Ctx;
use crate::evolve::dir::{cand_dir, iter_dir, write_json};
use crate::evolve::pool::in_parallel;
use crate::evolve::screen::{dropped, screen_key};
use crate::evolve::{CandidateError, CandidateResult, Event, EvolveError, Run, ScreenMode, Stage};
use crate::trainer::{RunFiles, Session, TrainError};

/// Where a candidate's training begins.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Checkpoint {
    /// From zero.
    Fresh,
    /// From its checkpoint if it has one (a first rung: one may be there from a job that
    /// stopped part way).
    IfThere,
    /// From its checkpoint, which it must have (a later rung).
    Required,
}

/// How a candidate trains.
enum Training {
    /// sdkre's PPO, kept in memory between rungs.
    Ppo(Box<Session>),
    /// The task file's own trainer command (a one-rung plan): its rows once it has run.
    Command(Option<Vec<LogRow>>),
}

/// A candidate in training.
pub(super) struct Live {
    j: u32,
    cdir: PathBuf,
    res: CandidateResult,
    ready: Ready,
    training: Training,
}

impl Live {
    /// The candidate's index.
    pub(super) fn j(&self) -> u32 {
        self.j
    }

    /// The TPS of its training's last row (`None`: no row yet).
    fn tps(&self) -> Option<f64> {
        match &self.training {
            Training::Ppo(s) => s.log().last().map(|row| row.tps),
            Training::Command(rows) => rows.as_ref()?.last().map(|row| row.tps),
        }
    }
}

/// A candidate as a rung's worker takes it.
pub(super) enum Entry {
    /// Not begun: its work, and where its training starts.
    New(u32, Work, Checkpoint),
    /// Stopped at rung `.2` before its result was written (a resumed run): scored on its log.
    Stopped(u32, Work, u32),
    /// In training.
    Live(Box<Live>),
}

/// What a rung's worker made of a candidate.
pub(super) enum Step {
    /// Trained to the rung, with its TPS there, and going on unless the rung ranks it out.
    Reached(Live, Option<f64>),
    /// Trained to the plan's last rung: its result (written) and its TPS there.
    Finished(u32, CandidateResult, Option<f64>),
    /// Ended before the rung: failed, or stopped at an earlier one (its result, written).
    Ended(u32, CandidateResult),
}

/// One rung of a plan, as its worker sees it.
#[derive(Clone, Copy)]
pub(super) struct Rung {
    /// Iterations it trains to.
    pub(super) to: u64,
    /// Whether it is the plan's last (every candidate that reaches it is scored there).
    pub(super) last: bool,
    /// Whether trainings are resumable from their checkpoints (a plan of several rungs).
    pub(super) staged: bool,
    /// Threads each candidate's physics steps on.
    pub(super) threads: usize,
}

fn train_error(e: TrainError) -> CandidateError {
    error(Stage::Train, e.category(), e)
}

impl Run {
    /// Candidate `j`'s training, started or resumed from its checkpoint in `cdir`: the one
    /// place every schedule begins one. A checkpoint that should be there and cannot be read is
    /// not passed over in silence: the candidate trains from zero to the same budget, and its
    /// result's warnings (and an event) say why.
    fn start_or_resume(
        &self,
        ctx: &Ctx<'_>,
        j: u32,
        rung: Rung,
        ready: &Ready,
        from: Checkpoint,
        res: &mut CandidateResult,
    ) -> Result<Session, TrainError> {
        let cdir = cand_dir(&self.dir, ctx.i, j);
        let files = RunFiles {
            resumable: rung.staged,
            dir: cdir.clone(),
        };
        let fresh = || {
            Session::new(
                &self.training_config(ctx.i, j, rung.threads),
                ready.reward.as_ref(),
                "reward.wasm",
                Some(&files),
            )
        };
        if from == Checkpoint::Fresh {
            return fresh();
        }
        let present = cdir.join("state.json").exists();
        match crate::trainer::resume::open(&cdir) {
            Ok(r) => Session::resumed(r, ready.reward.as_ref(), &files),
            Err(e) if present || from == Checkpoint::Required => {
                let w = error(
                    Stage::Train,
                    "checkpoint",
                    format!(
                        "its checkpoint could not be read ({e}), so it trained again from zero \
                         to this rung's budget"
                    ),
                );
                ctx.event(Event::Note(format!("candidate {j}: {}", w.message)));
                res.warnings.push(w);
                fresh()
            }
            Err(_) => fresh(),
        }
    }

    /// The result of candidate `j` stopped at `rung` whose result was not written yet (a
    /// resumed run, or a Slurm rung job's candidate): begun again (its reward opened from the
    /// compile cache) and scored on the log of its checkpointed training.
    pub(super) fn score_stopped(
        &self,
        ctx: &Ctx<'_>,
        j: u32,
        w: Work,
        rung: u32,
    ) -> Result<CandidateResult, EvolveError> {
        let cdir = cand_dir(&self.dir, ctx.i, j);
        let (mut res, ready) = self.begin_candidate(ctx, j, w)?;
        let ready = match ready {
            Ok(r) => r,
            Err(e) => return self.end_candidate(&cdir, res, Err(e)),
        };
        let files = RunFiles {
            resumable: true,
            dir: cdir.clone(),
        };
        match crate::trainer::resume::open(&cdir)
            .and_then(|r| Session::resumed(r, ready.reward.as_ref(), &files))
        {
            Ok(s) => {
                self.finish_candidate(&ready, &s.report(), &mut res);
                res.stopped_at_rung = Some(rung);
                self.end_candidate(&cdir, res, Ok(()))
            }
            Err(e) => self.end_candidate(&cdir, res, Err(train_error(e))),
        }
    }

    /// A candidate begun: decoupled, compiled and loaded, its training started (or resumed
    /// `from` its checkpoint); or its result, when it cannot train.
    fn begin_training(
        &self,
        ctx: &Ctx<'_>,
        j: u32,
        w: Work,
        from: Checkpoint,
        rung: Rung,
    ) -> Result<Result<Live, CandidateResult>, EvolveError> {
        let cdir = cand_dir(&self.dir, ctx.i, j);
        let (mut res, ready) = self.begin_candidate(ctx, j, w)?;
        let mut ready = match ready {
            Ok(r) => r,
            Err(e) => return self.end_candidate(&cdir, res, Err(e)).map(Err),
        };
        // Screened whenever it is begun (a few milliseconds): a candidate resumed at a later
        // rung, here or in a Slurm job, writes the same verdict again.
        self.screen_candidate(ctx, &mut ready, &mut res);
        let training = match ctx.trainer {
            Some(_) => Training::Command(None),
            None => match self.start_or_resume(ctx, j, rung, &ready, from, &mut res) {
                Ok(s) => Training::Ppo(Box::new(s)),
                Err(e) => {
                    return self.end_candidate(&cdir, res, Err(train_error(e))).map(Err);
                }
            },
        };
        Ok(Ok(Live {
            j,
            cdir,
            res,
            ready,
            training,
        }))
    }

    /// Trains `l` to the rung's iterations.
    fn advance(&self, ctx: &Ctx<'_>, l: &mut Live, rung: Rung) -> Result<(), CandidateError> {
        let j = l.j;
        let t = Instant::now();
        let outcome = match &mut l.training {
            Training::Ppo(session) => {
                ctx.event(Event::Training {
                    candidate: j,
                    iterations: rung.to,
                });
                session
                    .advance(l.ready.reward.as_mut(), rung.to, &mut |row| {
                        ctx.event(Event::TrainStep {
                            candidate: j,
                            tps: row.tps,
                        })
                    })
                    .map_err(train_error)
            }
            Training::Command(rows) => {
                let trainer = ctx
                    .trainer
                    .expect("a command training has the task's trainer");
                let cfg = self.training_config(ctx.i, j, rung.threads);
                crate::trainer::command::CommandRun {
                    trainer,
                    task: &self.config.task,
                    reward: &l.cdir.join("reward.wasm"),
                    out: &l.cdir,
                    steps: cfg.steps,
                    seed: cfg.seed,
                    units: l.ready.reward.units(),
                }
                .run()
                .map(|r| *rows = Some(r))
                .map_err(|e| error(Stage::Train, e.category(), e))
            }
        };
        l.res.times.train += t.elapsed().as_secs_f64();
        outcome
    }

    /// Scores a candidate that trained to the end of its plan (or was ranked out at an earlier
    /// rung) and writes its result.
    fn finish_live(
        &self,
        ctx: &Ctx<'_>,
        mut l: Live,
        stopped_at: Option<u32>,
    ) -> Result<CandidateResult, EvolveError> {
        match &l.training {
            Training::Ppo(s) => self.finish_candidate(&l.ready, &s.report(), &mut l.res),
            Training::Command(rows) => {
                let rows = rows.clone().unwrap_or_default();
                self.finish_rows(&l.ready, rows, 0, &mut l.res)
            }
        }
        l.res.stopped_at_rung = stopped_at;
        let res = self.end_candidate(&l.cdir, l.res, Ok(()))?;
        ctx.event(Event::Candidate(&res));
        Ok(res)
    }

    /// One candidate through one rung: begun at its first, trained to the rung, and scored
    /// when the rung is the plan's last or its training fails.
    pub(super) fn rung_step(
        &self,
        ctx: &Ctx<'_>,
        entry: Entry,
        rung: Rung,
    ) -> Result<Step, EvolveError> {
        let ended = |j: u32, res: CandidateResult| {
            ctx.event(Event::Candidate(&res));
            Ok(Step::Ended(j, res))
        };
        let mut l = match entry {
            Entry::Live(l) => *l,
            Entry::New(j, w, from) => match self.begin_training(ctx, j, w, from, rung)? {
                Ok(l) => l,
                Err(res) => return ended(j, res),
            },
            Entry::Stopped(j, w, at) => return ended(j, self.score_stopped(ctx, j, w, at)?),
        };
        if let Err(e) = self.advance(ctx, &mut l, rung) {
            let j = l.j;
            let res = self.end_candidate(&l.cdir, l.res, Err(e))?;
            return ended(j, res);
        }
        let tps = l.tps();
        if rung.last {
            let j = l.j;
            let res = self.finish_live(ctx, l, None)?;
            return Ok(Step::Finished(j, res, tps));
        }
        Ok(Step::Reached(l, tps))
    }

    /// `screen = "order"` and `"drop"`: every candidate begun (compiled, loaded, screened and
    /// its training started) before any trains, then the best screened first; with `drop`, those
    /// below `screen_min` end here, untrained (their results in `out`).
    fn screened_first(
        &self,
        ctx: &Ctx<'_>,
        entries: Vec<Entry>,
        plan: &[u64],
        jobs: usize,
        threads: usize,
        out: &mut Vec<(u32, CandidateResult)>,
    ) -> Result<Vec<Entry>, EvolveError> {
        let rung = Rung {
            to: plan[0],
            last: plan.len() == 1,
            staged: plan.len() > 1,
            threads,
        };
        let begun = in_parallel(jobs, entries, |e| match e {
            Entry::New(j, w, from) => self.begin_training(ctx, j, w, from, rung).map(|b| (j, b)),
            _ => unreachable!("only new candidates are screened"),
        });
        if crate::util::stop::requested() {
            return Err(EvolveError::Interrupted);
        }
        let mut live = Vec::new();
        for b in begun.into_iter().map(|b| b.expect("every candidate began")) {
            match b? {
                (_, Ok(l)) => live.push(l),
                (j, Err(res)) => {
                    ctx.event(Event::Candidate(&res));
                    out.push((j, res));
                }
            }
        }
        live.sort_by(|a, b| {
            let (ka, kb) = (screen_key(&a.res), screen_key(&b.res));
            kb.total_cmp(&ka).then(a.j.cmp(&b.j))
        });
        let mut going = Vec::new();
        for mut l in live {
            let why = (self.config.search.screen == ScreenMode::Drop)
                .then(|| dropped(self.config.search.screen_min, &l.res))
                .flatten();
            match why {
                None => going.push(Entry::Live(Box::new(l))),
                Some(why) => {
                    if let Some(s) = &mut l.res.screen {
                        s.dropped = true;
                    }
                    let e = error(Stage::Screen, "screened", why);
                    let res = self.end_candidate(&l.cdir, l.res, Err(e))?;
                    ctx.event(Event::Candidate(&res));
                    out.push((l.j, res));
                }
            }
        }
        Ok(going)
    }

    /// The iteration's candidates through `plan` (iterations per rung), `jobs` at a time, each
    /// candidate's physics on `threads`. After a stop request no candidate starts; those
    /// running stop themselves.
    pub(super) fn run_rungs(
        &self,
        ctx: &Ctx<'_>,
        work: Vec<(u32, Work)>,
        plan: &[u64],
        jobs: usize,
        threads: usize,
    ) -> Result<Vec<(u32, CandidateResult)>, EvolveError> {
        let staged = plan.len() > 1;
        let rungs_file = iter_dir(&self.dir, ctx.i).join("rungs.json");
        let mut rungs = if staged {
            Rungs::load(&rungs_file, plan, Vec::new())?
        } else {
            Rungs::fresh(plan, Vec::new())
        };
        let resuming = rungs.done > 0;
        let mut entries: Vec<Entry> = work
            .into_iter()
            .map(|(j, w)| {
                if !resuming {
                    Entry::New(j, w, Checkpoint::Fresh)
                } else if rungs.alive.contains(&j) {
                    Entry::New(j, w, Checkpoint::Required)
                } else {
                    Entry::Stopped(j, w, rungs.done as u32)
                }
            })
            .collect();
        let search = &self.config.search;
        let mut out = Vec::new();
        if !resuming && matches!(search.screen, ScreenMode::Order | ScreenMode::Drop) {
            entries = self.screened_first(ctx, entries, plan, jobs, threads, &mut out)?;
        }
        for (index, &to) in plan.iter().enumerate().skip(rungs.done) {
            let rung = Rung {
                to,
                last: index + 1 == plan.len(),
                staged,
                threads,
            };
            let stepped = in_parallel(jobs, std::mem::take(&mut entries), |e| {
                self.rung_step(ctx, e, rung)
            });
            if crate::util::stop::requested() {
                return Err(EvolveError::Interrupted);
            }
            let mut reached = Vec::new();
            for step in stepped.into_iter().map(|s| s.expect("every candidate ran")) {
                match step? {
                    Step::Reached(l, tps) => {
                        rungs.tps.push((index + 1, l.j, tps));
                        reached.push((l, tps));
                    }
                    Step::Finished(j, res, tps) => {
                        rungs.tps.push((index + 1, j, tps));
                        out.push((j, res));
                    }
                    Step::Ended(j, res) => out.push((j, res)),
                }
            }
            let (going, stopped) = split_rung(search, rung.last, reached, |(l, tps)| (l.j, *tps));
            for (l, _) in stopped {
                let j = l.j;
                out.push((j, self.finish_live(ctx, l, Some(index as u32 + 1))?));
            }
            entries = going
                .into_iter()
                .map(|(l, _)| Entry::Live(Box::new(l)))
                .collect();
            rungs.done = index + 1;
            rungs.alive = entries
                .iter()
                .filter_map(|e| match e {
                    Entry::Live(l) => Some(l.j),
                    _ => None,
                })
                .collect();
            rungs.alive.sort_unstable();
            if staged {
                write_json(&rungs_file, &rungs)?;
            }
        }
        out.sort_by_key(|(j, _)| *j);
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use crate::evolve::SearchConfig;

    #[test]
    fn the_full_schedule_is_one_rung_at_the_whole_budget() {
        let mut search = SearchConfig::default();
        assert_eq!(search.plan(40), vec![40]);
        search.schedule = crate::evolve::Schedule::Halving;
        assert_eq!(search.plan(40), vec![5, 10, 20, 40]);
        assert_eq!(search.plan(40), search.rung_iterations(40));
    }
}
