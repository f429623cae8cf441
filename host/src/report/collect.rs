//! Reading a run or comparison directory into a [`Report`].

use std::path::Path;

use statrs::distribution::{ContinuousCDF, StudentsT};

use super::{Block, Figure, Report, ReportError, Section, Series};
use crate::core::kb::KnowledgeBase;
use crate::core::score::Tier;
use crate::evolve::compare::{CompareConfig, FinalFigure, ModeRow};
use crate::evolve::{EvolveConfig, StageTimes, Summary};

pub(super) fn read<T: for<'de> serde::Deserialize<'de>>(path: &Path) -> Result<T, ReportError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| ReportError::Input(format!("{}: {e}", path.display())))?;
    serde_json::from_str(&text)
        .map_err(|e| ReportError::Input(format!("{}: not what sdkre wrote ({e})", path.display())))
}

/// (env-steps, TPS) of every row of a training log; `None` when there is no log.
fn curve(log: &Path) -> Option<Vec<(f64, f64)>> {
    let text = std::fs::read_to_string(log).ok()?;
    let pts: Vec<(f64, f64)> = text
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter_map(|v| Some((v["env_steps"].as_f64()?, v["tps"].as_f64()?)))
        .filter(|(_, y)| y.is_finite())
        .collect();
    (!pts.is_empty()).then_some(pts)
}

fn fmt(v: Option<f64>) -> String {
    v.map_or("-".into(), |v| format!("{v:.2}"))
}

pub(super) fn text(t: impl Into<String>) -> Block {
    Block::Text(t.into())
}

fn line(label: impl Into<String>, points: Vec<(f64, f64)>) -> Series {
    Series {
        label: label.into(),
        points,
        band: Vec::new(),
    }
}

