//! The WebAssembly sandbox: the only file of sdkre that touches wasmtime.
//!
//! - [`Sandbox`] owns the one `Engine` (fuel metering, epoch interruption, NaN canonicalisation,
//!   no relaxed SIMD), the linker, and an epoch ticker thread that is the wall-clock backstop.
//! - [`RewardPlugin`] is a compiled, checked reward component: cheap to clone and to share between
//!   threads. Loading checks the component's imports against an allow-list (only `wasi:io` and
//!   `wasi:cli`, linked with nothing granted), its exports against the `reward` world, and the
//!   `info` it reports.
//! - [`RewardInstance`] owns one `Store` and is what a worker calls once per step. Every call gets
//!   a fuel budget scaled by the batch size and an epoch deadline; every result is checked for
//!   length and finiteness. After a trap the store is dropped and the next call instantiates a
//!   fresh one, so a trapped instance is never reused.

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use serde::{Deserialize, Serialize};
use wasmtime::component::{Component, Linker, ResourceTable};
use wasmtime::{Config, Engine, ResourceLimiter, Store, StoreLimits, StoreLimitsBuilder, Trap};
use wasmtime_wasi::p2::pipe::MemoryOutputPipe;
use wasmtime_wasi::{WasiCtx, WasiCtxBuilder, WasiCtxView, WasiView};

use crate::reward::{RewardError, RewardFn, RewardOutput, check_output};

mod bindings {
    wasmtime::component::bindgen!({ path: "../wit", world: "reward" });
}
use bindings::sdkre::reward::types::{RewardBatch, RewardInfo};

mod unit_bindings {
    wasmtime::component::bindgen!({ path: "../wit", world: "unit" });
}

/// A world of `wit/reward.wit` that a component may export: how to link and instantiate it.
trait World: Sized + 'static {
    type Pre: Clone + Send + Sync + 'static;
    const NAME: &'static str;
    fn pre(pre: wasmtime::component::InstancePre<HostState>) -> wasmtime::Result<Self::Pre>;
    fn instantiate(pre: &Self::Pre, store: &mut Store<HostState>) -> wasmtime::Result<Self>;
}

impl World for bindings::Reward {
    type Pre = bindings::RewardPre<HostState>;
    const NAME: &'static str = "reward";
    fn pre(pre: wasmtime::component::InstancePre<HostState>) -> wasmtime::Result<Self::Pre> {
        bindings::RewardPre::new(pre)
    }
    fn instantiate(pre: &Self::Pre, store: &mut Store<HostState>) -> wasmtime::Result<Self> {
        pre.instantiate(store)
    }
}

impl World for unit_bindings::Unit {
    type Pre = unit_bindings::UnitPre<HostState>;
    const NAME: &'static str = "unit";
    fn pre(pre: wasmtime::component::InstancePre<HostState>) -> wasmtime::Result<Self::Pre> {
        unit_bindings::UnitPre::new(pre)
    }
    fn instantiate(pre: &Self::Pre, store: &mut Store<HostState>) -> wasmtime::Result<Self> {
        pre.instantiate(store)
    }
}

/// Links a component against the sandbox's linker as world `W`.
fn link<W: World>(sandbox: &Sandbox, component: &Component) -> Result<W::Pre, RewardError> {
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

/// The WIT contract version this host speaks (`reward-info.abi-version`).
pub const ABI_VERSION: u32 = 1;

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

/// Epoch ticker period: the granularity of the wall-clock limit.
const TICK: Duration = Duration::from_millis(5);

/// Resource limits of one reward component, as data (loadable from a run config).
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

/// How the engine is configured; part of every precompiled artefact's cache key.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct SandboxOptions {
    /// Meter fuel (deterministic CPU budget). Off only for benchmarks.
    pub fuel: bool,
    /// Interrupt calls at the wall-clock deadline.
    pub epoch: bool,
    /// Canonicalise NaNs produced by float operations, so no computation can observe
    /// platform-dependent NaN bits. Off only for benchmarks (to measure its cost).
    pub nan_canonicalization: bool,
}

impl Default for SandboxOptions {
    fn default() -> SandboxOptions {
        SandboxOptions {
            fuel: true,
            epoch: true,
            nan_canonicalization: true,
        }
    }
}

struct Ticker {
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<()>>,
}

impl Drop for Ticker {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

struct Inner {
    engine: Engine,
    linker: Linker<HostState>,
    options: SandboxOptions,
    _ticker: Option<Ticker>,
}

/// The process's reward sandbox: one engine, one linker, one epoch ticker. Cheap to clone.
#[derive(Clone)]
pub struct Sandbox {
    inner: Arc<Inner>,
}

impl std::fmt::Debug for Sandbox {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Sandbox")
            .field("options", &self.inner.options)
            .finish()
    }
}

impl Sandbox {
    /// A sandbox with fuel and the epoch deadline on.
    pub fn new() -> Result<Sandbox, RewardError> {
        Sandbox::with_options(SandboxOptions::default())
    }

