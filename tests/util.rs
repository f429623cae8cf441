//! Shared fixtures: one cache directory (so the SDK is built once per test run), one compiler,
//! one sandbox, and rollouts of the real tasks.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use sdkre::compiler::{CompileOptions, Compiler, Target};
use sdkre::sandbox::{RewardPlugin, Sandbox, SandboxLimits};

/// The workspace root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The cache directory shared by every test (and the binary under test).
pub fn cache() -> PathBuf {
    Path::new(env!("CARGO_TARGET_TMPDIR")).join("sdkre-cache")
}

/// The shared compiler (builds the SDK on first use).
pub fn compiler() -> &'static Compiler {
    static C: OnceLock<Compiler> = OnceLock::new();
    C.get_or_init(|| Compiler::with_cache(&cache(), CompileOptions::default()).expect("compiler"))
}

/// The shared sandbox.
pub fn sandbox() -> &'static Sandbox {
    static S: OnceLock<Sandbox> = OnceLock::new();
    S.get_or_init(|| Sandbox::new().expect("sandbox"))
}

/// The compile target of a task.
pub fn target(task: &str) -> Target {
    Target::of(&sdkre_tasks::resolve(task).unwrap().spec)
}

/// A fixture file's text.
pub fn fixture(rel: &str) -> String {
    std::fs::read_to_string(root().join(rel)).unwrap_or_else(|e| panic!("{rel}: {e}"))
}

/// Compiles a candidate source for a task and loads it.
pub fn plugin(source: &str, task: &str) -> RewardPlugin {
    plugin_with(source, task, SandboxLimits::default())
}

/// Compiles and loads with limits.
pub fn plugin_with(source: &str, task: &str, limits: SandboxLimits) -> RewardPlugin {
    let c = compiler()
        .compile(source, &target(task))
        .unwrap_or_else(|e| panic!("compile: {e}"));
    sandbox()
        .load_as(&c.wasm, limits, sdkre::sandbox::Provenance::Sdkre)
        .unwrap_or_else(|e| panic!("load: {e}"))
}

/// Reward rows of `steps` steps of a task with uniformly random actions: `steps` batches of
/// `n_envs` rows.
pub fn rollout_rows(task: &str, n_envs: usize, steps: usize, seed: u64) -> Vec<Vec<f32>> {
    let mut roll = sdkre_tasks::RandomRollout::new(task, n_envs, seed).unwrap();
    (0..steps)
        .map(|_| roll.step().unwrap().rows.clone())
        .collect()
}

/// The `sdkre` binary with the shared cache.
pub fn sdkre() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_sdkre"));
    c.env("SDKRE_CACHE", cache()).env("NO_COLOR", "1");
    c
}

/// The output of a finished command.
pub struct Out {
    /// Exit status code.
    pub code: i32,
    /// Standard output.
    pub stdout: String,
    /// Standard error.
    pub stderr: String,
}

impl From<std::process::Output> for Out {
    fn from(o: std::process::Output) -> Out {
        Out {
            code: o.status.code().unwrap_or(-1),
            stdout: String::from_utf8_lossy(&o.stdout).into(),
            stderr: String::from_utf8_lossy(&o.stderr).into(),
        }
    }
}

/// Runs `sdkre` with arguments.
pub fn run(args: &[&str]) -> Out {
    sdkre().args(args).output().expect("run sdkre").into()
}

/// Runs `sdkre` and insists it succeeds.
pub fn ok(args: &[&str]) -> Out {
    let o = run(args);
    assert_eq!(
        o.code, 0,
        "sdkre {args:?} failed\nstdout:\n{}\nstderr:\n{}",
        o.stdout, o.stderr
    );
    o
}

/// A fresh temporary directory.
pub fn tmp() -> tempfile::TempDir {
    tempfile::tempdir().expect("tempdir")
}

/// The expectation on a fixture's first line: `// expect: WHAT`.
pub fn expectation(text: &str) -> String {
    text.lines()
        .next()
        .unwrap_or_default()
        .trim_start_matches("// expect:")
        .trim()
        .to_string()
}
