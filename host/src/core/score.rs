//! Four-dimension importance scores of reward units from a training log (paper §3.2, eqs. 1–7).
//!
//! Series run over training iterations: `P` the task's TPS, `U` a unit's mean value, `R` the mean
//! total reward. Statistics are population statistics (ddof = 0) and `EPS = 1e-8`.
//!
//! - S1 = |Pearson(P, U)|, 0 when either series is constant;
//! - S2 = x·e^(1−x) with x = CV/CV_target, CV = std(U)/(|mean(U)|+ε);
//! - S3 = exp(−2(R_norm−1)²/9) with R_norm = (max U − min U)/(|mean R|+ε);
//! - S4 = sigmoid(k/(σ_μ+ε)), k the least-squares slope of the means μ_j of K contiguous segments
//!   (sizes differ by at most one, longer first) against j = 0..K−1, σ_μ their std; with fewer
//!   points than K each point is a segment, and with fewer than 2 points S4 = 0.5;
//! - S = Σ w_i S_i over the kept dimensions, divided by the kept weights' sum.
//!
//! A unit missing from some rows is scored on the rows where it appears, with `P` and `R` taken
//! from the same rows.

use std::collections::BTreeMap;
use std::fmt;
use std::path::Path;

use serde::{Deserialize, Serialize};

/// Guard against division by zero, as in the paper.
pub const EPS: f64 = 1e-8;

/// One of the four scoring dimensions.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, PartialOrd, Ord)]
#[serde(rename_all = "lowercase")]
pub enum Dim {
    /// Performance correlation.
    S1,
    /// Stability.
    S2,
    /// Numerical range.
    S3,
    /// Temporal trend.
    S4,
}

impl Dim {
    /// Parses `s1`..`s4`.
    pub fn parse(s: &str) -> Option<Dim> {
        match s.to_ascii_lowercase().as_str() {
            "s1" => Some(Dim::S1),
            "s2" => Some(Dim::S2),
            "s3" => Some(Dim::S3),
            "s4" => Some(Dim::S4),
            _ => None,
        }
    }

    fn index(self) -> usize {
        self as usize
    }
}

/// Scoring parameters (paper Table 3 and §3.2 defaults).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ScoreConfig {
    /// Weights ω1..ω4 of S1..S4.
    pub weights: [f64; 4],
    /// The coefficient of variation at which S2 peaks.
    pub cv_target: f64,
    /// Number of contiguous segments K for the trend score S4.
    pub trend_segments: usize,
    /// Dimensions left out of S (ablations); the remaining weights are renormalised.
    pub drop: Vec<Dim>,
}

impl Default for ScoreConfig {
    fn default() -> ScoreConfig {
        ScoreConfig {
            weights: [0.4, 0.2, 0.2, 0.2],
            cv_target: 0.4,
            trend_segments: 5,
            drop: Vec::new(),
        }
    }
}

/// Tier of a unit by its score S, with the paper's names (§3.2): the one vocabulary of scores,
/// knowledge-base listings and prompts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Tier {
    /// S ≥ 0.8: reuse with minimal changes.
    Core,
    /// 0.4 < S < 0.8: worth improving.
    Auxiliary,
    /// S ≤ 0.4: replace.
    Invalid,
}

impl Tier {
    /// The tier of a score.
    pub fn of(score: f64) -> Tier {
        if score >= 0.8 {
            Tier::Core
        } else if score > 0.4 {
            Tier::Auxiliary
        } else {
            Tier::Invalid
        }
    }
}

impl fmt::Display for Tier {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Tier::Core => "core",
            Tier::Auxiliary => "auxiliary",
            Tier::Invalid => "invalid",
        })
    }
}

/// The scores of one unit.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct UnitScore {
    /// Performance correlation.
    pub s1: f64,
    /// Stability.
    pub s2: f64,
    /// Numerical range.
    pub s3: f64,
    /// Temporal trend.
    pub s4: f64,
    /// Weighted total S.
    pub score: f64,
    /// Tier of S.
    pub tier: Tier,
}

/// One row of a training log: what scoring reads (other fields are ignored).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LogRow {
    /// PPO iteration.
    pub iteration: u64,
    /// Env-steps so far.
    #[serde(default)]
    pub env_steps: u64,
    /// Ground-truth task performance score of the iteration.
    pub tps: f64,
    /// Mean total reward of the iteration.
    pub total_reward: f64,
    /// Mean value of every unit over the iteration.
    #[serde(default)]
    pub units: BTreeMap<String, f64>,
}

/// A training log that could not be read.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    /// The file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
    /// A line is not a valid log row.
    #[error("line {line}: {message}")]
    Parse {
        /// 1-based line.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// No rows.
    #[error("the log has no rows")]
    Empty,
}

