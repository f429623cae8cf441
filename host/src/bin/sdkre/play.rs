//! `sdkre play`: a trained policy run with deterministic actions.

use std::io::Write;
use std::path::{Path, PathBuf};

use clap::Args;

use super::common::{Failure, Outcome, open_reward, print_json};
use sdkre::render::{self, GifOptions};
use sdkre::sandbox::SandboxLimits;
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
    /// Draw one episode into this animated GIF instead (from a camera at a fixed angle, with the
    /// task's own shapes).
    #[arg(long, value_name = "OUT.gif")]
    gif: Option<PathBuf>,
    /// Most frames of the GIF.
    #[arg(long, default_value_t = 300, requires = "gif")]
    frames: usize,
    /// Control steps between frames (default: about 25 frames per second of simulated time).
    #[arg(long, requires = "gif")]
    every: Option<usize>,
    /// Frame size of the GIF, WIDTHxHEIGHT.
    #[arg(long, default_value = "480x360", value_parser = parse_size, requires = "gif")]
    size: (u16, u16),
    /// Also compute this reward on every step of the counted episodes and print the mean per
    /// step of its total and each unit: a metric to judge the policy by (a component, a reward
    /// source, or `human`). It does not change the actions.
    #[arg(long, value_name = "REWARD", conflicts_with = "gif")]
    reward: Option<String>,
    /// Run `--reward human` natively instead of sandboxed.
    #[arg(long, requires = "reward")]
    native: bool,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

fn parse_size(s: &str) -> Result<(u16, u16), String> {
    let bad = || format!("`{s}` is not WIDTHxHEIGHT (for example 480x360, each 16..=4096)");
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(bad)?;
    let (w, h): (u16, u16) = (
        w.trim().parse().map_err(|_| bad())?,
        h.trim().parse().map_err(|_| bad())?,
    );
    if !(16..=4096).contains(&w) || !(16..=4096).contains(&h) {
        return Err(bad());
    }
    Ok((w, h))
}

/// Runs `sdkre play`.
pub fn run(a: PlayArgs) -> Outcome {
    match &a.gif {
        Some(out) => gif(&a, out),
        None => play(&a),
    }
}

fn gif(a: &PlayArgs, out: &Path) -> Outcome {
    let policy = Policy::load(&a.dir.join("policy.json")).map_err(|e| Failure::work("input", e))?;
    let opts = GifOptions {
        width: a.size.0,
        height: a.size.1,
        every: a.every.unwrap_or(0),
        max_frames: a.frames,
        seed: a.seed,
    };
    let report = render::gif(&policy, out, &opts).map_err(|e| Failure::work(e.category(), e))?;
    if a.json {
        print_json(&serde_json::to_value(&report).expect("json"));
    } else {
        let why = match report.ended.as_str() {
            "frames" => format!("stopped at the frame limit ({}; --frames)", a.frames),
            other => format!("the episode was {other}"),
        };
        println!(
            "{}: {} frame(s), one every {} control step(s) ({:.2} s each), {} step(s), {why}; {} KB",
            out.display(),
            report.frames,
            report.every,
            f64::from(report.delay_cs) / 100.0,
            report.steps,
            report.bytes / 1024
        );
    }
    Ok(())
}

fn play(a: &PlayArgs) -> Outcome {
    let policy = Policy::load(&a.dir.join("policy.json")).map_err(|e| Failure::work("input", e))?;
    let report = match &a.reward {
        None => trainer::play(&policy, a.episodes, a.seed),
        Some(what) => {
            let (opened, _sandbox) =
                open_reward(what, &policy.task, a.native, SandboxLimits::default())?;
            let mut reward = opened.into_fn();
            trainer::play_scored(&policy, a.episodes, a.seed, reward.as_mut())
        }
    }
    .map_err(|e| Failure::work(e.category(), e))?;
    if a.json {
        print_json(&serde_json::to_value(&report).expect("json"));
    } else {
        let mean_len = report.lengths.iter().map(|&l| f64::from(l)).sum::<f64>()
            / report.lengths.len().max(1) as f64;
        println!(
            "{}: TPS {} over {} episode(s) of {mean_len:.1} steps on average (policy after {} env-steps)",
            report.task,
            super::common::tps(report.tps),
            report.episodes.len(),
            policy.env_steps
        );
        if report.blown_up > 0 {
            println!(
                "{} episode(s) ended in a physics blow-up (a body past the task's max_body_speed) and do not count",
                report.blown_up
            );
        }
        if let Some(what) = &a.reward {
            println!("{what}, mean per step over the counted episodes:");
            for (name, v) in &report.units {
                println!("  {name:<24} {v:>12.5}");
            }
        }
    }
    let _ = std::io::stdout().flush();
    Ok(())
}