    /// A sandbox with the given engine options.
    pub fn with_options(options: SandboxOptions) -> Result<Sandbox, RewardError> {
        let mut cfg = Config::new();
        cfg.consume_fuel(options.fuel)
            .epoch_interruption(options.epoch)
            .cranelift_nan_canonicalization(options.nan_canonicalization)
            .wasm_relaxed_simd(false)
            .max_wasm_stack(512 << 10);
        let engine = Engine::new(&cfg).map_err(|e| RewardError::load(format!("engine: {e}")))?;
        let mut linker = Linker::new(&engine);
        wasmtime_wasi::p2::add_to_linker_sync(&mut linker)
            .map_err(|e| RewardError::load(format!("linking WASI: {e}")))?;
        let ticker = options.epoch.then(|| {
            let stop = Arc::new(AtomicBool::new(false));
            let weak = engine.weak();
            let flag = stop.clone();
            let handle = std::thread::Builder::new()
                .name("sdkre-epoch".into())
                .spawn(move || {
                    while !flag.load(Ordering::Relaxed) {
                        std::thread::sleep(TICK);
                        match weak.upgrade() {
                            Some(e) => e.increment_epoch(),
                            None => break,
                        }
                    }
                })
                .expect("spawning the epoch ticker thread");
            Ticker {
                stop,
                handle: Some(handle),
            }
        });
        Ok(Sandbox {
            inner: Arc::new(Inner {
                engine,
                linker,
                options,
                _ticker: ticker,
            }),
        })
    }

    /// The engine options.
    pub fn options(&self) -> SandboxOptions {
        self.inner.options
    }

    /// A fingerprint of the engine (wasmtime version and configuration) for cache keys of
    /// precompiled artefacts.
    pub fn fingerprint(&self) -> String {
        format!(
            "wasmtime-48.0.11;fuel={};epoch={};nan-canon={};no-relaxed-simd;stack=512k",
            self.inner.options.fuel,
            self.inner.options.epoch,
            self.inner.options.nan_canonicalization
        )
    }

    /// Compiles a component binary to native code (about 0.1 s for a reward).
    fn compile(&self, bytes: &[u8]) -> Result<Component, RewardError> {
        Component::from_binary(&self.inner.engine, bytes)
            .map_err(|e| RewardError::load(format!("not a valid component: {e:#}")))
    }

    /// The names of everything a component imports (for diagnostics).
    pub fn imports_of(&self, bytes: &[u8]) -> Result<Vec<String>, RewardError> {
        let component = self.compile(bytes)?;
        let ty = component.component_type();
        Ok(ty
            .imports(&self.inner.engine)
            .map(|(name, _)| name.to_string())
            .collect())
    }

    /// Loads a reward component from its bytes.
    pub fn load(&self, bytes: &[u8], limits: SandboxLimits) -> Result<RewardPlugin, RewardError> {
        let component = self.compile(bytes)?;
        RewardPlugin::new(self.clone(), component, limits)
    }

    /// Loads a reward component from a `.wasm` file.
    pub fn load_file(
        &self,
        path: &Path,
        limits: SandboxLimits,
    ) -> Result<RewardPlugin, RewardError> {
        let bytes = std::fs::read(path)
            .map_err(|e| RewardError::load(format!("cannot read {}: {e}", path.display())))?;
        self.load(&bytes, limits)
    }

    /// Loads a reward component, reusing wasmtime's precompiled artefact for the same bytes and
    /// engine from `cache_dir` (written there on first load, atomically).
    pub fn load_cached(
        &self,
        bytes: &[u8],
        limits: SandboxLimits,
        cache_dir: &Path,
    ) -> Result<RewardPlugin, RewardError> {
        let key = crate::hash::sha256_hex(&[bytes, self.fingerprint().as_bytes()]);
        let path = cache_dir.join(format!("{key}.cwasm"));
        if path.is_file() {
            // SAFETY: the artefact was written by `Component::serialize` of an engine with the same
            // fingerprint (the cache key covers the component bytes and the engine configuration),
            // into sdkre's own cache directory, by an atomic rename, and is never modified in place.
            // wasmtime additionally checks its version and configuration header.
            #[allow(unsafe_code)]
            let loaded = unsafe { Component::deserialize_file(&self.inner.engine, &path) };
            if let Ok(component) = loaded {
                return RewardPlugin::new(self.clone(), component, limits);
            }
        }
        let component = self.compile(bytes)?;
        if let Ok(serialized) = component.serialize() {
            let _ = crate::atomic::write(&path, &serialized);
        }
        RewardPlugin::new(self.clone(), component, limits)
    }
}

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
}

impl std::fmt::Debug for RewardPlugin {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RewardPlugin")
            .field("info", &self.info)
            .field("limits", &self.limits)
            .finish()
    }
}

