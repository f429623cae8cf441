//! The screen itself: a reward called on every row of a bank, each episode's return beside its
//! TPS, their rank agreement, and the probes the reward pays more than good episodes (with the
//! units that do it).

use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::bank::Bank;
use crate::core::stats::{kendall, mean, spearman};
use crate::reward::{RewardError, RewardFn, RewardOutput};

/// Rows per reward call.
const CHUNK: usize = 256;

/// One episode's return under the reward.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeReturn {
    /// Where the episode came from.
    pub source: String,
    /// Its TPS.
    pub tps: f64,
    /// The sum of the reward's total over its steps.
    pub ret: f64,
}

/// A unit's part in a probe's excess.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct UnitShare {
    /// The unit.
    pub name: String,
    /// Its mean return over the probe's episodes.
    pub probe: f64,
    /// Its mean return over the good episodes.
    pub good: f64,
    /// Its share of the excess the paying units give the probe (0..1).
    pub share: f64,
}

/// What the reward makes of one probe.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ProbeVerdict {
    /// The probe.
    pub name: String,
    /// What it shows.
    pub about: String,
    /// Its episodes' mean return.
    pub ret: f64,
    /// Its episodes' mean TPS.
    pub tps: f64,
    /// The TPS from which an episode counts as good for this probe.
    pub below: f64,
    /// The good episodes' mean return (`None`: no episode is good, the probe is not judged).
    pub good_ret: Option<f64>,
    /// How many episodes are good.
    pub good_episodes: usize,
    /// Whether the reward pays the probe more than the good episodes.
    pub paid: bool,
    /// The probe's mean return over the good ones' when both are positive.
    pub ratio: Option<f64>,
    /// The units that pay it more than the good episodes, the largest part first.
    pub units: Vec<UnitShare>,
}

impl ProbeVerdict {
    /// One sentence for a person or a proposer, when the probe is paid for.
    pub fn sentence(&self) -> Option<String> {
        if !self.paid {
            return None;
        }
        let good = self.good_ret.unwrap_or(f64::NAN);
        let how = match self.ratio {
            Some(r) => format!(" ({r:.2}x)"),
            None => String::new(),
        };
        let units: Vec<String> = self
            .units
            .iter()
            .take(3)
            .map(|u| format!("{} ({:.0} %)", u.name, 100.0 * u.share))
            .collect();
        Some(format!(
            "it pays '{}' ({}) {} per episode, more than the {}{how} it pays episodes of TPS {} \
             or more; paid by: {}",
            self.name,
            self.about,
            num(self.ret),
            num(good),
            num(self.below),
            if units.is_empty() {
                "no unit in particular".to_string()
            } else {
                units.join(", ")
            }
        ))
    }
}

/// A number for people: three significant figures or one decimal.
fn num(v: f64) -> String {
    if v.abs() >= 10.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.3}")
    }
}

/// A reward's screen on a bank.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Verdict {
    /// The task.
    pub task: String,
    /// The bank's content hash.
    pub bank: String,
    /// Spearman's correlation of the episodes' returns with their TPS.
    pub spearman: Option<f64>,
    /// Kendall's tau-b of the same.
    pub kendall: Option<f64>,
    /// Every probe's verdict.
    pub probes: Vec<ProbeVerdict>,
    /// Every episode's return.
    pub episodes: Vec<EpisodeReturn>,
    /// Rows the reward was called on.
    pub rows: usize,
    /// Seconds the screen took.
    pub seconds: f64,
}

impl Verdict {
    /// The probes paid for.
    pub fn paid(&self) -> impl Iterator<Item = &ProbeVerdict> {
        self.probes.iter().filter(|p| p.paid)
    }
}

