//! PPO for continuous actions over the vectorised tasks, taking its reward only from a
//! [`RewardFn`] (a sandboxed component or the native build of the same source), and writing the
//! training log SD-KRE scores units from.
//!
//! The algorithm is the clipped-surrogate PPO of Schulman et al. with GAE and a Gaussian policy
//! with a state-independent log-std; running-mean/std observation normalisation, return-based
//! reward scaling, per-minibatch advantage normalisation and one global gradient-norm clip.
//! The defaults follow the SD-KRE paper's Table 3 (separate tanh MLPs for actor and critic, a
//! linearly annealed learning rate); a task's `[train.ppo]` table can choose rl_games' features
//! instead (`config.rs`: ELU, one shared trunk, the KL-adaptive rate, value normalisation,
//! value clipping, the bounds loss).
//!
//! One iteration, as [`train`] reads: collect a rollout (`rollout.rs`) → advantages (`gae.rs`)
//! → minibatch epochs (`update.rs`) → a log row (`log.rs`, and TensorBoard's event files in
//! `tensorboard.rs`) and, now and then, a checkpoint of the policy (`policy.rs`). Settings are
//! in `config.rs`; the networks in `nn.rs` and `norm.rs`.

pub mod command;
mod config;
mod gae;
mod log;
mod loss;
pub mod nn;
pub mod norm;
mod policy;
pub mod resume;
mod rollout;
mod session;
pub mod tensorboard;
mod update;

use rand_chacha::ChaCha8Rng;

use crate::reward::{RewardError, RewardFn};
use nn::Mlp;
use norm::RunningNorm;
use sdkre_tasks::TaskError;

pub use config::{PpoConfig, TrainConfig};
pub use log::{IterationLog, Losses, RunFiles, Timing, TrainReport};
pub use policy::{Caches, POLICY_FORMAT, PlayReport, Policy, play, play_scored, rollout_rows};
pub use resume::Resumed;
pub use session::Session;

/// The category of a training stopped on request (SIGINT, or a stop file).
pub const INTERRUPTED: &str = "interrupted";

/// Why training stopped early.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// The reward failed; the log up to the previous iteration is kept.
    #[error("iteration {iteration} (after {env_steps} env-steps): {source}")]
    Reward {
        /// Iteration that failed.
        iteration: u64,
        /// Env-steps done before the failure.
        env_steps: u64,
        /// The reward's error.
        source: RewardError,
    },
    /// The task refused the actions.
    #[error("task: {0}")]
    Task(#[from] TaskError),
    /// The configuration is inconsistent.
    #[error("{0}")]
    Config(String),
    /// The optimisation produced non-finite numbers (weights are left as they were before).
    #[error("iteration {iteration}: {what} became non-finite; the update was discarded")]
    Diverged {
        /// Iteration.
        iteration: u64,
        /// What went non-finite.
        what: String,
    },
    /// Writing the log or a checkpoint failed.
    #[error("{0}")]
    Io(String),
    /// A stop was requested ([`crate::util::stop`]) after this many finished iterations; a
    /// resumable run wrote its checkpoint first.
    #[error("stopped on request after {iterations} training iteration(s)")]
    Interrupted {
        /// Iterations finished.
        iterations: u64,
    },
    /// A task file's trainer command failed: `trainer-crash`, `trainer-timeout` or
    /// `trainer-log` ([`command`]).
    #[error("{message}")]
    Trainer {
        /// The category.
        category: &'static str,
        /// What happened, with the tail of its stderr.
        message: String,
    },
}

impl TrainError {
    /// The short category for `error[CATEGORY]` lines: the reward's own category for reward
    /// failures.
    pub fn category(&self) -> &'static str {
        match self {
            TrainError::Reward { source, .. } => source.category(),
            TrainError::Task(_) => "task",
            TrainError::Config(_) => "config",
            TrainError::Diverged { .. } => "diverged",
            TrainError::Io(_) => "io",
            TrainError::Interrupted { .. } => INTERRUPTED,
            TrainError::Trainer { category, .. } => category,
        }
    }
}

/// Trains a policy on `cfg.task` with `reward`, writing files into `files` when given, and calling
/// `observe` after every iteration.
pub fn train(
    cfg: &TrainConfig,
    reward: &mut dyn RewardFn,
    reward_name: &str,
    files: Option<&RunFiles>,
    observe: &mut dyn FnMut(&IterationLog),
) -> Result<TrainReport, TrainError> {
    run(cfg, reward, reward_name, files, observe, None)
}

/// Continues the run `resumed` (read from `files.dir` by [`resume::open`]) from its last
/// checkpoint to the end of its budget. The log keeps its rows up to the checkpoint and goes on
/// from there; the report covers the whole run.
pub fn resume(
    resumed: Resumed,
    reward: &mut dyn RewardFn,
    files: &RunFiles,
    observe: &mut dyn FnMut(&IterationLog),
) -> Result<TrainReport, TrainError> {
    let Resumed {
        config,
        reward: name,
        state,
    } = resumed;
    run(&config, reward, &name, Some(files), observe, Some(state))
}

fn run(
    cfg: &TrainConfig,
    reward: &mut dyn RewardFn,
    reward_name: &str,
    files: Option<&RunFiles>,
    observe: &mut dyn FnMut(&IterationLog),
    resumed: Option<resume::TrainState>,
) -> Result<TrainReport, TrainError> {
    let mut s = Session::start(cfg, reward, reward_name, files, resumed)?;
    let all = s.iterations();
    s.advance(reward, all, observe)?;
    Ok(s.into_report())
}

impl Policy {
    /// A freshly initialised policy for `cfg`: actor then critic drawn from `rng` (with a shared
    /// trunk: the trunk, then the actor head, then the critic head).
    pub(crate) fn new(cfg: &TrainConfig, od: usize, ad: usize, rng: &mut ChaCha8Rng) -> Policy {
        let p = &cfg.ppo;
        let mut sizes = vec![od];
        sizes.extend(&p.hidden);
        let (trunk, actor, critic) = if p.shared {
            let trunk = Mlp::new(&sizes, std::f32::consts::SQRT_2, rng)
                .with_activation(p.activation)
                .with_activated_output();
            let h = *sizes.last().expect("sizes");
            let actor = Mlp::new(&[h, ad], 0.01, rng);
            let critic = Mlp::new(&[h, 1], 1.0, rng);
            (Some(trunk), actor, critic)
        } else {
            let actor_sizes: Vec<usize> = sizes.iter().copied().chain([ad]).collect();
            let critic_sizes: Vec<usize> = sizes.iter().copied().chain([1]).collect();
            let actor = Mlp::new(&actor_sizes, 0.01, rng).with_activation(p.activation);
            let critic = Mlp::new(&critic_sizes, 1.0, rng).with_activation(p.activation);
            (None, actor, critic)
        };
        Policy {
            format: POLICY_FORMAT.into(),
            task: cfg.task.clone(),
            iteration: 0,
            env_steps: 0,
            actor,
            critic,
            trunk,
            value_norm: p.normalize_value.then(|| RunningNorm::new(1)),
            log_std: vec![p.init_log_std; ad],
            obs_norm: p.normalize_obs.then(|| RunningNorm::new(od)),
            obs_clip: p.obs_clip,
        }
    }
}

#[cfg(test)]
mod tests;
