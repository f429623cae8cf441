//! The policy: a Gaussian over actions whose mean is the actor network and whose log standard
//! deviation is state-independent, with the critic and the observation normaliser beside it, as
//! `policy.json` holds it; and [`play`], which runs it with deterministic actions.
//!
//! Actor and critic are separate networks (cleanrl's layout, the default), or two linear heads
//! on one shared trunk (rl_games' `separate: False`, which IsaacGymEnvs' tasks use): the trunk's
//! every layer is activated, and its gradient is the sum of both heads'. With value
//! normalisation the critic predicts values in the units of a running mean and variance of the
//! value targets; [`Policy::values`] gives them back in reward units.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::TrainError;
use super::nn::{Activation, Cache, Mlp};
use super::norm::RunningNorm;
use crate::reward::{RewardFn, RewardOutput};
use sdkre_tasks::{Done, StepResult};

/// ln(2π).
pub(super) const LOG_2PI: f32 = 1.837_877_1;

/// Log-density of action `a` under a diagonal Gaussian with mean `mu` and log-std `log_std`.
pub(super) fn gaussian_logp(a: &[f32], mu: &[f32], log_std: &[f32]) -> f32 {
    let mut s = 0.0;
    for j in 0..a.len() {
        let z = (a[j] - mu[j]) * (-log_std[j]).exp();
        s += -0.5 * z * z - log_std[j] - 0.5 * LOG_2PI;
    }
    s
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
    /// The actor network (outputs action means): from the observation, or the head on the
    /// shared trunk.
    pub actor: Mlp,
    /// The critic network: from the observation, or the head on the shared trunk.
    pub critic: Mlp,
    /// The shared trunk under both heads, when actor and critic share one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trunk: Option<Mlp>,
    /// Running statistics of the value targets, when values are normalised: the critic's output
    /// is in their units.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub value_norm: Option<RunningNorm>,
    /// Log standard deviation per action dimension.
    pub log_std: Vec<f32>,
    /// Observation normaliser (identity when normalisation is off).
    pub obs_norm: Option<RunningNorm>,
    /// Clip of normalised observations.
    pub obs_clip: f32,
}

/// The checkpoint format tag.
pub const POLICY_FORMAT: &str = "sdkre-policy-v1";

/// The activations of one forward pass of the policy's networks.
#[derive(Clone, Debug, Default)]
pub struct Caches {
    pub(super) trunk: Cache,
    pub(super) actor: Cache,
    pub(super) critic: Cache,
    d_feat: Vec<f32>,
    d_feat_critic: Vec<f32>,
}

impl Caches {
    /// Action means of the last forward pass.
    pub fn mu(&self) -> &[f32] {
        self.actor.output()
    }

    /// Critic outputs of the last forward pass with the critic (normalised units when values
    /// are normalised).
    pub fn value_out(&self) -> &[f32] {
        self.critic.output()
    }
}

