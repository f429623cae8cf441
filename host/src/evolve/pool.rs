//! The one worker pool of the loop: items handed to `jobs` threads of this process.

use std::sync::Mutex;

/// Runs `f` on every item, `jobs` at a time, in the items' order of starting; the results in
/// the items' order. After a stop request ([`crate::util::stop`]) no item starts: those not
/// started give `None`.
pub(super) fn in_parallel<T: Send, R: Send>(
    jobs: usize,
    items: Vec<T>,
    f: impl Fn(T) -> R + Sync,
) -> Vec<Option<R>> {
    let n = items.len();
    let mut queue: Vec<(usize, T)> = items.into_iter().enumerate().collect();
    queue.reverse();
    let queue = Mutex::new(queue);
    let done = Mutex::new(Vec::with_capacity(n));
    std::thread::scope(|s| {
        for _ in 0..jobs.clamp(1, n.max(1)) {
            s.spawn(|| {
                while !crate::util::stop::requested() {
                    let Some((k, item)) = queue.lock().expect("lock").pop() else {
                        break;
                    };
                    let r = f(item);
                    done.lock().expect("lock").push((k, r));
                }
            });
        }
    });
    let mut out: Vec<Option<R>> = (0..n).map(|_| None).collect();
    for (k, r) in done.into_inner().expect("lock") {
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
}
