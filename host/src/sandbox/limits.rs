//! Resource limits of a reward component, as data (loadable from a run config).

use serde::{Deserialize, Serialize};

/// Resource limits of one reward component.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SandboxLimits {
    /// Fuel (roughly, wasm instructions) granted per environment in a call, to components sdkre
    /// compiled from validated Rust source.
    pub fuel_per_env: u64,
    /// Fuel per environment for every other component (another toolchain's, or of unknown
    /// origin): the larger of this and `fuel_per_env`.
    pub foreign_fuel_per_env: u64,
    /// Fuel granted per call on top of the per-env budget (allocation, copying).
    pub fuel_per_call: u64,
    /// Largest linear memory of the component, in bytes.
    pub max_memory_bytes: usize,
    /// Largest table of the component, in elements.
    pub max_table_elements: usize,
    /// Wall-clock limit of one call, in milliseconds (backstop for fuel).
    pub wall_clock_ms: u64,
    /// Wall-clock limit of instantiating the component, in milliseconds: its start-up, which
    /// for an interpreter compiled to wasm (componentize-py, QuickJS) is its initialisation and
    /// takes far longer than a reward call, the more so on a loaded machine.
    pub instantiate_ms: u64,
    /// Bytes of the guest's stderr kept for error messages.
    pub stderr_bytes: usize,
}

impl Default for SandboxLimits {
    /// The built-in rewards use at most about 1,500 fuel per env (see BENCHMARKS.md), so 20,000
    /// leaves over 10x headroom; a runaway at 4,096 envs exhausts its ~82 M fuel in well under
    /// 100 ms. Interpreters compiled to wasm burn far more per env on the same formula (cart-pole's
    /// human reward: Rust 137, QuickJS about 25,000, Python about 35,000, StarlingMonkey about
    /// 167,000; BENCHMARKS.md), so foreign components get 250,000: 7x headroom for Python and
    /// QuickJS. 64 MiB holds the observation batch of 100k+ envs.
    fn default() -> SandboxLimits {
        SandboxLimits {
            fuel_per_env: 20_000,
            foreign_fuel_per_env: 250_000,
            fuel_per_call: 2_000_000,
            max_memory_bytes: 64 << 20,
            max_table_elements: 100_000,
            wall_clock_ms: 100,
            instantiate_ms: 10_000,
            stderr_bytes: 16 << 10,
        }
    }
}

impl SandboxLimits {
    /// The limits a component of this provenance runs under: foreign components get
    /// `max(fuel_per_env, foreign_fuel_per_env)` per env.
    pub fn for_provenance(&self, p: super::Provenance) -> SandboxLimits {
        match p {
            super::Provenance::Sdkre => self.clone(),
            super::Provenance::Foreign => SandboxLimits {
                fuel_per_env: self.fuel_per_env.max(self.foreign_fuel_per_env),
                ..self.clone()
            },
        }
    }

    /// Sets the fuel per env of every component, whatever its provenance (`--fuel`).
    pub fn set_fuel(&mut self, per_env: u64) {
        self.fuel_per_env = per_env;
        self.foreign_fuel_per_env = per_env;
    }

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

    #[test]
    fn foreign_components_get_the_larger_budget_unless_fuel_is_set() {
        use crate::sandbox::Provenance::{Foreign, Sdkre};
        let l = SandboxLimits::default();
        assert_eq!(l.for_provenance(Sdkre).fuel_per_env, 20_000);
        assert_eq!(l.for_provenance(Foreign).fuel_per_env, 250_000);
        let generous = SandboxLimits {
            fuel_per_env: 1_000_000,
            ..SandboxLimits::default()
        };
        assert_eq!(generous.for_provenance(Foreign).fuel_per_env, 1_000_000);
        let mut set = SandboxLimits::default();
        set.set_fuel(5);
        assert_eq!(set.for_provenance(Foreign).fuel_per_env, 5);
        assert_eq!(set.for_provenance(Sdkre).fuel_per_env, 5);
    }
}
