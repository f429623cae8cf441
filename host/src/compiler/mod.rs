//! The reward compiler: untrusted reward source → validated → wasm component, cached, with
//! diagnostics a language model can act on.
//!
//! 1. The code is taken from a file or a reply's fenced block ([`crate::compiler::unwrap`]).
//! 2. It is validated against the allow-list ([`crate::compiler::validate`]), which also yields the unit
//!    names of its `rew_dict!`s.
//! 3. A glue crate is generated around it in a private temporary directory: the task's `Obs` view,
//!    the candidate as module `candidate` (its own file, so rustc's line numbers are the
//!    candidate's), and `export_reward!` with the task, layout hash and unit names.
//! 4. rustc (the real binary, not cargo) compiles it for `wasm32-wasip2` against the prebuilt SDK,
//!    in a clean environment, with a timeout and memory, CPU and file-size caps (`jail.rs`,
//!    `rustc.rs`).
//! 5. rustc's errors are condensed to the first few, located in the candidate's own lines.
//! 6. The component is cached by a hash of (source, task layout, SDK, rustc version, flags).

//!
//! Files: `unwrap.rs` (reply → code), `validate/` (the allow-list), `glue.rs` (the generated crate
//! root), `rustc.rs` and `jail.rs` (the compiler run), `diagnostics.rs` (rustc's errors for a
//! model), `toolchain.rs` and `sdk.rs` (finding rustc, prebuilding the SDK), `native.rs` (the
//! human rewards built into this binary).

pub mod diagnostics;
mod glue;
pub(crate) mod jail;
pub mod native;
pub mod normalize;
mod rustc;
pub mod sdk;
pub mod toolchain;
pub mod unwrap;
pub mod validate;

use std::fmt;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use crate::util::hash::sha256_hex;
use sdk::{Sdk, default_cache_dir, ensure_sdk};
use toolchain::{SetupError, Toolchain};
use unwrap::{ExtractError, extract_code};
use validate::{Rejection, validate};

pub use rustc::RUSTC_FLAGS;

/// Why a reward source did not become a component. [`CompileError::category`] gives the
/// `error[CATEGORY]` name.
#[derive(Debug, thiserror::Error)]
pub enum CompileError {
    /// No code in the input.
    #[error("{0}")]
    Extract(ExtractError),
    /// The source broke the allow-list.
    #[error("the reward source was refused:\n{0}")]
    Rejected(Rejection),
    /// rustc reported errors (condensed, with candidate line numbers).
    #[error("rustc could not compile the reward:\n{diagnostics}")]
    Rustc {
        /// The condensed diagnostics.
        diagnostics: String,
        /// The errors' fixes that have one clear meaning ([`diagnostics::fixes`]).
        fixes: Vec<diagnostics::Fix>,
    },
    /// rustc ran past its time limit and was killed.
    #[error(
        "compiling the reward took longer than {secs} s and was stopped (a const-evaluation or macro bomb?)"
    )]
    Timeout {
        /// The limit.
        secs: u64,
    },
    /// rustc hit a resource cap or was killed by a signal.
    #[error("compiling the reward exceeded a resource limit: {message}")]
    Resource {
        /// What happened.
        message: String,
    },
    /// The toolchain or SDK is not usable.
    #[error("{message}")]
    Setup {
        /// What is wrong and how to fix it.
        message: String,
    },
    /// A file could not be read or written.
    #[error("{0}")]
    Io(String),
    /// A unit's name or snippet cannot make a unit component.
    #[error("{0}")]
    Unit(String),
}

impl CompileError {
    /// `validate`, `compile`, `setup` or `io`.
    pub fn category(&self) -> &'static str {
        match self {
            CompileError::Extract(_) | CompileError::Rejected(_) | CompileError::Unit(_) => {
                "validate"
            }
            CompileError::Rustc { .. }
            | CompileError::Timeout { .. }
            | CompileError::Resource { .. } => "compile",
            CompileError::Setup { .. } => "setup",
            CompileError::Io(_) => "io",
        }
    }
}

