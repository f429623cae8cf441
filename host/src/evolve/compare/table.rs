//! The comparison's table: one row per mode with its mean, spread, Welch's test against SD-KRE,
//! correlation with the human reward and Eureka's human-normalised score; as Markdown and CSV.

use serde::{Deserialize, Serialize};

use super::reference;
use crate::core::stats::{Welch, mean, sample_std, welch};

/// One row of the table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModeRow {
    /// Mode name.
    pub mode: String,
    /// Runs with a final figure.
    pub n: usize,
    /// Mean of the runs' figures (NaN, written as null, without any).
    #[serde(deserialize_with = "nan_if_null")]
    pub mean: f64,
    /// Their sample standard deviation (NaN, written as null, with fewer than two).
    #[serde(deserialize_with = "nan_if_null")]
    pub std: f64,
    /// Welch's test against `sdkre` (none for `sdkre` itself, or too few runs).
    pub vs_sdkre: Option<Welch>,
    /// The figures, in seed order.
    pub values: Vec<f64>,
    /// Mean correlation of the mode's best rewards with the human reward (see
    /// [`FinalFigure::corr_human`]).
    pub corr_human: Option<f64>,
    /// Eureka's human-normalised score of the mode's mean ([`normalized`]), when the comparison
    /// has both the `human` and the `sparse` mode and their means differ.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub normalized: Option<f64>,
}

/// Eureka's human-normalised score: `(method - sparse) / |human - sparse|`, so the sparse
/// baseline is 0 and the human reward 1 (or -1, when sparse beats human). Undefined (`None`)
/// when human and sparse are equal, or any of the three is not a number.
pub fn normalized(method: f64, human: f64, sparse: f64) -> Option<f64> {
    let gap = (human - sparse).abs();
    (method.is_finite() && human.is_finite() && sparse.is_finite() && gap > 0.0)
        .then(|| (method - sparse) / gap)
}

/// A number that JSON holds as null when it is NaN (serde_json writes NaN so).
fn nan_if_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// One run's entry in the table: mode, seed, final figure, correlation with the human reward.
pub type Figure = (String, u64, f64, Option<f64>);

/// The table: one row per mode, in the comparison's order, with figures per seed.
pub fn table(modes: &[String], figures: &[Figure]) -> Vec<ModeRow> {
    let values = |m: &str| -> Vec<f64> {
        let mut v: Vec<(u64, f64)> = figures
            .iter()
            .filter(|(mm, ..)| mm == m)
            .map(|(_, s, f, _)| (*s, *f))
            .collect();
        v.sort_by_key(|(s, _)| *s);
        v.into_iter().map(|(_, f)| f).collect()
    };
    let corr = |m: &str| -> Option<f64> {
        let c: Vec<f64> = figures
            .iter()
            .filter(|(mm, ..)| mm == m)
            .filter_map(|(.., c)| *c)
            .collect();
        (!c.is_empty()).then(|| mean(&c))
    };
    let reference_mode = reference(modes);
    let reference = reference_mode.map(values).unwrap_or_default();
    let of = |name: &str| modes.iter().any(|m| m == name).then(|| mean(&values(name)));
    let (human, sparse) = (of("human"), of("sparse"));
    modes
        .iter()
        .map(|m| {
            let v = values(m);
            ModeRow {
                mode: m.clone(),
                n: v.len(),
                mean: mean(&v),
                std: sample_std(&v),
                vs_sdkre: if Some(m.as_str()) == reference_mode {
                    None
                } else {
                    welch(&v, &reference)
                },
                normalized: match (human, sparse) {
                    (Some(h), Some(s)) => normalized(mean(&v), h, s),
                    _ => None,
                },
                values: v,
                corr_human: corr(m),
            }
        })
        .collect()
}

fn num(x: f64) -> String {
    if x.is_finite() {
        format!("{x:.3}")
    } else {
        "-".into()
    }
}

/// The table as Markdown (with a human-normalised column when the comparison has one).
pub fn markdown(task: &str, rows: &[ModeRow]) -> String {
    let norm = rows.iter().any(|r| r.normalized.is_some());
    let mut s = format!(
        "Final TPS on {task}: each run's best reward retrained with fresh seeds, deterministic policy; mean ± sample std over runs; Welch's t-test against sdkre; r human: correlation of the best reward with the human reward on visited states{}.\n\n| mode | n | mean | std | t vs sdkre | p vs sdkre | r human |{}\n|---|---:|---:|---:|---:|---:|---:|{}\n",
        if norm {
            "; norm.: Eureka's human-normalised score, (mean − sparse) / |human − sparse|"
        } else {
            ""
        },
        if norm { " norm. |" } else { "" },
        if norm { "---:|" } else { "" },
    );
    for r in rows {
        let (t, p) = match &r.vs_sdkre {
            Some(w) => (num(w.t), format!("{:.4}", w.p)),
            None => ("-".into(), "-".into()),
        };
        s.push_str(&format!(
            "| {} | {} | {} | {} | {t} | {p} | {} |",
            r.mode,
            r.n,
            num(r.mean),
            num(r.std),
            r.corr_human.map(num).unwrap_or("-".into())
        ));
        if norm {
            s.push_str(&format!(
                " {} |",
                r.normalized.map(num).unwrap_or("-".into())
            ));
        }
        s.push('\n');
    }
    s
}

