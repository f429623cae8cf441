//! The sandboxed reward call against the same reward built natively (1, 64, 4096 envs), and
//! candidate compile time, cold (rustc runs) and warm (cache hit).
#![allow(missing_docs)] // criterion_group! generates undocumented public functions

use std::time::{Duration, Instant};

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use sdkre::compiler::{Compiler, Target};
use sdkre::reward::{RewardFn, RewardOutput};
use sdkre::sandbox::{Provenance, Sandbox, SandboxLimits, SandboxOptions};

fn rows(task: &str, n: usize) -> Vec<f32> {
    sdkre_tasks::RandomRollout::new(task, n, 1)
        .and_then(|mut r| r.rows_after(20))
        .unwrap()
}

fn target(task: &str) -> Target {
    Target::of(&sdkre_tasks::resolve(task).unwrap().spec)
}

fn reward_call(c: &mut Criterion) {
    let compiler = Compiler::new().expect("compiler");
    let sandbox = Sandbox::new().unwrap();
    let unlimited = Sandbox::with_options(SandboxOptions {
        fuel: false,
        epoch: false,
        ..SandboxOptions::default()
    })
    .unwrap();
    let bare = Sandbox::with_options(SandboxOptions {
        fuel: false,
        epoch: false,
        nan_canonicalization: false,
    })
    .unwrap();
    for task in sdkre_tasks::names() {
        let src = sdkre::compiler::native::human::source(task).unwrap();
        let wasm = compiler.compile(src, &target(task)).unwrap().wasm;
        // As sdkre's own compiled components run (no NaN canonicalisation), and as a foreign
        // component of the same code would (canonicalised).
        let plugin = sandbox
            .load_as(&wasm, SandboxLimits::default(), Provenance::Sdkre)
            .unwrap();
        let foreign = sandbox.load(&wasm, SandboxLimits::default()).unwrap();
        let free = unlimited.load(&wasm, SandboxLimits::default()).unwrap();
        let naked = bare.load(&wasm, SandboxLimits::default()).unwrap();
        let mut g = c.benchmark_group(format!("reward call/{task}"));
        for n in [1usize, 64, 4096] {
            let obs = rows(task, n);
            let mut out = RewardOutput::default();
            let mut native = sdkre::compiler::native::human::native(task).unwrap();
            g.bench_with_input(BenchmarkId::new("native", n), &n, |b, &n| {
                b.iter(|| native.compute(&obs, n, &mut out).unwrap())
            });
            let mut inst = plugin.instance();
            g.bench_with_input(BenchmarkId::new("sandboxed", n), &n, |b, &n| {
                b.iter(|| inst.compute(&obs, n, &mut out).unwrap())
            });
            let mut inst = foreign.instance();
            g.bench_with_input(
                BenchmarkId::new("sandboxed as foreign (NaN canonicalised)", n),
                &n,
                |b, &n| b.iter(|| inst.compute(&obs, n, &mut out).unwrap()),
            );
            let mut inst = naked.instance();
            g.bench_with_input(
                BenchmarkId::new("sandboxed, no fuel, epoch or NaN canonicalisation", n),
                &n,
                |b, &n| b.iter(|| inst.compute(&obs, n, &mut out).unwrap()),
            );
            let mut inst = free.instance();
            g.bench_with_input(
                BenchmarkId::new("sandboxed, no fuel or epoch", n),
                &n,
                |b, &n| b.iter(|| inst.compute(&obs, n, &mut out).unwrap()),
            );
        }
        // A reward that reads nothing: what remains is moving the batch in and out of the guest
        // and the batch loop itself.
        let noop = "pub fn compute_reward(o: &Obs) -> (f32, RewDict) { (0.0, rew_dict! { \"zero\" => 0.0 }) }";
        let noop = sandbox
            .load(
                &compiler.compile(noop, &target(task)).unwrap().wasm,
                SandboxLimits::default(),
            )
            .unwrap();
        let noop_wasm = compiler.compile(
            "pub fn compute_reward(o: &Obs) -> (f32, RewDict) { (0.0, rew_dict! { \"zero\" => 0.0 }) }",
            &target(task),
        );
        let noop_bare = bare
            .load(&noop_wasm.unwrap().wasm, SandboxLimits::default())
            .unwrap();
        let obs = rows(task, 4096);
        let mut out = RewardOutput::default();
        let mut inst = noop.instance();
        g.bench_function("sandboxed no-op reward/4096", |b| {
            b.iter(|| inst.compute(&obs, 4096, &mut out).unwrap())
        });
        let mut inst = noop_bare.instance();
        g.bench_function(
            "sandboxed no-op reward, no fuel, epoch or NaN canonicalisation/4096",
            |b| b.iter(|| inst.compute(&obs, 4096, &mut out).unwrap()),
        );
        let obs = rows(task, 1);
        g.bench_function("instantiate + first call (1 env)", |b| {
            b.iter(|| plugin.instance().compute(&obs, 1, &mut out).unwrap())
        });
        g.finish();
    }
}

