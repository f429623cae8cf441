//! Training settings as data: PPO's hyper-parameters with cleanrl's names and the SD-KRE paper's
//! Table 3 defaults, and one run's task, environments, budget and seed. Any subset loads from a
//! TOML or JSON file; unknown keys are refused.

use serde::{Deserialize, Serialize};

use super::TrainError;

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
    /// Also write the log as TensorBoard event files (`DIR/tb/`) when the run has a directory.
    pub tensorboard: bool,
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
            tensorboard: true,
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

#[cfg(test)]
mod tests {
    use super::*;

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
}