/// The table as CSV.
pub fn csv(rows: &[ModeRow]) -> String {
    let mut s =
        String::from("mode,n,mean,std,t_vs_sdkre,df_vs_sdkre,p_vs_sdkre,corr_human,normalized\n");
    for r in rows {
        let w = |f: fn(&Welch) -> f64| {
            r.vs_sdkre
                .as_ref()
                .map(|w| f(w).to_string())
                .unwrap_or_default()
        };
        let n = |x: f64| {
            if x.is_finite() {
                x.to_string()
            } else {
                String::new()
            }
        };
        s.push_str(&format!(
            "{},{},{},{},{},{},{},{},{}\n",
            r.mode,
            r.n,
            n(r.mean),
            n(r.std),
            w(|w| w.t),
            w(|w| w.df),
            w(|w| w.p),
            r.corr_human.map(n).unwrap_or_default(),
            r.normalized.map(n).unwrap_or_default()
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_table_tests_each_mode_against_sdkre() {
        let modes = vec!["sdkre".to_string(), "eureka".to_string()];
        let figs = vec![
            ("eureka".to_string(), 2, 312.0, Some(0.5)),
            ("sdkre".to_string(), 1, 500.0, None),
            ("sdkre".to_string(), 2, 487.5, None),
            ("eureka".to_string(), 1, 455.5, Some(0.25)),
            ("sdkre".to_string(), 3, 492.0, None),
            ("eureka".to_string(), 3, 398.0, None),
        ];
        let rows = table(&modes, &figs);
        assert_eq!(rows[0].values, vec![500.0, 487.5, 492.0]);
        assert_eq!(rows[1].values, vec![455.5, 312.0, 398.0], "in seed order");
        assert!(rows[0].vs_sdkre.is_none());
        assert_eq!(rows[0].corr_human, None);
        assert_eq!(
            rows[1].corr_human,
            Some(0.375),
            "the mean of the runs that have one"
        );
        let w = rows[1].vs_sdkre.unwrap();
        let direct = welch(&[455.5, 312.0, 398.0], &[500.0, 487.5, 492.0]).unwrap();
        assert_eq!(w, direct);
        let md = markdown("cart-pole", &rows);
        assert!(md.contains("| sdkre | 3 | 493.167 |"), "{md}");
        let c = csv(&rows);
        assert_eq!(c.lines().count(), 3);
        assert!(
            c.lines().nth(2).unwrap().starts_with("eureka,3,388.5,"),
            "{c}"
        );
    }

    #[test]
    fn a_table_of_single_runs_reads_back_from_its_json() {
        let modes = vec!["sdkre".to_string()];
        let rows = table(&modes, &[("sdkre".to_string(), 1, 51.3, None)]);
        assert!(rows[0].std.is_nan(), "one run has no sample std");
        let text = serde_json::to_string(&rows).unwrap();
        assert!(text.contains("\"std\":null"), "{text}");
        let back: Vec<ModeRow> = serde_json::from_str(&text).unwrap();
        assert_eq!(back[0].mean, 51.3);
        assert!(back[0].std.is_nan());
    }

    #[test]
    fn the_human_normalised_score_is_eurekas_formula_and_undefined_when_human_equals_sparse() {
        // Hand-computed: human 400, sparse 100, so 250 is (250 - 100) / 300 = 0.5.
        assert_eq!(normalized(250.0, 400.0, 100.0), Some(0.5));
        assert_eq!(normalized(400.0, 400.0, 100.0), Some(1.0));
        assert_eq!(normalized(100.0, 400.0, 100.0), Some(0.0));
        assert_eq!(normalized(550.0, 400.0, 100.0), Some(1.5));
        // Sparse above human: the gap is taken as a magnitude, human is -1.
        assert_eq!(normalized(100.0, 100.0, 400.0), Some(-1.0));
        assert_eq!(normalized(250.0, 300.0, 300.0), None);
        assert_eq!(normalized(f64::NAN, 300.0, 100.0), None);
        let modes: Vec<String> = ["sdkre", "human", "sparse"].map(String::from).to_vec();
        let f = |m: &str, s: u64, v: f64| (m.to_string(), s, v, None);
        let rows = table(
            &modes,
            &[
                f("sdkre", 1, 300.0),
                f("sdkre", 2, 200.0),
                f("human", 1, 400.0),
                f("human", 2, 400.0),
                f("sparse", 1, 50.0),
                f("sparse", 2, 150.0),
            ],
        );
        let norm: Vec<Option<f64>> = rows.iter().map(|r| r.normalized).collect();
        assert_eq!(norm, [Some(0.5), Some(1.0), Some(0.0)]);
        let md = markdown("cart-pole", &rows);
        assert!(md.contains("| norm. |") && md.contains("| 0.500 |"), "{md}");
        assert!(
            csv(&rows).lines().nth(1).unwrap().ends_with(",0.5"),
            "{}",
            csv(&rows)
        );
        // Human equal to sparse: undefined, not a division by zero; no column without it.
        let rows = table(
            &modes,
            &[f("sdkre", 1, 3.0), f("human", 1, 2.0), f("sparse", 1, 2.0)],
        );
        assert!(rows.iter().all(|r| r.normalized.is_none()));
        assert!(!markdown("t", &rows).contains("norm."));
    }
}
