//! Training settings as data: PPO's hyper-parameters with cleanrl's names and the SD-KRE paper's
//! Table 3 defaults, and one run's task, environments, budget and seed. Any subset loads from a
//! TOML or JSON file; unknown keys are refused.
//!
//! Beside cleanrl's PPO, what rl_games' `a2c_continuous` (IsaacGymEnvs' trainer) has, each off by
//! default so the paper's settings stay the defaults; rl_games' names in brackets:
//! - `normalize_value` (`normalize_value`): value targets and predictions in running mean/std
//!   units, de-normalised for GAE;
//! - `clip_value` (`clip_value`, with `e_clip`): the value loss is the larger of the plain and
//!   the clipped squared error, the prediction clipped to within `clip` of the rollout's;
//! - `lr_schedule = "adaptive"` (`lr_schedule: adaptive`): the learning rate is divided by 1.5
//!   when the KL exceeds twice `kl_threshold` and multiplied by 1.5 when it is below half, within
//!   `[lr_min, lr_max]`, after every minibatch (`kl_every = "minibatch"`, rl_games'
//!   `schedule_type: legacy`) or after every epoch on its mean KL (`"epoch"`, `standard`). The KL
//!   is rl_games': KL(new ‖ old) of the two diagonal Gaussians, summed over actions and averaged
//!   over the minibatch, where old is the policy that last saw those samples (the rollout's in the
//!   first epoch);
//! - `activation = "elu"` (`activation: elu`); `shared = true` (`separate: False`): one trunk with
//!   a linear actor head and a linear critic head;
//! - `bounds_loss_coef` (`bounds_loss_coef`): `Σ_a relu(μ − 1.1)² + relu(−1.1 − μ)²`, batch mean;
//! - `vf_coef` is rl_games' `critic_coef`: both weigh `½ (v − R)²`;
//! - `learn_log_std = false` keeps the log-std at `init_log_std` (rl_games' `fixed_sigma` means a
//!   learnt state-independent log-std, which is this crate's default);
//! - `max_grad_norm = inf` turns gradient clipping off (rl_games' `truncate_grads: False`).

use serde::{Deserialize, Serialize};

use super::TrainError;
use super::nn::Activation;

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
    /// Global gradient-norm clip (`inf` turns it off; JSON, which has no infinity, writes the
    /// string `"inf"`).
    #[serde(with = "maybe_inf")]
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
    /// How the learning rate changes over the run (`linear` follows `anneal_lr`).
    pub lr_schedule: LrSchedule,
    /// The KL the adaptive schedule aims at.
    pub kl_threshold: f32,
    /// When the adaptive schedule adjusts the rate.
    pub kl_every: KlEvery,
    /// The adaptive schedule's lowest rate.
    pub lr_min: f32,
    /// The adaptive schedule's highest rate.
    pub lr_max: f32,
    /// Value targets and predictions in running mean/std units.
    pub normalize_value: bool,
    /// Clip the value prediction to within `clip` of the rollout's (normalised units when values
    /// are normalised).
    pub clip_value: bool,
    /// Hidden layers' activation.
    pub activation: Activation,
    /// One shared trunk (`hidden`) with linear actor and critic heads, instead of two networks.
    pub shared: bool,
    /// Coefficient of the loss on action means outside ±1.1.
    pub bounds_loss_coef: f32,
    /// Learn the log-std (else it stays at `init_log_std`).
    pub learn_log_std: bool,
}

/// How the learning rate changes over a run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LrSchedule {
    /// Linear to zero over the run when `anneal_lr` (the default), else constant.
    #[default]
    Linear,
    /// The start value throughout.
    Constant,
    /// Adjusted by the KL of each minibatch or epoch (see the module docs).
    Adaptive,
}

/// When the adaptive schedule looks at the KL.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum KlEvery {
    /// After every minibatch, on its KL (rl_games' `schedule_type: legacy`).
    Minibatch,
    /// After every epoch, on the mean KL of its minibatches (rl_games' `standard`).
    #[default]
    Epoch,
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
            lr_schedule: LrSchedule::Linear,
            kl_threshold: 0.008,
            kl_every: KlEvery::Epoch,
            lr_min: 1e-6,
            lr_max: 1e-2,
            normalize_value: false,
            clip_value: false,
            activation: Activation::Tanh,
            shared: false,
            bounds_loss_coef: 0.0,
            learn_log_std: true,
        }
    }
}

