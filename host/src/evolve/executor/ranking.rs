//! Ranking a rung, the one place every executor does it: the order of candidates by their
//! TPS there, the split into those going on and those stopping, and the iteration's record of
//! the rungs done (`iter_NN/rungs.json`).

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::evolve::dir::read_json;
use crate::evolve::{EvolveError, SearchConfig};

/// An iteration's progress through the rungs (`iter_NN/rungs.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Rungs {
    /// Rungs finished.
    pub done: usize,
    /// Iterations each rung trains to.
    pub until: Vec<u64>,
    /// The candidates going on after the last rung finished.
    pub alive: Vec<u32>,
    /// Each rung's TPS of every candidate that trained to it: (rung, candidate, TPS; `None`
    /// when its training wrote no row).
    pub tps: Vec<(usize, u32, Option<f64>)>,
}

impl Rungs {
    /// The record of iteration `i` in `file`, or a fresh one for the schedule `until`; a
    /// record written for another schedule is refused (its rungs' TPS would not compare).
    pub(super) fn load(file: &Path, until: &[u64], alive: Vec<u32>) -> Result<Rungs, EvolveError> {
        match read_json::<Rungs>(file)? {
            Some(r) if r.until != until => Err(EvolveError::Config(format!(
                "{}: its rungs train to {:?} iterations, this run's [search] and [train] to \
                 {until:?}: resume with the settings the run began with",
                file.display(),
                r.until
            ))),
            Some(r) => Ok(r),
            None => Ok(Rungs::fresh(until, alive)),
        }
    }

    /// No rung done yet of the plan `until`, `alive` going on.
    pub(super) fn fresh(until: &[u64], alive: Vec<u32>) -> Rungs {
        Rungs {
            done: 0,
            until: until.to_vec(),
            alive,
            tps: Vec::new(),
        }
    }
}

/// A rung's order: the best TPS first, a candidate without one last, ties by the lower
/// candidate index (the same on every executor).
pub(super) fn rung_order(a: (u32, Option<f64>), b: (u32, Option<f64>)) -> std::cmp::Ordering {
    let key = |t: Option<f64>| t.unwrap_or(f64::NEG_INFINITY);
    key(b.1)
        .total_cmp(&key(a.1))
        .then(a.1.is_none().cmp(&b.1.is_none()))
        .then(a.0.cmp(&b.0))
}

/// Ranks the candidates that trained to a rung (`key`: each one's index and TPS there) and
/// splits them into those going on, best first, and those stopping: the one ranking of every
/// executor. At the last rung all stop.
pub(super) fn split_rung<T>(
    search: &SearchConfig,
    last: bool,
    mut trained: Vec<T>,
    key: impl Fn(&T) -> (u32, Option<f64>),
) -> (Vec<T>, Vec<T>) {
    trained.sort_by(|a, b| rung_order(key(a), key(b)));
    let kept = if last { 0 } else { search.kept(trained.len()) };
    let stopped = trained.split_off(kept.min(trained.len()));
    (trained, stopped)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::evolve::dir::write_json;

    #[test]
    fn a_rung_ranks_by_tps_with_no_tps_last_and_ties_by_index() {
        let mut v = [
            (3, None),
            (2, Some(1.0)),
            (0, Some(5.0)),
            (1, Some(1.0)),
            (4, None),
        ];
        v.sort_by(|a, b| rung_order(*a, *b));
        let order: Vec<u32> = v.iter().map(|(j, _)| *j).collect();
        assert_eq!(order, [0, 1, 2, 3, 4]);
        // A TPS of f64::MIN still ranks above none at all.
        assert_eq!(
            rung_order((1, Some(f64::MIN)), (0, None)),
            std::cmp::Ordering::Less
        );
    }

    #[test]
    fn a_candidate_without_tps_reads_back_and_another_schedule_is_refused() {
        let d = tempfile::tempdir().unwrap();
        let file = d.path().join("rungs.json");
        let r = Rungs {
            done: 1,
            until: vec![2, 6],
            alive: vec![0],
            tps: vec![(1, 0, Some(3.5)), (1, 1, None)],
        };
        write_json(&file, &r).unwrap();
        assert_eq!(Rungs::load(&file, &[2, 6], Vec::new()).unwrap(), r);
        let e = Rungs::load(&file, &[3, 6], Vec::new()).unwrap_err();
        assert!(
            matches!(&e, EvolveError::Config(m) if m.contains("[2, 6]") && m.contains("[3, 6]")),
            "{e}"
        );
        let fresh = Rungs::load(&d.path().join("none.json"), &[3, 6], vec![7]).unwrap();
        assert_eq!(
            (fresh.done, fresh.until, fresh.alive),
            (0, vec![3, 6], vec![7])
        );
    }
}