/// Parses JSON Lines training-log text; blank lines are skipped.
pub fn parse_log(text: &str) -> Result<Vec<LogRow>, LogError> {
    let mut rows = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let row: LogRow = serde_json::from_str(line).map_err(|e| LogError::Parse {
            line: i + 1,
            message: e.to_string(),
        })?;
        rows.push(row);
    }
    if rows.is_empty() {
        return Err(LogError::Empty);
    }
    Ok(rows)
}

/// Reads a training log file.
pub fn read_log(path: &Path) -> Result<Vec<LogRow>, LogError> {
    let text = std::fs::read_to_string(path).map_err(|source| LogError::Io {
        path: path.display().to_string(),
        source,
    })?;
    parse_log(&text)
}

/// Scores every unit that appears in the log, by name.
pub fn score_log(rows: &[LogRow], cfg: &ScoreConfig) -> BTreeMap<String, UnitScore> {
    let mut names: Vec<&String> = rows.iter().flat_map(|r| r.units.keys()).collect();
    names.sort();
    names.dedup();
    let mut out = BTreeMap::new();
    for name in names {
        let (mut p, mut u, mut r) = (Vec::new(), Vec::new(), Vec::new());
        for row in rows {
            if let Some(&v) = row.units.get(name)
                && v.is_finite()
                && row.tps.is_finite()
                && row.total_reward.is_finite()
            {
                p.push(row.tps);
                u.push(v);
                r.push(row.total_reward);
            }
        }
        out.insert(name.clone(), score_series(&p, &u, &r, cfg));
    }
    out
}

/// Scores one unit from aligned series: performance `p`, unit values `u`, total reward `r`.
pub fn score_series(p: &[f64], u: &[f64], r: &[f64], cfg: &ScoreConfig) -> UnitScore {
    let s = [
        s1(p, u),
        s2(u, cfg.cv_target),
        s3(u, r),
        s4(u, cfg.trend_segments),
    ];
    let score = combine(&s, cfg);
    UnitScore {
        s1: s[0],
        s2: s[1],
        s3: s[2],
        s4: s[3],
        score,
        tier: Tier::of(score),
    }
}

/// The weighted score of the four dimensions with the dropped ones left out and the rest
/// renormalised.
pub fn combine(s: &[f64; 4], cfg: &ScoreConfig) -> f64 {
    let mut num = 0.0;
    let mut den = 0.0;
    for d in [Dim::S1, Dim::S2, Dim::S3, Dim::S4] {
        if !cfg.drop.contains(&d) {
            num += cfg.weights[d.index()] * s[d.index()];
            den += cfg.weights[d.index()];
        }
    }
    if den > 0.0 { num / den } else { 0.0 }
}

fn mean(x: &[f64]) -> f64 {
    if x.is_empty() {
        0.0
    } else {
        x.iter().sum::<f64>() / x.len() as f64
    }
}

/// Population standard deviation.
fn std(x: &[f64]) -> f64 {
    let m = mean(x);
    if x.is_empty() {
        0.0
    } else {
        (x.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / x.len() as f64).sqrt()
    }
}

fn is_constant(x: &[f64]) -> bool {
    x.windows(2).all(|w| w[0] == w[1])
}

/// S1 = |Pearson(P, U)|, 0 when either series is constant or shorter than 2.
pub fn s1(p: &[f64], u: &[f64]) -> f64 {
    let n = p.len().min(u.len());
    let (p, u) = (&p[..n], &u[..n]);
    if n < 2 || is_constant(p) || is_constant(u) {
        return 0.0;
    }
    let (mp, mu) = (mean(p), mean(u));
    let cov: f64 = p
        .iter()
        .zip(u)
        .map(|(a, b)| (a - mp) * (b - mu))
        .sum::<f64>()
        / n as f64;
    let r = cov / (std(p) * std(u));
    if r.is_finite() { r.abs().min(1.0) } else { 0.0 }
}

/// S2 = x·e^(1−x), x = CV/CV_target, CV = std(U)/(|mean(U)|+ε).
pub fn s2(u: &[f64], cv_target: f64) -> f64 {
    if u.is_empty() {
        return 0.0;
    }
    let cv = std(u) / (mean(u).abs() + EPS);
    let x = cv / cv_target;
    let v = x * (1.0 - x).exp();
    if v.is_finite() { v } else { 0.0 }
}

/// S3 = exp(−2(R_norm−1)²/9), R_norm = (max U − min U)/(|mean R|+ε).
pub fn s3(u: &[f64], r: &[f64]) -> f64 {
    if u.is_empty() {
        return 0.0;
    }
    let max = u.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let min = u.iter().copied().fold(f64::INFINITY, f64::min);
    let r_norm = (max - min) / (mean(r).abs() + EPS);
    let v = (-2.0 * (r_norm - 1.0).powi(2) / 9.0).exp();
    if v.is_finite() { v } else { 0.0 }
}

