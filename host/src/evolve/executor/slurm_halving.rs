//! Successive halving on the Slurm executor: one job per rung and candidate.
//!
//! Each job runs `sdkre candidate DIR ITER CAND --until N`, which trains the candidate from its
//! checkpoint (`state.json`; none at the first rung) to `N` iterations, checkpoints, and writes
//! `rung.json` (the iterations and the TPS reached), or at the last rung its `result.json`. The
//! coordinator ranks the candidates at each rung as the local schedule does
//! ([`super::halving`]), scores the stopped ones from their logs here (their `result.json` with
//! `stopped_at_rung`), and submits the next rung's jobs for the rest; `rungs.json` records the
//! progress, so a resumed run goes on at the rung it was at (re-attaching to that rung's jobs).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::Work;
use super::halving::{Checkpoint, Rungs, split_rung};
use crate::evolve::candidate::error;
use crate::evolve::context::Ctx;
use crate::evolve::dir::{cand_dir, io, iter_dir, read_json, read_result, write_json};
use crate::evolve::{CandidateResult, Event, EvolveError, Run, Stage};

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
    /// The iteration's candidates by successive halving, one Slurm job per rung and candidate.
    pub(super) fn run_slurm_halving(
        &self,
        ctx: &Ctx<'_>,
        work: Vec<(u32, Work)>,
    ) -> Result<Vec<(u32, CandidateResult)>, EvolveError> {
        let i = ctx.i;
        let search = &self.config.search;
        let rungs_file = iter_dir(&self.dir, i).join("rungs.json");
        let until = search.rung_iterations(self.config.train.iterations());
        let all: Vec<u32> = work.iter().map(|(j, _)| *j).collect();
        let mut rungs = Rungs::load(&rungs_file, &until, all.clone())?;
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
        for r in rungs.done..until.len() {
            let to = until[r];
            let last = r + 1 == until.len();
            let mut trained = Vec::new();
            for (j, res) in self.slurm_wave(i, &alive, Some(to), ctx.tools.events)? {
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
            write_json(&rungs_file, &rungs)?;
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
        let (res, ready) = self.begin_candidate(ctx, j, w)?;
        match ready {
            Ok(ready) => self.finish_stopped_at(&cdir, res, &ready, rung),
            Err(e) => self.end_candidate(&cdir, res, Err(e)),
        }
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
        let cdir = cand_dir(&self.dir, ctx.i, j);
        let (mut res, ready) = self.begin_candidate(ctx, j, w)?;
        let mut ready = match ready {
            Ok(r) => r,
            Err(e) => return self.end_candidate(&cdir, res, Err(e)).map(Some),
        };
        // Past the first rung a checkpoint must be there.
        let first = self
            .config
            .search
            .rung_iterations(self.config.train.iterations())
            .first()
            .copied()
            .unwrap_or(until);
        let from = if until > first {
            Checkpoint::Required
        } else {
            Checkpoint::IfThere
        };
        let t = std::time::Instant::now();
        let session = self.start_or_resume(ctx, j, threads, &ready, from, &mut res);
        let trained = session.and_then(|mut s| {
            s.advance(ready.reward.as_mut(), until, &mut |_| {})
                .map(|()| s)
        });
        res.times.train += t.elapsed().as_secs_f64();
        let session = match trained {
            Ok(s) => s,
            Err(e) => {
                let e = error(Stage::Train, e.category(), e);
                return self.end_candidate(&cdir, res, Err(e)).map(Some);
            }
        };
        if until >= self.config.train.iterations() {
            self.finish_candidate(&ready, &session.report(), &mut res);
            return self.end_candidate(&cdir, res, Ok(())).map(Some);
        }
        let tps = session.log().last().map(|r| r.tps);
        write_json(&cdir.join("rung.json"), &RungRecord { until, tps })?;
        Ok(None)
    }
}
