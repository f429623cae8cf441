//! What every command shares: the failure type and its exit codes, task lookup, reading input,
//! JSON output, opening a reward, the compiler, and the training progress bar.

use std::path::Path;

use indicatif::{ProgressBar, ProgressStyle};

use sdkre::compiler::Compiler;
use sdkre::sandbox::{Sandbox, SandboxLimits};
use sdkre::share::Opened;

/// A failure: its category, a one-line message, detail, and the exit status.
pub struct Failure {
    pub category: String,
    pub message: String,
    pub detail: String,
    pub code: u8,
}

impl Failure {
    pub fn work(category: &str, message: impl std::fmt::Display) -> Failure {
        let full = message.to_string();
        let (first, rest) = full.split_once('\n').unwrap_or((&full, ""));
        Failure {
            category: category.into(),
            message: first.to_string(),
            detail: rest.to_string(),
            code: 1,
        }
    }

    pub fn usage(message: impl std::fmt::Display) -> Failure {
        Failure {
            code: 2,
            ..Failure::work("usage", message)
        }
    }
}

pub type Outcome = Result<(), Failure>;

pub fn spec_of(task: &str) -> Result<sdkre_tasks::TaskSpec, Failure> {
    sdkre_tasks::entry(task)
        .map(|e| (e.spec)())
        .map_err(Failure::usage)
}

pub fn print_json(v: &serde_json::Value) {
    println!("{}", serde_json::to_string_pretty(v).expect("json"));
}

pub fn read_text(path: &Path) -> Result<String, Failure> {
    std::fs::read_to_string(path)
        .map_err(|e| Failure::work("input", format!("cannot read {}: {e}", path.display())))
}

pub fn compiler() -> Result<Compiler, sdkre::compiler::CompileError> {
    Compiler::new()
}

pub fn open_reward(
    what: &str,
    task: &str,
    native: bool,
    limits: SandboxLimits,
) -> Result<(Opened, Sandbox), Failure> {
    let sandbox = Sandbox::new().map_err(|e| Failure::work(e.category(), e))?;
    let opened = sdkre::share::open_reward(what, task, native, &sandbox, compiler, limits)
        .map_err(|e| Failure::work(e.category(), e))?;
    Ok((opened, sandbox))
}

/// A training progress bar over iterations.
pub fn train_bar(iterations: u64, prefix: &str) -> ProgressBar {
    let bar = ProgressBar::new(iterations);
    bar.set_style(
        ProgressStyle::with_template(
            "{prefix} [{bar:30}] {pos}/{len} it {msg} ({elapsed} < {eta})",
        )
        .expect("template")
        .progress_chars("=> "),
    );
    bar.set_prefix(prefix.to_string());
    bar
}
