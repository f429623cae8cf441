//! `sdkre score`: the four-dimension scores of every unit in a training log.

use std::path::PathBuf;

use clap::Args;

use super::common::{Failure, Outcome, print_json};
use sdkre::core::score::{Dim, ScoreConfig};

/// Arguments of `sdkre score`.
#[derive(Args)]
pub struct ScoreArgs {
    /// A training log (JSON Lines).
    log: PathBuf,
    /// Drop a dimension (s1..s4) and renormalise the rest; repeatable.
    #[arg(long = "drop")]
    drop: Vec<String>,
    /// The CV at which S2 peaks.
    #[arg(long)]
    cv_target: Option<f64>,
    /// Segments of the trend score S4.
    #[arg(long)]
    segments: Option<usize>,
    /// Weights of S1..S4, comma-separated.
    #[arg(long)]
    weights: Option<String>,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

/// Runs `sdkre score`.
pub fn run(a: ScoreArgs) -> Outcome {
    let mut cfg = ScoreConfig::default();
    for d in &a.drop {
        cfg.drop.push(
            Dim::parse(d).ok_or_else(|| {
                Failure::usage(format!("--drop takes s1, s2, s3 or s4, not `{d}`"))
            })?,
        );
    }
    if let Some(c) = a.cv_target {
        if c.is_nan() || c <= 0.0 {
            return Err(Failure::usage("--cv-target must be positive"));
        }
        cfg.cv_target = c;
    }
    if let Some(k) = a.segments {
        if k == 0 {
            return Err(Failure::usage("--segments must be positive"));
        }
        cfg.trend_segments = k;
    }
    if let Some(w) = &a.weights {
        let ws: Vec<f64> = w
            .split(',')
            .map(|x| x.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|_| Failure::usage("--weights takes four numbers, e.g. 0.4,0.2,0.2,0.2"))?;
        if ws.len() != 4 || ws.iter().any(|x| *x < 0.0) {
            return Err(Failure::usage("--weights takes four non-negative numbers"));
        }
        cfg.weights = [ws[0], ws[1], ws[2], ws[3]];
    }
    if cfg.drop.len() >= 4 {
        return Err(Failure::usage("at least one dimension must remain"));
    }
    let rows = sdkre::core::score::read_log(&a.log)
        .map_err(|e| Failure::work("log", format!("{}: {e}", a.log.display())))?;
    let scores = sdkre::core::score::score_log(&rows, &cfg);
    if scores.is_empty() {
        return Err(Failure::work(
            "log",
            format!("{}: no row has any unit values", a.log.display()),
        ));
    }
    if a.json {
        print_json(&serde_json::to_value(&scores).expect("json"));
    } else {
        println!(
            "{} iterations; weights {:?}{}",
            rows.len(),
            cfg.weights,
            if cfg.drop.is_empty() {
                String::new()
            } else {
                format!(", dropped {:?}", cfg.drop)
            }
        );
        println!(
            "{:<24} {:>6} {:>6} {:>6} {:>6} {:>6}  tier",
            "unit", "S1", "S2", "S3", "S4", "S"
        );
        for (name, s) in &scores {
            println!(
                "{:<24} {:>6.3} {:>6.3} {:>6.3} {:>6.3} {:>6.3}  {}",
                name, s.s1, s.s2, s.s3, s.s4, s.score, s.tier
            );
        }
    }
    Ok(())
}
