//! Unit plugins: a compiled, checked component of the `unit` world (one Reward Structural Unit)
//! and one worker's store running it.

use std::sync::Arc;

use serde::{Deserialize, Serialize};

use super::link::{link, unit_bindings};
use super::reward_plugin::{batch_envs, check_abi, check_built_for};
use super::store::{HostState, Live, instantiate, prepare_call};
use super::traps::classify;
use super::{Sandbox, SandboxLimits};
use crate::reward::{RewardError, check_output, check_unit_name};

/// What a loaded unit component says about itself.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct UnitPluginInfo {
    /// The unit's name.
    pub name: String,
    /// Task identifier.
    pub task: String,
    /// Observation layout hash the component was built against.
    pub layout_hash: String,
    /// Values per environment row.
    pub row_width: usize,
}

/// A compiled and checked `unit` component (one Reward Structural Unit); share it freely.
#[derive(Clone)]
pub struct UnitPlugin {
    sandbox: Sandbox,
    pre: unit_bindings::UnitPre<HostState>,
    info: Arc<UnitPluginInfo>,
    limits: SandboxLimits,
}

impl std::fmt::Debug for UnitPlugin {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("UnitPlugin")
            .field("info", &self.info)
            .field("limits", &self.limits)
            .finish()
    }
}

impl Sandbox {
    /// Compiles and checks a `unit` component.
    pub fn load_unit(
        &self,
        bytes: &[u8],
        limits: SandboxLimits,
    ) -> Result<UnitPlugin, RewardError> {
        let component = self.compile(bytes)?;
        let pre = link::<unit_bindings::Unit>(self, &component)?;
        let mut live = instantiate::<unit_bindings::Unit>(self, &pre, &limits)?;
        let fuel = limits.fuel_per_call;
        prepare_call(&mut live.store, fuel, &limits, self.inner.options)?;
        let raw = live.world.call_info(&mut live.store).map_err(|e| {
            RewardError::load(format!(
                "`info` failed: {}",
                classify(e, &live, &limits, 0, fuel)
            ))
        })?;
        check_abi(raw.abi_version)?;
        check_unit_name(&raw.name).map_err(RewardError::load)?;
        if raw.row_width == 0 {
            return Err(RewardError::load(format!(
                "the unit `{}` reports a row width of 0",
                raw.name
            )));
        }
        let info = UnitPluginInfo {
            name: raw.name,
            task: raw.task,
            layout_hash: raw.layout_hash,
            row_width: raw.row_width as usize,
        };
        Ok(UnitPlugin {
            sandbox: self.clone(),
            pre,
            info: Arc::new(info),
            limits,
        })
    }
}

impl UnitPlugin {
    /// What the component reported at load.
    pub fn info(&self) -> &UnitPluginInfo {
        &self.info
    }

    /// Refuses the unit unless it was built for `task` with layout `layout_hash`.
    pub fn check_layout(
        &self,
        task: &str,
        layout_hash: &str,
        row_width: usize,
    ) -> Result<(), RewardError> {
        let i = &self.info;
        let what = format!("the unit `{}`", i.name);
        check_built_for(
            &what,
            (&i.task, &i.layout_hash, i.row_width),
            task,
            layout_hash,
            row_width,
        )
    }

    /// A new instance with its own store, for one worker.
    pub fn instance(&self) -> UnitInstance {
        UnitInstance {
            plugin: self.clone(),
            live: None,
        }
    }
}

/// One store running a unit plugin; a trapped store is replaced on the next call.
pub struct UnitInstance {
    plugin: UnitPlugin,
    live: Option<Live<unit_bindings::Unit>>,
}

impl UnitInstance {
    /// The plugin this instance runs.
    pub fn plugin(&self) -> &UnitPlugin {
        &self.plugin
    }

    /// The unit's value for each of `n_envs` rows of `obs`, into `out`.
    pub fn compute(
        &mut self,
        obs: &[f32],
        n_envs: usize,
        out: &mut Vec<f32>,
    ) -> Result<(), RewardError> {
        let n = batch_envs(obs, n_envs, self.plugin.info.row_width)?;
        let mut live = match self.live.take() {
            Some(l) => l,
            None => instantiate::<unit_bindings::Unit>(
                &self.plugin.sandbox,
                &self.plugin.pre,
                &self.plugin.limits,
            )?,
        };
        let budget = self.plugin.limits.fuel_for(n_envs);
        prepare_call(
            &mut live.store,
            budget,
            &self.plugin.limits,
            self.plugin.sandbox.inner.options,
        )?;
        let values = match live.world.call_compute(&mut live.store, obs, n) {
            Ok(Ok(v)) => v,
            Ok(Err(message)) => {
                self.live = Some(live);
                return Err(RewardError::Shape {
                    message: format!("the unit refused the batch: {message}"),
                });
            }
            Err(e) => return Err(classify(e, &live, &self.plugin.limits, n_envs, budget)),
        };
        self.live = Some(live);
        // One value per env: the unit's values are its totals; a non-finite one names the unit.
        let name = &self.plugin.info.name;
        check_output(std::slice::from_ref(name), n_envs, &values, &values).map_err(
            |e| match e {
                RewardError::NonFinite { env, value, .. } => RewardError::NonFinite {
                    unit: name.clone(),
                    env,
                    value,
                },
                other => other,
            },
        )?;
        *out = values;
        Ok(())
    }
}
