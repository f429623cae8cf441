//! One training in progress: everything a run carries from iteration to iteration (the task's
//! environments, the policy, the optimiser, the reward scaler, the random stream, the log and
//! its files), advanced as far as asked. [`super::train`] advances a session to the end of its
//! budget at once; a budget-aware search advances many to a rung, keeps the best and advances
//! those further, and a session advanced in steps gives exactly the rows of one advanced at once
//! (the learning-rate schedule is the whole budget's either way).

use std::fs::File;
use std::io::Write;
use std::time::Instant;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::nn::Mlp;
use super::rollout::{Collector, Rollout};
use super::update::{self, Optimiser};
use super::{
    IterationLog, Policy, RunFiles, TrainConfig, TrainError, TrainReport, gae, resume, tensorboard,
};
use crate::reward::RewardFn;
use sdkre_tasks::Task;

/// A training in progress.
pub struct Session {
    cfg: TrainConfig,
    files: Option<RunFiles>,
    started: Instant,
    task: Box<dyn Task>,
    policy: Policy,
    optimiser: Optimiser,
    collector: Collector,
    ro: Rollout,
    adv: Vec<f32>,
    returns: Vec<f32>,
    units: Vec<String>,
    log: Vec<IterationLog>,
    log_file: Option<File>,
    events: Option<tensorboard::Events>,
    env_steps: u64,
    rng: ChaCha8Rng,
}

impl Session {
    /// A new training of `cfg` with `reward`, writing into `files` when given; nothing is run
    /// until [`Session::advance`].
    pub fn new(
        cfg: &TrainConfig,
        reward: &dyn RewardFn,
        reward_name: &str,
        files: Option<&RunFiles>,
    ) -> Result<Session, TrainError> {
        Session::start(cfg, reward, reward_name, files, None)
    }

