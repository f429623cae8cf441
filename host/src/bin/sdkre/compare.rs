//! `sdkre compare`: every mode x seed as an evolve run under one directory, each run's best reward
//! retrained with fresh seeds, and the table (`table.md`, `table.csv`, `table.json`). The
//! comparison itself is the library's (`sdkre::evolve::compare`); this parses and prints.

use std::path::PathBuf;

use clap::Args;

use super::common::{Failure, Outcome, canonical_task, layered_config, task_def};
use sdkre::evolve::compare::{self, CompareConfig};
use sdkre::evolve::{EvolveConfig, ProposerKind};

/// Arguments of `sdkre compare`.
#[derive(Args)]
pub struct CompareArgs {
    /// Task.
    #[arg(long, required_unless_present = "resume")]
    task: Option<String>,
    /// Finish the comparison in this directory (finished runs are never redone).
    #[arg(long, conflicts_with_all = ["task", "config", "modes", "seeds", "schedule"])]
    resume: Option<PathBuf>,
    /// Modes, comma-separated: sdkre, eureka, text2reward, human, no-decouple, no-kb, drop-s1..s4;
    /// each may end in `+halving` or `+full` to set its search schedule.
    #[arg(long, default_value = "sdkre,eureka,text2reward,human")]
    modes: String,
    /// Runs per mode.
    #[arg(long, default_value_t = 5)]
    seeds: u32,
    /// Search schedules, comma-separated (full, halving): every mode is run under each, side by
    /// side (rows `MODE` and `MODE+halving`). Default: the config's `[search] schedule`.
    #[arg(long, value_enum, value_delimiter = ',')]
    schedule: Vec<sdkre::evolve::Schedule>,
    /// Fresh trainings of each run's best reward for its final figure.
    #[arg(long, default_value_t = 3)]
    retrain: u32,
    /// Episodes each retrained policy is evaluated on (deterministic actions).
    #[arg(long, default_value_t = 16)]
    episodes: usize,
    /// Iterations N of each run.
    #[arg(long)]
    iterations: Option<u32>,
    /// Candidates K per iteration.
    #[arg(long)]
    samples: Option<u32>,
    /// Env-steps of training per candidate (and per retraining).
    #[arg(long)]
    train_steps: Option<u64>,
    /// Environments per training.
    #[arg(long)]
    envs: Option<usize>,
    /// Candidates trained at once.
    #[arg(long)]
    jobs: Option<usize>,
    /// Who writes candidates.
    #[arg(long, value_enum)]
    proposer: Option<ProposerKind>,
    /// Where candidates train; with `slurm` every run's search goes on at once, its candidates
    /// as jobs of the cluster (settings in the config's [executor] table).
    #[arg(long, value_enum)]
    executor: Option<sdkre::evolve::ExecutorKind>,
    /// A TOML or JSON EvolveConfig every run starts from (flags override it).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Output directory (default: runs/compare-TASK-TIMESTAMP).
    #[arg(long)]
    out: Option<PathBuf>,
}

fn fail(e: impl std::fmt::Display, category: &str) -> Failure {
    Failure::work(category, e)
}

fn new_comparison(a: &CompareArgs) -> Result<(PathBuf, CompareConfig), Failure> {
    let task = a.task.clone().expect("clap requires --task");
    let def = task_def(&task)?;
    let mut base: EvolveConfig = layered_config(&def, Some("train"), a.config.as_deref())?;
    base.task = canonical_task(&task);
    if let Some(v) = a.iterations {
        base.iterations = v;
    }
    if let Some(v) = a.samples {
        base.samples = v;
    }
    if let Some(v) = a.train_steps {
        base.train.steps = v;
    }
    if let Some(v) = a.envs {
        base.train.envs = v;
    }
    if let Some(v) = a.jobs {
        base.jobs = v;
    }
    if let Some(v) = a.proposer {
        base.proposer = v;
    }
    if let Some(v) = a.executor {
        base.executor.kind = v;
    }
    base.llm = base.llm.from_env();
    let mut modes: Vec<String> = a.modes.split(',').map(|m| m.trim().to_string()).collect();
    if !a.schedule.is_empty() {
        if let Some(m) = modes.iter().find(|m| m.contains('+')) {
            return Err(Failure::usage(format!(
                "mode `{m}` names its schedule, and --schedule sets every mode's: use one or the other"
            )));
        }
        modes = compare::with_schedules(&modes, &a.schedule);
    }
    let cfg = CompareConfig {
        modes,
        seeds: a.seeds,
        retrain: a.retrain,
        episodes: a.episodes,
        base,
    };
    cfg.check().map_err(Failure::usage)?;
    let dir = a.out.clone().unwrap_or_else(|| {
        PathBuf::from(format!(
            "runs/compare-{}-{}",
            def.spec.name,
            sdkre::core::kb::now()
        ))
    });
    if dir.join("compare.json").exists() {
        return Err(Failure::usage(format!(
            "{} already holds a comparison: finish it with `sdkre compare --resume {}`",
            dir.display(),
            dir.display()
        )));
    }
    std::fs::create_dir_all(&dir).map_err(|e| fail(format!("{}: {e}", dir.display()), "io"))?;
    let text = serde_json::to_string_pretty(&cfg).expect("json");
    sdkre::util::atomic::write(&dir.join("compare.json"), text.as_bytes())
        .map_err(|e| fail(e, "io"))?;
    Ok((dir, cfg))
}

/// Runs `sdkre compare`.
pub fn run(a: CompareArgs) -> Outcome {
    let (dir, cfg) = match &a.resume {
        Some(d) => {
            let text = std::fs::read_to_string(d.join("compare.json")).map_err(|e| {
                fail(
                    format!("{} holds no comparison (compare.json: {e})", d.display()),
                    "input",
                )
            })?;
            let cfg: CompareConfig = serde_json::from_str(&text)
                .map_err(|e| fail(format!("{}/compare.json: {e}", d.display()), "input"))?;
            (d.clone(), cfg)
        }
        None => new_comparison(&a)?,
    };
    cfg.runs(&dir).map_err(Failure::usage)?;
    let task = cfg.base.task.clone();
    // A proposer that cannot be made (no endpoint, no key) is bad usage, told before any run.
    super::evolve::proposer_for(&cfg.base)?;
    eprintln!(
        "sdkre compare: {} mode(s) x {} seed(s) on {task}, each best reward retrained {} time(s); in {}",
        cfg.modes.len(),
        cfg.seeds,
        cfg.retrain,
        dir.display()
    );
    sdkre::util::stop::install().map_err(|e| Failure::work("setup", e))?;
    let _lock = sdkre::evolve::lock::acquire(&dir, &mut |n| eprintln!("{n}"))
        .map_err(|e| fail(&e, e.category()))?;
    let proposer_for = |c: &EvolveConfig| {
        super::evolve::proposer_for(c).map_err(|f| {
            let message = if f.detail.is_empty() {
                f.message
            } else {
                format!("{}\n{}", f.message, f.detail)
            };
            compare::CompareError::new(&f.category, message)
        })
    };
    let rows = compare::run_comparison(&dir, &cfg, &proposer_for, &|n| eprintln!("{n}"))
        .map_err(|e| fail(&e.message, e.category()))?;
    let md = compare::markdown(&task, &rows);
    println!("{md}");
    println!(
        "tables: {0}/table.md, {0}/table.csv, {0}/table.json",
        dir.display()
    );
    Ok(())
}