impl PpoConfig {
    /// The learning rate of update `iteration` (from 1) of `iterations` under a fixed schedule;
    /// the adaptive schedule starts at `learning_rate` and is kept by the optimiser.
    pub fn scheduled_lr(&self, iteration: u64, iterations: u64) -> f32 {
        match self.lr_schedule {
            LrSchedule::Linear if self.anneal_lr => {
                self.learning_rate * (1.0 - (iteration - 1) as f32 / iterations as f32)
            }
            _ => self.learning_rate,
        }
    }

    /// The adaptive rule: the rate after an update whose KL was `kl`.
    pub fn adapt_lr(&self, lr: f32, kl: f64) -> f32 {
        let t = self.kl_threshold as f64;
        if kl > 2.0 * t {
            (lr / 1.5).max(self.lr_min)
        } else if kl < 0.5 * t {
            (lr * 1.5).min(self.lr_max)
        } else {
            lr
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
        if p.lr_schedule == LrSchedule::Adaptive
            && !(p.kl_threshold > 0.0 && p.lr_min > 0.0 && p.lr_min <= p.lr_max)
        {
            return bad(format!(
                "the adaptive schedule needs kl_threshold > 0 and 0 < lr_min <= lr_max (got {}, {}, {})",
                p.kl_threshold, p.lr_min, p.lr_max
            ));
        }
        if p.max_grad_norm.is_nan() || p.max_grad_norm <= 0.0 {
            return bad("max_grad_norm must be positive (inf turns clipping off)".into());
        }
        Ok(())
    }

    /// Update iterations the run will make.
    pub fn iterations(&self) -> u64 {
        (self.steps / self.ppo.batch_steps as u64).max(1)
    }
}

/// An `f32` that may be infinite, in formats with and without infinity: written as a number when
/// finite and as `"inf"` otherwise; read from a number, `"inf"`, or `null` (what serde_json
/// wrote for infinity before, so older `config.json` files resume).
mod maybe_inf {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &f32, s: S) -> Result<S::Ok, S::Error> {
        if v.is_infinite() && *v > 0.0 {
            s.serialize_str("inf")
        } else {
            s.serialize_f32(*v)
        }
    }

    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Repr {
        Num(f32),
        Text(String),
        Null(()),
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f32, D::Error> {
        match Repr::deserialize(d)? {
            Repr::Num(v) => Ok(v),
            Repr::Null(()) => Ok(f32::INFINITY),
            Repr::Text(t) if matches!(t.as_str(), "inf" | "+inf" | "infinity") => Ok(f32::INFINITY),
            Repr::Text(t) => Err(serde::de::Error::custom(format!(
                "`{t}` is not a number (write a number, or inf for none)"
            ))),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_infinite_grad_norm_round_trips_through_json_and_toml() {
        let c: TrainConfig = toml::from_str("[ppo]\nmax_grad_norm = inf\n").unwrap();
        assert_eq!(c.ppo.max_grad_norm, f32::INFINITY);
        let json = serde_json::to_string(&c).unwrap();
        assert!(json.contains("\"max_grad_norm\":\"inf\""), "{json}");
        let back: TrainConfig = serde_json::from_str(&json).unwrap();
        assert_eq!(back, c);
        // A config.json written before (serde_json turns infinity into null) still loads.
        let old = json.replace("\"inf\"", "null");
        let back: TrainConfig = serde_json::from_str(&old).unwrap();
        assert_eq!(back.ppo.max_grad_norm, f32::INFINITY);
        let finite: TrainConfig = serde_json::from_str(r#"{"ppo":{"max_grad_norm":0.5}}"#).unwrap();
        assert_eq!(finite.ppo.max_grad_norm, 0.5);
        assert_eq!(
            toml::from_str::<TrainConfig>(&toml::to_string(&finite).unwrap()).unwrap(),
            finite
        );
        let e = serde_json::from_str::<TrainConfig>(r#"{"ppo":{"max_grad_norm":"big"}}"#);
        assert!(e.is_err());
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
}
