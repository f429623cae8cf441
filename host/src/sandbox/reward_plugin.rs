//! Reward plugins: a compiled, checked component of the `reward` world ([`RewardPlugin`], shared
//! across threads) and one worker's store running it ([`RewardInstance`]).

use std::sync::Arc;

use serde::{Deserialize, Serialize};
use wasmtime::component::Component;

use super::link::{bindings, link};
use super::store::{HostState, Live, instantiate, prepare_call};
use super::traps::classify;
use super::{Sandbox, SandboxLimits};
use crate::reward::{
    ABI_VERSION, RewardError, RewardFn, RewardOutput, check_output, check_unit_name,
};
use bindings::sdkre::reward::types::{RewardBatch, RewardInfo};

/// What a loaded reward component says about itself.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct PluginInfo {
    /// Task identifier.
    pub task: String,
    /// Observation layout hash the component was built against.
    pub layout_hash: String,
    /// Values per environment row.
    pub row_width: usize,
    /// Unit names, in output order.
    pub units: Vec<String>,
}

/// A compiled and checked reward component; clone it freely and share it across threads.
#[derive(Clone)]
pub struct RewardPlugin {
    sandbox: Sandbox,
    pre: bindings::RewardPre<HostState>,
    info: Arc<PluginInfo>,
    limits: SandboxLimits,
    provenance: super::Provenance,
}

impl std::fmt::Debug for RewardPlugin {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RewardPlugin")
            .field("info", &self.info)
            .field("limits", &self.limits)
            .field("provenance", &self.provenance)
            .finish()
    }
}

impl RewardPlugin {
    pub(super) fn new(
        sandbox: Sandbox,
        component: Component,
        limits: SandboxLimits,
        provenance: super::Provenance,
    ) -> Result<RewardPlugin, RewardError> {
        let pre = link::<bindings::Reward>(&sandbox, &component)?;
        let mut plugin = RewardPlugin {
            sandbox,
            pre,
            info: Arc::new(PluginInfo {
                task: String::new(),
                layout_hash: String::new(),
                row_width: 0,
                units: Vec::new(),
            }),
            limits: limits.for_provenance(provenance),
            provenance,
        };
        let mut live = plugin.instantiate()?;
        let fuel = plugin.limits.fuel_per_call;
        prepare_call(
            &mut live.store,
            fuel,
            &plugin.limits,
            plugin.sandbox.inner.options,
        )?;
        let raw = live.world.call_info(&mut live.store).map_err(|e| {
            RewardError::load(format!(
                "`info` failed: {}",
                classify(e, &live, &plugin.limits, 0, fuel)
            ))
        })?;
        plugin.info = Arc::new(check_info(raw)?);
        Ok(plugin)
    }

    /// What the component reported at load.
    pub fn info(&self) -> &PluginInfo {
        &self.info
    }

    /// The limits every instance of this plugin runs under.
    pub fn limits(&self) -> &SandboxLimits {
        &self.limits
    }

    /// Where the component came from.
    pub fn provenance(&self) -> super::Provenance {
        self.provenance
    }

    /// Whether it runs with NaN canonicalisation (foreign components do).
    pub fn nan_canonicalized(&self) -> bool {
        self.sandbox.canonicalises_nans()
    }

    /// A copy of this plugin with other limits (adjusted for its provenance).
    pub fn with_limits(&self, limits: SandboxLimits) -> RewardPlugin {
        RewardPlugin {
            limits: limits.for_provenance(self.provenance),
            ..self.clone()
        }
    }

    /// Refuses the plugin unless it was built for `task` with layout `layout_hash`.
    pub fn check_layout(
        &self,
        task: &str,
        layout_hash: &str,
        row_width: usize,
    ) -> Result<(), RewardError> {
        let i = &self.info;
        check_built_for(
            "the component",
            (&i.task, &i.layout_hash, i.row_width),
            task,
            layout_hash,
            row_width,
        )
    }

    /// A new instance with its own store, for one worker.
    pub fn instance(&self) -> RewardInstance {
        RewardInstance {
            plugin: self.clone(),
            live: None,
            last_fuel_used: 0,
        }
    }

    fn instantiate(&self) -> Result<Live, RewardError> {
        instantiate::<bindings::Reward>(&self.sandbox, &self.pre, &self.limits)
    }
}

