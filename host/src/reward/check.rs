//! The check every reward output passes, natively and sandboxed: lengths against the call, and
//! finiteness of every value (branch-free, since it runs on every step).

use super::RewardError;

/// Checks a raw result against the call it answers: lengths and finiteness of every value.
pub fn check_output(
    units: &[String],
    n_envs: usize,
    total: &[f32],
    values: &[f32],
) -> Result<(), RewardError> {
    if total.len() != n_envs {
        return Err(RewardError::Shape {
            message: format!("{} totals for {} envs", total.len(), n_envs),
        });
    }
    if values.len() != units.len() * n_envs {
        return Err(RewardError::Shape {
            message: format!(
                "{} unit values for {} units x {} envs (expected {})",
                values.len(),
                units.len(),
                n_envs,
                units.len() * n_envs
            ),
        });
    }
    if let Some(e) = first_non_finite(total) {
        return Err(RewardError::NonFinite {
            unit: "total".into(),
            env: e,
            value: total[e].to_string(),
        });
    }
    if let Some(i) = first_non_finite(values) {
        let (u, e) = (i / n_envs.max(1), i % n_envs.max(1));
        return Err(RewardError::NonFinite {
            unit: units[u].clone(),
            env: e,
            value: values[i].to_string(),
        });
    }
    Ok(())
}

/// Index of the first value that is NaN or infinite.
///
/// Checks 64 values at a time without an early exit, which the compiler vectorises, and looks
/// for the exact index only in a chunk that fails: 2.5-3x faster than `position` on the 16,384
/// values of a 4096-env, 3-unit batch (`cargo bench -p sdkre --bench core`, BENCHMARKS.md).
/// Every reward call is checked, natively and sandboxed.
pub fn first_non_finite(xs: &[f32]) -> Option<usize> {
    const CHUNK: usize = 64;
    for (c, chunk) in xs.chunks(CHUNK).enumerate() {
        // An exponent of all ones is NaN or infinity; summing the flags keeps the loop branch-free.
        let bad: u32 = chunk
            .iter()
            .map(|v| u32::from(v.to_bits() & 0x7f80_0000 == 0x7f80_0000))
            .sum();
        if bad != 0 {
            return chunk
                .iter()
                .position(|v| !v.is_finite())
                .map(|i| c * CHUNK + i);
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn output_checks_name_the_unit_and_env() {
        let units = vec!["a".to_string(), "b".to_string()];
        assert!(check_output(&units, 2, &[1.0, 2.0], &[0.0; 4]).is_ok());
        let e = check_output(&units, 2, &[1.0, 2.0], &[0.0, 0.0, 0.0, f32::NAN]).unwrap_err();
        assert_eq!(
            e,
            RewardError::NonFinite {
                unit: "b".into(),
                env: 1,
                value: "NaN".into()
            }
        );
        assert_eq!(e.category(), "non-finite");
        let e = check_output(&units, 2, &[f32::INFINITY, 2.0], &[0.0; 4]).unwrap_err();
        assert!(matches!(e, RewardError::NonFinite { ref unit, env: 0, .. } if unit == "total"));
        assert_eq!(
            check_output(&units, 2, &[1.0], &[0.0; 4])
                .unwrap_err()
                .category(),
            "shape"
        );
        assert_eq!(
            check_output(&units, 2, &[1.0, 1.0], &[0.0; 3])
                .unwrap_err()
                .category(),
            "shape"
        );
    }

    #[test]
    fn first_non_finite_finds_the_first_bad_value_anywhere() {
        assert_eq!(first_non_finite(&[]), None);
        let mut xs = vec![1.5f32; 200];
        assert_eq!(first_non_finite(&xs), None);
        for (at, bad) in [
            (0, f32::NAN),
            (63, f32::INFINITY),
            (64, -f32::INFINITY),
            (199, f32::NAN),
        ] {
            xs[at] = bad;
            if at + 7 < xs.len() {
                xs[at + 7] = f32::NAN;
            }
            assert_eq!(first_non_finite(&xs), Some(at), "{bad} at {at}");
            xs.fill(1.5);
        }
        // -0.0, subnormals and the largest finite value are finite.
        assert_eq!(
            first_non_finite(&[-0.0, f32::MIN_POSITIVE / 2.0, f32::MAX, f32::MIN]),
            None
        );
    }
}
