//! The reward compiler: untrusted reward source → validated → wasm component, cached, with
//! diagnostics a language model can act on.
//!
//! 1. The code is taken from a file or a reply's fenced block ([`crate::source`]).
//! 2. It is validated against the allow-list ([`crate::validate`]), which also yields the unit
//!    names of its `rew_dict!`s.
//! 3. A glue crate is generated around it in a private temporary directory: the task's `Obs` view,
//!    the candidate as module `candidate` (its own file, so rustc's line numbers are the
//!    candidate's), and `export_reward!` with the task, layout hash and unit names.
//! 4. rustc (the real binary, not cargo) compiles it for `wasm32-wasip2` against the prebuilt SDK,
//!    in a clean environment, with a timeout and memory, CPU and file-size caps (`host/src/jail.rs`).
//! 5. rustc's errors are condensed to the first few, located in the candidate's own lines.
//! 6. The component is cached by a hash of (source, task layout, SDK, rustc version, flags).

use std::fmt;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use crate::hash::sha256_hex;
use crate::jail::{JailLimits, JailOutcome};
use crate::source::{ExtractError, extract_code};
use crate::toolchain::{Sdk, Toolchain, default_cache_dir, ensure_sdk};
use crate::validate::{Rejection, validate};

/// Flags every candidate is compiled with (part of the cache key).
const RUSTC_FLAGS: &[&str] = &[
    "--edition=2024",
    "--crate-type=cdylib",
    "--crate-name=reward",
    "--target=wasm32-wasip2",
    "-Copt-level=2",
    "-Ccodegen-units=1",
    "-Cdebuginfo=0",
    "-Cstrip=debuginfo",
    "-Ctarget-feature=+simd128",
    "-Awarnings",
    "--error-format=json",
];

/// The most rustc errors reported.
const MAX_ERRORS: usize = 5;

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

    /// Compiles a knowledge-base unit's standalone snippet (helpers, constants and the unit's
    /// own `fn NAME(o: &Obs) -> f32`, written last) into a component of the `unit` world, through
    /// the same validator: the snippet is wrapped in a `compute_reward` whose total is the unit.
    pub fn compile_unit(
        &self,
        name: &str,
        snippet: &str,
        target: &Target,
    ) -> Result<Compiled, CompileError> {
        self.compile_world(&unit_source(name, snippet)?, target, Some(name))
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
            None => glue(&validated.units, target),
            Some(name) => unit_glue(name, target),
        };
        let wasm = self.run_rustc(source, &glue)?;
        let rustc_time = started.elapsed();
        let io = |e: std::io::Error| CompileError::Io(format!("writing the component cache: {e}"));
        crate::atomic::write(&path, &wasm).map_err(io)?;
        let meta = serde_json::to_vec(&CacheMeta {
            units: validated.units.clone(),
        })
        .expect("meta serialises");
        crate::atomic::write(&meta_path, &meta).map_err(io)?;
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

    fn run_rustc(&self, source: &str, glue: &str) -> Result<Vec<u8>, CompileError> {
        // The candidate keeps its own line numbers: the imports it sees are appended, not prepended.
        let candidate = format!(
            "{source}\n#[allow(unused_imports)]\nuse super::Obs;\n#[allow(unused_imports)]\nuse sdkre_sdk::prelude::*;\n"
        );
        self.rustc_in_tmp(&[("candidate.rs", &candidate), ("glue.rs", glue)], source)
    }

    /// Writes `files` into a fresh private directory and runs rustc on its `glue.rs`; `source` is
    /// what diagnostics quote lines from.
    fn rustc_in_tmp(&self, files: &[(&str, &str)], source: &str) -> Result<Vec<u8>, CompileError> {
        let tmp_root = self
            .options
            .build_dir
            .clone()
            .unwrap_or_else(|| self.cache.join("tmp"));
        std::fs::create_dir_all(&tmp_root)
            .map_err(|e| CompileError::Io(format!("creating {}: {e}", tmp_root.display())))?;
        let tmp = tempfile::Builder::new()
            .prefix("build-")
            .tempdir_in(&tmp_root)
            .map_err(|e| CompileError::Io(format!("creating a build directory: {e}")))?;
        let write = |name: &str, text: &str| {
            std::fs::write(tmp.path().join(name), text)
                .map_err(|e| CompileError::Io(format!("writing {name}: {e}")))
        };
        for (name, text) in files {
            write(name, text)?;
        }
        let out = tmp.path().join("reward.wasm");
        let mut cmd = Command::new(&self.toolchain.rustc);
        cmd.env_clear()
            .env("TMPDIR", tmp.path())
            .current_dir(tmp.path())
            .args(RUSTC_FLAGS)
            .arg(format!(
                "--remap-path-prefix={}=/candidate",
                tmp.path().display()
            ))
            .arg(format!(
                "--remap-path-prefix={}=/sdkre-sdk",
                self.sdk.root.display()
            ))
            .arg("--extern")
            .arg(format!("sdkre_sdk={}", self.sdk.rlib.display()));
        for d in &self.sdk.dep_dirs {
            cmd.arg("-L").arg(format!("dependency={}", d.display()));
        }
        cmd.arg("glue.rs").arg("-o").arg(&out);
        let limits = JailLimits {
            timeout: Duration::from_secs(self.options.timeout_secs),
            memory_bytes: self.options.memory_bytes,
            file_bytes: self.options.max_output_bytes,
            output_bytes: 1 << 20,
        };
        let outcome = crate::jail::run(cmd, limits).map_err(|e| CompileError::Setup {
            message: format!(
                "cannot run rustc at {}: {e}",
                self.toolchain.rustc.display()
            ),
        })?;
        match outcome {
            JailOutcome::TimedOut => Err(CompileError::Timeout {
                secs: self.options.timeout_secs,
            }),
            JailOutcome::Exited { code: Some(0), .. } => std::fs::read(&out)
                .map_err(|e| CompileError::Io(format!("reading the compiled component: {e}"))),
            JailOutcome::Exited {
                code,
                signal,
                stderr,
                ..
            } => {
                let text = String::from_utf8_lossy(&stderr);
                let diagnostics = condense(&text, source);
                if let Some(sig) = signal {
                    return Err(CompileError::Resource {
                        message: format!("rustc was killed by signal {sig} ({})", signal_name(sig)),
                    });
                }
                if diagnostics.is_empty() {
                    let oom =
                        text.contains("memory allocation of") || text.contains("out of memory");
                    let message = if oom {
                        "rustc ran out of memory".to_string()
                    } else {
                        format!(
                            "rustc exited with status {} and no error message",
                            code.unwrap_or(-1)
                        )
                    };
                    return Err(CompileError::Resource { message });
                }
                Err(CompileError::Rustc { diagnostics })
            }
        }
    }
}

