//! Screening one candidate: the task's human reward, sandboxed, over every row of a bank of the
//! task (4 episodes of each source; the bank's training is one PPO batch, since only its rows'
//! count matters here). The build time of each bank is printed beside it.
#![allow(missing_docs)] // criterion_group! generates undocumented public functions

use std::time::Instant;

use criterion::{Criterion, criterion_group, criterion_main};
use sdkre::compiler::{Compiler, Target};
use sdkre::sandbox::{Provenance, Sandbox, SandboxLimits};

fn screen(c: &mut Criterion) {
    let compiler = Compiler::new().expect("compiler");
    let sandbox = Sandbox::new().unwrap();
    let mut g = c.benchmark_group("screen one candidate");
    g.sample_size(20);
    for task in ["cart-pole", "ant", "humanoid", "shadow-hand"] {
        let spec = sdkre_tasks::resolve(task).unwrap().spec;
        let src = sdkre::compiler::native::human::source(task).unwrap();
        let wasm = compiler.compile(src, &Target::of(&spec)).unwrap().wasm;
        let plugin = sandbox
            .load_as(&wasm, SandboxLimits::default(), Provenance::Sdkre)
            .unwrap();
        let mut opts = sdkre::screen::record::default_options(task).unwrap();
        opts.train.steps = opts.train.ppo.batch_steps as u64;
        let t = Instant::now();
        let mut human = plugin.instance();
        let bank = sdkre::screen::record::build(
            &opts,
            sdkre::screen::record::Policies::Train(&mut human),
            &mut |_| {},
        )
        .unwrap();
        let rows = bank.rows.len() / bank.header.row_width;
        eprintln!(
            "{task}: bank of {} episodes, {rows} rows, recorded in {:.1} s",
            bank.header.episodes.len(),
            t.elapsed().as_secs_f64()
        );
        let mut inst = plugin.instance();
        g.bench_function(format!("{task} ({rows} rows)"), |b| {
            b.iter(|| sdkre::screen::screen(&bank, &mut inst).unwrap())
        });
    }
    g.finish();
}

criterion_group!(benches, screen);
criterion_main!(benches);
