//! `sdkre eval`: a reward on rollouts with random actions, per-unit mean, min and max.

use std::collections::BTreeMap;
use std::time::Instant;

use clap::Args;
use serde_json::json;

use super::common::{Failure, Outcome, open_reward, print_json, spec_of};
use sdkre::reward::RewardOutput;
use sdkre::sandbox::SandboxLimits;

/// Arguments of `sdkre eval`.
#[derive(Args)]
pub struct EvalArgs {
    /// A component (.wasm), a reward source (.rs), or `human`.
    reward: String,
    /// Task.
    #[arg(long)]
    task: String,
    /// Environments per call.
    #[arg(long, default_value_t = 64)]
    envs: usize,
    /// Steps (calls).
    #[arg(long, default_value_t = 200)]
    steps: usize,
    /// Fuel per environment per call (default: the sandbox default).
    #[arg(long)]
    fuel: Option<u64>,
    /// Seed of the rollouts.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Run `human` natively instead of sandboxed.
    #[arg(long)]
    native: bool,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

/// Runs `sdkre eval`.
pub fn run(a: EvalArgs) -> Outcome {
    spec_of(&a.task)?;
    if a.envs == 0 || a.steps == 0 {
        return Err(Failure::usage("--envs and --steps must be positive"));
    }
    let mut limits = SandboxLimits::default();
    if let Some(f) = a.fuel {
        limits.set_fuel(f);
    }
    let (opened, _sandbox) = open_reward(&a.reward, &a.task, a.native, limits)?;
    let units = opened.units();
    // What the component is, and so the fuel it runs with.
    let runs_as = match &opened {
        sdkre::share::Opened::Plugin(p) => Some((
            p.provenance(),
            p.limits().fuel_per_env,
            p.nan_canonicalized(),
        )),
        _ => None,
    };
    let mut reward = opened.into_fn();
    let mut roll = sdkre_tasks::RandomRollout::new(&a.task, a.envs, a.seed)
        .map_err(super::common::task_failure)?;
    let mut out = RewardOutput::default();
    let mut stats: Vec<(f64, f64, f64)> =
        vec![(0.0, f64::INFINITY, f64::NEG_INFINITY); units.len() + 1];
    let mut call_time = 0.0;
    let mut fuel = 0u64;
    for step in 0..a.steps {
        let sr = roll.step().map_err(|e| Failure::work("task", e))?;
        let t = Instant::now();
        reward
            .compute(&sr.rows, a.envs, &mut out)
            .map_err(|e| Failure::work(e.category(), format!("step {step}: {e}")))?;
        call_time += t.elapsed().as_secs_f64();
        fuel += reward.last_fuel_used().unwrap_or(0);
        for (u, s) in stats.iter_mut().enumerate() {
            let vals = if u == 0 {
                &out.total[..]
            } else {
                out.unit(u - 1)
            };
            for &v in vals {
                s.0 += v as f64;
                s.1 = s.1.min(v as f64);
                s.2 = s.2.max(v as f64);
            }
        }
    }
    let samples = (a.envs * a.steps) as f64;
    let names: Vec<String> = std::iter::once("total".to_string())
        .chain(units.iter().cloned())
        .collect();
    let per_call_us = call_time / a.steps as f64 * 1e6;
    if a.json {
        let m: BTreeMap<_, _> = names
            .iter()
            .zip(&stats)
            .map(|(n, s)| {
                (
                    n.clone(),
                    json!({"mean": s.0 / samples, "min": s.1, "max": s.2}),
                )
            })
            .collect();
        let mut v = json!({"task": a.task, "envs": a.envs, "steps": a.steps, "per_call_us": per_call_us, "values": m});
        if let Some((p, budget, nan)) = runs_as {
            v["provenance"] = json!(p);
            v["fuel_per_env"] = json!(budget);
            v["nan_canonicalization"] = json!(nan);
            v["fuel_used_per_env"] = json!(fuel as f64 / samples);
        }
        print_json(&v);
    } else {
        println!(
            "{} calls x {} envs of {} ({:.1} us per call)",
            a.steps, a.envs, a.task, per_call_us
        );
        if let Some((p, budget, nan)) = runs_as {
            println!(
                "component: {p}; fuel {budget} per env; NaN canonicalisation {}",
                if nan { "on" } else { "off" }
            );
            println!("fuel used: {:.0} per env per call", fuel as f64 / samples);
        }
        println!("{:<24} {:>12} {:>12} {:>12}", "unit", "mean", "min", "max");
        for (n, s) in names.iter().zip(&stats) {
            println!(
                "{:<24} {:>12.5} {:>12.5} {:>12.5}",
                n,
                s.0 / samples,
                s.1,
                s.2
            );
        }
    }
    Ok(())
}
