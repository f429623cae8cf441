//! `sdkre train`: PPO on a task with a reward, with a progress bar and the time split.

use std::path::PathBuf;

use clap::Args;
use serde_json::json;

use super::common::{
    Failure, Outcome, canonical_task, layered_config, open_reward, print_json, task_def,
    task_failure, train_bar,
};
use sdkre::sandbox::SandboxLimits;
use sdkre::trainer::{self, RunFiles, TrainConfig};

/// Arguments of `sdkre train`.
#[derive(Args)]
pub struct TrainArgs {
    /// Task: a name from `sdkre task list`, or the path of a task file (`.toml`).
    #[arg(long, required_unless_present = "resume")]
    task: Option<String>,
    /// A component (.wasm), a reward source (.rs), a composition (.toml), or `human`.
    #[arg(long, required_unless_present = "resume")]
    reward: Option<String>,
    /// Continue the run in this directory from its last checkpoint (its settings and reward are
    /// taken from its config.json; `--steps` sets a new total budget).
    #[arg(long, conflicts_with_all = ["task", "envs", "seed", "threads", "config", "force"])]
    resume: Option<PathBuf>,
    /// Env-steps.
    #[arg(long)]
    steps: Option<u64>,
    /// Parallel environments.
    #[arg(long)]
    envs: Option<usize>,
    /// Seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Physics threads (1 is bit-for-bit reproducible).
    #[arg(long)]
    threads: Option<usize>,
    /// A TOML or JSON training config (flags override it).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Output directory.
    #[arg(long, default_value = "runs/train")]
    out: PathBuf,
    /// Run `human` natively instead of sandboxed.
    #[arg(long)]
    native: bool,
    /// Replace a training run already in the output directory.
    #[arg(long)]
    force: bool,
    /// Print the final report as JSON.
    #[arg(long)]
    json: bool,
}

/// How a reward is written into a run's config.json: a file by its absolute path (so the run
/// resumes from any directory), `human` as it is; ` (native)` marks a native build.
fn reward_name(reward: &str, native: bool) -> String {
    let named = match std::fs::canonicalize(reward) {
        Ok(p) if reward != "human" => p.display().to_string(),
        _ => reward.to_string(),
    };
    if native {
        format!("{named} (native)")
    } else {
        named
    }
}

/// Runs `sdkre train`.
pub fn run(a: TrainArgs) -> Outcome {
    if let Some(dir) = &a.resume {
        return resume(dir, &a);
    }
    let (task, reward) = (
        a.task.clone().expect("clap requires --task"),
        a.reward.clone().expect("clap requires --reward"),
    );
    let def = task_def(&task)?;
    let mut cfg: TrainConfig = layered_config(&def, None, a.config.as_deref())?;
    cfg.task = canonical_task(&task);
    if let Some(v) = a.steps {
        cfg.steps = v;
    }
    if let Some(v) = a.envs {
        cfg.envs = v;
    }
    if let Some(v) = a.seed {
        cfg.seed = v;
    }
    if let Some(v) = a.threads {
        cfg.threads = v;
    }
    cfg.check().map_err(Failure::usage)?;
    // A Gymnasium environment that does not start or match its file is refused here, before
    // anything of the run is written.
    def.probe().map_err(task_failure)?;
    if a.out.join("log.jsonl").exists() && !a.force {
        return Err(Failure::usage(format!(
            "{} already holds a training run; pass --force to replace it, or pick another --out",
            a.out.display()
        )));
    }
    let (opened, _sandbox) = open_reward(&reward, &cfg.task, a.native, SandboxLimits::default())?;
    if let Some(trainer) = &def.trainer {
        return with_command(trainer, &def, &cfg, &reward, &opened.units(), &a);
    }
    let mut reward_fn = opened.into_fn();
    let bar = train_bar(cfg.iterations(), &def.spec.name);
    let files = RunFiles {
        dir: a.out.clone(),
        resumable: true,
    };
    let result = trainer::train(
        &cfg,
        reward_fn.as_mut(),
        &reward_name(&reward, a.native),
        Some(&files),
        &mut |row| progress(&bar, row),
    );
    bar.finish_and_clear();
    finish(result, &cfg, &a.out, a.json)
}

/// A task file with a `[trainer]`: its command trains the reward (a component, or a source
/// compiled into one, copied to `OUT/reward.wasm`), and its log is checked row by row.
fn with_command(
    trainer: &sdkre_tasks::Trainer,
    def: &sdkre_tasks::TaskDef,
    cfg: &TrainConfig,
    reward: &str,
    units: &[String],
    a: &TrainArgs,
) -> Outcome {
    let wasm = if reward.ends_with(".wasm") {
        std::fs::read(reward).map_err(|e| Failure::work("io", format!("{reward}: {e}")))?
    } else if reward.ends_with(".rs") {
        let source = super::common::read_text(std::path::Path::new(reward))?;
        super::common::compiler()
            .and_then(|c| c.compile(&source, &sdkre::compiler::Target::of(&def.spec)))
            .map_err(|e| Failure::work(e.category(), e))?
            .wasm
    } else {
        return Err(Failure::usage(format!(
            "{} is trained by its [trainer] command, which loads a component: give --reward a \
             .wasm component or a .rs source",
            cfg.task
        )));
    };
    let component = a.out.join("reward.wasm");
    std::fs::create_dir_all(&a.out)
        .and_then(|()| sdkre::util::atomic::write(&component, &wasm))
        .map_err(|e| Failure::work("io", format!("{}: {e}", component.display())))?;
    eprintln!(
        "training with the task file's [trainer] command (its output: {}/trainer.out, trainer.err)",
        a.out.display()
    );
    let t = std::time::Instant::now();
    let rows = trainer::command::CommandRun {
        trainer,
        task: &cfg.task,
        reward: &component,
        out: &a.out,
        steps: cfg.steps,
        seed: cfg.seed,
        units,
    }
    .run()
    .map_err(|e| Failure::work(e.category(), e))?;
    let wall = t.elapsed().as_secs_f64();
    let last = rows.last().expect("a checked log has rows");
    let best = rows.iter().map(|r| r.tps).fold(f64::NEG_INFINITY, f64::max);
    if a.json {
        print_json(&json!({
            "task": cfg.task, "iterations": rows.len(), "env_steps": last.env_steps,
            "final_tps": last.tps, "best_tps": best, "wall_secs": wall, "trainer": "command",
            "out": a.out,
        }));
    } else {
        println!(
            "trained {} with its trainer command for {} env-steps in {wall:.1} s: TPS {} (best {})",
            cfg.task,
            last.env_steps,
            super::common::tps(last.tps),
            super::common::tps(best)
        );
        println!(
            "log {} ({} rows)",
            a.out.join("log.jsonl").display(),
            rows.len()
        );
    }
    Ok(())
}