/// `sqrt(var + ε)` of a value normaliser (rl_games' ε).
fn value_scale(n: &RunningNorm) -> f64 {
    (n.var[0] + 1e-5).sqrt()
}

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

    /// Observations the networks take.
    pub fn obs_width(&self) -> usize {
        self.trunk.as_ref().unwrap_or(&self.actor).input()
    }

    /// Action means for `n` rows of normalised observations `x` (`c.mu()`).
    pub fn forward_actor(&self, x: &[f32], n: usize, c: &mut Caches) {
        match &self.trunk {
            Some(t) => {
                t.forward(x, n, &mut c.trunk);
                self.actor.forward(c.trunk.output(), n, &mut c.actor);
            }
            None => self.actor.forward(x, n, &mut c.actor),
        }
    }

    /// Action means and critic outputs for `n` rows of normalised observations `x`.
    pub fn forward(&self, x: &[f32], n: usize, c: &mut Caches) {
        self.forward_actor(x, n, c);
        match &self.trunk {
            Some(_) => self.critic.forward(c.trunk.output(), n, &mut c.critic),
            None => self.critic.forward(x, n, &mut c.critic),
        }
    }

    /// Critic outputs only (the trunk is run when it is shared).
    pub fn forward_critic(&self, x: &[f32], n: usize, c: &mut Caches) {
        match &self.trunk {
            Some(t) => {
                t.forward(x, n, &mut c.trunk);
                self.critic.forward(c.trunk.output(), n, &mut c.critic);
            }
            None => self.critic.forward(x, n, &mut c.critic),
        }
    }

    /// The last forward pass's values in reward units (de-normalised when values are
    /// normalised), into `out`.
    pub fn values(&self, c: &Caches, out: &mut Vec<f32>) {
        out.clear();
        match &self.value_norm {
            Some(n) => {
                let (m, s) = (n.mean[0], value_scale(n));
                out.extend(c.critic.output().iter().map(|v| (*v as f64 * s + m) as f32));
            }
            None => out.extend_from_slice(c.critic.output()),
        }
    }

    /// `v` in the critic's output units: normalised by the value statistics, or as it is.
    pub fn to_value_units(&self, v: f32) -> f32 {
        match &self.value_norm {
            Some(n) => ((v as f64 - n.mean[0]) / value_scale(n)) as f32,
            None => v,
        }
    }

    /// Adds the gradients of a loss with output gradients `d_mu` (action means) and `d_v`
    /// (critic outputs) of the last [`Policy::forward`]: actor weights into `grad_actor`, critic
    /// weights into `grad_critic`, and the shared trunk's into `grad_trunk` (empty when there is
    /// none).
    #[allow(clippy::too_many_arguments)]
    pub(super) fn backward(
        &self,
        c: &mut Caches,
        n: usize,
        d_mu: &[f32],
        d_v: &[f32],
        grad_actor: &mut [f32],
        grad_critic: &mut [f32],
        grad_trunk: &mut [f32],
    ) {
        match &self.trunk {
            None => {
                self.actor.backward(&mut c.actor, n, d_mu, grad_actor);
                self.critic.backward(&mut c.critic, n, d_v, grad_critic);
            }
            Some(t) => {
                self.actor
                    .backward_input(&mut c.actor, n, d_mu, grad_actor, &mut c.d_feat);
                self.critic.backward_input(
                    &mut c.critic,
                    n,
                    d_v,
                    grad_critic,
                    &mut c.d_feat_critic,
                );
                c.d_feat
                    .iter_mut()
                    .zip(&c.d_feat_critic)
                    .for_each(|(a, b)| *a += b);
                t.backward(&mut c.trunk, n, &c.d_feat, grad_trunk);
            }
        }
    }

    /// The trunk's parameter count (0 when actor and critic are separate).
    pub fn trunk_len(&self) -> usize {
        self.trunk.as_ref().map_or(0, Mlp::len)
    }

    /// The hidden layers' activation.
    pub fn activation(&self) -> Activation {
        self.trunk.as_ref().unwrap_or(&self.actor).activation
    }

    /// Deterministic actions (the Gaussian means) for `n` rows of raw observations.
    pub fn act_mean(
        &self,
        raw: &[f32],
        n: usize,
        scratch: &mut Vec<f32>,
        caches: &mut Caches,
    ) -> Vec<f32> {
        self.normalise(raw, scratch);
        self.forward_actor(scratch, n, caches);
        caches.mu().to_vec()
    }

    /// Whether the networks fit `spec`'s observations and actions.
    pub fn fits(&self, spec: &sdkre_tasks::TaskSpec) -> Result<(), TrainError> {
        if self.obs_width() != spec.obs_width() || self.actor.output() != spec.act_dim {
            return Err(TrainError::Config(format!(
                "the policy maps {} observations to {} actions but {} has {} and {}",
                self.obs_width(),
                self.actor.output(),
                spec.name,
                spec.obs_width(),
                spec.act_dim
            )));
        }
        Ok(())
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

/// The result of evaluating a policy.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlayReport {
    /// Task identifier.
    pub task: String,
    /// TPS of each finished episode.
    pub episodes: Vec<f64>,
    /// Their mean (NaN when none finished).
    pub tps: f64,
    /// Episodes cut short by a physics blow-up, which do not count.
    #[serde(default)]
    pub blown_up: usize,
    /// Control steps of each finished episode (in the order of `episodes`).
    #[serde(default)]
    pub lengths: Vec<u32>,
    /// With a reward to score by ([`play_scored`]): the mean per step of its total (`total`) and
    /// of each unit over the counted episodes.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub units: BTreeMap<String, f64>,
}

