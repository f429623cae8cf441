//! The Task Performance Score (paper §4.1): computed by the task from its ground truth, never by
//! the reward.

use std::collections::VecDeque;

use serde::Serialize;

/// How per-step performance values make one episode's TPS.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum TpsAgg {
    /// The sum over the episode (a value of 1 per step gives the episode length).
    Sum,
    /// The mean over the episode's steps.
    Mean,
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
}
