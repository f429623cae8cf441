//! `sdkre compare`: the paper's Table 5 on a task. Every mode × seed is an ordinary `evolve` run
//! under one directory; each run's final figure is the paper's, its best reward re-trained with
//! fresh seeds and evaluated with deterministic actions (`final.json`); the table gives per mode
//! the mean, standard deviation and n of those figures and Welch's t-test against `sdkre`.
//! Everything is resumable: a finished run and a written final figure are never redone.
//!
//! Here: the settings, runs and table; `run.rs` the whole comparison, `retrain.rs` the final
//! figures (by the trainer the search used), `correlate.rs` the correlations with the human
//! reward.

mod correlate;
mod retrain;
mod run;
pub mod sparse;
mod table;

pub use correlate::correlate;
pub use retrain::final_figure;
pub use run::{ProposerFor, run_comparison};
pub use table::{Figure, ModeRow, csv, markdown, normalized, table};

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::{EvolveConfig, EvolveError, Mode, Schedule, Summary};
use crate::core::score::Dim;

/// Why a comparison stopped: a category for `error[CATEGORY]` and a message.
#[derive(Debug, thiserror::Error)]
#[error("{message}")]
pub struct CompareError {
    category: String,
    /// What failed (a first line, then detail).
    pub message: String,
}

impl CompareError {
    /// An error of `category`.
    pub fn new(category: &str, message: impl std::fmt::Display) -> CompareError {
        CompareError {
            category: category.into(),
            message: message.to_string(),
        }
    }

    /// The `error[CATEGORY]` name.
    pub fn category(&self) -> &str {
        &self.category
    }

    /// The error with how to go on: what finished is kept in `dir`.
    fn kept(mut self, dir: &Path) -> CompareError {
        self.message.push_str(&format!(
            "\nevery finished search and figure is kept; `sdkre compare --resume {}` goes on from here",
            dir.display()
        ));
        self
    }
}

impl From<EvolveError> for CompareError {
    fn from(e: EvolveError) -> CompareError {
        CompareError::new(e.category(), &e)
    }
}

/// A reward of a run opened in the sandbox (with the sandbox, which must outlive it).
fn open(
    path: &Path,
    task: &str,
    config: &EvolveConfig,
) -> Result<(crate::share::Opened, crate::sandbox::Sandbox), CompareError> {
    let sandbox = crate::sandbox::Sandbox::new()
        .map_err(|e| CompareError::new(e.category(), e.to_string()))?;
    let opened = crate::share::open_reward(
        &path.to_string_lossy(),
        task,
        false,
        &sandbox,
        crate::compiler::Compiler::new,
        config.limits.clone(),
    )
    .map_err(|e| CompareError::new(e.category(), e.to_string()))?;
    Ok((opened, sandbox))
}

/// The modes a comparison knows: the four methods and the paper's ablations of SD-KRE.
pub const MODES: &[&str] = &[
    "sdkre",
    "eureka",
    "text2reward",
    "human",
    "sparse",
    "no-decouple",
    "no-kb",
    "drop-s1",
    "drop-s2",
    "drop-s3",
    "drop-s4",
];

/// A comparison's settings (`compare.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CompareConfig {
    /// The modes, in table order (`sdkre` is the reference of the t-tests).
    pub modes: Vec<String>,
    /// Runs per mode, seeded 1..=seeds.
    pub seeds: u32,
    /// Fresh trainings of each run's best reward for its final figure.
    pub retrain: u32,
    /// Episodes each retrained policy is evaluated on.
    pub episodes: usize,
    /// The settings every run starts from (its mode, ablations and seed are set per run).
    pub base: EvolveConfig,
}

/// One run of a comparison.
#[derive(Clone, Debug, PartialEq)]
pub struct RunSpec {
    /// Mode name.
    pub mode: String,
    /// Seed.
    pub seed: u64,
    /// Its directory.
    pub dir: PathBuf,
    /// Its settings.
    pub config: EvolveConfig,
}

