//! Running mean and variance (Chan et al.'s parallel update), for observation normalisation and
//! return-based reward scaling.

use serde::{Deserialize, Serialize};

/// Running per-dimension mean and population variance.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunningNorm {
    /// Means.
    pub mean: Vec<f64>,
    /// Population variances.
    pub var: Vec<f64>,
    /// Samples seen (starts at a tiny positive count, so the first batch dominates).
    pub count: f64,
}

impl RunningNorm {
    /// A normaliser of `dim` dimensions with mean 0 and variance 1.
    pub fn new(dim: usize) -> RunningNorm {
        RunningNorm {
            mean: vec![0.0; dim],
            var: vec![1.0; dim],
            count: 1e-4,
        }
    }

    /// Dimensions.
    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// Folds `rows` rows of `x` into the statistics.
    pub fn update(&mut self, x: &[f32], rows: usize) {
        let d = self.dim();
        debug_assert_eq!(x.len(), rows * d);
        if rows == 0 {
            return;
        }
        let n = rows as f64;
        for j in 0..d {
            let mut sum = 0.0;
            for r in 0..rows {
                sum += x[r * d + j] as f64;
            }
            let bm = sum / n;
            let mut m2 = 0.0;
            for r in 0..rows {
                let dv = x[r * d + j] as f64 - bm;
                m2 += dv * dv;
            }
            let bv = m2 / n;
            let total = self.count + n;
            let delta = bm - self.mean[j];
            self.mean[j] += delta * n / total;
            self.var[j] =
                (self.var[j] * self.count + bv * n + delta * delta * self.count * n / total)
                    / total;
        }
        self.count += n;
    }

    /// Writes `(x − mean) / sqrt(var + 1e-8)`, clipped to `±clip`, into `out`.
    pub fn apply(&self, x: &[f32], clip: f32, out: &mut Vec<f32>) {
        let d = self.dim();
        out.clear();
        for (i, v) in x.iter().enumerate() {
            let j = i % d;
            let z = ((*v as f64 - self.mean[j]) / (self.var[j] + 1e-8).sqrt()) as f32;
            out.push(z.clamp(-clip, clip));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn batches_give_the_statistics_of_the_whole() {
        let data: Vec<f32> = (0..40).map(|i| ((i * 37) % 11) as f32 - 3.0).collect();
        let mut a = RunningNorm::new(2);
        a.count = 0.0;
        a.update(&data[..14], 7);
        a.update(&data[14..], 13);
        for j in 0..2 {
            let col: Vec<f64> = data.iter().skip(j).step_by(2).map(|v| *v as f64).collect();
            let m = col.iter().sum::<f64>() / col.len() as f64;
            let v = col.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / col.len() as f64;
            assert!((a.mean[j] - m).abs() < 1e-9 && (a.var[j] - v).abs() < 1e-9);
        }
    }

    #[test]
    fn apply_standardises_and_clips() {
        let n = RunningNorm {
            mean: vec![1.0],
            var: vec![4.0],
            count: 10.0,
        };
        let mut out = Vec::new();
        n.apply(&[3.0, 1.0, 101.0], 5.0, &mut out);
        assert!((out[0] - 1.0).abs() < 1e-6 && out[1] == 0.0 && out[2] == 5.0);
    }
}
