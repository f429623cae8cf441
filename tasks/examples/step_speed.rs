//! Env-steps per second of a task under random actions, as one JSON line: what
//! `tasks/benches/hand_speed.py` sets beside MuJoCo stepping the same hand.
//!
//! `cargo run --release -p sdkre-tasks --example step_speed -- TASK ENVS THREADS STEPS`

use rand::{Rng, SeedableRng};
use sdkre_tasks::StepResult;

fn main() {
    let a: Vec<String> = std::env::args().skip(1).collect();
    if a.len() != 4 {
        eprintln!("usage: step_speed TASK ENVS THREADS STEPS");
        std::process::exit(2);
    }
    let def = sdkre_tasks::resolve(&a[0]).unwrap_or_else(|e| {
        eprintln!("error[task]: {e}");
        std::process::exit(1);
    });
    let n: usize = a[1].parse().expect("ENVS");
    let threads: usize = a[2].parse().expect("THREADS");
    let steps: usize = a[3].parse().expect("STEPS");
    let mut t = def.make(n, threads).expect("task");
    t.reset(1);
    let ad = def.spec.act_dim;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let mut out = StepResult::default();
    let mut act = vec![0.0f32; n * ad];
    // A short warm-up, then the timed loop (action draws included, as in training).
    for _ in 0..5 {
        t.step(&act, &mut out).unwrap();
    }
    let start = std::time::Instant::now();
    for _ in 0..steps {
        for v in act.iter_mut() {
            *v = rng.random_range(-1.0..1.0);
        }
        t.step(&act, &mut out).unwrap();
    }
    let secs = start.elapsed().as_secs_f64();
    let env_steps = (n * steps) as f64;
    println!(
        "{{\"task\": \"{}\", \"envs\": {n}, \"threads\": {threads}, \"env_steps_per_sec\": {:.1}, \"sim_secs_per_sec\": {:.2}, \"blowups\": {}}}",
        def.spec.name,
        env_steps / secs,
        env_steps / secs * f64::from(def.spec.control_dt),
        t.stats().blowups
    );
}
