//! Resource limits of a reward component, as data (loadable from a run config).

use serde::{Deserialize, Serialize};

/// Resource limits of one reward component.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SandboxLimits {
    /// Fuel (roughly, wasm instructions) granted per environment in a call.
    pub fuel_per_env: u64,
    /// Fuel granted per call on top of the per-env budget (allocation, copying).
    pub fuel_per_call: u64,
    /// Largest linear memory of the component, in bytes.
    pub max_memory_bytes: usize,
    /// Largest table of the component, in elements.
    pub max_table_elements: usize,
    /// Wall-clock limit of one call, in milliseconds (backstop for fuel).
    pub wall_clock_ms: u64,
    /// Bytes of the guest's stderr kept for error messages.
    pub stderr_bytes: usize,
}

impl Default for SandboxLimits {
    /// The built-in rewards use at most about 1,500 fuel per env (see BENCHMARKS.md), so 20,000
    /// leaves over 10x headroom; a runaway at 4,096 envs exhausts its ~82 M fuel in well under
    /// 100 ms. 64 MiB holds the observation batch of 100k+ envs.
    fn default() -> SandboxLimits {
        SandboxLimits {
            fuel_per_env: 20_000,
            fuel_per_call: 2_000_000,
            max_memory_bytes: 64 << 20,
            max_table_elements: 100_000,
            wall_clock_ms: 100,
            stderr_bytes: 16 << 10,
        }
    }
}

impl SandboxLimits {
    /// The fuel budget of a call over `n_envs` environments.
    pub fn fuel_for(&self, n_envs: usize) -> u64 {
        self.fuel_per_call
            .saturating_add(self.fuel_per_env.saturating_mul(n_envs as u64))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fuel_scales_with_the_batch() {
        let l = SandboxLimits::default();
        assert_eq!(l.fuel_for(0), l.fuel_per_call);
        assert_eq!(l.fuel_for(10), l.fuel_per_call + 10 * l.fuel_per_env);
        let huge = SandboxLimits {
            fuel_per_env: u64::MAX,
            ..SandboxLimits::default()
        };
        assert_eq!(huge.fuel_for(3), u64::MAX);
    }
}