/// Moving a 4096-env quadcopter batch (33 values per row): the row copy the sandbox does, against
/// gathering only the columns a reward reads into column-major order (an alternative input
/// layout that would copy less).
fn input_batch(c: &mut Criterion) {
    let n = 4096;
    let w = 33;
    let rows = rows("quadcopter", n);
    let mut out = vec![0.0f32; n * w];
    let mut g = c.benchmark_group("input batch/quadcopter 4096 envs");
    g.bench_function("copy the rows (540 KB)", |b| {
        b.iter(|| out.copy_from_slice(std::hint::black_box(&rows)))
    });
    let gather = |cols: &[usize], out: &mut [f32]| {
        for (c, &col) in cols.iter().enumerate() {
            for (o, row) in out[c * n..][..n].iter_mut().zip(rows.chunks_exact(w)) {
                *o = row[col];
            }
        }
    };
    let read: Vec<usize> = vec![0, 1, 2, 3, 4, 5, 6, 10, 11, 12];
    g.bench_function("gather the 10 columns the human reward reads", |b| {
        b.iter(|| gather(std::hint::black_box(&read), &mut out))
    });
    let all: Vec<usize> = (0..w).collect();
    g.bench_function("gather all 33 columns", |b| {
        b.iter(|| gather(std::hint::black_box(&all), &mut out))
    });
    g.finish();
}

fn compile_time(c: &mut Criterion) {
    let compiler = Compiler::new().expect("compiler");
    let t = target("cart-pole");
    let src = sdkre::compiler::native::human::source("cart-pole").unwrap();
    let mut g = c.benchmark_group("compile/cart-pole human reward");
    g.sample_size(10).measurement_time(Duration::from_secs(10));
    let stamp = std::process::id() as u64 * 1_000_000 + Instant::now().elapsed().as_nanos() as u64;
    let mut k = 0u64;
    g.bench_function("cold (rustc)", |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            for _ in 0..iters {
                k += 1;
                // A distinct comment makes a distinct cache key, so rustc runs every time.
                let unique = format!("{src}\n// bench {stamp} {k} {:?}\n", Instant::now());
                let start = Instant::now();
                compiler.compile(&unique, &t).unwrap();
                total += start.elapsed();
            }
            total
        })
    });
    let sandbox = Sandbox::new().unwrap();
    let cwasm_dir = tempfile::tempdir().unwrap();
    g.bench_function(
        "cold: source to loaded plugin (validate + rustc + wasmtime compile)",
        |b| {
            b.iter_custom(|iters| {
                let mut total = Duration::ZERO;
                for _ in 0..iters {
                    k += 1;
                    let unique = format!("{src}\n// bench load {stamp} {k} {:?}\n", Instant::now());
                    let start = Instant::now();
                    let c = compiler.compile(&unique, &t).unwrap();
                    sandbox.load(&c.wasm, SandboxLimits::default()).unwrap();
                    total += start.elapsed();
                }
                total
            })
        },
    );
    compiler.compile(src, &t).unwrap();
    g.bench_function("warm: component cache hit", |b| {
        b.iter(|| compiler.compile(src, &t).unwrap())
    });
    let wasm = compiler.compile(src, &t).unwrap().wasm;
    sandbox
        .load_cached(
            &wasm,
            SandboxLimits::default(),
            Provenance::Sdkre,
            cwasm_dir.path(),
        )
        .unwrap();
    g.bench_function(
        "warm: cached source to loaded plugin (component + precompiled artefact)",
        |b| {
            b.iter(|| {
                let c = compiler.compile(src, &t).unwrap();
                sandbox
                    .load_cached(
                        &c.wasm,
                        SandboxLimits::default(),
                        Provenance::Sdkre,
                        cwasm_dir.path(),
                    )
                    .unwrap()
            })
        },
    );
    g.finish();
}

criterion_group! {
    name = sandbox;
    config = Criterion::default().sample_size(30).measurement_time(Duration::from_secs(2)).warm_up_time(Duration::from_millis(500));
    targets = reward_call, input_batch, compile_time
}
criterion_main!(sandbox);
