//! A comparison from start to table: every run's search (created, resumed, or kept when
//! finished), its final figure, the correlations, and the tables written beside them.

use std::path::Path;

use super::{
    CompareConfig, CompareError, Figure, FinalFigure, ModeRow, correlate, finished_summary,
};
use crate::evolve::{Event, EvolveConfig, ExecutorKind, Run, Summary};
use crate::proposers::Proposer;

/// Makes the proposer of a run from its settings.
pub type ProposerFor<'a> =
    &'a (dyn Fn(&EvolveConfig) -> Result<Box<dyn Proposer>, CompareError> + Sync);

/// Runs (or finishes) the comparison in `dir`: what every run found, the table's rows, and the
/// table as markdown, CSV and JSON in `dir` (`table.md`, `table.csv`, `table.json`). Progress
/// goes to `note`.
pub fn run_comparison(
    dir: &Path,
    cfg: &CompareConfig,
    proposer_for: ProposerFor<'_>,
    note: &(dyn Fn(&str) + Sync),
) -> Result<Vec<ModeRow>, CompareError> {
    let runs = cfg.runs(dir).map_err(|m| CompareError::new("config", m))?;
    let label = |k: usize| {
        let r = &runs[k];
        format!("[{}/{}] {} seed {}", k + 1, runs.len(), r.mode, r.seed)
    };
    let summary_of = |k: usize| -> Result<Summary, CompareError> {
        let r = &runs[k];
        match finished_summary(&r.dir)? {
            Some(s) => {
                note(&format!("{}: search finished before, kept", label(k)));
                Ok(s)
            }
            None => search(&label(k), &r.dir, &r.config, proposer_for, note),
        }
    };
    // On a cluster every search goes on at once (each mostly waits for its jobs); here, one
    // after another, each using the cores for its candidates.
    let summaries: Vec<Result<Summary, CompareError>> =
        if cfg.base.executor.kind == ExecutorKind::Slurm {
            std::thread::scope(|s| {
                let handles: Vec<_> = (0..runs.len())
                    .map(|k| s.spawn(move || summary_of(k)))
                    .collect();
                handles
                    .into_iter()
                    .map(|h| h.join().expect("search thread"))
                    .collect()
            })
        } else {
            let mut v = Vec::new();
            for k in 0..runs.len() {
                v.push(Ok(summary_of(k)?));
            }
            v
        };
    let mut done: Vec<(usize, FinalFigure)> = Vec::new();
    for (k, (r, summary)) in runs.iter().zip(summaries).enumerate() {
        let label = label(k);
        let summary = summary?;
        let figure = super::final_figure(&label, &r.dir, &r.config, cfg, &summary, note)
            .map_err(|e| e.kept(dir))?;
        match figure {
            Some(f) => done.push((k, f)),
            None => note(&format!(
                "{label}: no best reward (every candidate failed): no figure"
            )),
        }
    }
    correlate(&runs, &mut done)?;
    let figures: Vec<Figure> = done
        .iter()
        .map(|(k, f)| (runs[*k].mode.clone(), runs[*k].seed, f.mean, f.corr_human))
        .collect();
    let rows = super::table(&cfg.modes, &figures);
    let write = |name: &str, text: &str| {
        let p = dir.join(name);
        crate::util::atomic::write(&p, text.as_bytes())
            .map_err(|e| CompareError::new("io", format!("{}: {e}", p.display())))
    };
    write("table.md", &super::markdown(&cfg.base.task, &rows))?;
    write("table.csv", &super::csv(&rows))?;
    write(
        "table.json",
        &serde_json::to_string_pretty(&rows).expect("json"),
    )?;
    Ok(rows)
}

/// One evolve run, created or resumed, to its end.
fn search(
    label: &str,
    dir: &Path,
    config: &EvolveConfig,
    proposer_for: ProposerFor<'_>,
    note: &(dyn Fn(&str) + Sync),
) -> Result<Summary, CompareError> {
    let run = if dir.join("config.json").exists() {
        note(&format!("{label}: resuming the search"));
        Run::open(dir)
    } else {
        note(&format!("{label}: searching"));
        Run::create(dir, config.clone())
    }?;
    let mut proposer = proposer_for(&run.config)?;
    let s = run
        .run(proposer.as_mut(), &|e| {
            if let Event::Note(n) = e {
                note(&format!("{label}: {n}"));
            }
        })
        .map_err(|e| CompareError::new(e.category(), format!("{label}: {e}")))?;
    note(&format!(
        "{label}: best TPS in the search {}",
        s.best_tps.map(|t| format!("{t:.2}")).unwrap_or("-".into())
    ));
    Ok(s)
}
