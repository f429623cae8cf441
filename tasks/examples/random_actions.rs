//! How a task's physics holds up under random full-range actions: episodes, their mean length,
//! and blow-ups (environments reset because a body went non-finite or past the task file's
//! `max_body_speed`), over 30 environments x 300 control steps, or until EPISODES episodes have
//! ended.
//!
//! `cargo run --release -p sdkre-tasks --example random_actions -- humanoid [SCALE [EPISODES]]`,
//! where the task is a name or a task file and SCALE (default 1) multiplies the ±1 actions.
//! `SDKRE_PHYSICS=articulated|rapier` picks a robot's engine.

use rand::{Rng, SeedableRng};
use sdkre_tasks::{Done, StepResult};

fn main() {
    let mut args = std::env::args().skip(1);
    let task = args.next().unwrap_or_else(|| "humanoid".into());
    let scale: f32 = args.next().and_then(|s| s.parse().ok()).unwrap_or(1.0);
    let target: Option<u64> = args.next().and_then(|s| s.parse().ok());
    let n = 30;
    let mut t = match sdkre_tasks::resolve(&task).and_then(|d| d.make(n, 2)) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("error[task]: {e}");
            std::process::exit(1);
        }
    };
    t.reset(3);
    let mut out = StepResult::default();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let ad = t.spec().act_dim;
    let (mut episodes, mut lengths, mut running) = (0u64, 0u64, vec![0u64; n]);
    let start = std::time::Instant::now();
    let mut steps = 0;
    while target.map_or(steps < 300, |e| episodes < e) {
        steps += 1;
        let a: Vec<f32> = (0..n * ad)
            .map(|_| scale * if rng.random_bool(0.5) { 1.0 } else { -1.0 })
            .collect();
        t.step(&a, &mut out).expect("finite actions");
        for (e, d) in out.dones.iter().enumerate() {
            running[e] += 1;
            if *d != Done::No {
                episodes += 1;
                lengths += running[e];
                running[e] = 0;
            }
        }
    }
    println!(
        "{task}: {episodes} episode(s) ended, mean length {:.1} steps, {} blow-up(s), {:.2} s",
        lengths as f64 / episodes.max(1) as f64,
        t.stats().blowups,
        start.elapsed().as_secs_f64()
    );
}