impl RewardPlugin {
    fn new(
        sandbox: Sandbox,
        component: Component,
        limits: SandboxLimits,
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
            limits,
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

    /// A copy of this plugin with other limits.
    pub fn with_limits(&self, limits: SandboxLimits) -> RewardPlugin {
        RewardPlugin {
            limits,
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

fn instantiate<W: World>(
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
    let world = match W::instantiate(pre, &mut store) {
        Ok(w) => w,
        Err(e) => {
            if store.data().limits.hit {
                return Err(RewardError::Memory {
                    limit_bytes: limits_cfg.max_memory_bytes,
                    detail: "at instantiation".into(),
                });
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

/// Refuses a component (`what`) built for (task, layout hash, row width) `built` unless that is
/// the given task and layout.
fn check_built_for(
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
fn batch_envs(obs: &[f32], n_envs: usize, width: usize) -> Result<u32, RewardError> {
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
            "the component imports {} outside the allow-list (only wasi:io and wasi:cli, with nothing granted): {}",
            if refused.len() == 1 {
                "an interface"
            } else {
                "interfaces"
            },
            refused.join(", ")
        )))
    }
}

fn check_info(raw: RewardInfo) -> Result<PluginInfo, RewardError> {
    if raw.abi_version != ABI_VERSION {
        return Err(RewardError::load(format!(
            "the component speaks reward ABI version {}, this host speaks {ABI_VERSION}",
            raw.abi_version
        )));
    }
    if raw.row_width == 0 {
        return Err(RewardError::load("the component reports a row width of 0"));
    }
    for (i, u) in raw.units.iter().enumerate() {
        let ok = !u.is_empty()
            && u.len() <= 64
            && u.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
        if !ok {
            return Err(RewardError::load(format!(
                "unit name {u:?} is not 1-64 characters of [A-Za-z0-9_]"
            )));
        }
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

struct HostState {
    wasi: WasiCtx,
    table: ResourceTable,
    limits: Limits,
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
struct Limits {
    inner: StoreLimits,
    hit: bool,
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

struct Live<W = bindings::Reward> {
    store: Store<HostState>,
    world: W,
    stderr: MemoryOutputPipe,
}

fn prepare_call(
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

/// Turns a failed call into its category.
fn classify<W>(
    e: wasmtime::Error,
    live: &Live<W>,
    limits: &SandboxLimits,
    n_envs: usize,
    budget: u64,
) -> RewardError {
    let stderr = String::from_utf8_lossy(&live.stderr.contents())
        .trim()
        .to_string();
    if live.store.data().limits.hit {
        return RewardError::Memory {
            limit_bytes: limits.max_memory_bytes,
            detail: first_lines(&stderr, 3),
        };
    }
    if let Some(exit) = e.downcast_ref::<wasmtime_wasi::I32Exit>() {
        return RewardError::Panic {
            message: format!("the component called exit({})", exit.0),
        };
    }
    match e.downcast_ref::<Trap>() {
        Some(Trap::OutOfFuel) => RewardError::Fuel { budget, n_envs },
        Some(Trap::Interrupt) => RewardError::Timeout {
            limit_ms: limits.wall_clock_ms,
        },
        Some(Trap::StackOverflow) => RewardError::Stack,
        Some(trap) => {
            let message = panic_message(&stderr).unwrap_or_else(|| format!("wasm trap: {trap}"));
            RewardError::Panic { message }
        }
        None => RewardError::Panic {
            message: panic_message(&stderr).unwrap_or_else(|| format!("{e:#}")),
        },
    }
}

/// The panic message out of a Rust guest's stderr: the lines after `panicked at LOCATION:`.
fn panic_message(stderr: &str) -> Option<String> {
    if stderr.is_empty() {
        return None;
    }
    let msg = match stderr.find("panicked at ") {
        Some(p) => {
            let rest = &stderr[p + "panicked at ".len()..];
            let (location, message) = rest.split_once('\n').unwrap_or((rest, ""));
            let message: Vec<&str> = message
                .lines()
                .take_while(|l| !l.starts_with("note:"))
                .collect();
            format!(
                "{} (at {})",
                message.join(" ").trim(),
                location.trim_end_matches(':')
            )
        }
        None => first_lines(stderr, 3),
    };
    Some(msg)
}

fn first_lines(s: &str, n: usize) -> String {
    s.lines().take(n).collect::<Vec<_>>().join(" / ")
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
        if raw.abi_version != ABI_VERSION {
            return Err(RewardError::load(format!(
                "the component speaks reward ABI version {}, this host speaks {ABI_VERSION}",
                raw.abi_version
            )));
        }
        let ok = !raw.name.is_empty()
            && raw.name.len() <= 64
            && raw
                .name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_');
        if !ok || raw.row_width == 0 {
            return Err(RewardError::load(format!(
                "the unit reports an invalid name {:?} or row width {}",
                raw.name, raw.row_width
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn panic_messages_are_extracted() {
        let s = "thread '<unnamed>' panicked at candidate.rs:3:5:\nboom 42\nnote: run with `RUST_BACKTRACE=1`";
        assert_eq!(panic_message(s).unwrap(), "boom 42 (at candidate.rs:3:5)");
        assert_eq!(panic_message(""), None);
        assert_eq!(
            panic_message("memory allocation of 5 bytes failed").unwrap(),
            "memory allocation of 5 bytes failed"
        );
    }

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
