//! Successive halving on the local executor (`[search] schedule = "halving"`).
//!
//! Every candidate is decoupled, compiled and loaded, then its training is a
//! [`crate::trainer::Session`] kept in memory: all of them advance to the first rung (`jobs` at a
//! time), the best `keep` fraction by the task's TPS there goes on, the rest stop and are scored
//! on what they trained (`stopped_at_rung` in their `result.json`), and so on to the full
//! budget. A session advanced to a rung and then further gives the rows of one trained there at
//! once.
//!
//! Each rung's outcome is written as the iteration's `rungs.json` (the rungs done and the
//! candidates still going), and every training is resumable (`state.json` at each rung), so a
//! run stopped or killed mid-iteration resumes at the rung it was at: the candidates that
//! stopped keep their results, the ones going on continue from their checkpoints (with fresh
//! episodes, as any resumed training).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::Work;
use crate::evolve::candidate::{Ready, error};
use crate::evolve::context::Ctx;
use crate::evolve::dir::{cand_dir, iter_dir, read_json, write_json};
use crate::evolve::pool::in_parallel;
use crate::evolve::{
    CandidateError, CandidateResult, Event, EvolveError, Run, SearchConfig, Stage,
};
use crate::trainer::{RunFiles, Session, TrainError};

/// An iteration's progress through the rungs (`iter_NN/rungs.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Rungs {
    /// Rungs finished.
    pub done: usize,
    /// Iterations each rung trains to.
    pub until: Vec<u64>,
    /// The candidates going on after the last rung finished.
    pub alive: Vec<u32>,
    /// Each rung's TPS of every candidate that trained to it: (rung, candidate, TPS; `None`
    /// when its training wrote no row).
    pub tps: Vec<(usize, u32, Option<f64>)>,
}

impl Rungs {
    /// The record of iteration `i` in `file`, or a fresh one for the schedule `until`; a
    /// record written for another schedule is refused (its rungs' TPS would not compare).
    pub(super) fn load(file: &Path, until: &[u64], alive: Vec<u32>) -> Result<Rungs, EvolveError> {
        match read_json::<Rungs>(file)? {
            Some(r) if r.until != until => Err(EvolveError::Config(format!(
                "{}: its rungs train to {:?} iterations, this run's [search] and [train] to \
                 {until:?}: resume with the settings the run began with",
                file.display(),
                r.until
            ))),
            Some(r) => Ok(r),
            None => Ok(Rungs {
                done: 0,
                until: until.to_vec(),
                alive,
                tps: Vec::new(),
            }),
        }
    }
}

/// A rung's order: the best TPS first, a candidate without one last, ties by the lower
/// candidate index (the same on every executor).
pub(super) fn rung_order(a: (u32, Option<f64>), b: (u32, Option<f64>)) -> std::cmp::Ordering {
    let key = |t: Option<f64>| t.unwrap_or(f64::NEG_INFINITY);
    key(b.1)
        .total_cmp(&key(a.1))
        .then(a.1.is_none().cmp(&b.1.is_none()))
        .then(a.0.cmp(&b.0))
}

/// Ranks the candidates that trained to a rung (`key`: each one's index and TPS there) and
/// splits them into those going on, best first, and those stopping: the one ranking of every
/// executor. At the last rung all stop.
pub(super) fn split_rung<T>(
    search: &SearchConfig,
    last: bool,
    mut trained: Vec<T>,
    key: impl Fn(&T) -> (u32, Option<f64>),
) -> (Vec<T>, Vec<T>) {
    trained.sort_by(|a, b| rung_order(key(a), key(b)));
    let kept = if last { 0 } else { search.kept(trained.len()) };
    let stopped = trained.split_off(kept.min(trained.len()));
    (trained, stopped)
}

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

/// A candidate in training.
struct Live {
    j: u32,
    cdir: PathBuf,
    res: CandidateResult,
    ready: Ready,
    session: Session,
}

