//! `sdkre play`: a trained policy run with deterministic actions.

use std::io::Write;
use std::path::{Path, PathBuf};

use clap::Args;

use super::common::{Failure, Outcome, print_json};
use sdkre::trainer::{self, Policy};

/// Arguments of `sdkre play`.
#[derive(Args)]
pub struct PlayArgs {
    /// A training output directory (with policy.json and config.json).
    dir: PathBuf,
    /// Episodes to run.
    #[arg(long, default_value_t = 16)]
    episodes: usize,
    /// Seed of the initial states.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

/// Runs `sdkre play`.
pub fn run(a: PlayArgs) -> Outcome {
    play(&a.dir, a.episodes, a.seed, a.json)
}

fn play(dir: &Path, episodes: usize, seed: u64, json: bool) -> Outcome {
    let policy = Policy::load(&dir.join("policy.json")).map_err(|e| Failure::work("input", e))?;
    let report =
        trainer::play(&policy, episodes, seed).map_err(|e| Failure::work(e.category(), e))?;
    if json {
        print_json(&serde_json::to_value(&report).expect("json"));
    } else {
        println!(
            "{}: TPS {:.2} over {} episode(s) (policy after {} env-steps)",
            report.task,
            report.tps,
            report.episodes.len(),
            policy.env_steps
        );
        if report.blown_up > 0 {
            println!(
                "{} episode(s) ended in a physics blow-up (a body past the task's max_body_speed) and do not count",
                report.blown_up
            );
        }
    }
    let _ = std::io::stdout().flush();
    Ok(())
}
