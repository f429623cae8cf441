//! Embedding sdkre's sandboxed reward runtime in a program of your own.
//!
//! ```sh
//! cargo run --release -p sdkre --example embed -- [REWARD.wasm]
//! ```
//!
//! Without an argument it first compiles the human cart-pole reward into a component. It then
//! builds an observation batch in the task's documented row layout, loads the component under
//! sandbox limits, checks it against the layout, calls it from two threads (one instance each),
//! and prints every unit's values.

use std::sync::Arc;

use sdkre::compiler::{Compiler, Target};
use sdkre::reward::{RewardFn, RewardOutput};
use sdkre::sandbox::{Sandbox, SandboxLimits};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let spec = sdkre_tasks::resolve("cart-pole")?.spec;
    let layout = spec.layout();
    let wasm = match std::env::args().nth(1) {
        Some(path) => std::fs::read(path)?,
        None => {
            let source = std::fs::read_to_string(concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/../guests/human/cart_pole.rs"
            ))?;
            Compiler::new()?.compile(&source, &Target::of(&spec))?.wasm
        }
    };

    // One engine for the process; a plugin is compiled once and shared by every thread.
    let sandbox = Sandbox::new()?;
    let plugin = Arc::new(sandbox.load(&wasm, SandboxLimits::default())?);
    plugin.check_layout(&layout.task, &layout.hash, layout.row_width)?;
    println!(
        "loaded a reward for {} with units {:?}",
        plugin.info().task,
        plugin.info().units
    );

    // Eight environments, rows of `row_width` values: cart_pos, cart_vel, pole_angle, pole_vel, action.
    let n_envs = 8;
    let mut obs = vec![0.0f32; n_envs * layout.row_width];
    for (e, row) in obs.chunks_mut(layout.row_width).enumerate() {
        row[2] = 0.03 * e as f32; // pole_angle grows with the env index
        row[1] = -0.5 + 0.1 * e as f32; // cart_vel
    }
    let obs = Arc::new(obs);

    let handles: Vec<_> = (0..2)
        .map(|t| {
            let (plugin, obs) = (plugin.clone(), obs.clone());
            std::thread::spawn(
                move || -> Result<RewardOutput, sdkre::reward::RewardError> {
                    let mut instance = plugin.instance(); // one store per thread
                    let mut out = RewardOutput::default();
                    instance.compute(&obs, n_envs, &mut out)?;
                    println!("thread {t}: used {} fuel", instance.last_fuel_used());
                    Ok(out)
                },
            )
        })
        .collect();
    let outs: Vec<RewardOutput> = handles
        .into_iter()
        .map(|h| h.join().expect("thread"))
        .collect::<Result<_, _>>()?;
    assert_eq!(outs[0], outs[1], "every instance computes the same values");

    let out = &outs[0];
    println!("{:<18} {}", "total", fmt(&out.total));
    for (u, name) in plugin.info().units.iter().enumerate() {
        println!("{name:<18} {}", fmt(out.unit(u)));
    }
    Ok(())
}

fn fmt(v: &[f32]) -> String {
    v.iter()
        .map(|x| format!("{x:>8.4}"))
        .collect::<Vec<_>>()
        .join(" ")
}
