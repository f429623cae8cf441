//! The Task Performance Score (paper §4.1): computed by the task from its ground truth, never by
//! the reward.

use std::collections::VecDeque;

use serde::{Deserialize, Serialize};

/// How per-step performance values make one episode's TPS.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TpsAgg {
    /// The sum over the episode (a value of 1 per step gives the episode length).
    Sum,
    /// The mean over the episode's steps.
    Mean,
    /// The value of the episode's last step.
    Last,
    /// The largest value of the episode's steps.
    Max,
}

/// One episode's per-step values so far, aggregated as any [`TpsAgg`] asks.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EpisodeAcc {
    sum: f64,
    steps: u32,
    last: f64,
    max: f64,
}

impl EpisodeAcc {
    /// Adds one step's value.
    pub fn push(&mut self, v: f64) {
        self.max = if self.steps == 0 { v } else { self.max.max(v) };
        self.sum += v;
        self.last = v;
        self.steps += 1;
    }

    /// The episode's TPS so far (0 before its first step).
    pub fn value(&self, agg: TpsAgg) -> f64 {
        match agg {
            TpsAgg::Sum => self.sum,
            TpsAgg::Mean => self.sum / f64::from(self.steps.max(1)),
            TpsAgg::Last => self.last,
            TpsAgg::Max => self.max,
        }
    }

    /// Steps so far.
    pub fn steps(&self) -> u32 {
        self.steps
    }
}

/// The mean TPS of the most recent finished episodes.
#[derive(Clone, Debug)]
pub struct TpsTracker {
    window: usize,
    recent: VecDeque<f64>,
    total: u64,
}

impl TpsTracker {
    /// A tracker over the last `window` episodes.
    pub fn new(window: usize) -> TpsTracker {
        TpsTracker {
            window: window.max(1),
            recent: VecDeque::new(),
            total: 0,
        }
    }

    /// Records a finished episode's TPS.
    pub fn push(&mut self, tps: f64) {
        if self.recent.len() == self.window {
            self.recent.pop_front();
        }
        self.recent.push_back(tps);
        self.total += 1;
    }

    /// The mean over the window, or `None` before any episode finished.
    pub fn mean(&self) -> Option<f64> {
        (!self.recent.is_empty())
            .then(|| self.recent.iter().sum::<f64>() / self.recent.len() as f64)
    }

    /// Episodes finished so far.
    pub fn total(&self) -> u64 {
        self.total
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn window_keeps_the_most_recent_episodes() {
        let mut t = TpsTracker::new(3);
        assert_eq!(t.mean(), None);
        for v in [10.0, 20.0, 30.0, 40.0] {
            t.push(v);
        }
        assert_eq!(t.mean(), Some(30.0));
        assert_eq!(t.total(), 4);
    }

    #[test]
    fn an_episode_aggregates_its_steps_four_ways() {
        let mut e = EpisodeAcc::default();
        assert_eq!(e.value(TpsAgg::Mean), 0.0);
        for v in [-2.0, 5.0, 1.0] {
            e.push(v);
        }
        assert_eq!(e.value(TpsAgg::Sum), 4.0);
        assert_eq!(e.value(TpsAgg::Mean), 4.0 / 3.0);
        assert_eq!(e.value(TpsAgg::Last), 1.0);
        assert_eq!(e.value(TpsAgg::Max), 5.0);
        assert_eq!(e.steps(), 3);
        let mut neg = EpisodeAcc::default();
        neg.push(-3.0);
        assert_eq!(neg.value(TpsAgg::Max), -3.0, "the max of negative values");
    }
}
