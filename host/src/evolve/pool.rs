//! The one worker pool of the loop: groups of threads of this process taking work from a shared
//! [`Board`] until it says stop. [`in_parallel`] is the simple case (one group, a fixed list of
//! items); streaming (`stream.rs`) runs two groups, askers and builders, that add work for each
//! other on one board.

use std::sync::{Condvar, Mutex};
use std::time::Duration;

/// Shared state that workers take work from and add work to; every change wakes the waiting.
pub(super) struct Board<S> {
    state: Mutex<S>,
    changed: Condvar,
}

impl<S> Board<S> {
    /// A board holding `state`.
    pub(super) fn new(state: S) -> Board<S> {
        Board {
            state: Mutex::new(state),
            changed: Condvar::new(),
        }
    }

    /// The next piece of work `take` finds, waiting for a change while there is none; `None`
    /// once `stop` holds (checked first, on every change, and at least four times a second so
    /// that a stop request is seen while nothing changes).
    pub(super) fn next<T>(
        &self,
        stop: impl Fn(&S) -> bool,
        mut take: impl FnMut(&mut S) -> Option<T>,
    ) -> Option<T> {
        let mut s = self.state.lock().expect("lock");
        loop {
            if stop(&s) {
                return None;
            }
            if let Some(t) = take(&mut s) {
                return Some(t);
            }
            s = self
                .changed
                .wait_timeout(s, Duration::from_millis(250))
                .expect("lock")
                .0;
        }
    }

    /// Changes the state and wakes every waiting worker.
    pub(super) fn update<R>(&self, f: impl FnOnce(&mut S) -> R) -> R {
        let r = f(&mut self.state.lock().expect("lock"));
        self.changed.notify_all();
        r
    }

    /// The state, once every worker is done.
    pub(super) fn into_inner(self) -> S {
        self.state.into_inner().expect("lock")
    }
}

/// Runs every group's `count` workers at once, each calling its group's `work` once (a worker
/// loops on its board until it is told to stop); returns when all have returned.
pub(super) fn run_groups(groups: &[(usize, &(dyn Fn() + Sync))]) {
    std::thread::scope(|s| {
        for &(count, work) in groups {
            for _ in 0..count {
                s.spawn(work);
            }
        }
    });
}

/// Runs `f` on every item, `jobs` at a time, in the items' order of starting; the results in
/// the items' order. After a stop request ([`crate::util::stop`]) no item starts: those not
/// started give `None`.
pub(super) fn in_parallel<T: Send, R: Send>(
    jobs: usize,
    items: Vec<T>,
    f: impl Fn(T) -> R + Sync,
) -> Vec<Option<R>> {
    struct Items<T, R> {
        queue: Vec<(usize, T)>,
        done: Vec<(usize, R)>,
    }
    let n = items.len();
    let mut queue: Vec<(usize, T)> = items.into_iter().enumerate().collect();
    queue.reverse();
    let board = Board::new(Items {
        queue,
        done: Vec::with_capacity(n),
    });
    let worker = || {
        // Done when the list is empty (nothing adds to it) or a stop is asked for.
        while let Some((k, item)) = board.next(
            |s| s.queue.is_empty() || crate::util::stop::requested(),
            |s| s.queue.pop(),
        ) {
            let r = f(item);
            board.update(|s| s.done.push((k, r)));
        }
    };
    run_groups(&[(jobs.clamp(1, n.max(1)), &worker)]);
    let mut out: Vec<Option<R>> = (0..n).map(|_| None).collect();
    for (k, r) in board.into_inner().done {
        out[k] = Some(r);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_item_runs_once_and_results_keep_the_items_order() {
        let ran = Mutex::new(Vec::new());
        let out = in_parallel(3, (0..20).collect(), |k: u32| {
            ran.lock().unwrap().push(k);
            k * 10
        });
        let want: Vec<Option<u32>> = (0..20).map(|k| Some(k * 10)).collect();
        assert_eq!(out, want);
        let mut ran = ran.into_inner().unwrap();
        ran.sort_unstable();
        assert_eq!(ran, (0..20).collect::<Vec<_>>());
        // One job starts the items in their order.
        let order = Mutex::new(Vec::new());
        in_parallel(1, vec![5, 3, 9], |k: u32| order.lock().unwrap().push(k));
        assert_eq!(order.into_inner().unwrap(), [5, 3, 9]);
    }

    #[test]
    fn two_groups_hand_work_to_each_other_on_one_board() {
        // Producers turn each number into a job for the consumers, which halve it and hand it
        // back until it is 1: every number reaches 1 once, whoever takes it.
        #[derive(Default)]
        struct S {
            produce: Vec<u32>,
            consume: Vec<u32>,
            open: usize,
            done: Vec<u32>,
        }
        let board = Board::new(S {
            produce: (1..=40).collect(),
            open: 40,
            ..S::default()
        });
        let stop = |s: &S| s.open == 0;
        let producer = || {
            while let Some(x) = board.next(stop, |s| s.produce.pop()) {
                board.update(|s| s.consume.push(x));
            }
        };
        let consumer = || {
            while let Some(x) = board.next(stop, |s| s.consume.pop()) {
                board.update(|s| {
                    if x <= 1 {
                        s.done.push(x);
                        s.open -= 1;
                    } else {
                        s.produce.push(x / 2);
                    }
                });
            }
        };
        run_groups(&[(2, &producer), (3, &consumer)]);
        let s = board.into_inner();
        assert_eq!(s.done, vec![1; 40]);
        assert!(s.produce.is_empty() && s.consume.is_empty());
    }
}
