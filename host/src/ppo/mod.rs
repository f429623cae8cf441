//! PPO for continuous actions over the vectorised tasks, taking its reward only from a
//! [`RewardFn`] (a sandboxed component or the native build of the same source), and writing the
//! training log SD-KRE scores units from.
//!
//! The algorithm is the clipped-surrogate PPO of Schulman et al. with GAE, a Gaussian policy with
//! a state-independent log-std, separate two-hidden-layer tanh MLPs for actor and critic,
//! running-mean/std observation normalisation, return-based reward scaling, per-minibatch
//! advantage normalisation, one global gradient-norm clip and a linearly annealed learning rate.
//! Defaults follow the SD-KRE paper's Table 3.

pub mod nn;
pub mod norm;

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::reward::{RewardError, RewardFn, RewardOutput};
use nn::{Adam, Cache, Mlp};
use norm::RunningNorm;
use sdkre_tasks::{Done, StepResult, Task, TaskError};

const LOG_2PI: f32 = 1.837_877_1;

/// PPO hyper-parameters. Every field has a default; a TOML or JSON file may set any subset.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PpoConfig {
    /// Discount factor γ.
    pub gamma: f32,
    /// GAE λ.
    pub gae_lambda: f32,
    /// Adam learning rate (start value when annealed).
    pub learning_rate: f32,
    /// Anneal the learning rate linearly to zero over the run.
    pub anneal_lr: bool,
    /// Env-steps per update batch (envs × horizon); must be a multiple of the env count.
    pub batch_steps: usize,
    /// Passes over each batch.
    pub epochs: usize,
    /// Minibatches per pass.
    pub minibatches: usize,
    /// Surrogate clip ε.
    pub clip: f32,
    /// Entropy bonus coefficient.
    pub ent_coef: f32,
    /// Value loss coefficient.
    pub vf_coef: f32,
    /// Global gradient-norm clip.
    pub max_grad_norm: f32,
    /// Hidden layer widths of actor and critic.
    pub hidden: Vec<usize>,
    /// Initial log standard deviation of the policy.
    pub init_log_std: f32,
    /// Normalise observations with running statistics.
    pub normalize_obs: bool,
    /// Clip normalised observations to ±this.
    pub obs_clip: f32,
    /// Normalise advantages per minibatch.
    pub normalize_advantages: bool,
    /// Divide rewards by the running std of the discounted return (the log keeps raw values).
    pub scale_rewards: bool,
    /// Stop an update's epochs early once the approximate KL exceeds this.
    pub target_kl: Option<f32>,
}

impl Default for PpoConfig {
    fn default() -> PpoConfig {
        PpoConfig {
            gamma: 0.99,
            gae_lambda: 0.95,
            learning_rate: 5e-4,
            anneal_lr: true,
            batch_steps: 4096,
            epochs: 10,
            minibatches: 4,
            clip: 0.2,
            ent_coef: 0.01,
            vf_coef: 0.5,
            max_grad_norm: 0.5,
            hidden: vec![64, 64],
            init_log_std: 0.0,
            normalize_obs: true,
            obs_clip: 10.0,
            normalize_advantages: true,
            scale_rewards: true,
            target_kl: None,
        }
    }
}

/// One training run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    /// Task identifier.
    pub task: String,
    /// Parallel environments.
    pub envs: usize,
    /// Env-steps to train for (rounded down to whole update batches, at least one).
    pub steps: u64,
    /// Seed of the environments, the initial weights and the action noise.
    pub seed: u64,
    /// Threads stepping the physics (1 gives bit-for-bit reproducible runs).
    pub threads: usize,
    /// Write a checkpoint every this many iterations (and always at the end).
    pub checkpoint_every: u32,
    /// PPO hyper-parameters.
    pub ppo: PpoConfig,
}

impl Default for TrainConfig {
    fn default() -> TrainConfig {
        TrainConfig {
            task: "cart-pole".into(),
            envs: 64,
            steps: 200_000,
            seed: 0,
            threads: 1,
            checkpoint_every: 10,
            ppo: PpoConfig::default(),
        }
    }
}

impl TrainConfig {
    /// Checks the numbers fit together.
    pub fn check(&self) -> Result<(), TrainError> {
        let bad = |m: String| Err(TrainError::Config(m));
        let p = &self.ppo;
        if self.envs == 0 || p.batch_steps == 0 || !p.batch_steps.is_multiple_of(self.envs) {
            return bad(format!(
                "batch_steps ({}) must be a positive multiple of envs ({})",
                p.batch_steps, self.envs
            ));
        }
        if p.minibatches == 0 || !p.batch_steps.is_multiple_of(p.minibatches) {
            return bad(format!(
                "batch_steps ({}) must be a multiple of minibatches ({})",
                p.batch_steps, p.minibatches
            ));
        }
        if p.epochs == 0 || p.hidden.is_empty() || p.hidden.contains(&0) {
            return bad("epochs and every hidden width must be positive".into());
        }
        if self.threads == 0 {
            return bad("threads must be at least 1".into());
        }
        Ok(())
    }