fn check_info(raw: RewardInfo) -> Result<PluginInfo, RewardError> {
    check_abi(raw.abi_version)?;
    if raw.row_width == 0 {
        return Err(RewardError::load("the component reports a row width of 0"));
    }
    for (i, u) in raw.units.iter().enumerate() {
        check_unit_name(u).map_err(RewardError::load)?;
        if raw.units[..i].contains(u) {
            return Err(RewardError::load(format!("unit name {u:?} appears twice")));
        }
    }
    Ok(PluginInfo {
        task: raw.task,
        layout_hash: raw.layout_hash,
        row_width: raw.row_width as usize,
        units: raw.units,
    })
}

/// One worker's handle on a reward plugin: owns one store, re-made after any trap.
pub struct RewardInstance {
    plugin: RewardPlugin,
    live: Option<Live>,
    last_fuel_used: u64,
}

impl RewardInstance {
    /// The plugin this instance runs.
    pub fn plugin(&self) -> &RewardPlugin {
        &self.plugin
    }

    /// Fuel consumed by the last successful call (0 when fuel is off).
    pub fn last_fuel_used(&self) -> u64 {
        self.last_fuel_used
    }
}

impl RewardFn for RewardInstance {
    fn units(&self) -> &[String] {
        &self.plugin.info.units
    }

    fn last_fuel_used(&self) -> Option<u64> {
        Some(self.last_fuel_used)
    }

    fn row_width(&self) -> usize {
        self.plugin.info.row_width
    }

    fn compute(
        &mut self,
        obs: &[f32],
        n_envs: usize,
        out: &mut RewardOutput,
    ) -> Result<(), RewardError> {
        let n = batch_envs(obs, n_envs, self.plugin.info.row_width)?;
        let live = match self.live.take() {
            Some(l) => l,
            None => self.plugin.instantiate()?,
        };
        let mut live = live;
        let options = self.plugin.sandbox.inner.options;
        let budget = self.plugin.limits.fuel_for(n_envs);
        prepare_call(&mut live.store, budget, &self.plugin.limits, options)?;
        let result = live.world.call_compute(&mut live.store, obs, n);
        let batch: RewardBatch = match result {
            Ok(Ok(batch)) => batch,
            Ok(Err(message)) => {
                // The guest refused the call; its store is intact and may be kept.
                self.live = Some(live);
                return Err(RewardError::Shape {
                    message: format!("the component refused the batch: {message}"),
                });
            }
            Err(e) => return Err(classify(e, &live, &self.plugin.limits, n_envs, budget)),
        };
        self.last_fuel_used = if options.fuel {
            budget - live.store.get_fuel().unwrap_or(0)
        } else {
            0
        };
        self.live = Some(live);
        check_output(&self.plugin.info.units, n_envs, &batch.total, &batch.units)?;
        out.n_envs = n_envs;
        out.total = batch.total;
        out.units = batch.units;
        Ok(())
    }
}

/// Refuses a component (`what`) built for (task, layout hash, row width) `built` unless that is
/// the given task and layout.
pub(super) fn check_built_for(
    what: &str,
    built: (&str, &str, usize),
    task: &str,
    layout_hash: &str,
    row_width: usize,
) -> Result<(), RewardError> {
    let (built_task, built_hash, built_width) = built;
    if built_task != task {
        return Err(RewardError::load(format!(
            "{what} was built for task `{built_task}`, not `{task}`"
        )));
    }
    if built_hash != layout_hash || built_width != row_width {
        return Err(RewardError::load(format!(
            "{what} was built for another observation layout of `{task}` (layout {} with {built_width} values per env; this task has {} with {row_width}): rebuild it",
            short(built_hash),
            short(layout_hash),
        )));
    }
    Ok(())
}

/// Checks a batch's length against its env count and row width; the env count as the ABI's u32.
pub(super) fn batch_envs(obs: &[f32], n_envs: usize, width: usize) -> Result<u32, RewardError> {
    if obs.len() != n_envs * width {
        return Err(RewardError::Shape {
            message: format!(
                "observation batch has {} values, expected {n_envs} envs x {width}",
                obs.len()
            ),
        });
    }
    u32::try_from(n_envs).map_err(|_| RewardError::Shape {
        message: format!("{n_envs} envs is too many"),
    })
}

fn short(hash: &str) -> &str {
    &hash[..hash.len().min(12)]
}

/// Refuses a component built for another version of the contract.
pub(super) fn check_abi(version: u32) -> Result<(), RewardError> {
    if version == ABI_VERSION {
        Ok(())
    } else {
        Err(RewardError::load(format!(
            "the component speaks reward ABI version {version}, this host speaks {ABI_VERSION}"
        )))
    }
}
