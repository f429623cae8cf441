//! A run's candidates one by one: what each trained, its fitness, where successive halving
//! stopped it (`[search] schedule = "halving"`), and its screen (`[search] screen`).

use std::path::Path;

use super::collect::{read, text};
use super::{Block, Section};
use crate::evolve::{CandidateResult, EvolveConfig, Schedule, Summary};

/// The section, for a run searched by successive halving, with any candidate stopped at a rung,
/// or screened; none otherwise (every candidate then trained the whole budget).
pub fn section(dir: &Path, cfg: &EvolveConfig, summary: &Summary) -> Option<Section> {
    let mut rows = Vec::new();
    let mut stopped = 0;
    let mut steps = 0u64;
    let mut screened = false;
    for rec in &summary.per_iteration {
        for j in 0..cfg.samples {
            let path = dir
                .join(format!("iter_{:02}", rec.iteration))
                .join(format!("cand_{j:02}"))
                .join("result.json");
            let Ok(r) = read::<CandidateResult>(&path) else {
                continue;
            };
            steps += r.env_steps;
            let how = match (&r.error, r.stopped_at_rung) {
                (Some(e), _) => format!("failed: {} ({})", e.category, e.stage),
                (None, Some(rung)) => {
                    stopped += 1;
                    format!("stopped after rung {rung}")
                }
                (None, None) => "full budget".into(),
            };
            let best = rec.best_candidate == Some(j);
            let screen = r.screen.as_ref().map_or("-".into(), |s| {
                let rho = s.spearman.map_or("-".into(), |v| format!("{v:.3}"));
                match (s.dropped, s.paid.is_empty()) {
                    (true, _) => format!("{rho}, dropped"),
                    (false, true) => rho,
                    (false, false) => format!("{rho}, pays {}", s.paid.join(", ")),
                }
            });
            screened |= r.screen.is_some();
            rows.push(vec![
                rec.iteration.to_string(),
                if best {
                    format!("{j} (best)")
                } else {
                    j.to_string()
                },
                r.fitness.map_or("-".into(), |f| format!("{f:.3}")),
                r.env_steps.to_string(),
                how,
                screen,
            ]);
        }
    }
    if cfg.search.schedule != Schedule::Halving && stopped == 0 && !screened {
        return None;
    }
    let full = summary.iterations_done as u64 * cfg.samples as u64 * cfg.train.steps;
    let share = if full > 0 {
        format!(
            " ({:.0} % of the {full} a full search would have spent)",
            100.0 * steps as f64 / full as f64
        )
    } else {
        String::new()
    };
    Some(Section {
        heading: "Candidates".into(),
        blocks: vec![
            text(if cfg.search.schedule == Schedule::Halving {
                format!(
                    "Successive halving over rungs at {:?} of the budget, keeping {} of the \
                     candidates at each: {stopped} candidate(s) stopped at a rung, scored on \
                     what they trained; {steps} env-steps in all{share}. The best of an \
                     iteration is chosen among the candidates that trained the whole budget.",
                    cfg.search.rungs, cfg.search.keep
                )
            } else {
                format!(
                    "Each candidate screened on the task's trajectory bank before training \
                     (screen = {}): the Spearman correlation of its returns with the bank \
                     episodes' TPS, and the probes it pays more than good episodes; {steps} \
                     env-steps in all{share}.",
                    format!("{:?}", cfg.search.screen).to_lowercase()
                )
            }),
            Block::Table(
                [
                    "iteration",
                    "candidate",
                    "TPS (fitness)",
                    "env-steps",
                    "training",
                    "screen (Spearman with the bank's TPS; probes paid)",
                ]
                .map(String::from)
                .to_vec(),
                rows,
            ),
        ],
    })
}
