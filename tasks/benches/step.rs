//! Env-steps per second of every task at 1, 64 and 1024 envs on 1 and 2 threads.
//!
//! `SDKRE_BENCH_TASKS=a.toml,b.toml cargo bench -p sdkre-tasks --bench step` measures those tasks
//! (names or task files) instead, so variants of a robot's task file are compared in one run.
#![allow(missing_docs)] // criterion_group! generates undocumented public functions

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};

fn step(c: &mut Criterion) {
    let tasks: Vec<String> = match std::env::var("SDKRE_BENCH_TASKS") {
        Ok(list) => list.split(',').map(str::to_string).collect(),
        Err(_) => sdkre_tasks::names().iter().map(|n| n.to_string()).collect(),
    };
    for task in &tasks {
        let def = sdkre_tasks::resolve(task).unwrap_or_else(|e| panic!("{task}: {e}"));
        let name = std::path::Path::new(task)
            .file_stem()
            .map_or(task.clone(), |s| s.to_string_lossy().into());
        let mut g = c.benchmark_group(format!("step/{name}"));
        for (n, threads) in [(1usize, 1usize), (64, 1), (1024, 1), (64, 2), (1024, 2)] {
            let mut t = def.make(n, threads).unwrap();
            t.reset(0);
            let ad = t.spec().act_dim;
            let actions: Vec<f32> = (0..n * ad)
                .map(|i| ((i * 7919) % 200) as f32 / 100.0 - 1.0)
                .collect();
            let mut out = sdkre_tasks::StepResult::default();
            g.throughput(Throughput::Elements(n as u64));
            g.bench_with_input(
                BenchmarkId::new(format!("{threads} thread(s)"), n),
                &n,
                |b, _| b.iter(|| t.step(&actions, &mut out).unwrap()),
            );
        }
        g.finish();
    }
}

criterion_group! {
    name = tasks;
    config = Criterion::default().sample_size(10).measurement_time(std::time::Duration::from_secs(2)).warm_up_time(std::time::Duration::from_millis(300));
    targets = step
}
criterion_main!(tasks);
