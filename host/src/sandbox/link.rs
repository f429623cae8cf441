//! Linking a component: the generated bindings of both worlds of `wit/reward.wit`, the import
//! allow-list, and the check that a component exports the world it is loaded as.

use wasmtime::component::{Component, InstancePre};
use wasmtime::{Engine, Store};

use super::{HostState, Sandbox};
use crate::reward::RewardError;

pub(super) mod bindings {
    wasmtime::component::bindgen!({ path: "../wit", world: "reward" });
}
pub(super) mod unit_bindings {
    wasmtime::component::bindgen!({ path: "../wit", world: "unit" });
}

/// A world of `wit/reward.wit` that a component may export: how to link and instantiate it.
pub(super) trait World: Sized + 'static {
    type Pre: Clone + Send + Sync + 'static;
    const NAME: &'static str;
    fn pre(pre: InstancePre<HostState>) -> wasmtime::Result<Self::Pre>;
    fn instantiate(pre: &Self::Pre, store: &mut Store<HostState>) -> wasmtime::Result<Self>;
}

impl World for bindings::Reward {
    type Pre = bindings::RewardPre<HostState>;
    const NAME: &'static str = "reward";
    fn pre(pre: InstancePre<HostState>) -> wasmtime::Result<Self::Pre> {
        bindings::RewardPre::new(pre)
    }
    fn instantiate(pre: &Self::Pre, store: &mut Store<HostState>) -> wasmtime::Result<Self> {
        pre.instantiate(store)
    }
}

impl World for unit_bindings::Unit {
    type Pre = unit_bindings::UnitPre<HostState>;
    const NAME: &'static str = "unit";
    fn pre(pre: InstancePre<HostState>) -> wasmtime::Result<Self::Pre> {
        unit_bindings::UnitPre::new(pre)
    }
    fn instantiate(pre: &Self::Pre, store: &mut Store<HostState>) -> wasmtime::Result<Self> {
        pre.instantiate(store)
    }
}

/// Links a component against the sandbox's linker as world `W`.
pub(super) fn link<W: World>(
    sandbox: &Sandbox,
    component: &Component,
) -> Result<W::Pre, RewardError> {
    check_imports(&sandbox.inner.engine, component)?;
    let pre = sandbox
        .inner
        .linker
        .instantiate_pre(component)
        .map_err(|e| RewardError::load(format!("cannot link the component: {e:#}")))?;
    W::pre(pre).map_err(|e| {
        RewardError::load(format!(
            "the component does not export the `{}` world of wit/reward.wit: {e:#}",
            W::NAME
        ))
    })
}

/// Interfaces a reward component may import. A std-built `wasm32-wasip2` guest needs these for
/// panic and allocation-failure messages even when it does no I/O; they are linked with no
/// authority (stdin empty, stdout discarded, stderr captured in memory, no environment).
pub const ALLOWED_IMPORTS: &[&str] = &[
    // The contract's own type-only interface (records, no functions).
    "sdkre:reward/types",
    "wasi:io/error",
    "wasi:io/streams",
    "wasi:io/poll",
    "wasi:cli/environment",
    "wasi:cli/exit",
    "wasi:cli/stdin",
    "wasi:cli/stdout",
    "wasi:cli/stderr",
    "wasi:cli/terminal-input",
    "wasi:cli/terminal-output",
    "wasi:cli/terminal-stdin",
    "wasi:cli/terminal-stdout",
    "wasi:cli/terminal-stderr",
];

fn check_imports(engine: &Engine, component: &Component) -> Result<(), RewardError> {
    let ty = component.component_type();
    let refused: Vec<String> = ty
        .imports(engine)
        .map(|(name, _)| name.to_string())
        .filter(|name| {
            let base = name.split('@').next().unwrap_or(name);
            !ALLOWED_IMPORTS.contains(&base)
        })
        .collect();
    if refused.is_empty() {
        Ok(())
    } else {
        Err(RewardError::load(format!(
            "the component imports {} outside the allow-list (only wasi:io and wasi:cli, with nothing granted): {}\n\
             build it without those imports: componentize-py `componentize ... --stub-wasi`; \
             componentize-qjs `--stub-wasi --sync`; jco `componentize --disable all`; Rust for \
             wasm32-wasip2 without clocks, randomness, files or sockets",
            if refused.len() == 1 {
                "an interface"
            } else {
                "interfaces"
            },
            refused.join(", ")
        )))
    }
}