/// The report of an evolve run.
pub fn of_run(dir: &Path) -> Result<Report, ReportError> {
    let cfg: EvolveConfig = read(&dir.join("config.json"))?;
    let summary: Summary = read(&dir.join("summary.json")).map_err(|e| {
        ReportError::Input(format!(
            "{e}\n(the run has not finished an iteration yet; a report needs one)"
        ))
    })?;
    let mut sections = Vec::new();
    let mode = format!("{:?}", cfg.mode).to_lowercase();
    sections.push(Section {
        heading: "Run".into(),
        blocks: vec![text(format!(
            "{mode} on {}, {} of {} iteration(s) x {} candidate(s), {} env-steps per candidate; \
             proposer: {}. Best TPS {}{}.",
            cfg.task,
            summary.iterations_done,
            summary.iterations,
            cfg.samples,
            cfg.train.steps,
            summary.proposer,
            fmt(summary.best_tps),
            summary
                .best_at
                .map(|(i, j)| format!(" (iteration {i}, candidate {j})"))
                .unwrap_or_default()
        ))],
    });

    // Fig. 4 for one run: each iteration's best candidate's training curve.
    let mut curves = Vec::new();
    for r in &summary.per_iteration {
        if let Some(j) = r.best_candidate {
            let log = dir
                .join(format!("iter_{:02}", r.iteration))
                .join(format!("cand_{j:02}"))
                .join("log.jsonl");
            if let Some(pts) = curve(&log) {
                curves.push(line(
                    format!("iteration {}, candidate {j}", r.iteration),
                    pts,
                ));
            }
        }
    }
    let per_iter = |f: &dyn Fn(&crate::evolve::IterationRecord) -> Option<f64>| -> Vec<(f64, f64)> {
        summary
            .per_iteration
            .iter()
            .filter_map(|r| f(r).map(|v| (r.iteration as f64, v)))
            .collect()
    };
    sections.push(Section {
        heading: "Training curves".into(),
        blocks: vec![
            Block::Figure(Figure {
                name: "training".into(),
                title: format!(
                    "{}: TPS of each iteration's best candidate while it trained",
                    cfg.task
                ),
                x_label: "env-steps".into(),
                y_label: "TPS".into(),
                series: curves,
            }),
            Block::Figure(Figure {
                name: "loop".into(),
                title: format!("{}: fitness per loop iteration", cfg.task),
                x_label: "loop iteration".into(),
                y_label: "TPS (fitness F)".into(),
                series: vec![
                    line("best candidate", per_iter(&|r| r.best_tps)),
                    line("mean of trained candidates", per_iter(&|r| r.mean_tps)),
                ],
            }),
        ],
    });

    let kb_path = dir.join("kb.json");
    let kb = KnowledgeBase::load(&kb_path)
        .map_err(|e| ReportError::Input(format!("{}: {e}", kb_path.display())))?;
    let mut records: Vec<_> = kb.records.iter().collect();
    records.sort_by(|a, b| b.mean.score.total_cmp(&a.mean.score));
    let rows: Vec<Vec<String>> = records
        .iter()
        .take(25)
        .map(|r| {
            let s = &r.mean;
            vec![
                r.name.clone(),
                format!("{:.3}", s.s1),
                format!("{:.3}", s.s2),
                format!("{:.3}", s.s3),
                format!("{:.3}", s.s4),
                format!("{:.3}", s.score),
                Tier::of(s.score).to_string(),
                match r.first_found.candidate {
                    Some(c) => format!("{}/{c}", r.first_found.iteration),
                    None => r.first_found.iteration.to_string(),
                },
                r.expr.chars().take(80).collect(),
            ]
        })
        .collect();
    sections.push(Section {
        heading: "Knowledge base".into(),
        blocks: vec![
            text(format!(
                "{} unit(s) after the run; the {} best by S (mean over their scorings). S1 \
                 correlation with TPS, S2 stability, S3 range, S4 trend; tiers: core S >= 0.8, \
                 auxiliary 0.4 < S < 0.8, invalid S <= 0.4.",
                kb.records.len(),
                rows.len()
            )),
            Block::Table(
                [
                    "unit",
                    "S1",
                    "S2",
                    "S3",
                    "S4",
                    "S",
                    "tier",
                    "found (iter/cand)",
                    "expression",
                ]
                .map(String::from)
                .to_vec(),
                rows,
            ),
            Block::Figure(Figure {
                name: "kb_growth".into(),
                title: format!("{}: knowledge-base records after each iteration", cfg.task),
                x_label: "loop iteration".into(),
                y_label: "records".into(),
                series: vec![line("records", per_iter(&|r| Some(r.kb_records as f64)))],
            }),
        ],
    });
    sections.extend(super::candidates::section(dir, &cfg, &summary));
    sections.push(stage_times(&summary.times, &summary));
    sections.push(Section {
        heading: "Correlation with the human reward".into(),
        blocks: vec![text(
            "Computed by `sdkre compare` (each run's best reward against the human reward on \
             the states its policy and the human policy visit); report a comparison directory \
             to see it.",
        )],
    });
    Ok(Report {
        title: format!("sdkre report: {} ({mode})", cfg.task),
        source: dir.to_path_buf(),
        sections,
    })
}

/// Table 4: time per stage and SD-KRE's own overhead as a share of the run.
fn stage_times(t: &StageTimes, s: &Summary) -> Section {
    let stages = [
        ("prompt", t.prompt),
        ("propose", t.propose),
        ("repair", t.repair),
        ("decouple", t.decouple),
        ("compile", t.compile),
        ("train", t.train),
        ("score", t.score),
        ("knowledge base", t.kb),
    ];
    let total: f64 = stages.iter().map(|(_, v)| v).sum();
    let pct = |v: f64| {
        if total > 0.0 {
            format!("{:.2} %", v / total * 100.0)
        } else {
            "-".into()
        }
    };
    let mut rows: Vec<Vec<String>> = stages
        .iter()
        .map(|(n, v)| vec![n.to_string(), format!("{v:.3}"), pct(*v)])
        .collect();
    let overhead = t.prompt + t.decouple + t.score + t.kb;
    rows.push(vec![
        "SD-KRE overhead (prompt + decouple + score + knowledge base)".into(),
        format!("{overhead:.3}"),
        pct(overhead),
    ]);
    rows.push(vec!["all stages".into(), format!("{total:.3}"), pct(total)]);
    let wall: f64 = s.per_iteration.iter().map(|r| r.wall).sum();
    Section {
        heading: "Time per stage".into(),
        blocks: vec![
            text(format!(
                "Seconds per stage over the run (candidate stages summed over candidates, so \
                 with parallel training they exceed the wall time: {wall:.1} s over {} \
                 iteration(s)).",
                s.per_iteration.len()
            )),
            Block::Table(
                ["stage", "seconds", "share"].map(String::from).to_vec(),
                rows,
            ),
        ],
    }
}

