//! Tasks defined as data: an MJCF model (`mjcf/`) and a TOML task file (`file.rs`) beside it
//! make a robot a task with the whole of sdkre behind it (the `Obs` view, the language-model
//! context, the layout hash, training and the SD-KRE loop).
//!
//! - `load.rs` reads the task file and checks every name against the model (`resolve.rs`: the
//!   root, the actions' drives, declared objects, the goal's points);
//! - `build.rs` builds the model into one rapier world per environment: a free or fixed base,
//!   the robot as one multibody, the objects it acts on; `collide.rs` is MuJoCo's rule for which
//!   geoms touch;
//! - `drive.rs` is how actions move joints (torques, position and velocity drives) and how fixed
//!   tendons couple them;
//! - `manip.rs` holds the objects, the goal and success;
//! - `observe.rs` reads the observation fields;
//! - `env.rs` is one environment: reset, step, termination and the TPS.
//!
//! The built-in `ant` and `humanoid` are such files (`tasks/models/`), compiled into the binary.

mod build;
mod collide;
mod drive;
mod env;
pub mod file;
pub(crate) mod load;
mod manip;
pub mod mjcf;
mod observe;
mod resolve;

use std::path::{Path, PathBuf};

use build::Built;
use drive::{ActionDef, Coupling};
use file::TaskFile;
use manip::{GoalDef, ObjectDef, SuccessDef};
use observe::Reading;

pub use env::Robot;
pub use load::parse_with;

/// A task file or its model that cannot be used: the file, the line and what is wrong. Nothing
/// of it is built.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{file}:{line}: {message}")]
pub struct TaskFileError {
    /// The file (the task file, or its model).
    pub file: String,
    /// 1-based line (0 when the file could not be read).
    pub line: u32,
    /// What is wrong, naming the key or element.
    pub message: String,
}

/// A loaded robot task: its file, its model, and everything resolved against the model.
pub struct RobotDef {
    /// The task file, as written.
    pub file: TaskFile,
    /// The model.
    pub model: mjcf::Model,
    /// The spec derived from them.
    pub spec: TaskSpec,
    /// The root body's index in the model.
    pub root: usize,
    /// The actions, in order.
    actions: Vec<ActionDef>,
    /// The two-joint fixed tendons, grouped by follower.
    couplings: Vec<Coupling>,
    /// Every observation and reward-only field, in row order.
    fields: Vec<Reading>,
    /// The objects, in the task file's order.
    objects: Vec<ObjectDef>,
    /// The goal.
    goal: Option<GoalDef>,
    /// What reaching the goal is.
    success: Option<SuccessDef>,
    /// The point whose distance to the goal is tracked (the `distance` TPS).
    measured: Option<manip::Point>,
    /// The template world every environment is made from.
    template: Built,
}

use crate::spec::TaskSpec;

/// Loads the task file at `path` and its model (its includes and meshes from the file system).
pub fn load(path: &Path) -> Result<RobotDef, TaskFileError> {
    let text = std::fs::read_to_string(path).map_err(|e| TaskFileError {
        file: path.display().to_string(),
        line: 0,
        message: format!("cannot read the task file: {e}"),
    })?;
    let dir = path.parent().unwrap_or(Path::new("."));
    parse_with(&text, path, &mjcf::disk, |model| {
        let p = dir.join(model);
        let xml = std::fs::read_to_string(&p).map_err(|e| TaskFileError {
            file: p.display().to_string(),
            line: 0,
            message: format!("cannot read the model named by `model`: {e}"),
        })?;
        Ok((xml, p))
    })
}

/// Parses a task file's text (`path` names it in errors); `model` reads the model it names, whose
/// includes and meshes come from the file system.
pub fn parse(
    text: &str,
    path: &Path,
    model: impl FnOnce(&str) -> Result<(String, PathBuf), TaskFileError>,
) -> Result<RobotDef, TaskFileError> {
    parse_with(text, path, &mjcf::disk, model)
}

#[cfg(test)]
mod tests;
#[cfg(test)]
mod tests_hands;
#[cfg(test)]
mod tests_manip;
#[cfg(test)]
mod tests_objects;
