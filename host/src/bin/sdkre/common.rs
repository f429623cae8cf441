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

/// The task named `task` (a built-in name or a task file): an unknown name is a usage error,
/// a task file that cannot be used is a `task` error.
pub fn task_def(task: &str) -> Result<sdkre_tasks::TaskDef, Failure> {
    sdkre_tasks::resolve(task).map_err(task_failure)
}

pub fn task_failure(e: sdkre_tasks::TaskError) -> Failure {
    match e {
        sdkre_tasks::TaskError::File(f) => Failure::work("task", f),
        sdkre_tasks::TaskError::Gym(m) => Failure::work("task", m),
        e => Failure::usage(e),
    }
}

/// How a task is written into configs and logs: a task file by its absolute path (so runs
/// resume, and policies play, from any directory), a built-in task by its name.
pub fn canonical_task(task: &str) -> String {
    if task.ends_with(".toml") {
        std::fs::canonicalize(task)
            .map(|p| p.display().to_string())
            .unwrap_or_else(|_| task.to_string())
    } else {
        task.to_string()
    }
}

/// A config of type `T` for `task`: `T`'s defaults, then the task file's `[train]` table
/// (under `train_key` when `T` nests the training settings), then the user's settings file,
/// later ones winning key by key. The user's file is checked on its own first, so its errors
/// name its line.
pub fn layered_config<T>(
    task: &sdkre_tasks::TaskDef,
    train_key: Option<&str>,
    user: Option<&Path>,
) -> Result<T, Failure>
where
    T: serde::Serialize + serde::de::DeserializeOwned + Default,
{
    use sdkre::util::config;
    let fail = |e: config::ConfigError| Failure::work(e.category(), e);
    let mut layers = Vec::new();
    if let Some(t) = &task.train {
        let t = match train_key {
            Some(k) => toml::Table::from_iter([(k.to_string(), toml::Value::Table(t.clone()))]),
            None => t.clone(),
        };
        layers.push((format!("the [train] table of task `{}`", task.spec.name), t));
    }
    if let Some(p) = user {
        config::load::<T>(p).map_err(fail)?;
        layers.push((
            p.display().to_string(),
            config::load_table(p).map_err(fail)?,
        ));
    }
    config::layered(&layers).map_err(fail)
}

pub fn spec_of(task: &str) -> Result<sdkre_tasks::TaskSpec, Failure> {
    task_def(task).map(|d| d.spec)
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

/// A TPS for people: three significant figures or one decimal, whichever says more (a distance
/// TPS of -0.012 m reads as such, a walked 69.2 m as before).
pub fn tps(v: f64) -> String {
    let a = v.abs();
    if !v.is_finite() {
        format!("{v}")
    } else if a < 1.0 {
        format!("{v:.3}")
    } else if a < 10.0 {
        format!("{v:.2}")
    } else {
        format!("{v:.1}")
    }
}
