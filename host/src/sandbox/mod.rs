//! The WebAssembly sandbox: the only part of sdkre that touches wasmtime.
//!
//! - [`Sandbox`] owns the engines (fuel metering, epoch interruption, no relaxed SIMD; NaN
//!   canonicalisation for foreign components only, see [`Provenance`]), their linkers, and
//!   epoch ticker threads that are the wall-clock backstop.
//! - [`RewardPlugin`] is a compiled, checked reward component: cheap to clone and to share between
//!   threads. Loading checks the component's imports against an allow-list (only `wasi:io` and
//!   `wasi:cli`, linked with nothing granted; `link.rs`), its exports against the `reward` world,
//!   and the `info` it reports.
//! - [`RewardInstance`] owns one `Store` (`store.rs`) and is what a worker calls once per step.
//!   Every call gets a fuel budget scaled by the batch size ([`SandboxLimits`]) and an epoch
//!   deadline; every result is checked for length and finiteness; a failed call becomes its
//!   category (`traps.rs`). After a trap the store is dropped and the next call instantiates a
//!   fresh one, so a trapped instance is never reused.
//! - [`UnitPlugin`] and [`UnitInstance`] do the same for components of the `unit` world.

mod limits;
mod link;
mod reward_plugin;
mod store;
mod traps;
mod unit_plugin;

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;

use serde::{Deserialize, Serialize};
use wasmtime::component::{Component, Linker};
use wasmtime::{Config, Engine};

use crate::reward::RewardError;
use store::{HostState, TICK};

pub use limits::SandboxLimits;
pub use link::ALLOWED_IMPORTS;
pub use reward_plugin::{PluginInfo, RewardInstance, RewardPlugin};
pub use unit_plugin::{UnitInstance, UnitPlugin, UnitPluginInfo};

/// Where a component came from. Its default fuel follows it ([`SandboxLimits::for_provenance`])
/// and every plugin records it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Provenance {
    /// Compiled by sdkre's compiler from validated Rust source (in this process, or recorded in
    /// the compiler cache as made there).
    Sdkre,
    /// Anything else: another toolchain's component, or bytes of unknown origin.
    Foreign,
}

impl std::fmt::Display for Provenance {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Provenance::Sdkre => "compiled by sdkre from validated Rust source",
            Provenance::Foreign => "foreign (not compiled by sdkre)",
        })
    }
}

/// How the engine is configured; part of every precompiled artefact's cache key.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct SandboxOptions {
    /// Meter fuel (deterministic CPU budget). Off only for benchmarks.
    pub fuel: bool,
    /// Interrupt calls at the wall-clock deadline.
    pub epoch: bool,
    /// Canonicalise NaNs produced by float operations in foreign components, so no computation
    /// can observe platform-dependent NaN bits. Components sdkre compiled run without it: the
    /// validator refuses every way to observe those bits (`nan-bits`). Off only for benchmarks.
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

/// The process's reward sandbox: an engine, a linker and an epoch ticker for foreign components,
/// and a second set without NaN canonicalisation for the components sdkre compiled
/// ([`Provenance`]). Cheap to clone.
#[derive(Clone)]
pub struct Sandbox {
    inner: Arc<Inner>,
    /// The engine of [`Provenance::Sdkre`] components, when it differs from `inner`'s.
    exact: Option<Arc<Inner>>,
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
        let exact = options
            .nan_canonicalization
            .then(|| {
                Self::engine(SandboxOptions {
                    nan_canonicalization: false,
                    ..options
                })
            })
            .transpose()?;
        Ok(Sandbox {
            inner: Self::engine(options)?,
            exact,
        })
    }

    /// The sandbox a component of this provenance is compiled and run in.
    fn for_provenance(&self, p: Provenance) -> Sandbox {
        let inner = match (p, &self.exact) {
            (Provenance::Sdkre, Some(exact)) => exact.clone(),
            _ => self.inner.clone(),
        };
        Sandbox { inner, exact: None }
    }

    /// Whether components of this sandbox's engine run with NaN canonicalisation.
    pub(crate) fn canonicalises_nans(&self) -> bool {
        self.inner.options.nan_canonicalization
    }

    fn engine(options: SandboxOptions) -> Result<Arc<Inner>, RewardError> {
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
        Ok(Arc::new(Inner {
            engine,
            linker,
            options,
            _ticker: ticker,
        }))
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

    /// Loads a reward component from its bytes, as a foreign one (see [`Sandbox::load_as`]).
    pub fn load(&self, bytes: &[u8], limits: SandboxLimits) -> Result<RewardPlugin, RewardError> {
        self.load_as(bytes, limits, Provenance::Foreign)
    }

    /// Loads a reward component from its bytes, of a known provenance: [`Provenance::Sdkre`]
    /// only for what sdkre's compiler produced.
    pub fn load_as(
        &self,
        bytes: &[u8],
        limits: SandboxLimits,
        provenance: Provenance,
    ) -> Result<RewardPlugin, RewardError> {
        let s = self.for_provenance(provenance);
        let component = s.compile(bytes)?;
        RewardPlugin::new(s, component, limits, provenance)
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
        provenance: Provenance,
        cache_dir: &Path,
    ) -> Result<RewardPlugin, RewardError> {
        let s = self.for_provenance(provenance);
        let key = crate::util::hash::sha256_hex(&[bytes, s.fingerprint().as_bytes()]);
        let path = cache_dir.join(format!("{key}.cwasm"));
        if path.is_file() {
            // SAFETY: the artefact was written by `Component::serialize` of an engine with the same
            // fingerprint (the cache key covers the component bytes and the engine configuration),
            // into sdkre's own cache directory, by an atomic rename, and is never modified in place.
            // wasmtime additionally checks its version and configuration header.
            #[allow(unsafe_code)]
            let loaded = unsafe { Component::deserialize_file(&s.inner.engine, &path) };
            if let Ok(component) = loaded {
                return RewardPlugin::new(s, component, limits, provenance);
            }
        }
        let component = s.compile(bytes)?;
        if let Ok(serialized) = component.serialize() {
            let _ = crate::util::atomic::write(&path, &serialized);
        }
        RewardPlugin::new(s, component, limits, provenance)
    }
}
