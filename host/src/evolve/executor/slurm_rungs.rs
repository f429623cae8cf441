//! Every schedule on the Slurm executor: one job per rung and candidate, through the same plan of
//! rungs as the local executor ([`super::rungs`]). The full schedule's one rung is a job per
//! candidate running `sdkre candidate DIR ITER CAND` (the whole budget, no checkpoints kept).
//!
//! Under successive halving, each job runs `sdkre candidate DIR ITER CAND --until N`, which trains the candidate from its
//! checkpoint (`state.json`; none at the first rung) to `N` iterations, checkpoints, and writes
//! `rung.json` (the iterations and the TPS reached), or at the last rung its `result.json`. The
//! coordinator ranks the candidates at each rung as the local schedule does
//! ([`super::halving`]), scores the stopped ones from their logs here (their `result.json` with
//! `stopped_at_rung`), and submits the next rung's jobs for the rest; `rungs.json` records the
//! progress, so a resumed run goes on at the rung it was at (re-attaching to that rung's jobs).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::Work;
use super::ranking::{Rungs, split_rung};
use super::rungs::{Checkpoint, Entry, Rung, Step};
use crate::evolve::context::Ctx;
use crate::evolve::dir::{cand_dir, io, iter_dir, read_json, read_result, write_json};
use crate::evolve::{CandidateResult, Event, EvolveError, Run};

/// `cand_MM/rung.json`: how far a rung job trained the candidate.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RungRecord {
    /// Iterations trained.
    pub until: u64,
    /// The TPS of the last of them (`None`: its training wrote no row).
    pub tps: Option<f64>,
}

/// The TPS candidate `j` reached at `to` iterations or beyond, when its rung job wrote it.
pub(super) fn reached(
    dir: &std::path::Path,
    i: u32,
    j: u32,
    to: u64,
) -> Result<Option<Option<f64>>, EvolveError> {
    let r: Option<RungRecord> = read_json(&cand_dir(dir, i, j).join("rung.json"))?;
    Ok(r.filter(|r| r.until >= to).map(|r| r.tps))
}

impl Run {
    /// The iteration's candidates through `plan` (iterations per rung), one Slurm job per rung
    /// and candidate.
    pub(super) fn run_slurm_rungs(
        &self,
        ctx: &Ctx<'_>,
        work: Vec<(u32, Work)>,
        plan: &[u64],
    ) -> Result<Vec<(u32, CandidateResult)>, EvolveError> {
        let i = ctx.i;
        let search = &self.config.search;
        let rungs_file = iter_dir(&self.dir, i).join("rungs.json");
        let staged = plan.len() > 1;
        let all: Vec<u32> = work.iter().map(|(j, _)| *j).collect();
        let mut rungs = if staged {
            Rungs::load(&rungs_file, plan, all.clone())?
        } else {
            Rungs::fresh(plan, all.clone())
        };
        let mut out: BTreeMap<u32, CandidateResult> = BTreeMap::new();
        // Stopped at an earlier rung (or failed there) before this process last stopped.
        for &j in all.iter().filter(|j| !rungs.alive.contains(j)) {
            let r = match read_result(&self.dir, i, j)? {
                Some(r) => r,
                None => self.finish_stopped(ctx, j, rungs.done as u32)?,
            };
            out.insert(j, r);
        }
        let mut alive = rungs.alive.clone();
        for r in rungs.done..plan.len() {
            let to = plan[r];
            let last = r + 1 == plan.len();
            let mut trained = Vec::new();
            // A one-rung plan's jobs train the whole budget as `sdkre candidate` does alone.
            let job_until = staged.then_some(to);
            for (j, res) in self.slurm_wave(i, &alive, job_until, ctx.tools.events)? {
                match res {
                    // The last rung's results, and the candidates that failed on the way.
                    Some(res) => {
                        if last && let Some(f) = res.fitness {
                            rungs.tps.push((r + 1, j, Some(f)));
                        }
                        out.insert(j, res);
                    }
                    None => {
                        let tps = reached(&self.dir, i, j, to)?.expect("the rung was reached");
                        trained.push((j, tps));
                    }
                }
            }
            for &(j, tps) in &trained {
                rungs.tps.push((r + 1, j, tps));
            }
            // The best by TPS go on, as on the local executor.
            let (going, stopped) = split_rung(search, last, trained, |t| *t);
            for (j, _) in stopped {
                let res = self.finish_stopped(ctx, j, r as u32 + 1)?;
                ctx.event(Event::Candidate(&res));
                out.insert(j, res);
            }
            alive = going.iter().map(|(j, _)| *j).collect();
            alive.sort_unstable();
            rungs.done = r + 1;
            rungs.alive = alive.clone();
            if staged {
                write_json(&rungs_file, &rungs)?;
            }
        }
        Ok(out.into_iter().collect())
    }

    /// Scores a candidate stopped at `rung` from the log its rung jobs wrote (on this host:
    /// its reward is opened again, from the compile cache).
    fn finish_stopped(
        &self,
        ctx: &Ctx<'_>,
        j: u32,
        rung: u32,
    ) -> Result<CandidateResult, EvolveError> {
        let cdir = cand_dir(&self.dir, ctx.i, j);
        let wpath = cdir.join("work.json");
        let w: Work = read_json(&wpath)?
            .ok_or_else(|| io("missing: the candidate's work was not written", &wpath))?;
        self.score_stopped(ctx, j, w, rung)
    }

    /// What `sdkre candidate DIR ITER CAND --until N` runs: candidate `j` trained from its
    /// checkpoint to `until` iterations. At the full budget its result (as
    /// [`Run::run_candidate`]); before it, none, with `rung.json` written; a failure is its
    /// result either way.
    pub(super) fn candidate_to(
        &self,
        ctx: &Ctx<'_>,
        j: u32,
        threads: usize,
        until: u64,
        w: Work,
    ) -> Result<Option<CandidateResult>, EvolveError> {
        let plan = self.config.search.plan(self.config.train.iterations());
        // Past the first rung a checkpoint must be there.
        let from = if plan.first().is_some_and(|&first| until > first) {
            Checkpoint::Required
        } else {
            Checkpoint::IfThere
        };
        let rung = Rung {
            to: until,
            last: until >= self.config.train.iterations(),
            staged: true,
            threads,
        };
        match self.rung_step(ctx, Entry::New(j, w, from), rung)? {
            Step::Reached(l, tps) => {
                let path = cand_dir(&self.dir, ctx.i, l.j()).join("rung.json");
                write_json(&path, &RungRecord { until, tps })?;
                Ok(None)
            }
            Step::Finished(_, res, _) | Step::Ended(_, res) => Ok(Some(res)),
        }
    }
}
