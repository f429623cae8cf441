//! One plugin instance's store: the host state (WASI with nothing granted, stderr captured in
//! memory, resource limits that remember when they refused), instantiation, and the per-call fuel
//! and epoch deadline.

use std::time::Duration;

use wasmtime::component::ResourceTable;
use wasmtime::{ResourceLimiter, Store, StoreLimits, StoreLimitsBuilder};
use wasmtime_wasi::p2::pipe::MemoryOutputPipe;
use wasmtime_wasi::{WasiCtx, WasiCtxBuilder, WasiCtxView, WasiView};

use super::link::{World, bindings};
use super::{Sandbox, SandboxLimits, SandboxOptions};
use crate::reward::RewardError;

/// Epoch ticker period: the granularity of the wall-clock limit.
pub(super) const TICK: Duration = Duration::from_millis(5);

pub(super) struct HostState {
    wasi: WasiCtx,
    table: ResourceTable,
    pub(super) limits: Limits,
}

impl WasiView for HostState {
    fn ctx(&mut self) -> WasiCtxView<'_> {
        WasiCtxView {
            ctx: &mut self.wasi,
            table: &mut self.table,
        }
    }
}

/// `StoreLimits` that remembers whether a memory or table limit refused a growth.
pub(super) struct Limits {
    inner: StoreLimits,
    pub(super) hit: bool,
}

impl ResourceLimiter for Limits {
    fn memory_growing(
        &mut self,
        current: usize,
        desired: usize,
        maximum: Option<usize>,
    ) -> wasmtime::Result<bool> {
        let ok = self.inner.memory_growing(current, desired, maximum)?;
        self.hit |= !ok;
        Ok(ok)
    }

    fn table_growing(
        &mut self,
        current: usize,
        desired: usize,
        maximum: Option<usize>,
    ) -> wasmtime::Result<bool> {
        let ok = self.inner.table_growing(current, desired, maximum)?;
        self.hit |= !ok;
        Ok(ok)
    }
}

pub(super) struct Live<W = bindings::Reward> {
    pub(super) store: Store<HostState>,
    pub(super) world: W,
    pub(super) stderr: MemoryOutputPipe,
}

pub(super) fn prepare_call(
    store: &mut Store<HostState>,
    fuel: u64,
    limits: &SandboxLimits,
    options: SandboxOptions,
) -> Result<(), RewardError> {
    if options.fuel {
        store
            .set_fuel(fuel)
            .map_err(|e| RewardError::load(format!("fuel: {e}")))?;
    }
    if options.epoch {
        let ticks = limits.wall_clock_ms.div_ceil(TICK.as_millis() as u64) + 1;
        store.set_epoch_deadline(ticks);
    }
    Ok(())
}

pub(super) fn instantiate<W: World>(
    sandbox: &Sandbox,
    pre: &W::Pre,
    limits_cfg: &SandboxLimits,
) -> Result<Live<W>, RewardError> {
    let stderr = MemoryOutputPipe::new(limits_cfg.stderr_bytes.max(256));
    let wasi = WasiCtxBuilder::new().stderr(stderr.clone()).build();
    let limits = Limits {
        inner: StoreLimitsBuilder::new()
            .memory_size(limits_cfg.max_memory_bytes)
            .table_elements(limits_cfg.max_table_elements)
            .instances(4)
            .memories(2)
            .tables(4)
            .build(),
        hit: false,
    };
    let mut store = Store::new(
        &sandbox.inner.engine,
        HostState {
            wasi,
            table: ResourceTable::new(),
            limits,
        },
    );
    store.limiter(|s| &mut s.limits);
    prepare_call(
        &mut store,
        limits_cfg.fuel_per_call,
        limits_cfg,
        sandbox.inner.options,
    )?;
    if sandbox.inner.options.epoch {
        // At least the limit (one tick more, as for calls); 0 stops the first wasm code run.
        let ms = limits_cfg.instantiate_ms;
        store.set_epoch_deadline(ms.div_ceil(TICK.as_millis() as u64) + u64::from(ms > 0));
    }
    let world = match W::instantiate(pre, &mut store) {
        Ok(w) => w,
        Err(e) => {
            if store.data().limits.hit {
                return Err(RewardError::Memory {
                    limit_bytes: limits_cfg.max_memory_bytes,
                    detail: "at instantiation".into(),
                });
            }
            if e.downcast_ref::<wasmtime::Trap>() == Some(&wasmtime::Trap::Interrupt) {
                return Err(RewardError::load(format!(
                    "instantiation ran past its wall-clock limit of {} ms (limits.instantiate_ms)",
                    limits_cfg.instantiate_ms
                )));
            }
            return Err(RewardError::load(format!("instantiation failed: {e:#}")));
        }
    };
    Ok(Live {
        store,
        world,
        stderr,
    })
}
