//! Screening rewards before any RL: a trajectory bank per task ([`bank`], built by [`record`]),
//! with probes of known-bad behaviour ([`probe`]), and a candidate's verdict on it
//! ([`verdict`]): every reward is a deterministic, fuel-bounded component, so it can be called
//! on every recorded row of a task at almost no cost, and its returns ranked against the TPS
//! the task gave those episodes.

pub mod bank;
pub mod probe;
pub mod record;
pub mod verdict;

use std::path::PathBuf;

pub use bank::Bank;
pub use verdict::{Verdict, screen};

/// Why a bank could not be built or read, or a screen not run.
#[derive(Debug, thiserror::Error)]
pub enum ScreenError {
    /// A bank file that is not whole, not a bank, or of another task.
    #[error("{}: {message}", path.display())]
    Bank {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// A file that could not be written.
    #[error("cannot write {}: {message}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The system's words.
        message: String,
    },
    /// The task could not be made or stepped.
    #[error("{0}")]
    Task(String),
    /// The training whose policies the bank records failed.
    #[error("{message}")]
    Train {
        /// Its category.
        category: &'static str,
        /// What happened.
        message: String,
    },
    /// The reward failed on the bank's rows.
    #[error(transparent)]
    Reward(#[from] crate::reward::RewardError),
    /// A probe or option that means nothing for the task.
    #[error("{0}")]
    Input(String),
}

impl ScreenError {
    /// The `error[CATEGORY]` name.
    pub fn category(&self) -> &'static str {
        match self {
            ScreenError::Bank { .. } => "bank",
            ScreenError::Io { .. } => "io",
            ScreenError::Task(_) => "task",
            ScreenError::Train { category, .. } => category,
            ScreenError::Reward(e) => e.category(),
            ScreenError::Input(_) => "input",
        }
    }

    pub(crate) fn task(e: impl std::fmt::Display) -> ScreenError {
        ScreenError::Task(e.to_string())
    }

    pub(crate) fn train(e: crate::trainer::TrainError) -> ScreenError {
        ScreenError::Train {
            category: e.category(),
            message: e.to_string(),
        }
    }
}
