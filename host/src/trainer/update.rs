//! The PPO update: minibatch epochs over one rollout with the clipped surrogate, the value loss
//! and the entropy bonus, per-minibatch advantage normalisation, one global gradient-norm clip,
//! and Adam. An update that makes the gradient or the weights non-finite is discarded.

use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

use super::nn::{Adam, Cache};
use super::policy::{LOG_2PI, gaussian_logp};
use super::rollout::Rollout;
use super::{Losses, Policy, PpoConfig, TrainError};

/// One minibatch of PPO samples (advantages already normalised).
pub(super) struct Minibatch<'a> {
    obs: &'a [f32],
    actions: &'a [f32],
    old_logp: &'a [f32],
    adv: &'a [f32],
    returns: &'a [f32],
}

/// Means of a minibatch's loss terms.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct MbStats {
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
pub(super) struct Scratch {
    actor: Cache,
    critic: Cache,
    d_mu: Vec<f32>,
    d_v: Vec<f32>,
}

/// The PPO loss of one minibatch; its gradient is added to `grad_actor` (actor weights, then
/// log-std) and `grad_critic`.
pub(super) fn minibatch_loss(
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

/// The optimiser and the update's scratch buffers, kept across iterations.
pub(super) struct Optimiser {
    pub(super) adam_actor: Adam,
    pub(super) adam_critic: Adam,
    grad_actor: Vec<f32>,
    grad_critic: Vec<f32>,
    scratch: Scratch,
    order: Vec<usize>,
    mb_obs: Vec<f32>,
    mb_act: Vec<f32>,
    mb_old: Vec<f32>,
    mb_adv: Vec<f32>,
    mb_ret: Vec<f32>,
}

/// What an update adds to the training log.
pub(super) struct UpdateStats {
    /// Mean losses over the minibatches.
    pub(super) losses: Losses,
    /// Mean approximate KL between the old and the new policy.
    pub(super) approx_kl: f64,
    /// Fraction of samples whose ratio was clipped.
    pub(super) clipfrac: f64,
}

impl Optimiser {
    /// An optimiser for `policy`'s parameters (actor weights then log-std; critic) over batches
    /// of `n` samples.
    pub(super) fn new(policy: &Policy, n: usize) -> Optimiser {
        let ad = policy.log_std.len();
        Optimiser {
            adam_actor: Adam::new(policy.actor.len() + ad),
            adam_critic: Adam::new(policy.critic.len()),
            grad_actor: vec![0.0; policy.actor.len() + ad],
            grad_critic: vec![0.0; policy.critic.len()],
            scratch: Scratch::default(),
            order: (0..n).collect(),
            mb_obs: Vec::new(),
            mb_act: Vec::new(),
            mb_old: Vec::new(),
            mb_adv: Vec::new(),
            mb_ret: Vec::new(),
        }
    }

    /// `p.epochs` passes of minibatch steps over the rollout at learning rate `lr`.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn update(
        &mut self,
        policy: &mut Policy,
        p: &PpoConfig,
        ro: &Rollout,
        adv: &[f32],
        returns: &[f32],
        lr: f32,
        rng: &mut ChaCha8Rng,
        iteration: u64,
    ) -> Result<UpdateStats, TrainError> {
        let (od, ad) = (policy.actor.input(), policy.log_std.len());
        let mb = ro.logp.len() / p.minibatches;
        let (mut sum_pl, mut sum_vl, mut sum_ent, mut sum_kl, mut sum_cf, mut batches) =
            (0.0, 0.0, 0.0, 0.0, 0.0, 0.0f64);
        let before = (
            policy.actor.params.clone(),
            policy.log_std.clone(),
            policy.critic.params.clone(),
        );
        let restore = |policy: &mut Policy, what: &str| {
            policy.actor.params = before.0.clone();
            policy.log_std = before.1.clone();
            policy.critic.params = before.2.clone();
            TrainError::Diverged {
                iteration,
                what: what.into(),
            }
        };
        'epochs: for _ in 0..p.epochs {
            self.order.shuffle(rng);
            let mut epoch_kl = 0.0;
            let mut epoch_batches = 0.0;
            for c in 0..self.order.len().div_ceil(mb) {
                let chunk = &self.order[c * mb..((c + 1) * mb).min(self.order.len())];
                let b = chunk.len();
                self.mb_obs.clear();
                for &k in chunk {
                    self.mb_obs.extend_from_slice(&ro.obs[k * od..(k + 1) * od]);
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
                self.mb_act.clear();
                self.mb_old.clear();
                self.mb_adv.clear();
                self.mb_ret.clear();
                for &k in chunk {
                    self.mb_act
                        .extend_from_slice(&ro.actions[k * ad..(k + 1) * ad]);
                    self.mb_old.push(ro.logp[k]);
                    self.mb_adv.push(if p.normalize_advantages {
                        ((adv[k] as f64 - a_mean) / (a_std + 1e-8)) as f32
                    } else {
                        adv[k]
                    });
                    self.mb_ret.push(returns[k]);
                }
                self.grad_actor.iter_mut().for_each(|g| *g = 0.0);
                self.grad_critic.iter_mut().for_each(|g| *g = 0.0);
                let batch = Minibatch {
                    obs: &self.mb_obs,
                    actions: &self.mb_act,
                    old_logp: &self.mb_old,
                    adv: &self.mb_adv,
                    returns: &self.mb_ret,
                };
                let st = minibatch_loss(
                    policy,
                    p,
                    &batch,
                    &mut self.scratch,
                    &mut self.grad_actor,
                    &mut self.grad_critic,
                );
                let norm = self
                    .grad_actor
                    .iter()
                    .chain(&self.grad_critic)
                    .map(|g| (*g as f64) * (*g as f64))
                    .sum::<f64>()
                    .sqrt();
                if !norm.is_finite() {
                    return Err(restore(policy, "the gradient"));
                }
                if norm > p.max_grad_norm as f64 {
                    let s = (p.max_grad_norm as f64 / (norm + 1e-6)) as f32;
                    self.grad_actor
                        .iter_mut()
                        .chain(self.grad_critic.iter_mut())
                        .for_each(|g| *g *= s);
                }
                self.step(policy, lr);
                sum_pl += st.policy;
                sum_vl += st.value;
                sum_ent += st.entropy;
                sum_kl += st.kl;
                sum_cf += st.clipfrac;
                batches += 1.0;
                epoch_kl += st.kl;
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
            return Err(restore(policy, "the network weights"));
        }
        Ok(UpdateStats {
            losses: Losses {
                policy: sum_pl / batches,
                value: sum_vl / batches,
                entropy: sum_ent / batches,
            },
            approx_kl: sum_kl / batches,
            clipfrac: sum_cf / batches,
        })
    }

    /// One Adam step of the actor (weights and log-std together) and the critic.
    fn step(&mut self, policy: &mut Policy, lr: f32) {
        let off = policy.actor.len();
        let mut actor_params: Vec<f32> = Vec::with_capacity(self.grad_actor.len());
        actor_params.extend_from_slice(&policy.actor.params);
        actor_params.extend_from_slice(&policy.log_std);
        self.adam_actor
            .step(&mut actor_params, &self.grad_actor, lr);
        policy.log_std.copy_from_slice(&actor_params[off..]);
        actor_params.truncate(off);
        policy.actor.params = actor_params;
        self.adam_critic
            .step(&mut policy.critic.params, &self.grad_critic, lr);
    }
}

/// 1 − Var(returns − values) / Var(returns): how much of the value targets the critic explains.
pub(super) fn explained_variance(returns: &[f32], values: &[f32]) -> f64 {
    let n = returns.len() as f64;
    let rm = returns.iter().map(|r| *r as f64).sum::<f64>() / n;
    let dm = returns
        .iter()
        .zip(values)
        .map(|(r, v)| (*r - *v) as f64)
        .sum::<f64>()
        / n;
    let (mut vr, mut vres) = (0.0f64, 0.0f64);
    for (r, v) in returns.iter().zip(values) {
        vr += (*r as f64 - rm).powi(2);
        vres += ((*r - *v) as f64 - dm).powi(2);
    }
    if vr > 0.0 { 1.0 - vres / vr } else { 0.0 }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trainer::POLICY_FORMAT;
    use crate::trainer::nn::Mlp;
    use rand::SeedableRng;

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
    fn explained_variance_is_one_for_a_perfect_critic_and_zero_for_a_constant_one() {
        let r = [1.0, 2.0, 4.0, -1.0];
        assert!((explained_variance(&r, &r) - 1.0).abs() < 1e-12);
        let mean = [1.5; 4];
        assert!(explained_variance(&r, &mean).abs() < 1e-12);
        assert_eq!(explained_variance(&[3.0; 4], &[0.0; 4]), 0.0);
    }
}