fn signal_name(sig: i32) -> &'static str {
    match sig {
        libc::SIGKILL => "killed, probably the memory or time cap",
        libc::SIGXCPU => "CPU time limit",
        libc::SIGXFSZ => "output file size limit",
        libc::SIGSEGV => "segmentation fault, probably the memory cap",
        libc::SIGABRT => "aborted, probably out of memory",
        _ => "signal",
    }
}

/// The generated crate root around a candidate.
fn glue(units: &[String], target: &Target) -> String {
    let units: Vec<String> = units.iter().map(|u| format!("{u:?}")).collect();
    format!(
        "//! Generated by sdkre around one candidate reward.\n\
         #[allow(unused_imports)]\n\
         use sdkre_sdk::prelude::*;\n\n\
         {obs}\n\
         #[path = \"candidate.rs\"]\n\
         mod candidate;\n\n\
         sdkre_sdk::export_reward! {{\n    obs: Obs,\n    reward: candidate::compute_reward,\n    task: {task:?},\n    layout_hash: {hash:?},\n    units: [{units}],\n}}\n",
        obs = target.obs_view,
        task = target.task,
        hash = target.layout_hash,
        units = units.join(", "),
    )
}

fn unit_glue(name: &str, target: &Target) -> String {
    format!(
        "//! Generated by sdkre around one reward unit.\n\
         #[allow(unused_imports)]\n\
         use sdkre_sdk::prelude::*;\n\n\
         {obs}\n\
         #[path = \"candidate.rs\"]\n\
         mod candidate;\n\n\
         sdkre_sdk::export_unit! {{\n    obs: Obs,\n    reward: candidate::compute_reward,\n    name: {name:?},\n    task: {task:?},\n    layout_hash: {hash:?},\n}}\n",
        obs = target.obs_view,
        task = target.task,
        hash = target.layout_hash,
    )
}

/// The reward source a unit's snippet is compiled as: the snippet, and a `compute_reward`
/// returning its last function's value as both the total and the one unit.
pub fn unit_source(name: &str, snippet: &str) -> Result<String, CompileError> {
    static RE_FN: std::sync::LazyLock<regex::Regex> = std::sync::LazyLock::new(|| {
        regex::Regex::new(r"(?m)^\s*fn\s+([A-Za-z_][A-Za-z0-9_]*)\s*\(").expect("re")
    });
    let valid = !name.is_empty()
        && name.len() <= 64
        && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
    if !valid {
        return Err(CompileError::Unit(format!(
            "unit name {name:?} is not 1-64 characters of [A-Za-z0-9_]"
        )));
    }
    let masked = crate::scan::mask(snippet);
    let f = RE_FN
        .captures_iter(&masked)
        .last()
        .map(|c| c[1].to_string())
        .ok_or_else(|| {
            CompileError::Unit(format!(
                "the snippet of unit `{name}` has no `fn {name}(o: &Obs) -> f32`"
            ))
        })?;
    Ok(format!(
        "{}\n\npub fn compute_reward(o: &Obs) -> (f32, RewDict) {{\n    let v = {f}(o);\n    (v, rew_dict! {{ {name:?} => v }})\n}}\n",
        snippet.trim_end()
    ))
}

