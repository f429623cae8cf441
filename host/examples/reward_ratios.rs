//! Sandboxed reward calls against the native build of the task's human reward, interleaved.
//!
//! ```sh
//! cargo run --release -p sdkre --example reward_ratios -- TASK [COMPONENT.wasm ...]
//! ```
//!
//! Times one call over 4096 environments of rows from real rollouts, natively and for every
//! component (the task's human reward compiled now when none is given) under five engine
//! configurations: the default (fuel, epoch deadline, NaN canonicalisation), without fuel,
//! without the epoch deadline, without both, and without any of the three. Rounds go over every
//! variant in turn and each variant keeps its fastest round, so all of them see the same machine
//! load: on a shared machine this gives steadier ratios than timing one variant after another.
//! A component whose output differs from the native reward's is reported (it is still timed).

use std::time::Instant;

use sdkre::compiler::{Compiler, Target};
use sdkre::reward::{RewardFn, RewardOutput};
use sdkre::sandbox::{Sandbox, SandboxLimits, SandboxOptions};

const ENVS: usize = 4096;
const ROUNDS: usize = 60;
const CALLS_PER_ROUND: usize = 20;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(task) = args.first() else {
        return Err("usage: reward_ratios TASK [COMPONENT.wasm ...]".into());
    };
    let obs = sdkre_tasks::RandomRollout::new(task, ENVS, 1)?.rows_after(20)?;
    let mut native = sdkre::compiler::native::human::native(task)?;
    let mut reference = RewardOutput::default();
    native.compute(&obs, ENVS, &mut reference)?;

    let mut components = Vec::new();
    if args.len() == 1 {
        let spec = sdkre_tasks::resolve(task)?.spec;
        let source =
            sdkre::compiler::native::human::source(task).ok_or("no human reward source")?;
        let wasm = Compiler::new()?.compile(source, &Target::of(&spec))?.wasm;
        components.push(("human reward".to_string(), wasm));
    }
    for path in &args[1..] {
        components.push((path.clone(), std::fs::read(path)?));
    }

    let on = SandboxOptions::default();
    let configs = [
        ("default", on),
        ("no fuel", SandboxOptions { fuel: false, ..on }),
        ("no epoch", SandboxOptions { epoch: false, ..on }),
        (
            "no fuel, epoch",
            SandboxOptions {
                fuel: false,
                epoch: false,
                ..on
            },
        ),
        (
            "no fuel, epoch, NaN canon.",
            SandboxOptions {
                fuel: false,
                epoch: false,
                nan_canonicalization: false,
            },
        ),
    ];
    let sandboxes = configs
        .iter()
        .map(|(_, o)| Sandbox::with_options(*o))
        .collect::<Result<Vec<_>, _>>()?;

    let mut names = vec!["native".to_string()];
    let mut variants: Vec<Box<dyn RewardFn>> = vec![native];
    let mut out = RewardOutput::default();
    for (label, wasm) in &components {
        for ((config, _), sandbox) in configs.iter().zip(&sandboxes) {
            let mut instance = sandbox.load(wasm, SandboxLimits::default())?.instance();
            instance.compute(&obs, ENVS, &mut out)?;
            if out != reference {
                println!("note: {label} ({config}) computes other values than the native reward");
            }
            names.push(format!("{label}: {config}"));
            variants.push(Box::new(instance));
        }
    }

    let mut best = vec![f64::MAX; variants.len()];
    for _ in 0..ROUNDS {
        for (b, variant) in best.iter_mut().zip(&mut variants) {
            let start = Instant::now();
            for _ in 0..CALLS_PER_ROUND {
                variant.compute(&obs, ENVS, &mut out)?;
            }
            *b = b.min(start.elapsed().as_secs_f64() * 1e6 / CALLS_PER_ROUND as f64);
        }
    }
    println!("{task}, {ENVS} envs, fastest of {ROUNDS} rounds of {CALLS_PER_ROUND} calls:");
    for (name, b) in names.iter().zip(&best) {
        println!("  {name:60} {b:8.1} µs  {:5.2}×", b / best[0]);
    }
    Ok(())
}
