//! The PPO networks: forward + backward of one minibatch (1024 × obs → 64 → 64 → act) with the
//! hand-written MLP, against the same network in candle (autodiff on the CPU).
#![allow(missing_docs)] // criterion_group! generates undocumented public functions

use candle_core::{Device, Tensor, Var};
use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use rand::{Rng, SeedableRng};
use sdkre_checks::nn::{Cache, Mlp};

struct CandleMlp {
    layers: Vec<(Var, Var)>,
}

impl CandleMlp {
    fn from(m: &Mlp, dev: &Device) -> CandleMlp {
        let mut layers = Vec::new();
        let mut off = 0;
        for w in m.sizes.windows(2) {
            let (i, o) = (w[0], w[1]);
            let wt = Var::from_slice(&m.params[off..off + i * o], (i, o), dev).unwrap();
            let b = Var::from_slice(&m.params[off + i * o..off + i * o + o], o, dev).unwrap();
            off += i * o + o;
            layers.push((wt, b));
        }
        CandleMlp { layers }
    }

    fn loss_and_grads(&self, x: &Tensor, c: &Tensor) -> f32 {
        let mut h = x.clone();
        for (k, (w, b)) in self.layers.iter().enumerate() {
            h = h
                .matmul(w.as_tensor())
                .unwrap()
                .broadcast_add(b.as_tensor())
                .unwrap();
            if k + 1 < self.layers.len() {
                h = h.tanh().unwrap();
            }
        }
        let loss = h.mul(c).unwrap().sum_all().unwrap();
        let grads = loss.backward().unwrap();
        grads
            .get(self.layers[0].0.as_tensor())
            .unwrap()
            .sum_all()
            .unwrap()
            .to_scalar::<f32>()
            .unwrap()
    }
}

fn mlp(c: &mut Criterion) {
    let mut g = c.benchmark_group("mlp forward+backward, minibatch 1024");
    let dev = Device::Cpu;
    for (od, ad) in [(4usize, 1usize), (23, 3), (21, 12)] {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let net = Mlp::new(&[od, 64, 64, ad], 1.0, &mut rng);
        let b = 1024;
        let x: Vec<f32> = (0..b * od).map(|_| rng.random_range(-1.0..1.0)).collect();
        let d: Vec<f32> = (0..b * ad).map(|_| rng.random_range(-1.0..1.0)).collect();
        let label = format!("obs {od} act {ad}");
        let mut cache = Cache::default();
        let mut grad = vec![0.0; net.len()];
        g.bench_function(BenchmarkId::new("hand-written", &label), |bch| {
            bch.iter(|| {
                net.forward(&x, b, &mut cache);
                net.backward(&mut cache, b, &d, &mut grad);
            })
        });
        let cm = CandleMlp::from(&net, &dev);
        let xt = Tensor::from_slice(&x, (b, od), &dev).unwrap();
        let ct = Tensor::from_slice(&d, (b, ad), &dev).unwrap();
        g.bench_function(BenchmarkId::new("candle", &label), |bch| {
            bch.iter(|| cm.loss_and_grads(&xt, &ct))
        });
    }
    g.finish();
}

fn activation(c: &mut Criterion) {
    let mut g = c.benchmark_group("tanh of 65,536 values (one hidden layer of a minibatch)");
    let x: Vec<f32> = (0..65_536)
        .map(|i| ((i * 7919) % 4001) as f32 / 1000.0 - 2.0)
        .collect();
    let mut y = vec![0.0f32; x.len()];
    g.bench_function("f32::tanh", |b| {
        b.iter(|| y.iter_mut().zip(&x).for_each(|(y, x)| *y = x.tanh()))
    });
    g.bench_function("sdkre::trainer::nn::tanh", |b| {
        b.iter(|| {
            y.iter_mut()
                .zip(&x)
                .for_each(|(y, x)| *y = sdkre_checks::nn::tanh(*x))
        })
    });
    g.finish();
}

criterion_group! {
    name = ppo;
    config = Criterion::default().sample_size(30).measurement_time(std::time::Duration::from_secs(3)).warm_up_time(std::time::Duration::from_millis(500));
    targets = activation, mlp
}
criterion_main!(ppo);