/// What a component is compiled for: a task's layout and its `Obs` view.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Target {
    /// Task identifier.
    pub task: String,
    /// Layout hash the component will report.
    pub layout_hash: String,
    /// Rust source of the `Obs` view (from the task spec).
    pub obs_view: String,
}

impl Target {
    /// The target of a task spec.
    pub fn of(spec: &sdkre_tasks::TaskSpec) -> Target {
        Target {
            task: spec.name.to_string(),
            layout_hash: spec.layout().hash,
            obs_view: spec.obs_view(),
        }
    }
}

/// Limits and flags of the compiler.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CompileOptions {
    /// Wall-clock limit of one rustc run, seconds.
    pub timeout_secs: u64,
    /// Address-space cap of rustc, bytes.
    pub memory_bytes: u64,
    /// Largest file rustc may write, bytes (caps the component size).
    pub max_output_bytes: u64,
    /// Where each compile's private build directory is made (default: `CACHE/tmp`).
    pub build_dir: Option<PathBuf>,
}

impl Default for CompileOptions {
    fn default() -> CompileOptions {
        CompileOptions {
            timeout_secs: 60,
            memory_bytes: 3 << 30,
            max_output_bytes: 32 << 20,
            build_dir: None,
        }
    }
}

/// A compiled reward component.
#[derive(Clone, Debug)]
pub struct Compiled {
    /// The component binary.
    pub wasm: Vec<u8>,
    /// Where it is cached.
    pub path: PathBuf,
    /// Its cache key.
    pub key: String,
    /// The unit names it reports.
    pub units: Vec<String>,
    /// Whether it came from the cache.
    pub cached: bool,
    /// Time spent in rustc (zero when cached).
    pub rustc_time: Duration,
}

#[derive(Serialize, Deserialize)]
struct CacheMeta {
    units: Vec<String>,
}

impl From<SetupError> for CompileError {
    fn from(e: SetupError) -> CompileError {
        CompileError::Setup { message: e.0 }
    }
}

/// Compiles reward sources to components.
#[derive(Clone, Debug)]
pub struct Compiler {
    toolchain: Toolchain,
    sdk: Sdk,
    cache: PathBuf,
    options: CompileOptions,
}

impl Compiler {
    /// A compiler with the default cache directory (building the SDK there on first use).
    pub fn new() -> Result<Compiler, CompileError> {
        Compiler::with_cache(&default_cache_dir(), CompileOptions::default())
    }

    /// A compiler caching under `cache`.
    pub fn with_cache(cache: &Path, options: CompileOptions) -> Result<Compiler, CompileError> {
        let toolchain = Toolchain::discover()?;
        let sdk = ensure_sdk(&toolchain, cache)?;
        Ok(Compiler {
            toolchain,
            sdk,
            cache: cache.to_path_buf(),
            options,
        })
    }

    /// The cache directory.
    pub fn cache_dir(&self) -> &Path {
        &self.cache
    }

    /// Records in the cache (`own/SHA256`) that this compiler made `wasm` from validated source,
    /// so a later load of the file knows its provenance ([`made_here`]).
    fn mark_own(&self, wasm: &[u8]) {
        let p = own_marker(&self.cache, wasm);
        if !p.is_file() {
            let _ = std::fs::create_dir_all(self.cache.join("own"));
            let _ = crate::util::atomic::write(&p, b"");
        }
    }

    /// The key of a source compiled for a target.
    fn key(&self, source: &str, target: &Target) -> String {
        let flags = RUSTC_FLAGS.join(" ");
        sha256_hex(&[
            b"sdkre-component-v1",
            source.as_bytes(),
            target.task.as_bytes(),
            target.layout_hash.as_bytes(),
            target.obs_view.as_bytes(),
            self.sdk.key.as_bytes(),
            self.toolchain.version.as_bytes(),
            flags.as_bytes(),
        ])
    }