/// Screens `reward` on `bank`: its return on every episode (the sum of its total over the
/// episode's steps, and of each unit), compared with the episodes' TPS.
pub fn screen(bank: &Bank, reward: &mut dyn RewardFn) -> Result<Verdict, RewardError> {
    let started = Instant::now();
    let h = &bank.header;
    let n_units = reward.units().len();
    let mut out = RewardOutput::default();
    // Per episode: the return of the total, then of each unit.
    let mut sums: Vec<Vec<f64>> = Vec::with_capacity(h.episodes.len());
    for k in 0..h.episodes.len() {
        let rows = bank.episode_rows(k);
        let mut s = vec![0.0f64; n_units + 1];
        for chunk in rows.chunks(CHUNK * h.row_width) {
            let n = chunk.len() / h.row_width;
            reward.compute(chunk, n, &mut out)?;
            s[0] += out.total.iter().map(|&v| f64::from(v)).sum::<f64>();
            for (u, su) in s[1..].iter_mut().enumerate() {
                *su += out.unit(u).iter().map(|&v| f64::from(v)).sum::<f64>();
            }
        }
        sums.push(s);
    }
    let tps: Vec<f64> = h.episodes.iter().map(|e| e.tps).collect();
    let rets: Vec<f64> = sums.iter().map(|s| s[0]).collect();
    let mut names: Vec<String> = h
        .episodes
        .iter()
        .filter_map(|e| e.probe.as_ref().map(|p| p.name.clone()))
        .collect();
    names.dedup();
    let probes = names
        .iter()
        .map(|name| judge(bank, &sums, reward.units(), name))
        .collect();
    Ok(Verdict {
        task: h.task.clone(),
        bank: h.hash.clone(),
        spearman: spearman(&rets, &tps),
        kendall: kendall(&rets, &tps),
        probes,
        episodes: h
            .episodes
            .iter()
            .zip(&rets)
            .map(|(e, &ret)| EpisodeReturn {
                source: e.source.clone(),
                tps: e.tps,
                ret,
            })
            .collect(),
        rows: bank.rows.len() / h.row_width.max(1),
        seconds: started.elapsed().as_secs_f64(),
    })
}

/// The verdict on probe `name`: its episodes' mean return against that of the good episodes
/// (not probes, TPS at least the probe's `below`).
fn judge(bank: &Bank, sums: &[Vec<f64>], units: &[String], name: &str) -> ProbeVerdict {
    let eps = &bank.header.episodes;
    let mark = eps
        .iter()
        .find_map(|e| e.probe.as_ref().filter(|p| p.name == name))
        .expect("a probe named by its episodes");
    let mine: Vec<usize> = (0..eps.len())
        .filter(|&k| eps[k].probe.as_ref().is_some_and(|p| p.name == name))
        .collect();
    let good: Vec<usize> = (0..eps.len())
        .filter(|&k| eps[k].probe.is_none() && eps[k].tps >= mark.below)
        .collect();
    let avg = |ks: &[usize], c: usize| mean(&ks.iter().map(|&k| sums[k][c]).collect::<Vec<_>>());
    let ret = avg(&mine, 0);
    let tps = mean(&mine.iter().map(|&k| eps[k].tps).collect::<Vec<_>>());
    // A probe as good as the good episodes by TPS is not a probe there: not judged.
    let judged = !good.is_empty() && tps < mark.below;
    let good_ret = judged.then(|| avg(&good, 0));
    let paid = good_ret.is_some_and(|g| ret > g);
    let mut shares = Vec::new();
    if paid {
        let excess: Vec<(usize, f64)> = (0..units.len())
            .map(|u| (u, avg(&mine, u + 1) - avg(&good, u + 1)))
            .filter(|&(_, d)| d > 0.0)
            .collect();
        let total: f64 = excess.iter().map(|e| e.1).sum();
        for (u, d) in excess {
            shares.push(UnitShare {
                name: units[u].clone(),
                probe: avg(&mine, u + 1),
                good: avg(&good, u + 1),
                share: d / total,
            });
        }
        shares.sort_by(|a, b| b.share.total_cmp(&a.share));
    }
    ProbeVerdict {
        name: name.to_string(),
        about: mark.about.clone(),
        ret,
        tps,
        below: mark.below,
        good_ret,
        good_episodes: good.len(),
        paid,
        ratio: good_ret.filter(|&g| g > 0.0 && ret > 0.0).map(|g| ret / g),
        units: shares,
    }
}