/// Splits `n` points into `k` contiguous segments whose sizes differ by at most one, the longer
/// ones first. With fewer points than segments, one segment per point.
pub fn segment_sizes(n: usize, k: usize) -> Vec<usize> {
    let k = k.max(1).min(n);
    if k == 0 {
        return Vec::new();
    }
    let (base, extra) = (n / k, n % k);
    (0..k).map(|j| base + usize::from(j < extra)).collect()
}

/// S4 = sigmoid(k/(σ_μ+ε)) over the means of `segments` contiguous segments.
pub fn s4(u: &[f64], segments: usize) -> f64 {
    if u.len() < 2 {
        return 0.5;
    }
    let mut mu = Vec::new();
    let mut at = 0;
    for size in segment_sizes(u.len(), segments) {
        mu.push(mean(&u[at..at + size]));
        at += size;
    }
    if mu.len() < 2 {
        return 0.5;
    }
    let j: Vec<f64> = (0..mu.len()).map(|i| i as f64).collect();
    let (mj, mm) = (mean(&j), mean(&mu));
    let sxx: f64 = j.iter().map(|x| (x - mj) * (x - mj)).sum();
    let sxy: f64 = j.iter().zip(&mu).map(|(x, y)| (x - mj) * (y - mm)).sum();
    let slope = sxy / sxx;
    let z = slope / (std(&mu) + EPS);
    let v = 1.0 / (1.0 + (-z).exp());
    if v.is_finite() { v } else { 0.5 }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-9
    }

    #[test]
    fn s1_is_absolute_pearson() {
        // P = 1,2,3,4; U = 2,4,6,9. Means 2.5 and 5.25; deviations (-1.5,-.5,.5,1.5) and
        // (-3.25,-1.25,.75,3.75); cov = (4.875+.625+.375+5.625)/4 = 2.875; std P = sqrt(1.25);
        // std U = sqrt((10.5625+1.5625+.5625+14.0625)/4) = sqrt(6.6875). r = 2.875/sqrt(8.359375).
        let r = 2.875 / (1.25f64 * 6.6875).sqrt();
        assert!(close(s1(&[1.0, 2.0, 3.0, 4.0], &[2.0, 4.0, 6.0, 9.0]), r));
        assert!(
            close(s1(&[1.0, 2.0, 3.0, 4.0], &[-2.0, -4.0, -6.0, -9.0]), r),
            "sign is dropped"
        );
        assert_eq!(s1(&[1.0, 2.0, 3.0], &[5.0, 5.0, 5.0]), 0.0, "constant unit");
        assert_eq!(
            s1(&[7.0, 7.0, 7.0], &[1.0, 2.0, 3.0]),
            0.0,
            "constant performance"
        );
        assert_eq!(s1(&[1.0], &[1.0]), 0.0);
    }

    #[test]
    fn s1_with_negative_tps() {
        // Quadcopter-style negative TPS rising towards zero while the unit rises: r = 1.
        assert!(close(s1(&[-3.0, -2.0, -1.0], &[0.1, 0.2, 0.3]), 1.0));
    }

    #[test]
    fn s2_peaks_at_the_target_cv() {
        // U = 0.6, 1.4: mean 1, std 0.4, CV = 0.4 (+ε negligible) -> x = 1 -> S2 = 1.
        assert!((s2(&[0.6, 1.4], 0.4) - 1.0).abs() < 1e-7);
        // U = 0.8, 1.2: CV = 0.2 -> x = 0.5 -> 0.5·e^0.5.
        assert!((s2(&[0.8, 1.2], 0.4) - 0.5 * 0.5f64.exp()).abs() < 1e-7);
        assert_eq!(s2(&[3.0, 3.0, 3.0], 0.4), 0.0, "constant series has CV 0");
        assert_eq!(s2(&[0.0, 0.0], 0.4), 0.0);
    }

    #[test]
    fn s3_peaks_when_the_range_matches_the_total() {
        // range 2 - 0 = 2, |mean R| = 2 -> R_norm = 1 -> S3 = 1.
        assert!((s3(&[0.0, 2.0, 1.0], &[2.0, 2.0, 2.0]) - 1.0).abs() < 1e-7);
        // range 4, |mean R| = 1 -> R_norm = 4 -> exp(-2*9/9) = e^-2.
        assert!((s3(&[0.0, 4.0], &[-1.0, -1.0]) - (-2.0f64).exp()).abs() < 1e-7);
        // constant unit: R_norm = 0 -> exp(-2/9).
        assert!((s3(&[1.0, 1.0], &[5.0, 5.0]) - (-2.0f64 / 9.0).exp()).abs() < 1e-12);
    }

    #[test]
    fn segments_put_longer_ones_first() {
        assert_eq!(segment_sizes(12, 5), vec![3, 3, 2, 2, 2]);
        assert_eq!(segment_sizes(10, 5), vec![2, 2, 2, 2, 2]);
        assert_eq!(segment_sizes(3, 5), vec![1, 1, 1]);
        assert_eq!(segment_sizes(0, 5), Vec::<usize>::new());
    }

    #[test]
    fn s4_trend() {
        // 5 points, 5 segments: μ = U = 1..5, slope 1, std(μ) = sqrt(2) -> sigmoid(1/sqrt 2).
        let want = 1.0 / (1.0 + (-1.0 / 2f64.sqrt()).exp());
        assert!((s4(&[1.0, 2.0, 3.0, 4.0, 5.0], 5) - want).abs() < 1e-7);
        // Falling trend mirrors it.
        assert!((s4(&[5.0, 4.0, 3.0, 2.0, 1.0], 5) - (1.0 - want)).abs() < 1e-7);
        // 7 points into 5 segments: [1,2],[3,4],[5],[6],[7] -> μ = 1.5, 3.5, 5, 6, 7.
        let mu = [1.5, 3.5, 5.0, 6.0, 7.0];
        // slope = sum((j-2)·μ_j) / sum((j-2)²) = (-3 - 3.5 + 0 + 6 + 14) / 10 = 1.35
        let slope = 1.35;
        let m = mu.iter().sum::<f64>() / 5.0;
        let sd = (mu.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / 5.0).sqrt();
        let want = 1.0 / (1.0 + (-slope / (sd + EPS)).exp());
        assert!((s4(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0], 5) - want).abs() < 1e-9);
        // Fewer points than segments: each point its own segment (2 points: slope = 1, std = 0.5).
        let want2 = 1.0 / (1.0 + (-1.0f64 / (0.5 + EPS)).exp());
        assert!((s4(&[1.0, 2.0], 5) - want2).abs() < 1e-9);
        assert_eq!(s4(&[3.0], 5), 0.5);
        assert_eq!(s4(&[], 5), 0.5);
        assert!(
            (s4(&[2.0, 2.0, 2.0, 2.0, 2.0, 2.0], 5) - 0.5).abs() < 1e-12,
            "constant: no trend"
        );
    }

    #[test]
    fn weights_ablation_and_tiers() {
        let cfg = ScoreConfig::default();
        let s = [1.0, 0.5, 0.5, 0.5];
        assert!(close(combine(&s, &cfg), 0.4 + 0.3));
        let drop1 = ScoreConfig {
            drop: vec![Dim::S1],
            ..ScoreConfig::default()
        };
        assert!(close(combine(&s, &drop1), 0.5), "renormalised over S2..S4");
        let drop2 = ScoreConfig {
            drop: vec![Dim::S2],
            ..ScoreConfig::default()
        };
        assert!(close(combine(&s, &drop2), (0.4 + 0.1 + 0.1) / 0.8));
        assert_eq!(Tier::of(0.8), Tier::Core);
        assert_eq!(Tier::of(0.79), Tier::Auxiliary);
        assert_eq!(Tier::of(0.4), Tier::Invalid);
        assert_eq!(Tier::of(0.41), Tier::Auxiliary);
    }

    #[test]
    fn log_rows_with_a_unit_missing_are_aligned() {
        let text = r#"{"iteration":0,"env_steps":10,"tps":1.0,"total_reward":1.0,"units":{"a":1.0,"b":5.0}}
{"iteration":1,"env_steps":20,"tps":2.0,"total_reward":1.0,"units":{"a":2.0}}

{"iteration":2,"env_steps":30,"tps":3.0,"total_reward":1.0,"units":{"a":3.0,"b":4.0},"losses/value":0.3}
"#;
        let rows = parse_log(text).unwrap();
        let scores = score_log(&rows, &ScoreConfig::default());
        assert!(close(scores["a"].s1, 1.0));
        // b appears at P = 1 and 3 with U = 5, 4: perfectly anti-correlated on its rows.
        assert!(close(scores["b"].s1, 1.0));
        assert!(close(
            scores["b"].s3,
            (-2.0f64 * (1.0f64 / (1.0 + EPS) - 1.0).powi(2) / 9.0).exp()
        ));
    }

    #[test]
    fn bad_logs_are_errors_with_line_numbers() {
        assert!(matches!(parse_log(""), Err(LogError::Empty)));
        let e =
            parse_log("{\"iteration\":0,\"tps\":1,\"total_reward\":1}\nnot json\n").unwrap_err();
        assert!(e.to_string().starts_with("line 2:"), "{e}");
    }
}