    /// Compiles a reward given as a file's text or a reply (its fenced block is taken).
    pub fn compile_text(&self, text: &str, target: &Target) -> Result<Compiled, CompileError> {
        let code = extract_code(text).map_err(CompileError::Extract)?;
        self.compile(&code, target)
    }

    /// Validates and compiles reward source code.
    pub fn compile(&self, source: &str, target: &Target) -> Result<Compiled, CompileError> {
        self.compile_world(source, target, None)
    }

    /// Compiles a unit named `name` into a component of the `unit` world, through the same
    /// validator: `source` is a reward source whose total is the unit's value
    /// ([`crate::core::snippet::unit_source`] makes one from a knowledge-base snippet).
    pub fn compile_unit(
        &self,
        name: &str,
        source: &str,
        target: &Target,
    ) -> Result<Compiled, CompileError> {
        crate::reward::check_unit_name(name).map_err(CompileError::Unit)?;
        self.compile_world(source, target, Some(name))
    }

    fn compile_world(
        &self,
        source: &str,
        target: &Target,
        unit: Option<&str>,
    ) -> Result<Compiled, CompileError> {
        let validated = validate(source).map_err(CompileError::Rejected)?;
        let key = match unit {
            None => self.key(source, target),
            Some(name) => sha256_hex(&[
                b"sdkre-unit-v1",
                name.as_bytes(),
                self.key(source, target).as_bytes(),
            ]),
        };
        let dir = self.cache.join("components");
        let path = dir.join(format!("{key}.wasm"));
        let meta_path = dir.join(format!("{key}.json"));
        if let (Ok(wasm), Ok(meta)) = (std::fs::read(&path), std::fs::read(&meta_path))
            && let Ok(meta) = serde_json::from_slice::<CacheMeta>(&meta)
        {
            self.mark_own(&wasm);
            return Ok(Compiled {
                wasm,
                path,
                key,
                units: meta.units,
                cached: true,
                rustc_time: Duration::ZERO,
            });
        }
        let started = Instant::now();
        let glue = match unit {
            None => glue::glue(&validated.units, target),
            Some(name) => glue::unit_glue(name, target),
        };
        let wasm = self.run_rustc(source, &glue)?;
        let rustc_time = started.elapsed();
        let io = |e: std::io::Error| CompileError::Io(format!("writing the component cache: {e}"));
        crate::util::atomic::write(&path, &wasm).map_err(io)?;
        let meta = serde_json::to_vec(&CacheMeta {
            units: validated.units.clone(),
        })
        .expect("meta serialises");
        crate::util::atomic::write(&meta_path, &meta).map_err(io)?;
        self.mark_own(&wasm);
        Ok(Compiled {
            wasm,
            path,
            key,
            units: validated.units,
            cached: false,
            rustc_time,
        })
    }

    /// Compiles a complete crate root against the SDK, with no validation and no glue: for
    /// trusted code only (the hand-written fixtures of `guests/examples/`).
    pub fn compile_trusted_crate(&self, root_source: &str) -> Result<Vec<u8>, CompileError> {
        self.rustc_in_tmp(&[("glue.rs", root_source)], "")
    }
}

impl fmt::Display for Target {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} (layout {})",
            self.task,
            &self.layout_hash[..12.min(self.layout_hash.len())]
        )
    }
}

fn own_marker(cache: &Path, wasm: &[u8]) -> PathBuf {
    cache.join("own").join(sha256_hex(&[wasm]))
}

/// Whether the compiler with cache directory `cache` made these component bytes from validated
/// Rust source: their provenance ([`crate::sandbox::Provenance`]) when loaded from a file.
pub fn made_here(cache: &Path, wasm: &[u8]) -> bool {
    own_marker(cache, wasm).is_file()
}

/// The provenance of component bytes read from a file, by the default cache's record.
pub fn provenance_of(wasm: &[u8]) -> crate::sandbox::Provenance {
    if made_here(&default_cache_dir(), wasm) {
        crate::sandbox::Provenance::Sdkre
    } else {
        crate::sandbox::Provenance::Foreign
    }
}
