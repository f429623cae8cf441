//! The statistics of comparisons (the paper's Table 5 and Fig. 5): means and sample standard
//! deviations, Welch's two-sample t-test (unequal variances; two-sided p-value from the Student t
//! distribution with the Welch–Satterthwaite degrees of freedom), and Pearson's correlation.

use statrs::distribution::{ContinuousCDF, StudentsT};

/// Mean, or NaN for no values.
pub fn mean(x: &[f64]) -> f64 {
    x.iter().sum::<f64>() / x.len() as f64
}

/// Sample standard deviation (n − 1 in the denominator), or NaN for fewer than two values.
pub fn sample_std(x: &[f64]) -> f64 {
    if x.len() < 2 {
        return f64::NAN;
    }
    let m = mean(x);
    (x.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / (x.len() - 1) as f64).sqrt()
}

/// A Welch t-test of `a` against `b`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Welch {
    /// t statistic (positive when `a`'s mean is higher).
    pub t: f64,
    /// Welch–Satterthwaite degrees of freedom.
    pub df: f64,
    /// Two-sided p-value.
    pub p: f64,
}

/// Welch's t-test (as scipy's `ttest_ind(a, b, equal_var=False)`); `None` with fewer than two
/// values on a side or no variance on both.
pub fn welch(a: &[f64], b: &[f64]) -> Option<Welch> {
    if a.len() < 2 || b.len() < 2 {
        return None;
    }
    let (va, vb) = (
        sample_std(a).powi(2) / a.len() as f64,
        sample_std(b).powi(2) / b.len() as f64,
    );
    let se2 = va + vb;
    if se2 <= 0.0 || !se2.is_finite() {
        return None;
    }
    let t = (mean(a) - mean(b)) / se2.sqrt();
    let df = se2 * se2 / (va * va / (a.len() - 1) as f64 + vb * vb / (b.len() - 1) as f64);
    let dist = StudentsT::new(0.0, 1.0, df).ok()?;
    let p = 2.0 * (1.0 - dist.cdf(t.abs()));
    Some(Welch { t, df, p })
}

/// Pearson's correlation of paired values; `None` for fewer than two pairs or a constant side.
pub fn pearson(x: &[f64], y: &[f64]) -> Option<f64> {
    if x.len() != y.len() || x.len() < 2 {
        return None;
    }
    let (mx, my) = (mean(x), mean(y));
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (a, b) in x.iter().zip(y) {
        sxy += (a - mx) * (b - my);
        sxx += (a - mx) * (a - mx);
        syy += (b - my) * (b - my);
    }
    (sxx > 0.0 && syy > 0.0).then(|| sxy / (sxx * syy).sqrt())
}

/// The ranks of `x` from 1, ties given the mean of the ranks they span.
pub fn ranks(x: &[f64]) -> Vec<f64> {
    let mut order: Vec<usize> = (0..x.len()).collect();
    order.sort_by(|&a, &b| x[a].total_cmp(&x[b]));
    let mut r = vec![0.0; x.len()];
    let mut k = 0;
    while k < order.len() {
        let mut end = k + 1;
        while end < order.len() && x[order[end]] == x[order[k]] {
            end += 1;
        }
        // Positions k..end (0-based) are ranks k+1..=end.
        let mean_rank = (k + 1 + end) as f64 / 2.0;
        for &i in &order[k..end] {
            r[i] = mean_rank;
        }
        k = end;
    }
    r
}

/// Spearman's rank correlation (Pearson's of the tie-averaged ranks); `None` as [`pearson`].
pub fn spearman(x: &[f64], y: &[f64]) -> Option<f64> {
    if x.len() != y.len() {
        return None;
    }
    pearson(&ranks(x), &ranks(y))
}