/// The two-sided 95 % half-width of the mean of `v`: t(0.975, n-1) * sd / sqrt(n).
fn ci95(v: &[f64]) -> Option<f64> {
    if v.len() < 2 {
        return None;
    }
    let n = v.len() as f64;
    let sd = crate::core::stats::sample_std(v);
    let t = StudentsT::new(0.0, 1.0, n - 1.0).ok()?.inverse_cdf(0.975);
    Some(t * sd / n.sqrt())
}

/// Mean and 95 % band over curves, point k of each at the first curve's x.
fn band(label: &str, curves: &[Vec<(f64, f64)>]) -> Series {
    let len = curves.iter().map(|c| c.len()).max().unwrap_or(0);
    let mut points = Vec::new();
    let mut band = Vec::new();
    for k in 0..len {
        let at: Vec<(f64, f64)> = curves.iter().filter_map(|c| c.get(k).copied()).collect();
        let ys: Vec<f64> = at.iter().map(|p| p.1).collect();
        let x = at[0].0;
        let m = crate::core::stats::mean(&ys);
        points.push((x, m));
        if let Some(h) = ci95(&ys) {
            band.push((x, m - h, m + h));
        }
    }
    Series {
        label: format!("{label} (n = {})", curves.len()),
        points,
        band,
    }
}