    /// Update iterations the run will make.
    pub fn iterations(&self) -> u64 {
        (self.steps / self.ppo.batch_steps as u64).max(1)
    }
}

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
        }
    }
}

/// PPO losses of one update, means over its minibatches.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Losses {
    /// Clipped surrogate loss.
    pub policy: f64,
    /// Value loss (½ mean squared error).
    pub value: f64,
    /// Policy entropy.
    pub entropy: f64,
}

/// Seconds spent in each part of an iteration.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Timing {
    /// Stepping the physics.
    pub physics: f64,
    /// Calling the reward.
    pub reward: f64,
    /// Policy and value forward passes during the rollout.
    pub policy: f64,
    /// The PPO update.
    pub update: f64,
}

/// One row of `log.jsonl`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct IterationLog {
    /// Iteration, from 1.
    pub iteration: u64,
    /// Env-steps so far.
    pub env_steps: u64,
    /// The task's ground-truth performance score after this iteration's rollout.
    pub tps: f64,
    /// Mean total reward over the iteration's env-steps (unscaled).
    pub total_reward: f64,
    /// Mean of every unit over the iteration's env-steps.
    pub units: BTreeMap<String, f64>,
    /// PPO losses.
    pub losses: Losses,
    /// Mean approximate KL between old and new policy.
    pub approx_kl: f64,
    /// Fraction of samples whose ratio was clipped.
    pub clipfrac: f64,
    /// Explained variance of the value targets.
    pub explained_variance: f64,
    /// Env-steps per second of this iteration, update included.
    pub fps: f64,
    /// Episodes finished in this iteration.
    pub episodes: u64,
    /// Policy standard deviation (mean over action dims).
    pub action_std: f64,
    /// Time split.
    pub time: Timing,
}

/// A trained policy: what `policy.json` holds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Policy {
    /// Format tag.
    pub format: String,
    /// Task identifier.
    pub task: String,
    /// Iteration of the checkpoint.
    pub iteration: u64,
    /// Env-steps of the checkpoint.
    pub env_steps: u64,
    /// The actor network (outputs action means).
    pub actor: Mlp,
    /// The critic network.
    pub critic: Mlp,
    /// Log standard deviation per action dimension.
    pub log_std: Vec<f32>,
    /// Observation normaliser (identity when normalisation is off).
    pub obs_norm: Option<RunningNorm>,
    /// Clip of normalised observations.
    pub obs_clip: f32,
}

/// The checkpoint format tag.
pub const POLICY_FORMAT: &str = "sdkre-policy-v1";

impl Policy {
    /// Normalises raw observations into `out`.
    pub fn normalise(&self, raw: &[f32], out: &mut Vec<f32>) {
        match &self.obs_norm {
            Some(n) => n.apply(raw, self.obs_clip, out),
            None => {
                out.clear();
                out.extend_from_slice(raw);
            }
        }
    }

    /// Deterministic actions (the Gaussian means) for `n` rows of raw observations.
    pub fn act_mean(
        &self,
        raw: &[f32],
        n: usize,
        scratch: &mut Vec<f32>,
        cache: &mut Cache,
    ) -> Vec<f32> {
        self.normalise(raw, scratch);
        self.actor.forward(scratch, n, cache);
        cache.output().to_vec()
    }

    /// Loads a checkpoint.
    pub fn load(path: &Path) -> Result<Policy, String> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
        let p: Policy = serde_json::from_str(&text)
            .map_err(|e| format!("{} is not a policy checkpoint: {e}", path.display()))?;
        if p.format != POLICY_FORMAT {
            return Err(format!(
                "{} has format `{}`, expected `{POLICY_FORMAT}`",
                path.display(),
                p.format
            ));
        }
        Ok(p)
    }
}

/// What a finished (or cleanly stopped) run produced.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainReport {
    /// Every iteration's log row.
    pub log: Vec<IterationLog>,
    /// The final policy.
    pub policy: Policy,
    /// Wall time, seconds.
    pub wall: f64,
}

impl TrainReport {
    /// The TPS of the last iteration.
    pub fn final_tps(&self) -> f64 {
        self.log.last().map(|r| r.tps).unwrap_or(f64::NAN)
    }

    /// The best iteration TPS.
    pub fn best_tps(&self) -> f64 {
        self.log
            .iter()
            .map(|r| r.tps)
            .fold(f64::NEG_INFINITY, f64::max)
    }

    /// Summed time split.
    pub fn timing(&self) -> Timing {
        let mut t = Timing::default();
        for r in &self.log {
            t.physics += r.time.physics;
            t.reward += r.time.reward;
            t.policy += r.time.policy;
            t.update += r.time.update;
        }
        t
    }
}

