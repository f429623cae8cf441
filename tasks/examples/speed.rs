fn main() {
    let name = std::env::args().nth(1).unwrap_or("cart-pole".into());
    for (n, th) in [(1, 1), (64, 1), (1024, 1), (1024, 2)] {
        let mut t = sdkre_tasks::make(&name, n, th).unwrap();
        let ad = t.spec().act_dim;
        let mut out = sdkre_tasks::StepResult::default();
        let acts: Vec<f32> = (0..n * ad).map(|i| ((i * 7919) % 200) as f32 / 100.0 - 1.0).collect();
        let steps = (200_000 / n).max(50);
        let start = std::time::Instant::now();
        for _ in 0..steps { t.step(&acts, &mut out).unwrap(); }
        let el = start.elapsed().as_secs_f64();
        println!("{name} n={n} threads={th}: {:.0} env-steps/s; tps {:.1} stats {:?}", (steps * n) as f64 / el, t.tps(), t.stats());
    }
}
