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
    /// The task's own performance signal as the reward (Eureka's sparse baseline), trained K
    /// times.
    Sparse,
}

impl Mode {
    /// Whether the mode trains one fixed reward (human or sparse) rather than proposing.
    pub fn is_baseline(self) -> bool {
        matches!(self, Mode::Human | Mode::Sparse)
    }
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
    /// How an iteration spends its training budget on its candidates.
    pub search: SearchConfig,
}

/// How an iteration's candidates share the training budget (`[search]` of a run's config).
///
/// With `schedule = "halving"` (successive halving), every candidate trains to the first rung
/// (a fraction of the budget); the best `keep` fraction by the task's TPS there (at least one)
/// goes on to the next rung, and so on to the full budget. A candidate that stops keeps its log
/// and is scored on what it trained. The four scores are defined on any log length: S1 (the
/// correlation with TPS) and S3 (the range) just have fewer rows, while S2 (stability: the
/// variation of the unit's last segment) and S4 (trend: the change between segments) compare
/// segments of a shorter run, so they see the early, faster-moving part of training. A training
/// that goes on to the next rung continues where it stopped (the same rows as one trained there
/// at once), its learning-rate schedule the full budget's.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SearchConfig {
    /// `full` (every candidate trains the whole budget, the paper's method) or `halving`.
    pub schedule: Schedule,
    /// The rungs as fractions of the budget, increasing, the last 1.
    pub rungs: Vec<f64>,
    /// The fraction of candidates kept at each rung.
    pub keep: f64,
    /// With a proposer whose samples are separate requests (an LLM endpoint with `use_n` off,
    /// or one that ignores `n`), start each candidate's repair and training as soon as its
    /// reply is in (local executor, full budgets).
    pub stream: bool,
    /// Whether each candidate is screened on the task's trajectory bank before it trains, and
    /// what the verdict does ([`ScreenMode`]).
    pub screen: ScreenMode,
    /// With `screen = "drop"`: the Spearman correlation of a candidate's returns on the bank
    /// with the episodes' TPS below which it is not trained.
    pub screen_min: f64,
    /// The bank to screen on (default: the task's cached one, built on first use).
    pub bank: Option<std::path::PathBuf>,
}

/// What the screen does in the loop.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum ScreenMode {
    /// No screen.
    #[default]
    Off,
    /// Screen every candidate and record the verdict (`result.json`, the next prompt's
    /// feedback); train every one.
    Report,
    /// As `report`, and train the best-screened first.
    Order,
    /// As `order`, and train only those whose Spearman correlation reaches `screen_min`.
    Drop,
}

/// How the training budget is spent.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Schedule {
    /// Every candidate trains the whole budget.
    #[default]
    Full,
    /// Successive halving over the rungs.
    Halving,
}

impl Default for SearchConfig {
    fn default() -> SearchConfig {
        SearchConfig {
            schedule: Schedule::Full,
            rungs: vec![0.125, 0.25, 0.5, 1.0],
            keep: 0.5,
            stream: true,
            screen: ScreenMode::Off,
            screen_min: 0.0,
            bank: None,
        }
    }
}

impl SearchConfig {
    /// Checks the rungs and the kept fraction.
    pub fn check(&self) -> Result<(), String> {
        let increasing = self.rungs.windows(2).all(|w| w[0] < w[1]);
        if self.rungs.is_empty()
            || !increasing
            || self.rungs[0] <= 0.0
            || self.rungs.last() != Some(&1.0)
        {
            return Err(format!(
                "search.rungs {:?}: fractions of the budget, increasing, above 0, the last 1.0",
                self.rungs
            ));
        }
        if !(-1.0..=1.0).contains(&self.screen_min) {
            return Err(format!(
                "search.screen_min = {}: a correlation between -1 and 1",
                self.screen_min
            ));
        }
        if !(self.keep > 0.0 && self.keep < 1.0) {
            return Err(format!(
                "search.keep = {}: a fraction between 0 and 1",
                self.keep
            ));
        }
        Ok(())
    }

    /// Iterations each rung trains to, of a budget of `iterations`.
    pub fn rung_iterations(&self, iterations: u64) -> Vec<u64> {
        self.rungs
            .iter()
            .map(|f| ((f * iterations as f64).ceil() as u64).clamp(1, iterations))
            .collect()
    }

    /// The rungs a candidate trains through, as iterations of a budget of `iterations`: the full
    /// schedule is one rung at the whole budget; halving is [`SearchConfig::rung_iterations`].
    pub fn plan(&self, iterations: u64) -> Vec<u64> {
        match self.schedule {
            Schedule::Full => vec![iterations],
            Schedule::Halving => self.rung_iterations(iterations),
        }
    }

    /// Candidates kept of `alive` at a rung.
    pub fn kept(&self, alive: usize) -> usize {
        ((alive as f64 * self.keep).ceil() as usize).clamp(1, alive.max(1))
    }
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
            search: SearchConfig::default(),
        }
    }
}

impl EvolveConfig {
    /// Checks the loop's sizes: at least one iteration and one candidate.
    pub fn check(&self) -> Result<(), String> {
        if self.iterations == 0 || self.samples == 0 {
            return Err("iterations and samples must be positive".into());
        }
        self.search.check()?;
        self.executor.check()
    }
}

/// Parses `s1`..`s4` for `--drop-score`.
pub fn parse_dim(s: &str) -> Result<Dim, String> {
    Dim::parse(s).ok_or_else(|| format!("expected s1, s2, s3 or s4, not `{s}`"))
}