/// Where a run writes: `config.json`, `log.jsonl`, `policy.json`.
#[derive(Clone, Debug)]
pub struct RunFiles {
    /// The directory.
    pub dir: PathBuf,
}

impl RunFiles {
    fn io(e: impl std::fmt::Display, what: &Path) -> TrainError {
        TrainError::Io(format!("{}: {e}", what.display()))
    }

    fn start(&self, cfg: &TrainConfig, reward_name: &str) -> Result<std::fs::File, TrainError> {
        std::fs::create_dir_all(&self.dir).map_err(|e| Self::io(e, &self.dir))?;
        let mut meta = serde_json::to_value(cfg).expect("config serialises");
        meta["reward"] = serde_json::Value::String(reward_name.to_string());
        let path = self.dir.join("config.json");
        crate::atomic::write(
            &path,
            serde_json::to_string_pretty(&meta)
                .expect("json")
                .as_bytes(),
        )
        .map_err(|e| Self::io(e, &path))?;
        let log = self.dir.join("log.jsonl");
        std::fs::File::create(&log).map_err(|e| Self::io(e, &log))
    }

    fn checkpoint(&self, policy: &Policy) -> Result<(), TrainError> {
        let path = self.dir.join("policy.json");
        crate::atomic::write(
            &path,
            serde_json::to_string(policy)
                .expect("policy serialises")
                .as_bytes(),
        )
        .map_err(|e| Self::io(e, &path))
    }
}

struct Rollout {
    obs: Vec<f32>,
    actions: Vec<f32>,
    logp: Vec<f32>,
    values: Vec<f32>,
    rewards: Vec<f32>,
    ended: Vec<bool>,
}

fn gaussian_logp(a: &[f32], mu: &[f32], log_std: &[f32]) -> f32 {
    let mut s = 0.0;
    for j in 0..a.len() {
        let z = (a[j] - mu[j]) * (-log_std[j]).exp();
        s += -0.5 * z * z - log_std[j] - 0.5 * LOG_2PI;
    }
    s
}

/// One minibatch of PPO samples (advantages already normalised).
struct Minibatch<'a> {
    obs: &'a [f32],
    actions: &'a [f32],
    old_logp: &'a [f32],
    adv: &'a [f32],
    returns: &'a [f32],
}

/// Means of a minibatch's loss terms.
#[derive(Clone, Copy, Debug, Default)]
struct MbStats {
    policy: f64,
    value: f64,
    kl: f64,
    clipfrac: f64,
    entropy: f64,
    /// The loss the gradient is of: policy − ent_coef·entropy + vf_coef·value (read by the
    /// gradient test).
    #[cfg_attr(not(test), allow(dead_code))]
    loss: f64,
}

#[derive(Default)]
struct Scratch {
    actor: Cache,
    critic: Cache,
    d_mu: Vec<f32>,
    d_v: Vec<f32>,
}