/// The reward rows a policy visits with deterministic actions: `envs` environments reset with
/// `seed`, `steps` steps (environments that end are reset and go on).
pub fn rollout_rows(
    policy: &Policy,
    envs: usize,
    steps: usize,
    seed: u64,
) -> Result<Vec<f32>, TrainError> {
    let mut task = sdkre_tasks::make(&policy.task, envs, 1)?;
    policy.fits(task.spec())?;
    task.reset(seed);
    let (mut scratch, mut cache, mut sr) = (Vec::new(), Caches::default(), StepResult::default());
    let mut rows = Vec::new();
    for _ in 0..steps {
        let actions = policy.act_mean(task.observations(), envs, &mut scratch, &mut cache);
        task.step(&actions, &mut sr)?;
        rows.extend_from_slice(&sr.rows);
    }
    Ok(rows)
}

/// Runs `episodes` episodes of the policy's task with deterministic (mean) actions, one env per
/// episode, and reports their TPS.
pub fn play(policy: &Policy, episodes: usize, seed: u64) -> Result<PlayReport, TrainError> {
    play_inner(policy, episodes, seed, None)
}

/// [`play`], with `reward` computed on every step of the episodes that count: the report's
/// `units` hold the mean per step of its total and of each unit. A reward used this way is a
/// metric (a rotation distance, a height), not what the policy trained on.
pub fn play_scored(
    policy: &Policy,
    episodes: usize,
    seed: u64,
    reward: &mut dyn RewardFn,
) -> Result<PlayReport, TrainError> {
    play_inner(policy, episodes, seed, Some(reward))
}

fn play_inner(
    policy: &Policy,
    episodes: usize,
    seed: u64,
    mut reward: Option<&mut dyn RewardFn>,
) -> Result<PlayReport, TrainError> {
    let episodes = episodes.max(1);
    let mut task = sdkre_tasks::make(&policy.task, episodes, 1)?;
    let spec = task.spec().clone();
    policy.fits(&spec)?;
    if let Some(r) = &reward
        && r.row_width() != spec.row_width()
    {
        return Err(TrainError::Config(format!(
            "the reward reads rows of {} values but {} has {}",
            r.row_width(),
            spec.name,
            spec.row_width()
        )));
    }
    task.reset(seed);
    let mut done = vec![None; episodes];
    let n_units = reward.as_ref().map_or(0, |r| r.units().len());
    // Per env: the sums of the total and each unit over its episode's steps.
    let mut sums = vec![vec![0.0f64; n_units + 1]; episodes];
    let mut out = RewardOutput::default();
    let (mut scratch, mut cache, mut sr) = (Vec::new(), Caches::default(), StepResult::default());
    for step in 0..=spec.max_episode_steps {
        let actions = policy.act_mean(task.observations(), episodes, &mut scratch, &mut cache);
        task.step(&actions, &mut sr)?;
        if let Some(r) = reward.as_deref_mut() {
            r.compute(&sr.rows, episodes, &mut out)
                .map_err(|source| TrainError::Reward {
                    iteration: policy.iteration,
                    env_steps: u64::from(step) * episodes as u64,
                    source,
                })?;
            for (env, s) in sums.iter_mut().enumerate() {
                if done[env].is_some() {
                    continue;
                }
                s[0] += f64::from(out.total[env]);
                for u in 0..n_units {
                    s[u + 1] += f64::from(out.unit(u)[env]);
                }
            }
        }
        for &(env, tps) in &sr.episodes {
            done[env].get_or_insert((tps, step + 1));
        }
        // An env reset without a finished episode blew up: its sums so far are dropped.
        for (env, s) in sums.iter_mut().enumerate() {
            if done[env].is_none() && sr.dones[env] != Done::No {
                s.iter_mut().for_each(|v| *v = 0.0);
            }
        }
        if done.iter().all(Option::is_some) {
            break;
        }
    }
    // An env whose physics blew up was reset and its episode dropped; it may not have
    // finished another within the steps run.
    let eps: Vec<f64> = done.iter().flatten().map(|d| d.0).collect();
    let tps = eps.iter().sum::<f64>() / eps.len() as f64;
    let mut units = BTreeMap::new();
    if let Some(r) = &reward {
        let steps: u32 = done.iter().flatten().map(|d| d.1).sum();
        let names = std::iter::once("total".to_string()).chain(r.units().iter().cloned());
        for (u, name) in names.enumerate() {
            let sum: f64 = (0..episodes)
                .filter(|&e| done[e].is_some())
                .map(|e| sums[e][u])
                .sum();
            units.insert(name, sum / f64::from(steps.max(1)));
        }
    }
    Ok(PlayReport {
        task: policy.task.clone(),
        blown_up: episodes - eps.len(),
        lengths: done.iter().flatten().map(|d| d.1).collect(),
        episodes: eps,
        tps,
        units,
    })
}
