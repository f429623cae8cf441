//! SD-KRE core timings: decoupling one reward, scoring 10 units × 500 iterations, and upsert +
//! top-K on a 10,000-record knowledge base (the paper's Table 4 stages).
#![allow(missing_docs)] // criterion_group! generates undocumented public functions

use std::collections::BTreeMap;

use criterion::{Criterion, criterion_group, criterion_main};
use sdkre::core::kb::{Finding, KnowledgeBase, Origin};
use sdkre::core::score::{LogRow, ScoreConfig, Tier, UnitScore};

/// An LLM-style reply: prose, a helper, constants, five units.
const REPLY: &str = r#"Here is an improved reward function.

```rust
const DIST_SCALE: f32 = 0.5;
const VEL_W: f32 = 0.05;

fn tilt(o: &Obs) -> f32 {
    (1.0 - o.tray_rot.up().z).abs()
}

pub fn compute_reward(o: &Obs) -> (f32, RewDict) {
    let d = o.ball_pos.xy().norm();
    let distance_reward = (-d / DIST_SCALE).exp();
    let velocity_penalty = -VEL_W * o.ball_vel.norm_squared();
    let tilt_penalty = -0.2 * tilt(o);
    let contact_reward = if o.ball_contact > 0.5 { 0.3 } else { -1.0 };
    let smooth = {
        let a = o.actions;
        -0.01 * (a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
    };
    let total = distance_reward + velocity_penalty + tilt_penalty + contact_reward + smooth;
    (total, rew_dict! {
        "distance_reward" => distance_reward,
        "velocity_penalty" => velocity_penalty,
        "tilt_penalty" => tilt_penalty,
        "contact_reward" => contact_reward,
        "action_smoothness" => smooth,
    })
}
```
"#;

fn log(units: usize, iterations: usize) -> Vec<LogRow> {
    (0..iterations)
        .map(|i| {
            let x = i as f64;
            let u: BTreeMap<String, f64> = (0..units)
                .map(|k| {
                    (
                        format!("unit_{k}"),
                        (x * 0.01 * (k + 1) as f64).sin() + 0.001 * x,
                    )
                })
                .collect();
            LogRow {
                iteration: i as u64,
                env_steps: (i * 4096) as u64,
                tps: 10.0 + x * 0.9 + (x * 0.3).sin(),
                total_reward: 0.5 + 0.001 * x,
                units: u,
            }
        })
        .collect()
}

fn kb(n: usize) -> KnowledgeBase {
    let mut kb = KnowledgeBase::default();
    let tasks = ["cart-pole", "ball-balance", "quadcopter"];
    for i in 0..n {
        let s = (i % 97) as f64 / 97.0;
        let score = UnitScore {
            s1: s,
            s2: s,
            s3: s,
            s4: s,
            score: s,
            tier: Tier::of(s),
        };
        let snippet = format!(
            "fn unit_{i}(o: &Obs) -> f32 {{\n    -{}.5 * o.cart_vel.abs()\n}}\n",
            i
        );
        let name = format!("unit_{i}");
        let origin = Origin {
            run: "bench".into(),
            iteration: (i % 5) as u32,
            candidate: Some((i % 16) as u32),
            at: 0,
        };
        kb.upsert(&Finding {
            name: &name,
            task: tasks[i % 3],
            snippet: &snippet,
            expr: "e",
            score: &score,
            origin,
        });
    }
    kb
}

fn benches(c: &mut Criterion) {
    let code = sdkre::compiler::unwrap::extract_code(REPLY).unwrap();
    c.bench_function("decouple: 5-unit LLM reply", |b| {
        b.iter(|| sdkre::core::decouple::decouple(std::hint::black_box(&code)).unwrap())
    });
    let rows = log(10, 500);
    let cfg = ScoreConfig::default();
    c.bench_function("score: 10 units x 500 iterations", |b| {
        b.iter(|| sdkre::core::score::score_log(std::hint::black_box(&rows), &cfg))
    });
    let base = kb(10_000);
    let score = UnitScore {
        s1: 0.9,
        s2: 0.8,
        s3: 0.7,
        s4: 0.6,
        score: 0.8,
        tier: Tier::Core,
    };
    c.bench_function("kb: upsert + top-3 on 10,000 records", |b| {
        let mut k = base.clone();
        let mut i = 0u64;
        b.iter(|| {
            i += 1;
            let snippet = format!("fn fresh(o: &Obs) -> f32 {{ {i}.0 }}");
            let origin = Origin {
                run: "b".into(),
                iteration: 1,
                candidate: None,
                at: 0,
            };
            k.upsert(&Finding {
                name: "fresh",
                task: "cart-pole",
                snippet: &snippet,
                expr: "e",
                score: &score,
                origin,
            });
            k.top_k(Some("cart-pole"), 3).len()
        })
    });
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("kb.json");
    base.save(&path).unwrap();
    c.bench_function("kb: load a 10,000-record file", |b| {
        b.iter(|| KnowledgeBase::load(&path).unwrap().len())
    });
    c.bench_function(
        "kb: locked update (load, upsert, atomic save) of 10,000 records",
        |b| {
            b.iter(|| {
                sdkre::core::kb::update(&path, |k| {
                    let origin = Origin {
                        run: "b".into(),
                        iteration: 1,
                        candidate: None,
                        at: 0,
                    };
                    k.upsert(&Finding {
                        name: "again",
                        task: "cart-pole",
                        snippet: "fn again(o: &Obs) -> f32 { 1.0 }",
                        expr: "1.0",
                        score: &score,
                        origin,
                    })
                })
                .unwrap()
            })
        },
    );
}

/// Checking a reward batch for NaN and infinities: the vectorisable chunked check against
/// `position`, which stops at the first bad value and so is checked one value at a time.
fn output_check(c: &mut Criterion) {
    let values: Vec<f32> = (0..4096 * 4).map(|i| (i as f32 * 0.37).sin()).collect();
    let mut g = c.benchmark_group("finiteness check of 4096 envs x 4 values");
    g.bench_function("position(!is_finite)", |b| {
        b.iter(|| {
            std::hint::black_box(&values)
                .iter()
                .position(|v| !v.is_finite())
        })
    });
    g.bench_function("first_non_finite (chunks of 64)", |b| {
        b.iter(|| sdkre::reward::first_non_finite(std::hint::black_box(&values)))
    });
    g.finish();
}

criterion_group! {
    name = core;
    config = Criterion::default().sample_size(20).measurement_time(std::time::Duration::from_secs(3)).warm_up_time(std::time::Duration::from_secs(1));
    targets = benches, output_check
}
criterion_main!(core);