/// The PPO loss of one minibatch; its gradient is added to `grad_actor` (actor weights, then
/// log-std) and `grad_critic`.
fn minibatch_loss(
    policy: &Policy,
    p: &PpoConfig,
    mb: &Minibatch<'_>,
    s: &mut Scratch,
    grad_actor: &mut [f32],
    grad_critic: &mut [f32],
) -> MbStats {
    let ad = policy.log_std.len();
    let b = mb.old_logp.len();
    policy.actor.forward(mb.obs, b, &mut s.actor);
    policy.critic.forward(mb.obs, b, &mut s.critic);
    s.d_mu.clear();
    s.d_mu.resize(b * ad, 0.0);
    s.d_v.clear();
    s.d_v.resize(b, 0.0);
    let inv_std: Vec<f32> = policy.log_std.iter().map(|l| (-l).exp()).collect();
    let off = policy.actor.len();
    let (mut pl, mut vl, mut kl, mut cf) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for r in 0..b {
        let a = &mb.actions[r * ad..(r + 1) * ad];
        let mu = &s.actor.output()[r * ad..(r + 1) * ad];
        let log_ratio = gaussian_logp(a, mu, &policy.log_std) - mb.old_logp[r];
        let ratio = log_ratio.exp();
        let av = mb.adv[r];
        let unclipped = -av * ratio;
        let clipped = -av * ratio.clamp(1.0 - p.clip, 1.0 + p.clip);
        pl += unclipped.max(clipped) as f64;
        kl += ((ratio - 1.0) - log_ratio) as f64;
        if (ratio - 1.0).abs() > p.clip {
            cf += 1.0;
        }
        // d(surrogate)/d(logp): −A·ratio where the unclipped term is the max, else 0.
        let d_logp = if unclipped >= clipped {
            -av * ratio / b as f32
        } else {
            0.0
        };
        if d_logp != 0.0 {
            for j in 0..ad {
                let z = (a[j] - mu[j]) * inv_std[j];
                s.d_mu[r * ad + j] = d_logp * z * inv_std[j];
                grad_actor[off + j] += d_logp * (z * z - 1.0);
            }
        }
        let err = s.critic.output()[r] - mb.returns[r];
        vl += 0.5 * (err as f64) * (err as f64);
        s.d_v[r] = p.vf_coef * err / b as f32;
    }
    for j in 0..ad {
        grad_actor[off + j] -= p.ent_coef;
    }
    let entropy: f64 = policy
        .log_std
        .iter()
        .map(|l| (*l + 0.5 * (LOG_2PI + 1.0)) as f64)
        .sum();
    policy
        .actor
        .backward(&mut s.actor, b, &s.d_mu, &mut grad_actor[..off]);
    policy
        .critic
        .backward(&mut s.critic, b, &s.d_v, grad_critic);
    let n = b as f64;
    MbStats {
        policy: pl / n,
        value: vl / n,
        kl: kl / n,
        clipfrac: cf / n,
        entropy,
        loss: pl / n - p.ent_coef as f64 * entropy + p.vf_coef as f64 * vl / n,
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
    cfg.check()?;
    let started = Instant::now();
    let mut task: Box<dyn Task> = sdkre_tasks::make(&cfg.task, cfg.envs, cfg.threads)?;
    let spec = task.spec().clone();
    let (e, od, ad) = (cfg.envs, spec.obs_width(), spec.act_dim);
    if reward.row_width() != spec.row_width() {
        return Err(TrainError::Config(format!(
            "the reward reads rows of {} values but {} rows have {}",
            reward.row_width(),
            cfg.task,
            spec.row_width()
        )));
    }
    let p = &cfg.ppo;
    let horizon = p.batch_steps / e;
    let n = p.batch_steps;
    let mb = n / p.minibatches;
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ 0x5d4e_0b5e_ed00_0001);
    let mut sizes = vec![od];
    sizes.extend(&p.hidden);
    let actor_sizes: Vec<usize> = sizes.iter().copied().chain([ad]).collect();
    let critic_sizes: Vec<usize> = sizes.iter().copied().chain([1]).collect();
    let mut policy = Policy {
        format: POLICY_FORMAT.into(),
        task: cfg.task.clone(),
        iteration: 0,
        env_steps: 0,
        actor: Mlp::new(&actor_sizes, 0.01, &mut rng),
        critic: Mlp::new(&critic_sizes, 1.0, &mut rng),
        log_std: vec![p.init_log_std; ad],
        obs_norm: p.normalize_obs.then(|| RunningNorm::new(od)),
        obs_clip: p.obs_clip,
    };
    let mut adam_actor = Adam::new(policy.actor.len() + ad);
    let mut adam_critic = Adam::new(policy.critic.len());
    let mut ret_norm = RunningNorm::new(1);
    let mut running_return = vec![0.0f32; e];

    let mut log_file = match files {
        Some(f) => Some(f.start(cfg, reward_name)?),
        None => None,
    };
    task.reset(cfg.seed);
    let units = reward.units().to_vec();
    let mut ro = Rollout {
        obs: vec![0.0; n * od],
        actions: vec![0.0; n * ad],
        logp: vec![0.0; n],
        values: vec![0.0; n],
        rewards: vec![0.0; n],
        ended: vec![false; n],
    };
    let (mut ac, mut cc) = (Cache::default(), Cache::default());
    let mut norm_obs = Vec::new();
    let mut actions = vec![0.0f32; e * ad];
    let mut sr = StepResult::default();
    let mut out = RewardOutput::default();
    let mut report_log = Vec::new();
    let iterations = cfg.iterations();
    let mut env_steps = 0u64;
    let mut adv = vec![0.0f32; n];
    let mut returns = vec![0.0f32; n];
    let mut order: Vec<usize> = (0..n).collect();
    let mut mb_obs = Vec::new();
    let (mut mb_act, mut mb_old, mut mb_adv, mut mb_ret) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut scratch = Scratch::default();
    let (mut truncated, mut boot, mut finals): (Vec<usize>, Vec<f32>, Vec<f32>) =
        (Vec::new(), Vec::new(), Vec::new());
    let mut grad_actor = vec![0.0f32; policy.actor.len() + ad];
    let mut grad_critic = vec![0.0f32; policy.critic.len()];

    for iteration in 1..=iterations {
        let it_start = Instant::now();
        let mut time = Timing::default();
        let mut total_sum = 0.0f64;
        let mut unit_sums = vec![0.0f64; units.len()];
        let mut episodes = 0u64;
        for t in 0..horizon {
            let t0 = Instant::now();
            let raw = task.observations();
            if let Some(nrm) = policy.obs_norm.as_mut() {
                nrm.update(raw, e);
            }
            policy.normalise(raw, &mut norm_obs);
            let base = t * e;
            ro.obs[base * od..(base + e) * od].copy_from_slice(&norm_obs);
            policy.actor.forward(&norm_obs, e, &mut ac);
            policy.critic.forward(&norm_obs, e, &mut cc);
            let mu = ac.output();
            for i in 0..e {
                for j in 0..ad {
                    let z: f32 = StandardNormal.sample(&mut rng);
                    actions[i * ad + j] = mu[i * ad + j] + policy.log_std[j].exp() * z;
                }
                ro.logp[base + i] = gaussian_logp(
                    &actions[i * ad..(i + 1) * ad],
                    &mu[i * ad..(i + 1) * ad],
                    &policy.log_std,
                );
                ro.values[base + i] = cc.output()[i];
            }
            ro.actions[base * ad..(base + e) * ad].copy_from_slice(&actions);
            time.policy += t0.elapsed().as_secs_f64();

            let t1 = Instant::now();
            task.step(&actions, &mut sr)?;
            time.physics += t1.elapsed().as_secs_f64();

            let t2 = Instant::now();
            reward
                .compute(&sr.rows, e, &mut out)
                .map_err(|source| TrainError::Reward {
                    iteration,
                    env_steps,
                    source,
                })?;
            time.reward += t2.elapsed().as_secs_f64();

            let t3 = Instant::now();
            let rw = spec.row_width();
            for i in 0..e {
                let r = out.total[i];
                total_sum += r as f64;
                running_return[i] = running_return[i] * p.gamma + r;
            }
            for (u, s) in unit_sums.iter_mut().enumerate() {
                *s += out.unit(u).iter().map(|v| *v as f64).sum::<f64>();
            }
            if p.scale_rewards {
                ret_norm.update(&running_return, e);
            }
            let scale = if p.scale_rewards {
                1.0 / ((ret_norm.var[0] + 1e-8).sqrt() as f32)
            } else {
                1.0
            };
            // Truncated episodes bootstrap from the value of their final (pre-reset) observation.
            truncated.clear();
            truncated.extend((0..e).filter(|&i| sr.dones[i] == Done::Truncated));
            boot.clear();
            boot.resize(e, 0.0);
            if !truncated.is_empty() {
                finals.clear();
                for &i in &truncated {
                    finals.extend_from_slice(&sr.rows[i * rw..i * rw + od]);
                }
                policy.normalise(&finals, &mut norm_obs);
                policy.critic.forward(&norm_obs, truncated.len(), &mut cc);
                for (k, &i) in truncated.iter().enumerate() {
                    boot[i] = cc.output()[k];
                }
            }
            for i in 0..e {
                let done = sr.dones[i] != Done::No;
                ro.rewards[base + i] = out.total[i] * scale + p.gamma * boot[i];
                ro.ended[base + i] = done;
                if done {
                    running_return[i] = 0.0;
                }
            }
            episodes += sr.episodes.len() as u64;
            time.policy += t3.elapsed().as_secs_f64();
        }
        env_steps += n as u64;

        // GAE over the rollout, bootstrapping from the value of the observation after it.
        let t4 = Instant::now();
        policy.normalise(task.observations(), &mut norm_obs);
        policy.critic.forward(&norm_obs, e, &mut cc);
        let last_values = cc.output().to_vec();
        let mut gae = vec![0.0f32; e];
        for t in (0..horizon).rev() {
            for i in 0..e {
                let k = t * e + i;
                let next_v = if t + 1 == horizon {
                    last_values[i]
                } else {
                    ro.values[k + e]
                };
                let nonterminal = if ro.ended[k] { 0.0 } else { 1.0 };
                let delta = ro.rewards[k] + p.gamma * next_v * nonterminal - ro.values[k];
                gae[i] = delta + p.gamma * p.gae_lambda * nonterminal * gae[i];
                adv[k] = gae[i];
                returns[k] = gae[i] + ro.values[k];
            }
        }

        let lr = if p.anneal_lr {
            p.learning_rate * (1.0 - (iteration - 1) as f32 / iterations as f32)
        } else {
            p.learning_rate
        };
        let (mut sum_pl, mut sum_vl, mut sum_ent, mut sum_kl, mut sum_cf, mut batches) =
            (0.0, 0.0, 0.0, 0.0, 0.0, 0.0f64);
        let before = (
            policy.actor.params.clone(),
            policy.log_std.clone(),
            policy.critic.params.clone(),
        );
        'epochs: for _ in 0..p.epochs {
            order.shuffle(&mut rng);
            let mut epoch_kl = 0.0;
            let mut epoch_batches = 0.0;
            for chunk in order.chunks(mb) {
                let b = chunk.len();
                mb_obs.clear();
                for &k in chunk {
                    mb_obs.extend_from_slice(&ro.obs[k * od..(k + 1) * od]);
                }
                let (mut a_mean, mut a_std) = (0.0f64, 0.0f64);
                if p.normalize_advantages {
                    a_mean = chunk.iter().map(|&k| adv[k] as f64).sum::<f64>() / b as f64;
                    a_std = (chunk
                        .iter()
                        .map(|&k| (adv[k] as f64 - a_mean).powi(2))
                        .sum::<f64>()
                        / b as f64)
                        .sqrt();
                }
                mb_act.clear();
                mb_old.clear();
                mb_adv.clear();
                mb_ret.clear();
                for &k in chunk {
                    mb_act.extend_from_slice(&ro.actions[k * ad..(k + 1) * ad]);
                    mb_old.push(ro.logp[k]);
                    mb_adv.push(if p.normalize_advantages {
                        ((adv[k] as f64 - a_mean) / (a_std + 1e-8)) as f32
                    } else {
                        adv[k]
                    });
                    mb_ret.push(returns[k]);
                }
                grad_actor.iter_mut().for_each(|g| *g = 0.0);
                grad_critic.iter_mut().for_each(|g| *g = 0.0);
                let batch = Minibatch {
                    obs: &mb_obs,
                    actions: &mb_act,
                    old_logp: &mb_old,
                    adv: &mb_adv,
                    returns: &mb_ret,
                };
                let st = minibatch_loss(
                    &policy,
                    p,
                    &batch,
                    &mut scratch,
                    &mut grad_actor,
                    &mut grad_critic,
                );
                let (pl, vl, kl, cf, ent) = (
                    st.policy * b as f64,
                    st.value * b as f64,
                    st.kl * b as f64,
                    st.clipfrac * b as f64,
                    st.entropy,
                );
                let grad_log_std_off = policy.actor.len();
                let norm = grad_actor
                    .iter()
                    .chain(&grad_critic)
                    .map(|g| (*g as f64) * (*g as f64))
                    .sum::<f64>()
                    .sqrt();
                if !norm.is_finite() {
                    policy.actor.params = before.0;
                    policy.log_std = before.1;
                    policy.critic.params = before.2;
                    return Err(TrainError::Diverged {
                        iteration,
                        what: "the gradient".into(),
                    });
                }
                if norm > p.max_grad_norm as f64 {
                    let s = (p.max_grad_norm as f64 / (norm + 1e-6)) as f32;
                    grad_actor
                        .iter_mut()
                        .chain(grad_critic.iter_mut())
                        .for_each(|g| *g *= s);
                }
                let mut actor_params: Vec<f32> = Vec::with_capacity(grad_actor.len());
                actor_params.extend_from_slice(&policy.actor.params);
                actor_params.extend_from_slice(&policy.log_std);
                adam_actor.step(&mut actor_params, &grad_actor, lr);
                policy
                    .log_std
                    .copy_from_slice(&actor_params[grad_log_std_off..]);
                actor_params.truncate(grad_log_std_off);
                policy.actor.params = actor_params;
                adam_critic.step(&mut policy.critic.params, &grad_critic, lr);
                sum_pl += pl / b as f64;
                sum_vl += vl / b as f64;
                sum_ent += ent;
                sum_kl += kl / b as f64;
                sum_cf += cf / b as f64;
                batches += 1.0;
                epoch_kl += kl / b as f64;
                epoch_batches += 1.0;
            }
            if let Some(target) = p.target_kl
                && epoch_kl / epoch_batches > target as f64
            {
                break 'epochs;
            }
        }
        if policy
            .actor
            .params
            .iter()
            .chain(&policy.critic.params)
            .chain(&policy.log_std)
            .any(|v| !v.is_finite())
        {
            policy.actor.params = before.0;
            policy.log_std = before.1;
            policy.critic.params = before.2;
            return Err(TrainError::Diverged {
                iteration,
                what: "the network weights".into(),
            });
        }
        let (mut vr, mut vres) = (0.0f64, 0.0f64);
        let rm = returns.iter().map(|r| *r as f64).sum::<f64>() / n as f64;
        let dm = returns
            .iter()
            .zip(&ro.values)
            .map(|(r, v)| (*r - *v) as f64)
            .sum::<f64>()
            / n as f64;
        for k in 0..n {
            vr += (returns[k] as f64 - rm).powi(2);
            vres += ((returns[k] - ro.values[k]) as f64 - dm).powi(2);
        }
        time.update = t4.elapsed().as_secs_f64();
        let samples = n as f64;
        let row = IterationLog {
            iteration,
            env_steps,
            tps: task.tps(),
            total_reward: total_sum / samples,
            units: units
                .iter()
                .cloned()
                .zip(unit_sums.iter().map(|s| s / samples))
                .collect(),
            losses: Losses {
                policy: sum_pl / batches,
                value: sum_vl / batches,
                entropy: sum_ent / batches,
            },
            approx_kl: sum_kl / batches,
            clipfrac: sum_cf / batches,
            explained_variance: if vr > 0.0 { 1.0 - vres / vr } else { 0.0 },
            fps: samples / it_start.elapsed().as_secs_f64().max(1e-9),
            episodes,
            action_std: policy.log_std.iter().map(|l| l.exp() as f64).sum::<f64>() / ad as f64,
            time,
        };
        policy.iteration = iteration;
        policy.env_steps = env_steps;
        if let (Some(f), Some(file)) = (files, log_file.as_mut()) {
            let line = serde_json::to_string(&row).expect("row serialises");
            writeln!(file, "{line}")
                .and_then(|_| file.flush())
                .map_err(|e| RunFiles::io(e, &f.dir.join("log.jsonl")))?;
            if iteration % cfg.checkpoint_every.max(1) as u64 == 0 || iteration == iterations {
                f.checkpoint(&policy)?;
            }
        }
        observe(&row);
        report_log.push(row);
    }
    Ok(TrainReport {
        log: report_log,
        policy,
        wall: started.elapsed().as_secs_f64(),
    })
}

