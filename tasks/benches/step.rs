//! Env-steps per second of every task at 1, 64 and 1024 envs on 1 and 2 threads.
#![allow(missing_docs)] // criterion_group! generates undocumented public functions

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};

fn step(c: &mut Criterion) {
    for name in sdkre_tasks::names() {
        let mut g = c.benchmark_group(format!("step/{name}"));
        for (n, threads) in [(1usize, 1usize), (64, 1), (1024, 1), (64, 2), (1024, 2)] {
            let mut t = sdkre_tasks::make(name, n, threads).unwrap();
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
