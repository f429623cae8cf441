//! Rewards as they travel: any reward a user names opened as a [`RewardFn`] (`open.rs`),
//! knowledge-base units shared as `unit` components (`export.rs`, `manifest.rs`), and rewards
//! composed from them (`compose.rs`).
//!
//! `export` compiles a record's standalone snippet into a component of the `unit` world and
//! writes a manifest beside it (`NAME.wasm` → `NAME.json`): name, task, layout hash, the
//! record's content hash, the component's SHA-256, the snippet, scores, origins and the sdkre
//! version. [`open_unit`] refuses a unit whose manifest is missing or malformed, whose component bytes
//! or snippet do not match their hashes, or whose name, task or layout disagree with the
//! component or the task. A composition (`.toml`: the task and `[[unit]] path, weight`) is a
//! reward like any other: each unit runs in its own sandbox instance with its own limits, the
//! total is the weighted sum, and the dictionary holds every unit's weighted value.

mod compose;
mod export;
mod manifest;
mod open;
pub mod registry;

use std::path::Path;

use crate::compiler::CompileError;
use crate::reward::RewardError;

pub use compose::{Composed, ComposedUnit, Composition};
pub use export::export;
pub use manifest::{
    MANIFEST_FORMAT, Manifest, check_manifest, manifest_path, open_unit, read_manifest, record_of,
};
pub use open::{OpenError, Opened, open_reward};

/// Why a unit could not be exported, opened or composed.
#[derive(Debug, thiserror::Error)]
pub enum UnitError {
    /// The snippet did not compile.
    #[error(transparent)]
    Compile(#[from] CompileError),
    /// The component or its manifest was refused.
    #[error(transparent)]
    Reward(#[from] RewardError),
    /// A file could not be read or written.
    #[error("{0}")]
    Io(String),
}

impl UnitError {
    /// The `error[CATEGORY]` name.
    pub fn category(&self) -> &'static str {
        match self {
            UnitError::Compile(e) => e.category(),
            UnitError::Reward(e) => e.category(),
            UnitError::Io(_) => "io",
        }
    }
}

pub(crate) fn refuse(path: &Path, why: impl std::fmt::Display) -> UnitError {
    UnitError::Reward(RewardError::Load {
        message: format!("{}: {why}", path.display()),
    })
}

pub(crate) fn spec_of(task: &str) -> Result<sdkre_tasks::TaskSpec, UnitError> {
    sdkre_tasks::resolve(task)
        .map(|e| e.spec)
        .map_err(|e| UnitError::Io(e.to_string()))
}