/// The final figure of one run: its best reward re-trained with fresh seeds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FinalFigure {
    /// The training seeds.
    pub seeds: Vec<u64>,
    /// Deterministic-policy TPS of each retraining.
    pub tps: Vec<f64>,
    /// Their mean: the run's figure.
    pub mean: f64,
    /// The best TPS the search itself saw (for reference; not the figure).
    pub search_best_tps: Option<f64>,
    /// Pearson correlation of the best reward's total with the human reward's, on the states its
    /// first retrained policy and a human-reward policy visit (the paper's Fig. 5); none for a
    /// task without a human reward or a comparison without the `human` mode.
    #[serde(default)]
    pub corr_human: Option<f64>,
    /// The same correlation for each loop iteration's best candidate (its reward, on the states
    /// its own trained policy and the human-reward policy visit): Fig. 5's curve. One entry per
    /// iteration, none where the iteration trained no candidate.
    #[serde(default)]
    pub corr_by_iteration: Vec<Option<f64>>,
}

/// A mode name and the search schedule it names: `MODE` (the base config's schedule),
/// `MODE+full` or `MODE+halving`, so one comparison can set full and halving searches side by
/// side (`sdkre compare --schedule full,halving`).
pub fn split_mode(name: &str) -> Result<(&str, Option<Schedule>), String> {
    let (mode, schedule) = match name.split_once('+') {
        None => (name, None),
        Some((m, "full")) => (m, Some(Schedule::Full)),
        Some((m, "halving")) => (m, Some(Schedule::Halving)),
        Some((_, other)) => {
            return Err(format!(
                "unknown schedule `{other}` in mode `{name}`; schedules are full, halving"
            ));
        }
    };
    if MODES.contains(&mode) {
        Ok((mode, schedule))
    } else {
        Err(format!(
            "unknown mode `{mode}`; modes are {} (each may end in +full or +halving)",
            MODES.join(", ")
        ))
    }
}

/// Checks a mode name.
pub fn check_mode(name: &str) -> Result<(), String> {
    split_mode(name).map(|_| ())
}

/// The rows of `modes` under each of `schedules`: a mode as it is under `full` (the base config's
/// default), `MODE+halving` under `halving`; schedules outer, so each schedule's rows are together.
pub fn with_schedules(modes: &[String], schedules: &[Schedule]) -> Vec<String> {
    schedules
        .iter()
        .flat_map(|s| {
            modes.iter().map(move |m| match s {
                Schedule::Full => m.clone(),
                Schedule::Halving => format!("{m}+halving"),
            })
        })
        .collect()
}

/// The mode the t-tests compare against: `sdkre` if listed, else the first SD-KRE row.
pub fn reference(modes: &[String]) -> Option<&str> {
    modes
        .iter()
        .find(|m| *m == "sdkre")
        .or_else(|| modes.iter().find(|m| m.starts_with("sdkre+")))
        .map(String::as_str)
}

/// The settings of `mode` with `seed`, from `base`.
pub fn variant(base: &EvolveConfig, name: &str, seed: u64) -> Result<EvolveConfig, String> {
    let (mode, schedule) = split_mode(name)?;
    let mut c = base.clone();
    c.seed = seed;
    c.train.seed = seed;
    c.run_id = String::new();
    if let Some(s) = schedule {
        c.search.schedule = s;
    }
    match mode {
        "sdkre" => c.mode = Mode::Sdkre,
        "eureka" => c.mode = Mode::Eureka,
        "text2reward" => c.mode = Mode::Text2reward,
        "human" => c.mode = Mode::Human,
        "sparse" => c.mode = Mode::Sparse,
        "no-decouple" => c.decouple = false,
        "no-kb" => c.use_kb = false,
        d => {
            let dim = Dim::parse(d.trim_start_matches("drop-")).expect("checked");
            c.score.drop = vec![dim];
        }
    }
    Ok(c)
}

impl CompareConfig {
    /// Every run, mode by mode, seed by seed, under `dir`.
    pub fn runs(&self, dir: &Path) -> Result<Vec<RunSpec>, String> {
        let mut out = Vec::new();
        for m in &self.modes {
            for s in 1..=self.seeds as u64 {
                out.push(RunSpec {
                    mode: m.clone(),
                    seed: s,
                    dir: dir.join(format!("{}-seed{s}", m.replace('+', "-"))),
                    config: variant(&self.base, m, s)?,
                });
            }
        }
        Ok(out)
    }

