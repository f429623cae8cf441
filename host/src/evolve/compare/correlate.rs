//! Each figure's correlation with the human reward (the paper's Fig. 5): on the states a policy
//! of the reward visits and those the first `human` run's policy visits, the Pearson correlation
//! of the two rewards' totals. For the final figure, the run's best reward with its first
//! retrained policy; for the curve, each iteration's best candidate with the policy it trained.
//! Needs a task with a human reward, the `human` mode, and sdkre's own policies (a task trained
//! by its `[trainer]` command has none: no correlation).

use std::path::Path;

use super::{CompareError, FinalFigure, RunSpec, finished_summary};
use crate::trainer;

/// Rows each correlation is computed on: this many environments for this many steps, from each
/// of the two policies.
const CORR_ENVS: usize = 8;
const CORR_STEPS: usize = 250;

/// Fills in the correlations of every figure that lacks them, rewriting its `final.json`.
pub fn correlate(runs: &[RunSpec], done: &mut [(usize, FinalFigure)]) -> Result<(), CompareError> {
    let Some(first) = runs.first() else {
        return Ok(());
    };
    let name = sdkre_tasks::resolve(&first.config.task)
        .map_err(|e| CompareError::new("task", e.to_string()))?
        .spec
        .name;
    let Ok(mut human) = crate::compiler::native::human::native(&name) else {
        return Ok(());
    };
    let Some(human_policy) = runs
        .iter()
        .filter(|r| r.mode == "human")
        .map(|r| r.dir.join("retrain_1/policy.json"))
        .find(|p| p.exists())
    else {
        return Ok(());
    };
    let load =
        |p: &Path| trainer::Policy::load(p).map_err(|e| CompareError::new("input", e.to_string()));
    let human_policy = load(&human_policy)?;
    for (k, f) in done.iter_mut() {
        let r = &runs[*k];
        let before = (f.corr_human, f.corr_by_iteration.clone());
        let mut r_of = |reward: &Path, policy: &Path| -> Result<Option<f64>, CompareError> {
            if !reward.exists() || !policy.exists() {
                return Ok(None);
            }
            let own = load(policy)?;
            correlation(reward, &own, &human_policy, human.as_mut(), r)
        };
        if f.corr_human.is_none() {
            f.corr_human = r_of(
                &r.dir.join("best_reward.rs"),
                &r.dir.join("retrain_1/policy.json"),
            )?;
        }
        if f.corr_by_iteration.is_empty() {
            let summary = finished_summary(&r.dir)?.ok_or_else(|| {
                CompareError::new(
                    "input",
                    format!("{}: the search has no summary", r.dir.display()),
                )
            })?;
            for it in &summary.per_iteration {
                let c = match it.best_candidate {
                    Some(c) => {
                        let cand = r.dir.join(format!("iter_{:02}/cand_{c:02}", it.iteration));
                        r_of(&cand.join("reward.rs"), &cand.join("policy.json"))?
                    }
                    None => None,
                };
                f.corr_by_iteration.push(c);
            }
        }
        if (f.corr_human, &f.corr_by_iteration) != (before.0, &before.1) {
            let path = r.dir.join("final.json");
            let text = serde_json::to_string_pretty(&f).expect("json");
            crate::util::atomic::write(&path, text.as_bytes())
                .map_err(|e| CompareError::new("io", format!("{}: {e}", path.display())))?;
        }
    }
    Ok(())
}

/// Pearson r of `reward` with the human reward on rows `own` and `human_policy` visit.
fn correlation(
    reward: &Path,
    own: &trainer::Policy,
    human_policy: &trainer::Policy,
    human: &mut dyn crate::reward::RewardFn,
    r: &RunSpec,
) -> Result<Option<f64>, CompareError> {
    let rows_of = |p: &trainer::Policy| {
        trainer::rollout_rows(p, CORR_ENVS, CORR_STEPS, r.seed)
            .map_err(|e| CompareError::new(e.category(), e.to_string()))
    };
    let mut rows = rows_of(own)?;
    rows.extend(rows_of(human_policy)?);
    let (opened, _sandbox) = super::open(reward, &r.config.task, &r.config)?;
    let mut reward = opened.into_fn();
    let n = rows.len() / reward.row_width();
    let totals = |rf: &mut dyn crate::reward::RewardFn| -> Result<Vec<f64>, CompareError> {
        let mut out = crate::reward::RewardOutput::default();
        rf.compute(&rows, n, &mut out)
            .map_err(|e| CompareError::new(e.category(), e.to_string()))?;
        Ok(out.total.iter().map(|&v| f64::from(v)).collect())
    };
    let c = totals(reward.as_mut())?;
    let h = totals(human)?;
    Ok(crate::core::stats::pearson(&c, &h))
}
