//! The run directory: where every stage's output lives, read back on resume. Files are written
//! atomically; a file that exists but cannot be read is an error that names it, never a silent
//! redo.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::CandidateResult;

/// Why a run could not go on (candidate failures are not errors: they are recorded).
#[derive(Debug, thiserror::Error)]
pub enum EvolveError {
    /// Bad configuration.
    #[error("{0}")]
    Config(String),
    /// The run directory could not be read or written.
    #[error("{0}")]
    Io(String),
    /// The compiler or sandbox could not be set up.
    #[error("{0}")]
    Setup(String),
    /// Another process holds the run directory.
    #[error("{0}")]
    Busy(String),
    /// A stop was requested (SIGINT/SIGTERM); what finished is kept.
    #[error("stopped on request; finished candidates are kept")]
    Interrupted,
    /// Every proposal of an iteration failed.
    #[error("{message}")]
    Propose {
        /// The proposer's category: `llm` for an endpoint, `propose` for the offline proposer.
        category: String,
        /// What failed.
        message: String,
    },
}

impl EvolveError {
    /// The `error[CATEGORY]` name.
    pub fn category(&self) -> &str {
        match self {
            EvolveError::Config(_) => "config",
            EvolveError::Io(_) => "io",
            EvolveError::Setup(_) => "setup",
            EvolveError::Busy(_) => "busy",
            EvolveError::Interrupted => "interrupted",
            EvolveError::Propose { category, .. } => category,
        }
    }
}

pub(super) fn io(e: impl std::fmt::Display, p: &Path) -> EvolveError {
    EvolveError::Io(format!("{}: {e}", p.display()))
}

pub(super) fn write_json<T: Serialize>(path: &Path, v: &T) -> Result<(), EvolveError> {
    write_bytes(
        path,
        serde_json::to_string_pretty(v)
            .expect("serialises")
            .as_bytes(),
    )
}

pub(super) fn write_bytes(path: &Path, bytes: &[u8]) -> Result<(), EvolveError> {
    crate::util::atomic::write(path, bytes).map_err(|e| io(e, path))
}

/// A JSON file of the run, or `None` when it does not exist yet.
pub(super) fn read_json<T: for<'de> Deserialize<'de>>(
    path: &Path,
) -> Result<Option<T>, EvolveError> {
    match read_text(path)? {
        Some(t) => serde_json::from_str(&t).map(Some).map_err(|e| {
            io(
                format!("unreadable ({e}); delete it to redo this step"),
                path,
            )
        }),
        None => Ok(None),
    }
}

/// A text file of the run, or `None` when it does not exist yet; any other failure to read it
/// (permissions, bytes that are not UTF-8) is an error naming the file.
pub(super) fn read_text(path: &Path) -> Result<Option<String>, EvolveError> {
    match std::fs::read_to_string(path) {
        Ok(t) => Ok(Some(t)),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(io(
            format!("unreadable ({e}); delete it to redo this step"),
            path,
        )),
    }
}

pub(super) fn iter_dir(dir: &Path, i: u32) -> PathBuf {
    dir.join(format!("iter_{i:02}"))
}

pub(super) fn cand_dir(dir: &Path, i: u32, j: u32) -> PathBuf {
    iter_dir(dir, i).join(format!("cand_{j:02}"))
}

/// Candidate `j` of iteration `i`'s result, when it has one.
pub(super) fn read_result(
    dir: &Path,
    i: u32,
    j: u32,
) -> Result<Option<CandidateResult>, EvolveError> {
    read_json(&cand_dir(dir, i, j).join("result.json"))
}

/// Every result of an iteration recorded as finished.
pub(super) fn load_results(
    dir: &Path,
    i: u32,
    samples: u32,
) -> Result<Vec<CandidateResult>, EvolveError> {
    (0..samples)
        .map(|j| {
            read_result(dir, i, j)?.ok_or_else(|| {
                io(
                    "missing although the iteration is recorded as finished",
                    &cand_dir(dir, i, j).join("result.json"),
                )
            })
        })
        .collect()
}
