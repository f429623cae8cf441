//! What every reward looks like to the rest of sdkre, sandboxed or native: the [`RewardFn`]
//! trait, the caller-owned [`RewardOutput`] buffer, and the typed [`RewardError`].

use std::fmt;

/// A reward over a batch of environments: one call per simulation step for all envs.
pub trait RewardFn {
    /// Unit names, in the order of [`RewardOutput::units`].
    fn units(&self) -> &[String];
    /// Number of `f32` values in one environment's observation row.
    fn row_width(&self) -> usize;
    /// Computes totals and unit values for `n_envs` rows of `obs` into `out`.
    fn compute(
        &mut self,
        obs: &[f32],
        n_envs: usize,
        out: &mut RewardOutput,
    ) -> Result<(), RewardError>;
}

/// The result of one reward call, owned by the caller and reused across calls.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RewardOutput {
    /// Number of environments of the last call.
    pub n_envs: usize,
    /// Total reward of each environment.
    pub total: Vec<f32>,
    /// Unit values, unit-major: unit `u` of env `e` at `u * n_envs + e`.
    pub units: Vec<f32>,
}

impl RewardOutput {
    /// The values of unit `u` for every environment.
    pub fn unit(&self, u: usize) -> &[f32] {
        &self.units[u * self.n_envs..(u + 1) * self.n_envs]
    }
}

/// Why a reward call (or loading a reward) failed. [`RewardError::category`] gives the short
/// category name used in `error[CATEGORY]` lines and fed back to the proposer.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum RewardError {
    /// The call used up its fuel (CPU budget).
    #[error(
        "the reward used up its fuel budget of {budget} units for {n_envs} envs (an endless or very long loop?)"
    )]
    Fuel {
        /// Fuel granted to the call.
        budget: u64,
        /// Batch size of the call.
        n_envs: usize,
    },
    /// The guest tried to grow its memory past the limit.
    #[error("the reward tried to use more than {limit_bytes} bytes of memory{}", detail_suffix(.detail))]
    Memory {
        /// The memory cap.
        limit_bytes: usize,
        /// What the guest printed, if anything.
        detail: String,
    },
    /// The guest's call stack overflowed (unbounded recursion).
    #[error("the reward overflowed its call stack (unbounded recursion?)")]
    Stack,
    /// The guest panicked or trapped; the message is what it printed, or the trap.
    #[error("the reward panicked: {message}")]
    Panic {
        /// The panic message or trap description.
        message: String,
    },
    /// A returned value is NaN or infinite.
    #[error("the reward returned {value} for `{unit}` in env {env}; every value must be finite")]
    NonFinite {
        /// `total` or the unit's name.
        unit: String,
        /// Environment index in the batch.
        env: usize,
        /// The value, printed.
        value: String,
    },
    /// The output (or input) does not have the agreed shape.
    #[error("wrong shape: {message}")]
    Shape {
        /// What is wrong.
        message: String,
    },
    /// The call ran past its wall-clock deadline.
    #[error("the reward ran past its wall-clock limit of {limit_ms} ms")]
    Timeout {
        /// The limit.
        limit_ms: u64,
    },
    /// The component could not be loaded or is not a valid reward for this task.
    #[error("cannot load the reward component: {message}")]
    Load {
        /// Why.
        message: String,
    },
}

fn detail_suffix(detail: &str) -> String {
    if detail.is_empty() {
        String::new()
    } else {
        format!(" ({detail})")
    }
}

impl RewardError {
    /// The short category: `fuel`, `memory`, `stack`, `panic`, `non-finite`, `shape`, `timeout`,
    /// `load`.
    pub fn category(&self) -> &'static str {
        match self {
            RewardError::Fuel { .. } => "fuel",
            RewardError::Memory { .. } => "memory",
            RewardError::Stack => "stack",
            RewardError::Panic { .. } => "panic",
            RewardError::NonFinite { .. } => "non-finite",
            RewardError::Shape { .. } => "shape",
            RewardError::Timeout { .. } => "timeout",
            RewardError::Load { .. } => "load",
        }
    }

    pub(crate) fn load(message: impl fmt::Display) -> RewardError {
        RewardError::Load {
            message: message.to_string(),
        }
    }
}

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
