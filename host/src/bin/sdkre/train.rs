//! `sdkre train`: PPO on a task with a reward, with a progress bar and the time split.

use std::path::PathBuf;

use clap::Args;
use serde_json::json;

use super::common::{Failure, Outcome, open_reward, print_json, spec_of, train_bar};
use sdkre::sandbox::SandboxLimits;
use sdkre::trainer::{self, RunFiles, TrainConfig};

/// Arguments of `sdkre train`.
#[derive(Args)]
pub struct TrainArgs {
    /// Task.
    #[arg(long)]
    task: String,
    /// A component (.wasm), a reward source (.rs), or `human`.
    #[arg(long)]
    reward: String,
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

/// Runs `sdkre train`.
pub fn run(a: TrainArgs) -> Outcome {
    let mut cfg = match &a.config {
        Some(p) => sdkre::util::config::load(p).map_err(|e| Failure::work(e.category(), e))?,
        None => TrainConfig::default(),
    };
    spec_of(&a.task)?;
    cfg.task = a.task.clone();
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
    if a.out.join("log.jsonl").exists() && !a.force {
        return Err(Failure::usage(format!(
            "{} already holds a training run; pass --force to replace it, or pick another --out",
            a.out.display()
        )));
    }
    let (opened, _sandbox) = open_reward(&a.reward, &a.task, a.native, SandboxLimits::default())?;
    let mut reward = opened.into_fn();
    let bar = train_bar(cfg.iterations(), &a.task);
    let files = RunFiles { dir: a.out.clone() };
    let reward_name = if a.native {
        format!("{} (native)", a.reward)
    } else {
        a.reward.clone()
    };
    let result = trainer::train(
        &cfg,
        reward.as_mut(),
        &reward_name,
        Some(&files),
        &mut |row| {
            bar.set_message(format!(
                "TPS {:.1}  reward {:.3}  {:.0} steps/s",
                row.tps, row.total_reward, row.fps
            ));
            bar.inc(1);
        },
    );
    bar.finish_and_clear();
    let report = result.map_err(|e| {
        Failure::work(
            e.category(),
            format!(
                "training stopped: {e}\nthe log so far is in {}",
                a.out.join("log.jsonl").display()
            ),
        )
    })?;
    let t = report.timing();
    let total = (t.physics + t.reward + t.policy + t.update).max(1e-9);
    let steps = report.log.last().map(|r| r.env_steps).unwrap_or(0);
    if a.json {
        print_json(&json!({
            "task": cfg.task, "iterations": report.log.len(), "env_steps": steps, "final_tps": report.final_tps(),
            "best_tps": report.best_tps(), "wall_secs": report.wall, "env_steps_per_sec": steps as f64 / report.wall,
            "share": {"physics": t.physics / total, "reward": t.reward / total, "policy": t.policy / total, "update": t.update / total},
            "out": a.out,
        }));
    } else {
        println!(
            "trained {} for {} env-steps in {:.1} s ({:.0} env-steps/s): TPS {:.1} (best {:.1})",
            cfg.task,
            steps,
            report.wall,
            steps as f64 / report.wall,
            report.final_tps(),
            report.best_tps()
        );
        println!(
            "time: physics {:.0}%, reward {:.0}%, policy {:.0}%, update {:.0}%",
            100.0 * t.physics / total,
            100.0 * t.reward / total,
            100.0 * t.policy / total,
            100.0 * t.update / total
        );
        println!(
            "log {}, policy {}",
            a.out.join("log.jsonl").display(),
            a.out.join("policy.json").display()
        );
    }
    Ok(())
}