/// Kendall's tau-b (ties on either side corrected); `None` for fewer than two pairs or a side
/// that is all ties.
pub fn kendall(x: &[f64], y: &[f64]) -> Option<f64> {
    if x.len() != y.len() || x.len() < 2 {
        return None;
    }
    let (mut concordant, mut discordant, mut tied_x, mut tied_y) = (0i64, 0i64, 0i64, 0i64);
    for i in 0..x.len() {
        for j in i + 1..x.len() {
            let dx = x[i].total_cmp(&x[j]) as i64;
            let dy = y[i].total_cmp(&y[j]) as i64;
            match (dx, dy) {
                (0, 0) => {}
                (0, _) => tied_x += 1,
                (_, 0) => tied_y += 1,
                _ if dx == dy => concordant += 1,
                _ => discordant += 1,
            }
        }
    }
    let nx = (concordant + discordant + tied_x) as f64;
    let ny = (concordant + discordant + tied_y) as f64;
    (nx > 0.0 && ny > 0.0).then(|| (concordant - discordant) as f64 / (nx * ny).sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;

    // scipy 1.17's `spearmanr(x, y).statistic` and `kendalltau(x, y).statistic` (tau-b).
    #[test]
    fn rank_correlations_match_scipy_with_ties() {
        let x = [1.0, 2.0, 2.0, 4.0, 5.0, 3.5];
        let y = [2.0, 1.0, 3.0, 3.0, 6.0, 0.5];
        close(spearman(&x, &y).unwrap(), 0.4852941176470589);
        close(kendall(&x, &y).unwrap(), 0.35714285714285715);
        let (a, b) = ([3.0, 1.0, 4.0, 1.5, 5.0], [30.0, 10.0, 40.0, 15.0, 50.0]);
        close(spearman(&a, &b).unwrap(), 1.0);
        close(kendall(&a, &b).unwrap(), 1.0);
        let rev: Vec<f64> = b.iter().map(|v| -v).collect();
        close(kendall(&a, &rev).unwrap(), -1.0);
        assert_eq!(ranks(&[2.0, 1.0, 2.0]), [2.5, 1.0, 2.5]);
        assert_eq!(kendall(&[1.0, 1.0], &[1.0, 2.0]), None);
        assert_eq!(spearman(&[1.0], &[1.0]), None);
    }

    fn close(a: f64, b: f64) {
        assert!((a - b).abs() <= 1e-9 * (1.0 + b.abs()), "{a} vs {b}");
    }

    // The expected numbers are scipy 1.17's: `ttest_ind(a, b, equal_var=False)` (statistic,
    // pvalue, df) and `pearsonr(x, y).statistic`.
    #[test]
    fn welch_matches_scipy() {
        let a = [500.0, 487.5, 492.0, 478.25, 499.0];
        let b = [312.0, 455.5, 398.0, 401.25, 367.0];
        let w = welch(&a, &b).unwrap();
        close(w.t, 4.388686713179315);
        close(w.df, 4.23181300216227);
        close(w.p, 0.010395652268474342);
        let w = welch(&[1.0, 2.0, 3.0], &[1.5, 1.25, 7.0, 2.0]).unwrap();
        close(w.t, -0.6333004963811236);
        close(w.df, 3.9807625010950365);
        close(w.p, 0.5610955378736875);
        assert!(
            welch(&[1.0], &[2.0, 3.0]).is_none(),
            "one value is no sample"
        );
        assert!(
            welch(&[1.0, 1.0], &[2.0, 2.0]).is_none(),
            "no variance at all"
        );
    }

    #[test]
    fn pearson_matches_scipy() {
        let x = [0.1, 0.5, 0.9, 1.3, 2.0, 2.2];
        let y = [1.0, 1.9, 3.2, 3.9, 6.1, 6.0];
        close(pearson(&x, &y).unwrap(), 0.9944282770047543);
        let r = pearson(&[1.0, 2.0, 3.0, 4.0, 5.0], &[5.0, 3.0, 4.0, 1.0, 2.0]).unwrap();
        close(r, -0.7999999999999999);
        assert!(pearson(&[1.0, 1.0], &[1.0, 2.0]).is_none());
    }

    #[test]
    fn mean_and_sample_std() {
        close(mean(&[1.0, 2.0, 6.0]), 3.0);
        close(sample_std(&[1.0, 2.0, 6.0]), (7.0f64).sqrt());
        assert!(sample_std(&[1.0]).is_nan());
    }
}
