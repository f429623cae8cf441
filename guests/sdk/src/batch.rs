//! Running a per-environment `compute_reward` over a flat batch of observation rows.
//!
//! This loop is the same code natively and inside a wasm component, so the native build of a
//! reward is a faithful reference for the sandboxed one.

use crate::{MAX_UNITS, RewDict};

/// A typed view of one environment's observation row. Generated per task from its observation
/// spec (`sdkre task show TASK` prints it); reward code reads its fields.
pub trait RewardObs: Sized {
    /// Number of `f32` values in one row.
    const WIDTH: usize;
    /// Reads a row of exactly [`RewardObs::WIDTH`] values.
    fn from_row(row: &[f32]) -> Self;
}

/// Environments per block of the fast path of [`compute_batch`].
const BLOCK: usize = 16;

/// Computes `f` for every row of `obs` (`n_envs` rows of `O::WIDTH` values).
///
/// `total` receives one value per environment; `values` receives the unit values unit-major
/// (`values[u * n_envs + e]`) for the units named in `units`. A unit that a dictionary leaves out
/// is 0 for that environment; a dictionary naming a unit outside `units` is an error.
///
/// Environments go in blocks of 16 through a loop with no branches out of it, so the compiler
/// can vectorise the reward across environments (it does for `wasm32` with `simd128`, where it
/// is what makes the sandboxed call fast; see BENCHMARKS.md). The first block, a block whose
/// dictionaries do not all name `units` in order, and the last partial block take the general
/// path.
pub fn compute_batch<O, F>(
    f: F,
    units: &[&str],
    obs: &[f32],
    n_envs: usize,
    total: &mut Vec<f32>,
    values: &mut Vec<f32>,
) -> Result<(), String>
where
    O: RewardObs,
    F: Fn(&O) -> (f32, RewDict),
{
    let w = O::WIDTH;
    if obs.len() != n_envs * w {
        return Err(format!(
            "observation batch has {} values, expected {} envs x {} = {}",
            obs.len(),
            n_envs,
            w,
            n_envs * w
        ));
    }
    let k = units.len();
    if k > MAX_UNITS {
        return Err(format!(
            "{k} units are declared; a reward has at most {MAX_UNITS}"
        ));
    }
    total.clear();
    total.resize(n_envs, 0.0);
    values.clear();
    values.resize(k * n_envs, 0.0);
    // The dictionary names every env of a block must return (by pointer: a dictionary written
    // once returns the same static slice every time) for the block to take the fast path: those
    // of the first env the general path finds naming `units` in order.
    let mut expected: Option<&'static [&'static str]> = None;
    let mut gave_up = false;
    // A block that fails the fast path is computed twice; a reward whose dictionaries keep
    // differing (more than a quarter of its blocks, past the first few) stops trying.
    let (mut tried, mut missed) = (0usize, 0usize);
    let mut start = 0;
    while start < n_envs {
        let end = (start + BLOCK).min(n_envs);
        let fast = match expected {
            Some(names) if end - start == BLOCK => {
                // Slicing by the constant length lets the compiler drop the bounds checks.
                let rows = &obs[start * w..][..BLOCK * w];
                let mut t = [0.0f32; BLOCK];
                let mut v = [[0.0f32; BLOCK]; MAX_UNITS];
                let mut other = false;
                for i in 0..BLOCK {
                    let (ti, d) = f(&O::from_row(&rows[i * w..i * w + w]));
                    t[i] = ti;
                    other |= !core::ptr::eq(d.names(), names);
                    let dv = d.slots();
                    for u in 0..k {
                        v[u][i] = dv[u];
                    }
                }
                tried += 1;
                if other {
                    missed += 1;
                    if 4 * missed > tried + 4 {
                        expected = None;
                        gave_up = true;
                    }
                } else {
                    total[start..][..BLOCK].copy_from_slice(&t);
                    for u in 0..k {
                        values[u * n_envs + start..][..BLOCK].copy_from_slice(&v[u]);
                    }
                }
                !other
            }
            _ => false,
        };
        if !fast {
            for e in start..end {
                let (t, dict) = f(&O::from_row(&obs[e * w..e * w + w]));
                total[e] = t;
                if expected.is_none() && !gave_up && dict.names() == units {
                    expected = Some(dict.names());
                }
                for (name, v) in dict.iter() {
                    match units.iter().position(|u| *u == name) {
                        Some(u) => values[u * n_envs + e] = v,
                        None => {
                            return Err(format!(
                                "rew_dict! returned unit \"{name}\", which is not among the declared units {units:?}"
                            ));
                        }
                    }
                }
            }
        }
        start = end;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rew_dict;

    struct Two {
        a: f32,
        b: f32,
    }
    impl RewardObs for Two {
        const WIDTH: usize = 2;
        fn from_row(r: &[f32]) -> Two {
            Two { a: r[0], b: r[1] }
        }
    }

    fn reward(o: &Two) -> (f32, RewDict) {
        if o.a > 0.0 {
            (o.a + o.b, rew_dict! { "a" => o.a, "b" => o.b })
        } else {
            (o.b, rew_dict! { "b" => o.b })
        }
    }

    #[test]
    fn unit_major_output_with_missing_units_as_zero() {
        let (mut t, mut v) = (Vec::new(), Vec::new());
        compute_batch(
            reward,
            &["a", "b"],
            &[1.0, 2.0, -1.0, 5.0, 3.0, 4.0],
            3,
            &mut t,
            &mut v,
        )
        .unwrap();
        assert_eq!(t, vec![3.0, 5.0, 7.0]);
        assert_eq!(v, vec![1.0, 0.0, 3.0, 2.0, 5.0, 4.0]);
    }

    #[test]
    fn undeclared_unit_and_wrong_length_are_errors() {
        let (mut t, mut v) = (Vec::new(), Vec::new());
        let e = compute_batch(reward, &["a"], &[1.0, 2.0], 1, &mut t, &mut v).unwrap_err();
        assert!(e.contains("\"b\""), "{e}");
        let e =
            compute_batch(reward, &["a", "b"], &[1.0, 2.0, 3.0], 2, &mut t, &mut v).unwrap_err();
        assert!(e.contains("expected 2 envs x 2 = 4"), "{e}");
    }

    /// The batch contract computed the plain way, one env at a time.
    fn reference(
        f: impl Fn(&Two) -> (f32, RewDict),
        units: &[&str],
        obs: &[f32],
    ) -> (Vec<f32>, Vec<f32>) {
        let n = obs.len() / 2;
        let mut t = vec![0.0; n];
        let mut v = vec![0.0; units.len() * n];
        for e in 0..n {
            let (te, d) = f(&Two::from_row(&obs[2 * e..2 * e + 2]));
            t[e] = te;
            for (name, x) in d.iter() {
                v[units.iter().position(|u| *u == name).unwrap() * n + e] = x;
            }
        }
        (t, v)
    }

    #[test]
    fn fast_blocks_mixed_blocks_and_the_tail_agree_with_one_env_at_a_time() {
        // 3 full blocks and a tail of 5: block 0 all "a > 0" (one dictionary), block 1 mixed
        // (two dictionaries), block 2 all "a <= 0" (the other dictionary), then the tail.
        let n = 3 * BLOCK + 5;
        let obs: Vec<f32> = (0..n)
            .flat_map(|e| {
                let a = match e / BLOCK {
                    0 => 1.0 + e as f32,
                    1 => {
                        if e % 3 == 0 {
                            -1.0
                        } else {
                            2.0
                        }
                    }
                    2 => -(e as f32),
                    _ => e as f32 - 50.0,
                };
                [a, 0.5 * e as f32]
            })
            .collect();
        let (mut t, mut v) = (vec![9.0; 3], vec![9.0; 7]);
        for units in [&["a", "b"][..], &["b", "a"][..]] {
            compute_batch(reward, units, &obs, n, &mut t, &mut v).unwrap();
            assert_eq!(
                (t.clone(), v.clone()),
                reference(reward, units, &obs),
                "{units:?}"
            );
        }
        // A reward whose single dictionary matches `units` takes the fast path everywhere.
        let both = |o: &Two| (o.a * o.b, rew_dict! { "a" => o.a, "b" => -o.b });
        compute_batch(both, &["a", "b"], &obs, n, &mut t, &mut v).unwrap();
        assert_eq!((t, v), reference(both, &["a", "b"], &obs));
    }

    #[test]
    fn a_reward_whose_dictionaries_keep_differing_gives_the_same_values() {
        // Every block mixes the two dictionaries, so the fast path gives up after a few blocks;
        // a late run of single-dictionary blocks then goes the general way, just as correctly.
        let n = 40 * BLOCK + 3;
        let obs: Vec<f32> = (0..n)
            .flat_map(|e| {
                let a = if e < 30 * BLOCK && e % 5 == 0 {
                    -1.0
                } else {
                    1.0
                };
                [a, e as f32]
            })
            .collect();
        let (mut t, mut v) = (Vec::new(), Vec::new());
        compute_batch(reward, &["a", "b"], &obs, n, &mut t, &mut v).unwrap();
        assert_eq!((t.clone(), v.clone()), reference(reward, &["a", "b"], &obs));
        // The first env taking the rarer branch changes nothing either.
        let mut first_rare = obs.clone();
        first_rare[0] = -3.0;
        compute_batch(reward, &["a", "b"], &first_rare, n, &mut t, &mut v).unwrap();
        assert_eq!((t, v), reference(reward, &["a", "b"], &first_rare));
    }

    #[test]
    fn an_undeclared_unit_deep_in_a_fast_batch_is_still_an_error() {
        let odd = |o: &Two| {
            if o.b == 40.0 {
                (0.0, rew_dict! { "c" => 1.0 })
            } else {
                (o.a, rew_dict! { "a" => o.a, "b" => o.b })
            }
        };
        let obs: Vec<f32> = (0..64).flat_map(|e| [1.0, e as f32]).collect();
        let (mut t, mut v) = (Vec::new(), Vec::new());
        let e = compute_batch(odd, &["a", "b"], &obs, 64, &mut t, &mut v).unwrap_err();
        assert!(e.contains("\"c\""), "{e}");
    }

    #[test]
    fn more_units_than_a_dictionary_holds_are_refused() {
        let units = ["u"; MAX_UNITS + 1];
        let (mut t, mut v) = (Vec::new(), Vec::new());
        let e = compute_batch(reward, &units, &[1.0, 2.0], 1, &mut t, &mut v).unwrap_err();
        assert!(e.contains("at most 16"), "{e}");
    }
}