/// rustc's JSON diagnostics condensed to the first few errors, located in the candidate's lines.
pub fn condense(stderr: &str, source: &str) -> String {
    let lines: Vec<&str> = source.lines().collect();
    let mut out = Vec::new();
    for line in stderr.lines() {
        let Ok(d) = serde_json::from_str::<serde_json::Value>(line) else {
            continue;
        };
        if d["level"] != "error" {
            continue;
        }
        let message = d["message"].as_str().unwrap_or("").to_string();
        if message.starts_with("aborting due to") {
            continue;
        }
        let code = d["code"]["code"]
            .as_str()
            .map(|c| format!("[{c}]"))
            .unwrap_or_default();
        let span = candidate_span(&d);
        let mut entry = match &span {
            Some((l, c, label)) => {
                let label = if label.is_empty() {
                    String::new()
                } else {
                    format!(" ({label})")
                };
                let text = lines
                    .get(l.saturating_sub(1))
                    .map(|t| t.trim())
                    .unwrap_or("");
                format!("error{code} at line {l}:{c}: {message}{label}\n    {l} | {text}")
            }
            None => format!(
                "error{code} in the generated glue: {message} (check the `compute_reward` signature and that every rew_dict! value is an f32)"
            ),
        };
        for child in d["children"].as_array().into_iter().flatten() {
            let (level, msg) = (
                child["level"].as_str().unwrap_or(""),
                child["message"].as_str().unwrap_or(""),
            );
            if (level == "help" || level == "note")
                && !msg.is_empty()
                && msg.len() < 200
                && !msg.contains('/')
            {
                entry.push_str(&format!("\n    {level}: {msg}"));
                break;
            }
        }
        out.push(entry);
        if out.len() == MAX_ERRORS {
            break;
        }
    }
    out.join("\n")
}

/// The primary span of a diagnostic in `candidate.rs` (following macro expansions back to the
/// call site): (line, column, label).
fn candidate_span(d: &serde_json::Value) -> Option<(usize, usize, String)> {
    let spans = d["spans"].as_array()?;
    let in_candidate = |s: &serde_json::Value| {
        s["file_name"]
            .as_str()
            .is_some_and(|f| f.ends_with("candidate.rs"))
    };
    let mut ordered: Vec<&serde_json::Value> =
        spans.iter().filter(|s| s["is_primary"] == true).collect();
    ordered.extend(spans.iter().filter(|s| s["is_primary"] != true));
    for s in ordered {
        let mut cur = s;
        for _ in 0..16 {
            if in_candidate(cur) {
                let label = cur["label"].as_str().unwrap_or("").to_string();
                return Some((
                    cur["line_start"].as_u64()? as usize,
                    cur["column_start"].as_u64()? as usize,
                    label,
                ));
            }
            match cur.get("expansion").and_then(|e| e.get("span")) {
                Some(next) if !next.is_null() => cur = next,
                _ => break,
            }
        }
    }
    None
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn diagnostics_point_at_candidate_lines() {
        let stderr = r#"{"$message_type":"diagnostic","message":"mismatched types","code":{"code":"E0308","explanation":"x"},"level":"error","spans":[{"file_name":"candidate.rs","line_start":2,"column_start":18,"is_primary":true,"label":"expected `f32`, found `f64`","expansion":null}],"children":[{"level":"help","message":"change the type of the numeric literal from `f64` to `f32`","spans":[],"children":[]}],"rendered":""}
{"$message_type":"diagnostic","message":"cannot find value `y` in this scope","code":{"code":"E0425"},"level":"error","spans":[{"file_name":"glue.rs","line_start":40,"column_start":1,"is_primary":true,"label":"","expansion":{"span":{"file_name":"candidate.rs","line_start":3,"column_start":5,"is_primary":false,"label":"","expansion":null}}}],"children":[]}
{"$message_type":"diagnostic","message":"aborting due to 2 previous errors","code":null,"level":"error","spans":[],"children":[]}
{"$message_type":"diagnostic","message":"unused variable","code":null,"level":"warning","spans":[],"children":[]}"#;
        let src = "pub fn compute_reward(o: &Obs) -> (f32, RewDict) {\n    let x: f32 = 1.0f64;\n    y\n}";
        let c = condense(stderr, src);
        assert_eq!(
            c,
            "error[E0308] at line 2:18: mismatched types (expected `f32`, found `f64`)\n    2 | let x: f32 = 1.0f64;\n    help: change the type of the numeric literal from `f64` to `f32`\n\
             error[E0425] at line 3:5: cannot find value `y` in this scope\n    3 | y"
        );
    }

    #[test]
    fn glue_exports_the_declared_units() {
        let t = Target {
            task: "toy".into(),
            layout_hash: "ab".into(),
            obs_view: "pub struct Obs;".into(),
        };
        let g = glue(&["a_reward".into(), "b".into()], &t);
        assert!(g.contains("units: [\"a_reward\", \"b\"],"), "{g}");
        assert!(g.contains("task: \"toy\","), "{g}");
        assert!(
            g.contains("#[path = \"candidate.rs\"]\nmod candidate;"),
            "{g}"
        );
    }
}