/// The report of a comparison.
pub fn of_compare(dir: &Path) -> Result<Report, ReportError> {
    let cfg: CompareConfig = read(&dir.join("compare.json"))?;
    let task = cfg.base.task.clone();
    let rows: Vec<ModeRow> = read(&dir.join("table.json")).map_err(|e| {
        ReportError::Input(format!(
            "{e}\n(finish the comparison first: sdkre compare --resume)"
        ))
    })?;
    let runs = cfg.runs(dir).map_err(ReportError::Input)?;
    let mut sections = vec![Section {
        heading: "Comparison".into(),
        blocks: vec![
            text(format!(
                "{} mode(s) x {} seed(s) on {task}; each run's best reward retrained {} time(s) \
                 with fresh seeds and played with deterministic actions. Welch's t-test against \
                 sdkre; r human: correlation of the best reward with the human reward on visited \
                 states; human-normalised: (mean - sparse) / |human - sparse| (Eureka's score), \
                 with the human and sparse modes.",
                cfg.modes.len(),
                cfg.seeds,
                cfg.retrain
            )),
            Block::Table(
                [
                    "mode",
                    "n",
                    "mean TPS",
                    "std",
                    "t vs sdkre",
                    "p vs sdkre",
                    "r human",
                    "human-normalised",
                ]
                .map(String::from)
                .to_vec(),
                rows.iter()
                    .map(|r| {
                        vec![
                            r.mode.clone(),
                            r.n.to_string(),
                            format!("{:.3}", r.mean),
                            format!("{:.3}", r.std),
                            r.vs_sdkre.map_or("-".into(), |w| format!("{:.3}", w.t)),
                            r.vs_sdkre.map_or("-".into(), |w| format!("{:.4}", w.p)),
                            r.corr_human.map_or("-".into(), |c| format!("{c:.3}")),
                            r.normalized.map_or("-".into(), |n| format!("{n:.3}")),
                        ]
                    })
                    .collect(),
            ),
        ],
    }];
    let mut retrain = Vec::new();
    let mut loops = Vec::new();
    let mut corr = Vec::new();
    for m in &cfg.modes {
        let mine: Vec<_> = runs.iter().filter(|r| &r.mode == m).collect();
        let mut curves = Vec::new();
        for r in &mine {
            for k in 1..=cfg.retrain {
                if let Some(c) = curve(&r.dir.join(format!("retrain_{k}")).join("log.jsonl")) {
                    curves.push(c);
                }
            }
        }
        if !curves.is_empty() {
            retrain.push(band(m, &curves));
        }
        let bests: Vec<Vec<(f64, f64)>> = mine
            .iter()
            .filter_map(|r| read::<Summary>(&r.dir.join("summary.json")).ok())
            .map(|s| {
                s.per_iteration
                    .iter()
                    .filter_map(|i| i.best_tps.map(|b| (i.iteration as f64, b)))
                    .collect::<Vec<_>>()
            })
            .filter(|c| !c.is_empty())
            .collect();
        if !bests.is_empty() {
            loops.push(band(m, &bests));
        }
        // The human mode's rewards are the human reward: r = 1 by construction.
        if m != "human" {
            let by_iteration: Vec<Vec<(f64, f64)>> = mine
                .iter()
                .filter_map(|r| read::<FinalFigure>(&r.dir.join("final.json")).ok())
                .map(|f| {
                    f.corr_by_iteration
                        .iter()
                        .enumerate()
                        .filter_map(|(i, c)| c.map(|c| (i as f64 + 1.0, c)))
                        .collect::<Vec<_>>()
                })
                .filter(|c| !c.is_empty())
                .collect();
            if !by_iteration.is_empty() {
                corr.push(band(m, &by_iteration));
            }
        }
    }
    sections.push(Section {
        heading: "Learning curves".into(),
        blocks: vec![
            Block::Figure(Figure {
                name: "retrain".into(),
                title: format!(
                    "{task}: TPS while retraining each mode's best rewards (mean, 95 % CI)"
                ),
                x_label: "env-steps".into(),
                y_label: "TPS".into(),
                series: retrain,
            }),
            Block::Figure(Figure {
                name: "loop".into(),
                title: format!(
                    "{task}: best fitness per loop iteration (mean over seeds, 95 % CI)"
                ),
                x_label: "loop iteration".into(),
                y_label: "best TPS in the search".into(),
                series: loops,
            }),
        ],
    });
    sections.push(Section {
        heading: "Correlation with the human reward".into(),
        blocks: vec![
            text("Pearson r of each loop iteration's best reward with the human reward, on the states the candidate's own policy and a human-reward policy visit (Fig. 5): mean over seeds with a 95 % band. The table's r human is the same for each run's overall best reward."),
            Block::Figure(Figure {
                name: "correlation".into(),
                title: format!("{task}: correlation of each iteration's best reward with the human reward"),
                x_label: "loop iteration".into(),
                y_label: "Pearson r".into(),
                series: corr,
            }),
        ],
    });
    Ok(Report {
        title: format!("sdkre report: comparison on {task}"),
        source: dir.to_path_buf(),
        sections,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_band_is_the_mean_with_a_t_interval() {
        // Three curves of two points; scipy: t.ppf(0.975, 2) = 4.302652729911275.
        let curves = vec![
            vec![(10.0, 1.0), (20.0, 2.0)],
            vec![(10.0, 2.0), (20.0, 4.0)],
            vec![(10.0, 3.0), (20.0, 6.0)],
        ];
        let s = band("m", &curves);
        assert_eq!(s.label, "m (n = 3)");
        assert_eq!(s.points, vec![(10.0, 2.0), (20.0, 4.0)]);
        let h = 4.302652729911275 * 1.0 / 3f64.sqrt();
        assert!((s.band[0].1 - (2.0 - h)).abs() < 1e-9, "{:?}", s.band);
        assert!((s.band[1].2 - (4.0 + 2.0 * h)).abs() < 1e-9, "{:?}", s.band);
        assert!(ci95(&[1.0]).is_none());
    }
}