    /// Checks the settings.
    pub fn check(&self) -> Result<(), String> {
        if self.modes.is_empty() || self.seeds == 0 || self.retrain == 0 || self.episodes == 0 {
            return Err("modes, seeds, retrain and episodes must be non-empty/positive".into());
        }
        for (k, m) in self.modes.iter().enumerate() {
            check_mode(m)?;
            if self.modes[..k].contains(m) {
                return Err(format!("mode `{m}` is listed twice"));
            }
        }
        self.base.check()
    }
}

/// The seeds a run's best reward is retrained with: disjoint from every search training (those
/// use iterations from 1) and from every other run's.
pub fn retrain_seeds(run_seed: u64, count: u32) -> Vec<u64> {
    (0..count)
        .map(|r| crate::util::hash::training_seed(run_seed, 0, r))
        .collect()
}

/// Reads a run's finished summary, if it finished.
pub fn finished_summary(dir: &Path) -> Result<Option<Summary>, EvolveError> {
    let s: Option<Summary> = super::dir::read_json(&dir.join("summary.json"))?;
    Ok(s.filter(|s| s.finished))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn modes_set_what_their_names_say() {
        let base = EvolveConfig::default();
        assert_eq!(variant(&base, "eureka", 2).unwrap().mode, Mode::Eureka);
        let nd = variant(&base, "no-decouple", 2).unwrap();
        assert!(!nd.decouple && nd.mode == Mode::Sdkre && nd.seed == 2 && nd.train.seed == 2);
        assert!(!variant(&base, "no-kb", 1).unwrap().use_kb);
        assert_eq!(
            variant(&base, "drop-s3", 1).unwrap().score.drop,
            vec![Dim::S3]
        );
        assert!(
            variant(&base, "fancy", 1)
                .unwrap_err()
                .contains("unknown mode `fancy`")
        );
    }

    #[test]
    fn a_schedule_suffix_sets_the_search_and_names_its_own_runs() {
        let base = EvolveConfig::default();
        let h = variant(&base, "eureka+halving", 1).unwrap();
        assert_eq!(
            (h.mode, h.search.schedule),
            (Mode::Eureka, Schedule::Halving)
        );
        let mut halving_base = base.clone();
        halving_base.search.schedule = Schedule::Halving;
        let f = variant(&halving_base, "sdkre+full", 1).unwrap();
        assert_eq!(f.search.schedule, Schedule::Full);
        assert_eq!(
            variant(&base, "sdkre", 1).unwrap().search.schedule,
            Schedule::Full
        );
        let e = variant(&base, "sdkre+fast", 1).unwrap_err();
        assert!(e.contains("unknown schedule `fast`"), "{e}");
        let modes = with_schedules(
            &["sdkre".to_string(), "human".to_string()],
            &[Schedule::Full, Schedule::Halving],
        );
        assert_eq!(modes, ["sdkre", "human", "sdkre+halving", "human+halving"]);
        let cmp = CompareConfig {
            modes: modes.clone(),
            seeds: 1,
            retrain: 1,
            episodes: 1,
            base,
        };
        let dirs: Vec<_> = cmp
            .runs(Path::new("c"))
            .unwrap()
            .into_iter()
            .map(|r| r.dir)
            .collect();
        assert_eq!(
            dirs,
            [
                "sdkre-seed1",
                "human-seed1",
                "sdkre-halving-seed1",
                "human-halving-seed1"
            ]
            .map(|d| Path::new("c").join(d))
        );
        // Without a full-budget sdkre row, the halving one is the reference.
        let only = vec!["human+halving".to_string(), "sdkre+halving".to_string()];
        assert_eq!(reference(&only), Some("sdkre+halving"));
        let figs = vec![
            ("sdkre+halving".to_string(), 1, 5.0, None),
            ("sdkre+halving".to_string(), 2, 6.0, None),
            ("human+halving".to_string(), 1, 1.0, None),
            ("human+halving".to_string(), 2, 2.0, None),
        ];
        let rows = table(&only, &figs);
        assert!(rows[0].vs_sdkre.is_some() && rows[1].vs_sdkre.is_none());
    }

    #[test]
    fn retraining_seeds_are_not_search_seeds() {
        let r = retrain_seeds(1, 3);
        assert_eq!(r.len(), 3);
        for i in 1..=5 {
            for j in 0..16 {
                assert!(!r.contains(&crate::util::hash::training_seed(1, i, j)));
            }
        }
        assert!(retrain_seeds(2, 3).iter().all(|s| !r.contains(s)));
    }
}
