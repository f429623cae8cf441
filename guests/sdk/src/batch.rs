//! Running a per-environment `compute_reward` over a flat batch of observation rows.
//!
//! This loop is the same code natively and inside a wasm component, so the native build of a
//! reward is a faithful reference for the sandboxed one.

use crate::RewDict;

/// A typed view of one environment's observation row. Generated per task from its observation
/// spec (`sdkre task show TASK` prints it); reward code reads its fields.
pub trait RewardObs: Sized {
    /// Number of `f32` values in one row.
    const WIDTH: usize;
    /// Reads a row of exactly [`RewardObs::WIDTH`] values.
    fn from_row(row: &[f32]) -> Self;
}

/// Computes `f` for every row of `obs` (`n_envs` rows of `O::WIDTH` values).
///
/// `total` receives one value per environment; `values` receives the unit values unit-major
/// (`values[u * n_envs + e]`) for the units named in `units`. A unit that a dictionary leaves out
/// is 0 for that environment; a dictionary naming a unit outside `units` is an error.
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
    if obs.len() != n_envs * O::WIDTH {
        return Err(format!(
            "observation batch has {} values, expected {} envs x {} = {}",
            obs.len(),
            n_envs,
            O::WIDTH,
            n_envs * O::WIDTH
        ));
    }
    total.clear();
    total.reserve(n_envs);
    values.clear();
    values.resize(units.len() * n_envs, 0.0);
    // The dictionary names of the last env that matched `units` in order: a dictionary written
    // once returns the same static slice for every env, so one comparison serves the batch.
    let mut matched: Option<&'static [&'static str]> = None;
    for (e, row) in obs.chunks_exact(O::WIDTH).enumerate() {
        let (t, dict) = f(&O::from_row(row));
        total.push(t);
        let names = dict.names();
        let in_order = matched.is_some_and(|m| core::ptr::eq(m, names)) || {
            let eq = names == units;
            if eq {
                matched = Some(names);
            }
            eq
        };
        if in_order {
            for (u, v) in dict.values().iter().enumerate() {
                values[u * n_envs + e] = *v;
            }
        } else {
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
}
