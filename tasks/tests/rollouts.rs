//! Every built-in task and the arm examples step bit-identically from one release to the next:
//! 1,000 seeded random-action steps of 16 environments, hashed (the observations after each
//! step, the reward rows, the dones, the episodes that ended with their TPS, and the counters at
//! the end). The hashes were recorded before the simulators moved behind the `Backend`
//! boundary; a change of physics, observation, reset or frame code that alters a single bit of
//! a rollout fails here, naming the tasks whose hashes moved.

use rand::{Rng, SeedableRng};
use sha2::{Digest, Sha256};

use sdkre_tasks::{Done, StepResult};

const ENVS: usize = 16;
const STEPS: usize = 1000;
const SEED: u64 = 7;

/// Held while a rollout picks its engine.
static ENGINE: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// The hash of a task's rollout. The recorded rollouts are rapier's: every rollout here steps
/// the robots on it, whatever engine the process's `SDKRE_PHYSICS` asks for (CI runs the robot
/// tests on both engines).
#[allow(unsafe_code)]
fn rollout_hash(task: &str, threads: usize, seed: u64) -> String {
    let _pin = ENGINE.lock().unwrap_or_else(|e| e.into_inner());
    // SAFETY: this file's tests set the variable only here, under the lock, to one value.
    unsafe { std::env::set_var("SDKRE_PHYSICS", "rapier") };
    let def = sdkre_tasks::resolve(task).unwrap_or_else(|e| panic!("{task}: {e}"));
    let mut t = def
        .make(ENVS, threads)
        .unwrap_or_else(|e| panic!("{task}: {e}"));
    t.reset(seed);
    let mut h = Sha256::new();
    let put = |h: &mut Sha256, v: &[f32]| {
        for x in v {
            h.update(x.to_bits().to_le_bytes());
        }
    };
    put(&mut h, t.observations());
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut actions = vec![0.0f32; ENVS * def.spec.act_dim];
    let mut out = StepResult::default();
    for _ in 0..STEPS {
        for a in &mut actions {
            // Some actions beyond [-1, 1], so the clamping is part of the rollout.
            *a = rng.random_range(-1.2..1.2);
        }
        t.step(&actions, &mut out)
            .unwrap_or_else(|e| panic!("{task}: {e}"));
        put(&mut h, &out.rows);
        put(&mut h, t.observations());
        for d in &out.dones {
            h.update([match d {
                Done::No => 0u8,
                Done::Terminated => 1,
                Done::Truncated => 2,
            }]);
        }
        for (env, tps) in &out.episodes {
            h.update((*env as u64).to_le_bytes());
            h.update(tps.to_bits().to_le_bytes());
        }
    }
    let s = t.stats();
    h.update(s.episodes.to_le_bytes());
    h.update(s.blowups.to_le_bytes());
    h.update(
        s.running_average
            .unwrap_or(f64::NAN)
            .to_bits()
            .to_le_bytes(),
    );
    h.update(t.tps().to_bits().to_le_bytes());
    hex::encode(h.finalize())
}

fn arm(file: &str) -> String {
    format!("{}/models/arm/{file}", env!("CARGO_MANIFEST_DIR"))
}

/// (task, hash) as recorded with rapier's multibodies before the boundary (rapier then the
/// default engine).
const RECORDED: &[(&str, &str)] = &[
    (
        "cart-pole",
        "805205de355bfab909d5c25f2f57cd44d94fa5d172f502d8d562b04c617403cc",
    ),
    (
        "ball-balance",
        "4100dc92884767e8114be582e6c979df2909256dab36d0deb953c7de2631f0d0",
    ),
    (
        "quadcopter",
        "d6063f8288dedbe8e9cbeb6b8c9a9d1f328bbb81a9abe8fcf167b8bfddbd2d38",
    ),
    (
        "ant",
        "5ae968c1637541fee469eea4775f9174e3b5dd9de032927a780075604193f5c9",
    ),
    (
        "humanoid",
        "46a09d8e398317130eec50b9dc52126fce07c294e2420c7b6028e6787a38c720",
    ),
    (
        "shadow-hand",
        "500b2adf0bb7fa3f93d803ed9a4271f6fade7293f1d44661079ae7df643092c0",
    ),
    (
        "allegro-hand",
        "69e3e93fa39f2fdb7d3bb4218611b3cabc5b3953ae887d78a55de700e98ba5fb",
    ),
    (
        "arm/reach.toml",
        "db957c0057411897732461550300031628e73c80af850569d922f292a52f481b",
    ),
    (
        "arm/push.toml",
        "28893f5c786ef892496e2e82da1e720300315c9ef536e3b1da138b223bd0534c",
    ),
];

#[test]
fn every_built_in_task_and_the_arms_step_bit_identically() {
    let mut moved = Vec::new();
    let mut all = Vec::new();
    for (task, want) in RECORDED {
        let name = match task.strip_prefix("arm/") {
            Some(f) => arm(f),
            None => task.to_string(),
        };
        let got = rollout_hash(&name, 1, SEED);
        all.push(format!("    (\"{task}\", \"{got}\"),"));
        if got != *want {
            moved.push(*task);
        }
    }
    assert!(
        moved.is_empty(),
        "the rollouts of {moved:?} are not the recorded ones; now:\n{}",
        all.join("\n")
    );
}

#[test]
fn a_rollout_depends_on_its_seed_and_not_on_the_thread_count() {
    let one = rollout_hash("ant", 1, SEED);
    assert_eq!(
        one,
        rollout_hash("ant", 3, SEED),
        "three threads step the same rollout"
    );
    assert_ne!(
        one,
        rollout_hash("ant", 1, SEED + 1),
        "another seed, another rollout"
    );
}
