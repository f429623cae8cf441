//! Where candidates train. Every candidate is one unit of work with a file interface: its
//! `work.json` (the reply after repair rounds, and the errors those rounds addressed) beside the
//! run's `config.json` and the iteration's `prompt.json` is all [`Run::run_candidate`] needs to
//! decouple, compile, train and score it and write its `result.json`. The local executor runs
//! that in threads of this process; the Slurm executor ([`slurm`]) submits each candidate as a
//! job running `sdkre candidate DIR ITER CAND` on a node that shares the run directory.

mod ranking;
mod rungs;
mod slurm;
mod slurm_rungs;

pub use ranking::Rungs;

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use super::context::{Ctx, Tools};
use super::dir::{cand_dir, io, iter_dir, read_json, write_json};
use super::propose::ReplyText;
use super::repair::Repaired;
use super::{CandidateError, CandidateResult, EvolveError, PromptFile, Run};
use crate::compiler::Target;

/// Which executor trains candidates.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum ExecutorKind {
    /// Threads of the `evolve` process (`jobs` at a time).
    #[default]
    Local,
    /// One Slurm job per candidate (`sbatch`), the run directory on a shared filesystem.
    Slurm,
}

/// `[executor]` of a run's config.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExecutorConfig {
    /// `local` or `slurm`.
    pub kind: ExecutorKind,
    /// Slurm partition (`--partition`; default: the cluster's default partition).
    pub partition: Option<String>,
    /// Slurm account (`--account`).
    pub account: Option<String>,
    /// Time limit of a candidate's job (`--time`, e.g. `"02:00:00"`).
    pub time_limit: Option<String>,
    /// CPUs per candidate job (`--cpus-per-task`); the candidate steps its physics on that many
    /// threads.
    pub cpus_per_task: u32,
    /// Memory of a candidate's job (`--mem`, e.g. `"4G"`).
    pub mem: Option<String>,
    /// Further `sbatch` arguments, passed as they are.
    pub sbatch_args: Vec<String>,
    /// Seconds between polls of the jobs' states.
    pub poll_secs: f64,
    /// Jobs queued or running at once (0: every candidate of the iteration).
    pub max_jobs: usize,
    /// The `sdkre` binary the nodes run (default: this one; it must be reachable from them).
    pub sdkre: Option<PathBuf>,
}

impl Default for ExecutorConfig {
    fn default() -> ExecutorConfig {
        ExecutorConfig {
            kind: ExecutorKind::Local,
            partition: None,
            account: None,
            time_limit: None,
            cpus_per_task: 1,
            mem: None,
            sbatch_args: Vec::new(),
            poll_secs: 2.0,
            max_jobs: 0,
            sdkre: None,
        }
    }
}

impl ExecutorConfig {
    /// Checks the settings.
    pub fn check(&self) -> Result<(), String> {
        if self.cpus_per_task == 0 {
            return Err("executor.cpus_per_task must be at least 1".into());
        }
        if !(self.poll_secs.is_finite() && self.poll_secs > 0.0) {
            return Err("executor.poll_secs must be a positive number of seconds".into());
        }
        Ok(())
    }
}

/// A candidate's unit of work (`cand_MM/work.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Work {
    /// The reply to build it from, or why there is none.
    pub reply: Result<ReplyText, CandidateError>,
    /// The errors its repair rounds addressed.
    pub repairs: Vec<CandidateError>,
}

impl Run {
    /// Trains every repaired reply of the iteration on the run's executor.
    pub(super) fn execute(
        &self,
        ctx: &Ctx<'_>,
        replies: Vec<(u32, Repaired)>,
    ) -> Result<Vec<(u32, CandidateResult)>, EvolveError> {
        let mut work = Vec::new();
        for (j, r) in replies {
            let w = Work {
                reply: r.reply,
                repairs: r.repairs,
            };
            write_json(&cand_dir(&self.dir, ctx.i, j).join("work.json"), &w)?;
            work.push((j, w));
        }
        let plan = self.config.search.plan(self.config.train.iterations());
        match self.config.executor.kind {
            ExecutorKind::Local => {
                let jobs = self.jobs(work.len());
                self.run_rungs(ctx, work, &plan, jobs, 1)
            }
            ExecutorKind::Slurm => self.run_slurm_rungs(ctx, work, &plan),
        }
    }

    /// Candidates trained at once, of `n`: `jobs`, or one per core.
    pub(super) fn jobs(&self, n: usize) -> usize {
        if self.config.jobs == 0 {
            std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1)
        } else {
            self.config.jobs
        }
        .min(n.max(1))
    }

    /// Candidate `j` trained alone to the whole budget (a one-rung plan), its physics on
    /// `threads`: what a streamed reply and a Slurm job of the full schedule run.
    pub(super) fn candidate_stage(
        &self,
        ctx: &Ctx<'_>,
        j: u32,
        work: Work,
        threads: usize,
    ) -> Result<CandidateResult, EvolveError> {
        let plan = [self.config.train.iterations()];
        let mut out = self.run_rungs(ctx, vec![(j, work)], &plan, 1, threads)?;
        Ok(out.pop().expect("one candidate, one result").1)
    }

    /// Candidate `j` of iteration `i` from its files (what `sdkre candidate` runs): its result,
    /// also written to its `result.json`. Its physics steps on `threads` threads. With `until`
    /// (a rung of successive halving on Slurm), it trains from its checkpoint to that many
    /// iterations: none before the full budget (its `rung.json` says how far it got).
    pub fn run_candidate(
        &self,
        i: u32,
        j: u32,
        threads: usize,
        until: Option<u64>,
        tools: Tools<'_>,
    ) -> Result<Option<CandidateResult>, EvolveError> {
        let cfg = &self.config;
        if i == 0 || i > cfg.iterations || j >= cfg.samples {
            return Err(EvolveError::Config(format!(
                "the run has iterations 1..={} and candidates 0..{}, not iteration {i} candidate {j}",
                cfg.iterations, cfg.samples
            )));
        }
        let missing = |p: PathBuf| io("missing: the candidate's work was not written yet", &p);
        let ppath = iter_dir(&self.dir, i).join("prompt.json");
        let prompt: PromptFile = read_json(&ppath)?.ok_or_else(|| missing(ppath))?;
        let wpath = cand_dir(&self.dir, i, j).join("work.json");
        let work: Work = read_json(&wpath)?.ok_or_else(|| missing(wpath))?;
        let def =
            sdkre_tasks::resolve(&cfg.task).map_err(|e| EvolveError::Config(e.to_string()))?;
        let target = Target::of(&def.spec);
        // The coordinator built or read the bank before submitting: here it is read.
        let bank = self.screen_bank(tools)?;
        let ctx = Ctx {
            i,
            prompt: &prompt,
            target: &target,
            trainer: def.trainer.as_ref(),
            tools,
            bank: bank.as_ref(),
        };
        match until {
            Some(until) => self.candidate_to(&ctx, j, threads.max(1), until, work),
            None => self
                .candidate_stage(&ctx, j, work, threads.max(1))
                .map(Some),
        }
    }
}
