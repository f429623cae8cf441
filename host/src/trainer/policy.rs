//! The policy: a Gaussian over actions whose mean is the actor network and whose log standard
//! deviation is state-independent, with the critic and the observation normaliser beside it, as
//! `policy.json` holds it; and [`play`], which runs it with deterministic actions.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::TrainError;
use super::nn::{Cache, Mlp};
use super::norm::RunningNorm;
use sdkre_tasks::StepResult;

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

    /// Whether the networks fit `spec`'s observations and actions.
    pub fn fits(&self, spec: &sdkre_tasks::TaskSpec) -> Result<(), TrainError> {
        if self.actor.input() != spec.obs_width() || self.actor.output() != spec.act_dim {
            return Err(TrainError::Config(format!(
                "the policy maps {} observations to {} actions but {} has {} and {}",
                self.actor.input(),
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
    let (mut scratch, mut cache, mut sr) = (Vec::new(), Cache::default(), StepResult::default());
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
    let episodes = episodes.max(1);
    let mut task = sdkre_tasks::make(&policy.task, episodes, 1)?;
    let spec = task.spec().clone();
    policy.fits(&spec)?;
    task.reset(seed);
    let mut done = vec![None; episodes];
    let (mut scratch, mut cache, mut sr) = (Vec::new(), Cache::default(), StepResult::default());
    for step in 0..=spec.max_episode_steps {
        let actions = policy.act_mean(task.observations(), episodes, &mut scratch, &mut cache);
        task.step(&actions, &mut sr)?;
        for &(env, tps) in &sr.episodes {
            done[env].get_or_insert((tps, step + 1));
        }
        if done.iter().all(Option::is_some) {
            break;
        }
    }
    // An env whose physics blew up was reset and its episode dropped; it may not have
    // finished another within the steps run.
    let eps: Vec<f64> = done.iter().flatten().map(|d| d.0).collect();
    let tps = eps.iter().sum::<f64>() / eps.len() as f64;
    Ok(PlayReport {
        task: policy.task.clone(),
        blown_up: episodes - eps.len(),
        lengths: done.iter().flatten().map(|d| d.1).collect(),
        episodes: eps,
        tps,
    })
}
