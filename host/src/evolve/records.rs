//! What a run writes, as data: each candidate's `result.json`, each iteration's `record.json`,
//! the run's `summary.json`, the prompt file of an iteration, stage times, and the progress
//! events a front end draws bars from.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use super::Mode;
use crate::core::score::UnitScore;
use crate::proposers::{Message, UnitRef};

/// Seconds spent in each stage.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StageTimes {
    /// Building the prompt.
    pub prompt: f64,
    /// Proposing (LLM round trip, or offline generation).
    pub propose: f64,
    /// Decoupling.
    pub decouple: f64,
    /// Validating and compiling.
    pub compile: f64,
    /// Training.
    pub train: f64,
    /// Scoring units.
    pub score: f64,
    /// Screening on the trajectory bank.
    #[serde(default)]
    pub screen: f64,
    /// Updating the knowledge base and retrieving.
    pub kb: f64,
    /// Repair rounds: checking replies and asking for corrections.
    #[serde(default)]
    pub repair: f64,
}

impl StageTimes {
    pub(super) fn add(&mut self, o: &StageTimes) {
        self.prompt += o.prompt;
        self.propose += o.propose;
        self.decouple += o.decouple;
        self.compile += o.compile;
        self.train += o.train;
        self.score += o.score;
        self.kb += o.kb;
        self.repair += o.repair;
        self.screen += o.screen;
    }
}

/// The stage of a candidate's life that failed (written in snake case in `result.json`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Stage {
    /// The proposer gave no reply.
    Propose,
    /// No code could be taken from the reply.
    Extract,
    /// The reward's units could not be found.
    Decouple,
    /// The code did not compile.
    Compile,
    /// The component did not load or does not fit the task.
    Load,
    /// Training failed.
    Train,
    /// The executor (a Slurm job) lost the candidate.
    Executor,
    /// Screening on the trajectory bank (a reward that failed on its rows, or one dropped).
    Screen,
}

impl Stage {
    /// The name `result.json` and the CLI use.
    pub fn name(self) -> &'static str {
        match self {
            Stage::Propose => "propose",
            Stage::Extract => "extract",
            Stage::Decouple => "decouple",
            Stage::Compile => "compile",
            Stage::Load => "load",
            Stage::Train => "train",
            Stage::Executor => "executor",
            Stage::Screen => "screen",
        }
    }
}

impl std::fmt::Display for Stage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

pub use crate::trainer::INTERRUPTED;

/// A failed candidate's error.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CandidateError {
    /// Stage that failed.
    pub stage: Stage,
    /// Category (`validate`, `compile`, `fuel`, `panic`, ...).
    pub category: String,
    /// The message, as fed back to the proposer.
    pub message: String,
}

impl CandidateError {
    /// Whether training was stopped on request (nothing wrong with the candidate).
    pub fn interrupted(&self) -> bool {
        self.stage == Stage::Train && self.category == INTERRUPTED
    }
}

/// A unit of a trained candidate with its scores.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScoredUnit {
    /// Name.
    pub name: String,
    /// Expression.
    pub expr: String,
    /// Standalone snippet.
    pub snippet: String,
    /// Scores.
    pub score: UnitScore,
}

/// What became of one candidate (`result.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CandidateResult {
    /// Candidate index within the iteration.
    pub index: u32,
    /// Fitness F: the task's TPS at the end of training (None when it failed).
    pub fitness: Option<f64>,
    /// Best iteration TPS during training.
    pub best_tps: Option<f64>,
    /// The error, when it failed.
    pub error: Option<CandidateError>,
    /// Scored units.
    pub units: Vec<ScoredUnit>,
    /// Decoupling stage that found the units (0 when not decoupled).
    pub decouple_stage: u8,
    /// Env-steps trained.
    pub env_steps: u64,
    /// Stage times.
    pub times: StageTimes,
    /// What went wrong without failing the candidate: a reward that trained but could not be
    /// decoupled has no units to score, and says why here; reward calls that timed out and
    /// succeeded when run again are counted here.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<CandidateError>,
    /// The rewrites that made the reply's code fit the reward format (see
    /// [`crate::compiler::normalize`]).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub edits: Vec<String>,
    /// The errors each repair round was asked to fix, in order: the candidate's reply is the
    /// last round's (`repair_N.md`), or `reply.md` when this is empty.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub repairs: Vec<CandidateError>,
    /// With successive halving, the rung (from 1) after which this candidate stopped: its
    /// fitness and scores are of what it trained to there.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stopped_at_rung: Option<u32>,
    /// Its screen on the task's trajectory bank, when the run screens.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub screen: Option<ScreenResult>,
}

/// A candidate's screen ([`crate::screen`]), as its result records it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScreenResult {
    /// Spearman's correlation of its returns on the bank's episodes with their TPS.
    pub spearman: Option<f64>,
    /// Kendall's tau-b of the same.
    pub kendall: Option<f64>,
    /// The probes it pays more than good episodes.
    pub paid: Vec<String>,
    /// Each paid probe in a sentence, with the units that pay it.
    pub notes: Vec<String>,
    /// The bank's content hash.
    pub bank: String,
    /// Whether `screen = "drop"` kept it from training.
    pub dropped: bool,
}

