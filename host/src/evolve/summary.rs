//! Stage 5 of an iteration: the record of what it did (`record.json`), the best reward so far
//! (`best_reward.rs`), and the run's summary (`summary.json`).

use std::collections::BTreeMap;

use super::dir::write_json;
use super::{CandidateResult, EvolveError, IterationRecord, Run, StageTimes, Summary};

/// The best candidate so far: its fitness and where it is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Best {
    /// Its fitness F (the task's TPS at the end of training).
    pub(super) tps: f64,
    /// Iteration.
    pub(super) iteration: u32,
    /// Candidate within it.
    pub(super) candidate: u32,
}

/// Raises `best` to the fittest finite result of iteration `i`, if it beats it.
pub(super) fn update_best(best: &mut Option<Best>, i: u32, results: &[CandidateResult]) {
    for r in results {
        if let Some(f) = r.fitness
            && f.is_finite()
            && best.is_none_or(|b| f > b.tps)
        {
            *best = Some(Best {
                tps: f,
                iteration: i,
                candidate: r.index,
            });
        }
    }
}

/// Iteration `i`'s record from its results.
pub(super) fn iteration_record(
    i: u32,
    results: &[CandidateResult],
    times: StageTimes,
    wall: f64,
    kb_records: usize,
) -> IterationRecord {
    let ok: Vec<&CandidateResult> = results.iter().filter(|r| r.fitness.is_some()).collect();
    // With successive halving, the best is among the candidates that trained the full budget.
    let full: Vec<&CandidateResult> = ok
        .iter()
        .copied()
        .filter(|r| r.stopped_at_rung.is_none())
        .collect();
    let pool = if full.is_empty() { &ok } else { &full };
    let mut failures = BTreeMap::new();
    for r in results {
        if let Some(e) = &r.error {
            *failures.entry(e.category.clone()).or_insert(0) += 1;
        }
    }
    let best = pool.iter().max_by(|a, b| {
        a.fitness
            .partial_cmp(&b.fitness)
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    IterationRecord {
        iteration: i,
        best_tps: best.and_then(|b| b.fitness),
        best_candidate: best.map(|b| b.index),
        mean_tps: (!ok.is_empty())
            .then(|| ok.iter().filter_map(|r| r.fitness).sum::<f64>() / ok.len() as f64),
        ok: ok.len() as u32,
        failed: (results.len() - ok.len()) as u32,
        repaired: ok.iter().filter(|r| !r.repairs.is_empty()).count() as u32,
        failures,
        times,
        wall,
        kb_records,
        env_steps: results.iter().map(|r| r.env_steps).sum(),
        stopped: results
            .iter()
            .filter(|r| r.stopped_at_rung.is_some())
            .count() as u32,
        screened: results.iter().filter(|r| r.screen.is_some()).count() as u32,
        dropped: results
            .iter()
            .filter(|r| r.screen.as_ref().is_some_and(|s| s.dropped))
            .count() as u32,
        screen_vs_fitness: screen_vs_fitness(&ok),
    }
}

/// Spearman's correlation of the trained candidates' screens with their fitness.
fn screen_vs_fitness(ok: &[&CandidateResult]) -> Option<f64> {
    let (screen, fitness): (Vec<f64>, Vec<f64>) = ok
        .iter()
        .filter_map(|r| Some((r.screen.as_ref()?.spearman?, r.fitness?)))
        .unzip();
    crate::core::stats::spearman(&screen, &fitness)
}

impl Run {
    /// Writes `summary.json` for the iterations recorded so far.
    pub(super) fn write_summary(
        &self,
        describe: &str,
        records: &[IterationRecord],
        best: Option<Best>,
        times: StageTimes,
    ) -> Result<Summary, EvolveError> {
        let s = Summary {
            run_id: self.config.run_id.clone(),
            task: self.config.task.clone(),
            mode: self.config.mode,
            proposer: if self.config.mode.is_baseline() {
                "none (human reward)".into()
            } else {
                describe.to_string()
            },
            iterations_done: records.len() as u32,
            iterations: self.config.iterations,
            best_tps: best.map(|b| b.tps),
            best_reward: best.and_then(|_| {
                let copied = self.dir.join("best_reward.rs");
                if copied.exists() {
                    Some(copied)
                } else {
                    self.config.baseline.clone()
                }
            }),
            best_at: best.map(|b| (b.iteration, b.candidate)),
            per_iteration: records.to_vec(),
            times,
            finished: records.len() as u32 == self.config.iterations,
        };
        write_json(&self.dir.join("summary.json"), &s)?;
        Ok(s)
    }
}
