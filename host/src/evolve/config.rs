//! A run's settings as data (`config.json` in the run directory): the method, the loop's sizes,
//! the proposer, and the training, scoring and sandbox settings of every candidate.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::core::score::{Dim, ScoreConfig};
use crate::proposers::llm::LlmConfig;
use crate::sandbox::SandboxLimits;
use crate::trainer::TrainConfig;

/// Which method the loop runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// SD-KRE: decoupled, scored units in a knowledge base feed the next prompt.
    Sdkre,
    /// Eureka: the best reward and a reward reflection feed the next prompt.
    Eureka,
    /// Text2Reward: zero-shot, one round.
    Text2reward,
    /// The task's human reward, trained K times (different seeds): the baseline.
    Human,
}

/// Which proposer writes candidates.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum ProposerKind {
    /// The deterministic offline proposer (not an LLM).
    Offline,
    /// An OpenAI-compatible chat-completions endpoint.
    Llm,
}

/// A whole run's settings (saved as `config.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EvolveConfig {
    /// Run identifier (recorded in KB origins).
    pub run_id: String,
    /// Task identifier.
    pub task: String,
    /// Method.
    pub mode: Mode,
    /// Iterations N.
    pub iterations: u32,
    /// Candidates per iteration K.
    pub samples: u32,
    /// Units retrieved into each prompt, K_unit.
    pub k_unit: usize,
    /// Decouple rewards into units (off: the whole reward is one unit, the paper's ablation).
    pub decouple: bool,
    /// Keep units across iterations (off: only the last iteration's units are retrievable).
    pub use_kb: bool,
    /// Candidates trained at once (0: one per core).
    pub jobs: usize,
    /// Seed of the proposer (training uses `train.seed`).
    pub seed: u64,
    /// Proposer.
    pub proposer: ProposerKind,
    /// LLM endpoint settings.
    pub llm: LlmConfig,
    /// Follow-up turns a candidate that does not compile gets: its errors go back to the model
    /// in the same conversation, and the corrected reply replaces it (LLM proposer only).
    pub repair_rounds: u32,
    /// Training of every candidate.
    pub train: TrainConfig,
    /// Scoring (weights, ablation drops).
    pub score: ScoreConfig,
    /// Sandbox limits of every candidate.
    pub limits: SandboxLimits,
    /// A knowledge base file whose records the run starts from (read only).
    pub kb_seed: Option<PathBuf>,
    /// Where candidates train: in this process, or as jobs of a Slurm cluster.
    pub executor: super::executor::ExecutorConfig,
    /// In human mode, the reward trained instead of the task's human reward: a source (`.rs`), a
    /// component (`.wasm`) or a composition of unit plugins (`.toml`).
    pub baseline: Option<PathBuf>,
}

impl Default for EvolveConfig {
    fn default() -> EvolveConfig {
        EvolveConfig {
            run_id: String::new(),
            task: "cart-pole".into(),
            mode: Mode::Sdkre,
            iterations: 5,
            samples: 16,
            k_unit: 3,
            decouple: true,
            use_kb: true,
            jobs: 0,
            seed: 0,
            proposer: ProposerKind::Offline,
            llm: LlmConfig::default(),
            repair_rounds: 1,
            train: TrainConfig::default(),
            score: ScoreConfig::default(),
            limits: SandboxLimits::default(),
            kb_seed: None,
            executor: Default::default(),
            baseline: None,
        }
    }
}

impl EvolveConfig {
    /// Checks the loop's sizes: at least one iteration and one candidate.
    pub fn check(&self) -> Result<(), String> {
        if self.iterations == 0 || self.samples == 0 {
            return Err("iterations and samples must be positive".into());
        }
        self.executor.check()
    }
}

/// Parses `s1`..`s4` for `--drop-score`.
pub fn parse_dim(s: &str) -> Result<Dim, String> {
    Dim::parse(s).ok_or_else(|| format!("expected s1, s2, s3 or s4, not `{s}`"))
}