fn train_error(e: TrainError) -> CandidateError {
    error(Stage::Train, e.category(), e)
}

impl Run {
    /// Candidate `j`'s training, started or resumed from its checkpoint in `cdir`: the one
    /// place every schedule begins one. A checkpoint that should be there and cannot be read is
    /// not passed over in silence: the candidate trains from zero to the same budget, and its
    /// result's warnings (and an event) say why.
    pub(super) fn start_or_resume(
        &self,
        ctx: &Ctx<'_>,
        j: u32,
        threads: usize,
        ready: &Ready,
        from: Checkpoint,
        res: &mut CandidateResult,
    ) -> Result<Session, TrainError> {
        let cdir = cand_dir(&self.dir, ctx.i, j);
        let files = RunFiles {
            resumable: true,
            dir: cdir.clone(),
        };
        let fresh = || {
            Session::new(
                &self.training_config(ctx.i, j, threads),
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

    /// The result of a candidate stopped at `rung`, scored on the log of its checkpointed
    /// training in `cdir` (both executors' schedules stop candidates so).
    pub(super) fn finish_stopped_at(
        &self,
        cdir: &std::path::Path,
        mut res: CandidateResult,
        ready: &Ready,
        rung: u32,
    ) -> Result<CandidateResult, EvolveError> {
        let files = RunFiles {
            resumable: true,
            dir: cdir.to_path_buf(),
        };
        match crate::trainer::resume::open(cdir)
            .and_then(|r| Session::resumed(r, ready.reward.as_ref(), &files))
        {
            Ok(s) => {
                self.finish_candidate(ready, &s.report(), &mut res);
                res.stopped_at_rung = Some(rung);
                self.end_candidate(cdir, res, Ok(()))
            }
            Err(e) => self.end_candidate(cdir, res, Err(train_error(e))),
        }
    }

    /// The iteration's candidates by successive halving, in threads of this process.
    pub(super) fn run_halving(
        &self,
        ctx: &Ctx<'_>,
        work: Vec<(u32, Work)>,
    ) -> Result<Vec<(u32, CandidateResult)>, EvolveError> {
        let i = ctx.i;
        let jobs = self.jobs(work.len());
        let search = &self.config.search;
        let rungs_file = iter_dir(&self.dir, i).join("rungs.json");
        let until = search.rung_iterations(self.config.train.iterations());
        let mut rungs = Rungs::load(&rungs_file, &until, Vec::new())?;
        let resuming = rungs.done > 0;
        // Decouple, compile and load every candidate, and start (or resume) its training.
        let begun = in_parallel(jobs, work, |(j, w)| (j, self.begin_candidate(ctx, j, w)));
        if crate::util::stop::requested() {
            return Err(EvolveError::Interrupted);
        }
        let mut out = Vec::new();
        let mut live = Vec::new();
        for (j, begun) in begun.into_iter().map(|b| b.expect("every candidate began")) {
            let (mut res, ready) = begun?;
            let cdir = cand_dir(&self.dir, i, j);
            let ready = match ready {
                Ok(r) => r,
                Err(e) => {
                    out.push((j, self.end_candidate(&cdir, res, Err(e))?));
                    continue;
                }
            };
            if resuming && !rungs.alive.contains(&j) {
                // Stopped at an earlier rung before its result was written: scored on its log.
                let res = self.finish_stopped_at(&cdir, res, &ready, rungs.done as u32)?;
                out.push((j, res));
                continue;
            }
            let from = if resuming {
                Checkpoint::Required
            } else {
                Checkpoint::Fresh
            };
            match self.start_or_resume(ctx, j, 1, &ready, from, &mut res) {
                Ok(session) => live.push(Live {
                    j,
                    cdir,
                    res,
                    ready,
                    session,
                }),
                Err(e) => out.push((j, self.end_candidate(&cdir, res, Err(train_error(e)))?)),
            }
        }
        for r in rungs.done..until.len() {
            let to = until[r];
            let advanced = in_parallel(jobs, std::mem::take(&mut live), |mut l: Live| {
                ctx.event(Event::Training {
                    candidate: l.j,
                    iterations: to,
                });
                let t = std::time::Instant::now();
                let j = l.j;
                let outcome = l
                    .session
                    .advance(l.ready.reward.as_mut(), to, &mut |row| {
                        ctx.event(Event::TrainStep {
                            candidate: j,
                            tps: row.tps,
                        })
                    })
                    .map_err(train_error);
                l.res.times.train += t.elapsed().as_secs_f64();
                (l, outcome)
            });
            if crate::util::stop::requested() {
                return Err(EvolveError::Interrupted);
            }
            let mut trained = Vec::new();
            for (l, outcome) in advanced
                .into_iter()
                .map(|a| a.expect("every candidate ran"))
            {
                match outcome {
                    Ok(()) => trained.push(l),
                    Err(e) if e.interrupted() => return Err(EvolveError::Interrupted),
                    Err(e) => {
                        let res = self.end_candidate(&l.cdir, l.res, Err(e))?;
                        ctx.event(Event::Candidate(&res));
                        out.push((l.j, res));
                    }
                }
            }
            let tps = |l: &Live| l.session.log().last().map(|row| row.tps);
            for l in &trained {
                rungs.tps.push((r + 1, l.j, tps(l)));
            }
            let last = r + 1 == until.len();
            let (going, stopped) = split_rung(search, last, trained, |l| (l.j, tps(l)));
            for mut l in stopped {
                let report = l.session.report();
                self.finish_candidate(&l.ready, &report, &mut l.res);
                if !last {
                    l.res.stopped_at_rung = Some(r as u32 + 1);
                }
                let res = self.end_candidate(&l.cdir, l.res, Ok(()))?;
                ctx.event(Event::Candidate(&res));
                out.push((l.j, res));
            }
            live = going;
            rungs.done = r + 1;
            rungs.alive = live.iter().map(|l| l.j).collect();
            rungs.alive.sort_unstable();
            write_json(&rungs_file, &rungs)?;
        }
        out.sort_by_key(|(j, _)| *j);
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_rung_ranks_by_tps_with_no_tps_last_and_ties_by_index() {
        let mut v = [
            (3, None),
            (2, Some(1.0)),
            (0, Some(5.0)),
            (1, Some(1.0)),
            (4, None),
        ];
        v.sort_by(|a, b| rung_order(*a, *b));
        let order: Vec<u32> = v.iter().map(|(j, _)| *j).collect();
        assert_eq!(order, [0, 1, 2, 3, 4]);
        // A TPS of f64::MIN still ranks above none at all.
        assert_eq!(
            rung_order((1, Some(f64::MIN)), (0, None)),
            std::cmp::Ordering::Less
        );
    }

    #[test]
    fn a_candidate_without_tps_reads_back_and_another_schedule_is_refused() {
        let d = tempfile::tempdir().unwrap();
        let file = d.path().join("rungs.json");
        let r = Rungs {
            done: 1,
            until: vec![2, 6],
            alive: vec![0],
            tps: vec![(1, 0, Some(3.5)), (1, 1, None)],
        };
        write_json(&file, &r).unwrap();
        assert_eq!(Rungs::load(&file, &[2, 6], Vec::new()).unwrap(), r);
        let e = Rungs::load(&file, &[3, 6], Vec::new()).unwrap_err();
        assert!(
            matches!(&e, EvolveError::Config(m) if m.contains("[2, 6]") && m.contains("[3, 6]")),
            "{e}"
        );
        let fresh = Rungs::load(&d.path().join("none.json"), &[3, 6], vec![7]).unwrap();
        assert_eq!(
            (fresh.done, fresh.until, fresh.alive),
            (0, vec![3, 6], vec![7])
        );
    }
}