/// The result of evaluating a policy.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlayReport {
    /// Task identifier.
    pub task: String,
    /// TPS of each finished episode.
    pub episodes: Vec<f64>,
    /// Their mean.
    pub tps: f64,
}

/// Runs `episodes` episodes of the policy's task with deterministic (mean) actions, one env per
/// episode, and reports their TPS.
pub fn play(policy: &Policy, episodes: usize, seed: u64) -> Result<PlayReport, TrainError> {
    let episodes = episodes.max(1);
    let mut task = sdkre_tasks::make(&policy.task, episodes, 1)?;
    let spec = task.spec().clone();
    if policy.actor.input() != spec.obs_width() || policy.actor.output() != spec.act_dim {
        return Err(TrainError::Config(format!(
            "the policy maps {} observations to {} actions but {} has {} and {}",
            policy.actor.input(),
            policy.actor.output(),
            spec.name,
            spec.obs_width(),
            spec.act_dim
        )));
    }
    task.reset(seed);
    let mut done = vec![None; episodes];
    let (mut scratch, mut cache, mut sr) = (Vec::new(), Cache::default(), StepResult::default());
    for _ in 0..=spec.max_episode_steps {
        let actions = policy.act_mean(task.observations(), episodes, &mut scratch, &mut cache);
        task.step(&actions, &mut sr)?;
        for &(env, tps) in &sr.episodes {
            done[env].get_or_insert(tps);
        }
        if done.iter().all(Option::is_some) {
            break;
        }
    }
    let eps: Vec<f64> = done.into_iter().map(|d| d.unwrap_or(f64::NAN)).collect();
    let tps = eps.iter().sum::<f64>() / eps.len() as f64;
    Ok(PlayReport {
        task: policy.task.clone(),
        episodes: eps,
        tps,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reward::RewardOutput;

    /// The native human reward, failing with `error` from call `fail_at` on.
    struct FailsLater {
        inner: Box<dyn RewardFn + Send>,
        calls: usize,
        fail_at: usize,
        error: RewardError,
    }

    impl RewardFn for FailsLater {
        fn units(&self) -> &[String] {
            self.inner.units()
        }
        fn row_width(&self) -> usize {
            self.inner.row_width()
        }
        fn compute(
            &mut self,
            obs: &[f32],
            n: usize,
            out: &mut RewardOutput,
        ) -> Result<(), RewardError> {
            self.calls += 1;
            if self.calls >= self.fail_at {
                return Err(self.error.clone());
            }
            self.inner.compute(obs, n, out)
        }
    }

    fn small() -> TrainConfig {
        TrainConfig {
            envs: 16,
            steps: 4 * 256,
            ppo: PpoConfig {
                batch_steps: 256,
                minibatches: 2,
                ..PpoConfig::default()
            },
            ..TrainConfig::default()
        }
    }

    #[test]
    fn a_reward_failing_mid_training_stops_it_with_the_log_so_far() {
        let dir = tempfile::tempdir().unwrap();
        let files = RunFiles {
            dir: dir.path().to_path_buf(),
        };
        // 16 calls per iteration: call 40 is in iteration 3.
        let mut r = FailsLater {
            inner: crate::native::human::native("cart-pole").unwrap(),
            calls: 0,
            fail_at: 40,
            error: RewardError::Stack,
        };
        let mut seen = 0;
        let e = train(&small(), &mut r, "test", Some(&files), &mut |_| seen += 1).unwrap_err();
        assert_eq!(e.category(), "stack");
        assert!(
            matches!(
                e,
                TrainError::Reward {
                    iteration: 3,
                    env_steps: 512,
                    ..
                }
            ),
            "{e}"
        );
        assert_eq!(seen, 2);
        let log = std::fs::read_to_string(dir.path().join("log.jsonl")).unwrap();
        assert_eq!(
            log.lines().count(),
            2,
            "the two finished iterations are kept"
        );
        assert!(
            crate::score::parse_log(&log).is_ok(),
            "the kept log is scoreable"
        );
    }

    #[test]
    fn configs_load_partially_and_inconsistent_ones_are_refused() {
        let c: TrainConfig = toml::from_str("envs = 32\n[ppo]\nepochs = 3\n").unwrap();
        assert_eq!((c.envs, c.ppo.epochs, c.ppo.clip), (32, 3, 0.2));
        assert!(
            toml::from_str::<TrainConfig>("[ppo]\nclipp = 0.1\n").is_err(),
            "unknown fields are refused"
        );
        let bad = TrainConfig {
            envs: 100,
            ..TrainConfig::default()
        };
        assert_eq!(bad.check().unwrap_err().category(), "config");
    }

    #[test]
    fn the_ppo_loss_gradient_matches_finite_differences() {
        use rand::Rng;
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let (od, ad, b) = (3, 2, 24);
        let policy = Policy {
            format: POLICY_FORMAT.into(),
            task: "t".into(),
            iteration: 0,
            env_steps: 0,
            actor: Mlp::new(&[od, 8, 8, ad], 1.0, &mut rng),
            critic: Mlp::new(&[od, 8, 8, 1], 1.0, &mut rng),
            log_std: vec![-0.3, 0.2],
            obs_norm: None,
            obs_clip: 10.0,
        };
        let obs: Vec<f32> = (0..b * od).map(|_| rng.random_range(-1.0..1.0)).collect();
        let actions: Vec<f32> = (0..b * ad).map(|_| rng.random_range(-1.5..1.5)).collect();
        let adv: Vec<f32> = (0..b).map(|_| rng.random_range(-1.0..1.0)).collect();
        let returns: Vec<f32> = (0..b).map(|_| rng.random_range(-2.0..2.0)).collect();
        // Old log-probabilities near the current ones, some far enough to be clipped.
        let mut cache = Cache::default();
        policy.actor.forward(&obs, b, &mut cache);
        let old_logp: Vec<f32> = (0..b)
            .map(|r| {
                let lp = gaussian_logp(
                    &actions[r * ad..(r + 1) * ad],
                    &cache.output()[r * ad..(r + 1) * ad],
                    &policy.log_std,
                );
                lp + if r % 4 == 0 { 0.6 } else { 0.05 }
            })
            .collect();
        let p = PpoConfig::default();
        let mb = Minibatch {
            obs: &obs,
            actions: &actions,
            old_logp: &old_logp,
            adv: &adv,
            returns: &returns,
        };
        let loss_of = |pol: &Policy| {
            let mut ga = vec![0.0; pol.actor.len() + ad];
            let mut gc = vec![0.0; pol.critic.len()];
            minibatch_loss(pol, &p, &mb, &mut Scratch::default(), &mut ga, &mut gc)
        };
        let mut ga = vec![0.0; policy.actor.len() + ad];
        let mut gc = vec![0.0; policy.critic.len()];
        let st = minibatch_loss(&policy, &p, &mb, &mut Scratch::default(), &mut ga, &mut gc);
        assert!(st.clipfrac > 0.0, "some samples must be clipped");
        let h = 2e-3f32;
        let mut worst = 0.0f64;
        for k in 0..ga.len() + gc.len() {
            let bump = |pol: &mut Policy, d: f32| {
                if k < pol.actor.len() {
                    pol.actor.params[k] += d;
                } else if k < pol.actor.len() + ad {
                    pol.log_std[k - pol.actor.len()] += d;
                } else {
                    pol.critic.params[k - pol.actor.len() - ad] += d;
                }
            };
            let (mut plus, mut minus) = (policy.clone(), policy.clone());
            bump(&mut plus, h);
            bump(&mut minus, -h);
            let fd = (loss_of(&plus).loss - loss_of(&minus).loss) / (2.0 * h as f64);
            let g = if k < ga.len() {
                ga[k]
            } else {
                gc[k - ga.len()]
            } as f64;
            worst = worst.max((fd - g).abs() / (1e-2 + fd.abs()));
        }
        assert!(worst < 0.05, "worst relative error {worst}");
    }

    #[test]
    fn log_probabilities_are_gaussian() {
        let lp = gaussian_logp(&[0.5, -1.0], &[0.0, 0.0], &[0.0, (2.0f32).ln()]);
        let want = -0.5 * 0.25 - 0.5 * LOG_2PI + (-0.5 * 0.25 - 2.0f32.ln() - 0.5 * LOG_2PI);
        assert!((lp - want).abs() < 1e-6);
    }

    #[test]
    fn training_improves_cart_pole_and_play_reproduces_it() {
        let cfg = TrainConfig {
            steps: 40 * 1024,
            envs: 32,
            ppo: PpoConfig {
                batch_steps: 1024,
                ..PpoConfig::default()
            },
            ..TrainConfig::default()
        };
        let mut r = crate::native::human::native("cart-pole").unwrap();
        let rep = train(&cfg, r.as_mut(), "human", None, &mut |_| {}).unwrap();
        let first = rep.log[0].tps;
        assert!(
            rep.final_tps() > 3.0 * first,
            "TPS {first} -> {}",
            rep.final_tps()
        );
        let p = play(&rep.policy, 4, 9).unwrap();
        assert!(p.tps > 2.0 * first, "play TPS {}", p.tps);
    }
}