/// What is known about a saved reply besides its text (`usage.json`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ReplyMeta {
    /// Prompt tokens of the request, when the endpoint reported them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub prompt_tokens: Option<u64>,
    /// Completion tokens of the request.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub completion_tokens: Option<u64>,
    /// The reply stopped at the token limit.
    #[serde(default)]
    pub truncated: bool,
}

/// One iteration's record (`record.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct IterationRecord {
    /// Iteration, from 1.
    pub iteration: u32,
    /// Best fitness of the iteration.
    pub best_tps: Option<f64>,
    /// Candidate with the best fitness.
    pub best_candidate: Option<u32>,
    /// Mean fitness of the candidates that trained.
    pub mean_tps: Option<f64>,
    /// Candidates that trained.
    pub ok: u32,
    /// Candidates that failed.
    pub failed: u32,
    /// Of the candidates that trained, those that did only after a repair round.
    #[serde(default)]
    pub repaired: u32,
    /// Failures by category.
    pub failures: std::collections::BTreeMap<String, u32>,
    /// Stage times: prompt, propose and kb for the iteration, the rest summed over candidates.
    pub times: StageTimes,
    /// Wall time of the iteration (since its first stage started, across resumes).
    pub wall: f64,
    /// Records in the knowledge base after the iteration.
    pub kb_records: usize,
    /// Env-steps the iteration's candidates trained, in all.
    #[serde(default)]
    pub env_steps: u64,
    /// Candidates successive halving stopped before the full budget.
    #[serde(default)]
    pub stopped: u32,
    /// With `[search] screen`: the candidates screened on the trajectory bank.
    #[serde(default)]
    pub screened: u32,
    /// Of them, those `screen = "drop"` kept from training.
    #[serde(default)]
    pub dropped: u32,
    /// Spearman's correlation, over the iteration's candidates that were screened and trained,
    /// of their screen (its Spearman correlation with the bank's TPS) with their fitness: how
    /// well the screen predicted the training.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub screen_vs_fitness: Option<f64>,
}

/// The run summary (`summary.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Run identifier.
    pub run_id: String,
    /// Task.
    pub task: String,
    /// Mode.
    pub mode: Mode,
    /// The proposer's description.
    pub proposer: String,
    /// Iterations finished.
    pub iterations_done: u32,
    /// Iterations planned.
    pub iterations: u32,
    /// Best fitness over the run.
    pub best_tps: Option<f64>,
    /// Where the best reward's source is.
    pub best_reward: Option<PathBuf>,
    /// (iteration, candidate) of the best reward.
    pub best_at: Option<(u32, u32)>,
    /// Per-iteration records.
    pub per_iteration: Vec<IterationRecord>,
    /// Stage times summed over the run.
    pub times: StageTimes,
    /// Whether the run finished every iteration.
    pub finished: bool,
}

/// Progress events, for progress bars.
#[derive(Clone, Debug)]
pub enum Event<'a> {
    /// An iteration starts.
    Iteration {
        /// Iteration.
        iteration: u32,
        /// Of.
        of: u32,
        /// Candidates already finished (on resume).
        done: u32,
    },
    /// A candidate started training.
    Training {
        /// Candidate.
        candidate: u32,
        /// Training iterations planned.
        iterations: u64,
    },
    /// A training iteration of a candidate finished.
    TrainStep {
        /// Candidate.
        candidate: u32,
        /// Its TPS.
        tps: f64,
    },
    /// A candidate finished.
    Candidate(&'a CandidateResult),
    /// An iteration finished.
    IterationDone(&'a IterationRecord),
    /// Something a person watching should read (a lock taken over, a job submitted).
    Note(String),
}

/// What the proposers are given for an iteration (`prompt.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PromptFile {
    /// The messages.
    pub messages: Vec<Message>,
    /// Hashes of the KB records shown.
    pub used: Vec<String>,
    /// The units shown, as data.
    pub units: Vec<UnitRef>,
    /// The best source shown (Eureka).
    pub best_source: Option<String>,
    /// What was left out to keep the prompt within the token budget.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub trimmed: Vec<String>,
    /// The prompt's estimated size in tokens.
    #[serde(default)]
    pub estimated_tokens: u64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stages_are_written_by_their_names_and_read_back() {
        for (stage, name) in [
            (Stage::Propose, "propose"),
            (Stage::Extract, "extract"),
            (Stage::Decouple, "decouple"),
            (Stage::Compile, "compile"),
            (Stage::Load, "load"),
            (Stage::Train, "train"),
            (Stage::Executor, "executor"),
            (Stage::Screen, "screen"),
        ] {
            let e = CandidateError {
                stage,
                category: INTERRUPTED.into(),
                message: "m".into(),
            };
            let json = serde_json::to_string(&e).unwrap();
            assert!(json.contains(&format!("\"stage\":\"{name}\"")), "{json}");
            assert_eq!(stage.to_string(), name);
            assert_eq!(serde_json::from_str::<CandidateError>(&json).unwrap(), e);
            assert_eq!(e.interrupted(), stage == Stage::Train);
        }
    }
}
