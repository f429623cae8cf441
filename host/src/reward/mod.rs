//! The contract every reward meets wherever it runs, sandboxed or native: the [`RewardFn`]
//! trait, the caller-owned [`RewardOutput`] buffer, the typed [`RewardError`], the check every
//! output passes ([`check_output`]), and the unit-name rule and ABI version of `wit/reward.wit`
//! (defined once, in the SDK, and re-exported here).

use std::fmt;

mod check;

pub use check::{check_output, first_non_finite};
pub use sdkre_sdk::{ABI_VERSION, MAX_UNIT_NAME_LEN, is_valid_unit_name};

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
    /// Fuel the last call used, for rewards that run metered (sandboxed components).
    fn last_fuel_used(&self) -> Option<u64> {
        None
    }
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

/// The unit-name rule as an error message naming the offending name, for every place that
/// refuses one (validator, sandbox, unit export).
pub fn check_unit_name(name: &str) -> Result<(), String> {
    if is_valid_unit_name(name) {
        Ok(())
    } else {
        Err(format!(
            "unit name {name:?} is not 1-{MAX_UNIT_NAME_LEN} characters of [A-Za-z0-9_]"
        ))
    }
}