fn progress(bar: &indicatif::ProgressBar, row: &trainer::IterationLog) {
    bar.set_message(format!(
        "TPS {}  reward {:.3}  {:.0} steps/s",
        super::common::tps(row.tps),
        row.total_reward,
        row.fps
    ));
    bar.inc(1);
}

/// `sdkre train --resume DIR`: the run's own settings and reward, from its last checkpoint.
fn resume(dir: &std::path::Path, a: &TrainArgs) -> Outcome {
    let mut r = trainer::resume::open(dir).map_err(|e| Failure::work(e.category(), e))?;
    if let Some(steps) = a.steps {
        r.config.steps = steps;
        r.save_config(dir)
            .map_err(|e| Failure::work(e.category(), e))?;
    }
    if r.iteration() >= r.config.iterations() {
        return Err(Failure::usage(format!(
            "{} has done all {} iterations of its budget ({} env-steps); give a larger total with --steps",
            dir.display(),
            r.config.iterations(),
            r.config.steps
        )));
    }
    let stored = r.reward.clone();
    let (reward, native) = match (&a.reward, stored.strip_suffix(" (native)")) {
        (Some(given), _) => (given.clone(), a.native),
        (None, Some(s)) => (s.to_string(), true),
        (None, None) => (stored.clone(), a.native),
    };
    if reward.is_empty() {
        return Err(Failure::usage(format!(
            "{}/config.json does not name its reward; pass --reward",
            dir.display()
        )));
    }
    let cfg = r.config.clone();
    let (opened, _sandbox) = open_reward(&reward, &cfg.task, native, SandboxLimits::default())?;
    let mut reward_fn = opened.into_fn();
    let bar = train_bar(cfg.iterations(), &cfg.task);
    bar.set_position(r.iteration());
    eprintln!(
        "resuming {} at iteration {} of {} ({} env-steps done); episodes start afresh",
        dir.display(),
        r.iteration(),
        cfg.iterations(),
        r.env_steps()
    );
    let files = RunFiles {
        resumable: true,
        dir: dir.to_path_buf(),
    };
    let result = trainer::resume(r, reward_fn.as_mut(), &files, &mut |row| {
        progress(&bar, row)
    });
    bar.finish_and_clear();
    finish(result, &cfg, dir, a.json)
}

fn finish(
    result: Result<trainer::TrainReport, trainer::TrainError>,
    cfg: &TrainConfig,
    out: &std::path::Path,
    json: bool,
) -> Outcome {
    let report = result.map_err(|e| {
        Failure::work(
            e.category(),
            format!(
                "training stopped: {e}\nthe log so far is in {}; continue with `sdkre train --resume {}`",
                out.join("log.jsonl").display(),
                out.display()
            ),
        )
    })?;
    let t = report.timing();
    let total = (t.physics + t.reward + t.policy + t.update).max(1e-9);
    let steps = report.log.last().map(|r| r.env_steps).unwrap_or(0);
    if json {
        print_json(&json!({
            "task": cfg.task, "iterations": report.log.len(), "env_steps": steps, "final_tps": report.final_tps(),
            "best_tps": report.best_tps(), "wall_secs": report.wall, "env_steps_per_sec": steps as f64 / report.wall,
            "reward_retries": report.reward_retries(),
            "share": {"physics": t.physics / total, "reward": t.reward / total, "policy": t.policy / total, "update": t.update / total},
            "out": out,
        }));
    } else {
        println!(
            "trained {} for {} env-steps in {:.1} s ({:.0} env-steps/s): TPS {} (best {})",
            cfg.task,
            steps,
            report.wall,
            steps as f64 / report.wall,
            super::common::tps(report.final_tps()),
            super::common::tps(report.best_tps())
        );
        println!(
            "time: physics {:.0}%, reward {:.0}%, policy {:.0}%, update {:.0}%",
            100.0 * t.physics / total,
            100.0 * t.reward / total,
            100.0 * t.policy / total,
            100.0 * t.update / total
        );
        let retries = report.reward_retries();
        if retries > 0 {
            println!(
                "note: {retries} reward call(s) ran past the wall-clock limit and succeeded when run again (see reward_retries in the log)"
            );
        }
        println!(
            "log {}, policy {}",
            out.join("log.jsonl").display(),
            out.join("policy.json").display()
        );
    }
    Ok(())
}
