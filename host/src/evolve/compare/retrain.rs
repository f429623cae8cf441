//! A run's final figure (`final.json`): its best reward trained again with fresh seeds, by the
//! trainer the search used: sdkre's PPO, each policy then evaluated with deterministic actions;
//! or the task file's `[trainer]` command, whose figure is its log's last TPS (the fitness the
//! search ranked candidates by).

use std::path::{Path, PathBuf};

use super::{CompareConfig, CompareError, FinalFigure, retrain_seeds};
use crate::evolve::{EvolveConfig, Summary};
use crate::trainer;

/// The best reward's file: a relative path in the summary is relative to where the run was
/// started, so the run directory's own copy is used.
fn best_reward(dir: &Path, summary: &Summary) -> Option<PathBuf> {
    let best = summary.best_reward.as_ref()?;
    Some(if best.is_absolute() {
        best.clone()
    } else {
        dir.join(best.file_name().unwrap_or_default())
    })
}

/// The run's final figure, read back or made; `None` when the search found no reward.
pub fn final_figure(
    label: &str,
    dir: &Path,
    config: &EvolveConfig,
    cfg: &CompareConfig,
    summary: &Summary,
    note: &(dyn Fn(&str) + Sync),
) -> Result<Option<FinalFigure>, CompareError> {
    let path = dir.join("final.json");
    match std::fs::read_to_string(&path) {
        Ok(text) => match serde_json::from_str::<FinalFigure>(&text) {
            Ok(f) => return Ok(Some(f)),
            // Written atomically, so a damaged one was edited or is of another version: it is
            // made again, and said so.
            Err(e) => note(&format!(
                "warning: {label}: {} cannot be read ({e}): its best reward is retrained",
                path.display()
            )),
        },
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => {
            return Err(CompareError::new(
                "io",
                format!("{label}: {}: {e}", path.display()),
            ));
        }
    }
    let Some(best) = best_reward(dir, summary) else {
        return Ok(None);
    };
    let def =
        sdkre_tasks::resolve(&config.task).map_err(|e| CompareError::new("task", e.to_string()))?;
    let seeds = retrain_seeds(config.seed, cfg.retrain);
    // A task file's own trainer takes the component, built once, and the unit names.
    let command = match &def.trainer {
        Some(trainer) => Some((trainer, command_reward(&def.spec, &best, dir, config)?)),
        None => None,
    };
    let mut tps = Vec::new();
    for (r, &seed) in seeds.iter().enumerate() {
        let out = dir.join(format!("retrain_{}", r + 1));
        let what = format!("{label}: retraining {}", r + 1);
        let t = match &command {
            Some((trainer, (wasm, units))) => {
                by_command(trainer, wasm, units, config, &out, seed, &what)?
            }
            None => by_ppo(&best, config, cfg, &out, seed, &what)?,
        };
        note(&format!(
            "{label}: retraining {}/{}: TPS {t:.2}",
            r + 1,
            seeds.len()
        ));
        tps.push(t);
    }
    let f = FinalFigure {
        mean: tps.iter().sum::<f64>() / tps.len() as f64,
        seeds,
        tps,
        search_best_tps: summary.best_tps,
        corr_human: None,
        corr_by_iteration: Vec::new(),
    };
    let text = serde_json::to_string_pretty(&f).expect("json");
    crate::util::atomic::write(&path, text.as_bytes())
        .map_err(|e| CompareError::new("io", format!("{}: {e}", path.display())))?;
    Ok(Some(f))
}

/// One retraining with sdkre's PPO: the deterministic TPS of its policy.
fn by_ppo(
    best: &Path,
    config: &EvolveConfig,
    cfg: &CompareConfig,
    out: &Path,
    seed: u64,
    what: &str,
) -> Result<f64, CompareError> {
    let (opened, _sandbox) = super::open(best, &config.task, config)?;
    let mut reward = opened.into_fn();
    let mut tc = config.train.clone();
    tc.task = config.task.clone();
    tc.seed = seed;
    let files = trainer::RunFiles {
        dir: out.to_path_buf(),
        resumable: false,
    };
    let rep = trainer::train(&tc, reward.as_mut(), "best", Some(&files), &mut |_| {})
        .map_err(|e| CompareError::new(e.category(), format!("{what}: {e}")))?;
    let played = trainer::play(&rep.policy, cfg.episodes, seed)
        .map_err(|e| CompareError::new(e.category(), format!("{what}: evaluating: {e}")))?;
    Ok(played.tps)
}

/// The best reward as the component a trainer command takes (`best_reward.wasm`, compiled once)
/// and its unit names.
fn command_reward(
    spec: &sdkre_tasks::TaskSpec,
    best: &Path,
    dir: &Path,
    config: &EvolveConfig,
) -> Result<(PathBuf, Vec<String>), CompareError> {
    let wasm = dir.join("best_reward.wasm");
    if !wasm.exists() {
        let src = std::fs::read_to_string(best)
            .map_err(|e| CompareError::new("io", format!("{}: {e}", best.display())))?;
        let compiled = crate::compiler::Compiler::new()
            .and_then(|c| c.compile_text(&src, &crate::compiler::Target::of(spec)))
            .map_err(|e| CompareError::new(e.category(), format!("{}: {e}", best.display())))?;
        crate::util::atomic::write(&wasm, &compiled.wasm)
            .map_err(|e| CompareError::new("io", format!("{}: {e}", wasm.display())))?;
    }
    let units = super::open(&wasm, &config.task, config)?.0.units();
    Ok((wasm, units))
}

/// One retraining by the task file's own trainer: its log's last TPS.
fn by_command(
    trainer: &sdkre_tasks::Trainer,
    wasm: &Path,
    units: &[String],
    config: &EvolveConfig,
    out: &Path,
    seed: u64,
    what: &str,
) -> Result<f64, CompareError> {
    std::fs::create_dir_all(out)
        .map_err(|e| CompareError::new("io", format!("{}: {e}", out.display())))?;
    let rows = trainer::command::CommandRun {
        trainer,
        task: &config.task,
        reward: wasm,
        out,
        steps: config.train.steps,
        seed,
        units,
    }
    .run()
    .map_err(|e| CompareError::new(e.category(), format!("{what}: {e}")))?;
    rows.last().map(|r| r.tps).ok_or_else(|| {
        CompareError::new(
            "trainer-log",
            format!("{what}: the trainer's log holds no row"),
        )
    })
}