    /// A new training of `cfg` with `reward` (or one resumed from its checkpoint), writing into
    /// `files` when given.
    pub(super) fn start(
        cfg: &TrainConfig,
        reward: &dyn RewardFn,
        reward_name: &str,
        files: Option<&RunFiles>,
        resumed: Option<resume::TrainState>,
    ) -> Result<Session, TrainError> {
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
        let n = p.batch_steps;
        let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ 0x5d4e_0b5e_ed00_0001);
        let mut policy = Policy::new(cfg, od, ad, &mut rng);
        let mut optimiser = Optimiser::new(&policy, n, cfg.threads, p.learning_rate);
        let mut collector = Collector::new(e, od, ad, spec.row_width());
        let units = reward.units().to_vec();
        let mut log = Vec::new();
        let mut log_file = None;
        match resumed {
            None => {
                if let Some(f) = files {
                    log_file = Some(f.start(cfg, reward_name)?);
                }
                task.reset(cfg.seed);
            }
            Some(s) => {
                let shapes = |a: &Mlp, b: &Mlp| a.input() == b.input() && a.len() == b.len();
                let trunks = match (&s.policy.trunk, &policy.trunk) {
                    (None, None) => true,
                    (Some(a), Some(b)) => shapes(a, b),
                    _ => false,
                };
                if !shapes(&s.policy.actor, &policy.actor)
                    || !shapes(&s.policy.critic, &policy.critic)
                    || !trunks
                {
                    return Err(TrainError::Config(
                        "the checkpoint's networks do not match the run's config".into(),
                    ));
                }
                let f = files.expect("a resumed run has its directory");
                let (file, kept) = f.reopen(s.policy.iteration)?;
                if let Some(row) = kept.last()
                    && !row.units.keys().eq(sorted(&units).iter())
                {
                    return Err(TrainError::Config(format!(
                        "the reward's units ({}) are not the run's ({})",
                        units.join(", "),
                        row.units.keys().cloned().collect::<Vec<_>>().join(", ")
                    )));
                }
                log_file = Some(file);
                log = kept;
                optimiser.adam_actor = s.adam_actor;
                optimiser.adam_critic = s.adam_critic;
                if s.adam_trunk.is_some() {
                    optimiser.adam_trunk = s.adam_trunk;
                }
                if let Some(lr) = s.lr {
                    optimiser.lr = lr;
                }
                collector.running_return = s.running_return;
                collector.ret_norm = s.ret_norm;
                rng = s.rng.restore()?;
                policy = s.policy;
                // Fresh episodes, on seeds no earlier start of the run used.
                task.reset(cfg.seed ^ policy.iteration.wrapping_mul(0x9e37_79b9_7f4a_7c15));
            }
        }
        let events = match files {
            Some(f) if cfg.tensorboard => Some(tensorboard::Events::start(&f.dir, &log)?),
            _ => None,
        };
        Ok(Session {
            cfg: cfg.clone(),
            files: files.cloned(),
            started,
            task,
            env_steps: policy.env_steps,
            policy,
            optimiser,
            collector,
            ro: Rollout::new(n, od, ad),
            adv: vec![0.0; n],
            returns: vec![0.0; n],
            units,
            log,
            log_file,
            events,
            rng,
        })
    }

    /// Iterations of the whole budget.
    pub fn iterations(&self) -> u64 {
        self.cfg.iterations()
    }

    /// Iterations done so far.
    pub fn done(&self) -> u64 {
        self.policy.iteration
    }

    /// The log so far.
    pub fn log(&self) -> &[IterationLog] {
        &self.log
    }

    /// Resumes the run `resumed` (read from `files.dir` by [`resume::open`]) from its last
    /// checkpoint; nothing is run until [`Session::advance`].
    pub fn resumed(
        resumed: super::Resumed,
        reward: &dyn RewardFn,
        files: &RunFiles,
    ) -> Result<Session, TrainError> {
        let super::Resumed {
            config,
            reward: name,
            state,
        } = resumed;
        Session::start(&config, reward, &name, Some(files), Some(state))
    }

    /// Runs iterations up to `until` (at most the budget's), calling `observe` after each. A
    /// stop request ends it at the next iteration with [`TrainError::Interrupted`], after a
    /// checkpoint when the run is resumable.
    pub fn advance(
        &mut self,
        reward: &mut dyn RewardFn,
        until: u64,
        observe: &mut dyn FnMut(&IterationLog),
    ) -> Result<(), TrainError> {
        let iterations = self.iterations();
        let p = self.cfg.ppo.clone();
        let (e, n) = (self.cfg.envs, p.batch_steps);
        let ad = self.policy.log_std.len();
        for iteration in self.done() + 1..=until.min(iterations) {
            if crate::util::stop::requested() {
                if let Some(f) = &self.files
                    && iteration > 1
                {
                    f.checkpoint_state(&self.state())?;
                }
                return Err(TrainError::Interrupted {
                    iterations: iteration - 1,
                });
            }
            let it_start = Instant::now();
            let stats = self.collector.collect(
                self.task.as_mut(),
                reward,
                &mut self.policy,
                &p,
                &mut self.rng,
                &mut self.ro,
                iteration,
                self.env_steps,
            )?;
            self.env_steps += n as u64;

            // GAE over the rollout, bootstrapping from the value of the observation after it.
            let t4 = Instant::now();
            let c = &mut self.collector;
            self.policy
                .normalise(self.task.observations(), &mut c.norm_obs);
            self.policy.forward_critic(&c.norm_obs, e, &mut c.caches);
            let mut last_values = Vec::new();
            self.policy.values(&c.caches, &mut last_values);
            gae::advantages(
                &self.ro,
                &last_values,
                p.gamma,
                p.gae_lambda,
                &mut self.adv,
                &mut self.returns,
            );
            let lr = p.scheduled_lr(iteration, iterations);
            let up = self.optimiser.update(
                &mut self.policy,
                &p,
                &self.ro,
                &self.adv,
                &self.returns,
                lr,
                &mut self.rng,
                iteration,
            )?;
            let mut time = stats.time;
            time.update = t4.elapsed().as_secs_f64();
            let samples = n as f64;
            let task_stats = self.task.stats();
            let row = IterationLog {
                iteration,
                env_steps: self.env_steps,
                tps: self.task.tps(),
                total_reward: stats.total_sum / samples,
                units: self
                    .units
                    .iter()
                    .cloned()
                    .zip(stats.unit_sums.iter().map(|s| s / samples))
                    .collect(),
                losses: up.losses,
                approx_kl: up.approx_kl,
                learning_rate: up.lr as f64,
                clipfrac: up.clipfrac,
                explained_variance: update::explained_variance(&self.returns, &self.ro.values),
                fps: samples / it_start.elapsed().as_secs_f64().max(1e-9),
                episodes: stats.episodes,
                blowups: task_stats.blowups,
                consecutive_successes: task_stats.running_average,
                reward_retries: stats.reward_retries,
                action_std: self
                    .policy
                    .log_std
                    .iter()
                    .map(|l| l.exp() as f64)
                    .sum::<f64>()
                    / ad as f64,
                time,
            };
            self.policy.iteration = iteration;
            self.policy.env_steps = self.env_steps;
            if let (Some(f), Some(file)) = (&self.files, self.log_file.as_mut()) {
                let line = serde_json::to_string(&row).expect("row serialises");
                writeln!(file, "{line}")
                    .and_then(|_| file.flush())
                    .map_err(|e| RunFiles::io(e, &f.dir.join("log.jsonl")))?;
                if let Some(ev) = self.events.as_mut() {
                    ev.write(&row)?;
                }
                if iteration % self.cfg.checkpoint_every.max(1) as u64 == 0
                    || iteration == iterations
                    || iteration == until
                {
                    f.checkpoint_state(&self.state())?;
                }
            }
            observe(&row);
            self.log.push(row);
        }
        Ok(())
    }

    /// What the session has produced so far.
    pub fn report(&self) -> TrainReport {
        TrainReport {
            log: self.log.clone(),
            policy: self.policy.clone(),
            wall: self.started.elapsed().as_secs_f64(),
        }
    }

    /// The report, without copying the log.
    pub fn into_report(self) -> TrainReport {
        TrainReport {
            wall: self.started.elapsed().as_secs_f64(),
            log: self.log,
            policy: self.policy,
        }
    }

    /// What `sdkre train --resume` needs to go on from here.
    fn state(&self) -> resume::TrainState {
        state_of(&self.policy, &self.optimiser, &self.collector, &self.rng)
    }
}

/// What `sdkre train --resume` needs to go on from here.
fn state_of(
    policy: &Policy,
    optimiser: &Optimiser,
    collector: &Collector,
    rng: &ChaCha8Rng,
) -> resume::TrainState {
    resume::TrainState {
        format: resume::STATE_FORMAT.into(),
        policy: policy.clone(),
        adam_actor: optimiser.adam_actor.clone(),
        adam_critic: optimiser.adam_critic.clone(),
        adam_trunk: optimiser.adam_trunk.clone(),
        lr: Some(optimiser.lr),
        running_return: collector.running_return.clone(),
        ret_norm: collector.ret_norm.clone(),
        rng: resume::RngState::of(rng),
    }
}

fn sorted(names: &[String]) -> Vec<String> {
    let mut v = names.to_vec();
    v.sort();
    v
}
