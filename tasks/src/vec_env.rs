//! Vectorised execution of one [`Env`] type over N environments, with auto-reset, per-env seeded
//! randomness, blow-up recovery and the task's TPS.
//!
//! Each env has its own world and its own random stream (ChaCha8, stream = env index), so a
//! trajectory depends only on the seed and the actions, not on how many threads step the batch.
//! With more than one thread the batch is split over a private rayon pool.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::scene::Scene;
use crate::spec::TaskSpec;
use crate::tps::{EpisodeAcc, TpsAgg, TpsTracker};
use crate::{Done, StepResult, Task, TaskError, TaskStats};

/// Random number generator of one environment.
pub type EnvRng = ChaCha8Rng;

/// One environment: a small physics world and its rules.
pub trait Env: Send + Sized {
    /// Starts a new episode from a random initial state.
    fn reset(&mut self, rng: &mut EnvRng);
    /// Applies one action (values already clamped to [-1, 1]) and advances one control step.
    fn step(&mut self, action: &[f32]);
    /// Writes the observation fields, then the reward-only fields
    /// ([`TaskSpec::fields_width`] values).
    fn observe(&self, obs: &mut [f32]);
    /// Whether the episode failed (the env is reset after this step).
    fn terminated(&self) -> bool;
    /// This step's contribution to the episode's TPS.
    fn perf(&self) -> f64;
    /// The episode's TPS when it is not an aggregate of [`Env::perf`] (asked as the episode
    /// ends, before the reset): for example the mean distance over its last steps.
    fn episode_score(&self) -> Option<f64> {
        None
    }
    /// Whether the physical state is finite and the physics engine saw nothing non-finite.
    fn healthy(&self) -> bool;
    /// What the environment looks like now.
    fn scene(&self) -> Scene;
}

/// A task written in Rust: its spec, TPS rule and constructor need no data.
pub trait BuiltIn: Env {
    /// The task's spec.
    fn spec() -> TaskSpec;
    /// How the task's per-step performance values make an episode's TPS.
    fn tps_agg() -> TpsAgg;
    /// A new environment (its world built once; `reset` is called before use).
    fn new() -> Self;
}

struct Slot<E> {
    env: E,
    /// The fields an env writes after an auto-reset (observation and reward-only).
    fresh: Vec<f32>,
    /// The action, clamped to [-1, 1].
    clamped: Vec<f32>,
    rng: EnvRng,
    steps: u32,
    perf: EpisodeAcc,
    /// TPS of the episode that ended in the last step.
    ended: Option<f64>,
    blown_up: bool,
}

impl<E: Env> Slot<E> {
    fn reset(&mut self) {
        self.env.reset(&mut self.rng);
        self.steps = 0;
        self.perf = EpisodeAcc::default();
    }

    fn episode_tps(&self, agg: TpsAgg) -> f64 {
        self.perf.value(agg)
    }

    /// One step: writes the reward row (post-step observation, then the action) and the next
    /// observation (after an auto-reset when the episode ended).
    fn step(
        &mut self,
        spec: &TaskSpec,
        agg: TpsAgg,
        action: &[f32],
        row: &mut [f32],
        obs: &mut [f32],
    ) -> Done {
        let mut clamped = std::mem::take(&mut self.clamped);
        clamped.clear();
        clamped.extend(action.iter().map(|x| x.clamp(-1.0, 1.0)));
        let done = self.step_clamped(spec, agg, &clamped, row, obs);
        self.clamped = clamped;
        done
    }

    fn step_clamped(
        &mut self,
        spec: &TaskSpec,
        agg: TpsAgg,
        a: &[f32],
        row: &mut [f32],
        obs: &mut [f32],
    ) -> Done {
        self.env.step(a);
        self.ended = None;
        self.blown_up = false;
        let (ow, fw) = (spec.obs_width(), spec.fields_width());
        if !self.env.healthy() {
            // A physics blow-up: reset, count it, and report the fresh state so nothing
            // non-finite leaves the task. The episode does not count towards TPS.
            self.blown_up = true;
            self.reset();
            self.env.observe(&mut row[..fw]);
            row[fw..].copy_from_slice(a);
            obs.copy_from_slice(&row[..ow]);
            return Done::Terminated;
        }
        self.env.observe(&mut row[..fw]);
        row[fw..].copy_from_slice(a);
        self.steps += 1;
        self.perf.push(self.env.perf());
        let done = if self.env.terminated() {
            Done::Terminated
        } else if self.steps >= spec.max_episode_steps {
            Done::Truncated
        } else {
            Done::No
        };
        if done != Done::No {
            self.ended = Some(self.env.episode_score().unwrap_or(self.episode_tps(agg)));
            self.reset();
            self.env.observe(&mut self.fresh);
            obs.copy_from_slice(&self.fresh[..ow]);
        } else {
            obs.copy_from_slice(&row[..ow]);
        }
        done
    }
}

/// N environments of type `E` behind the [`Task`] trait.
pub struct VecTask<E: Env> {
    spec: TaskSpec,
    agg: TpsAgg,
    slots: Vec<Slot<E>>,
    obs: Vec<f32>,
    pool: Option<rayon::ThreadPool>,
    tracker: TpsTracker,
    blowups: u64,
    /// IsaacGymEnvs' running average of the TPS of the episodes ending each step, when kept.
    running: Option<f64>,
}

impl<E: BuiltIn> VecTask<E> {
    /// `n_envs` environments stepped on `threads` threads (1 = the calling thread only).
    pub fn new(n_envs: usize, threads: usize) -> VecTask<E> {
        VecTask::with(E::spec(), E::tps_agg(), n_envs, threads, E::new)
    }
}

impl<E: Env> VecTask<E> {
    /// `n_envs` environments made by `make`, of the task `spec` whose TPS aggregates by `agg`.
    pub fn with(
        spec: TaskSpec,
        agg: TpsAgg,
        n_envs: usize,
        threads: usize,
        mut make: impl FnMut() -> E,
    ) -> VecTask<E> {
        let fw = spec.fields_width();
        let slots = (0..n_envs)
            .map(|_| Slot {
                env: make(),
                fresh: vec![0.0; fw],
                clamped: Vec::with_capacity(spec.act_dim),
                rng: EnvRng::seed_from_u64(0),
                steps: 0,
                perf: EpisodeAcc::default(),
                ended: None,
                blown_up: false,
            })
            .collect();
        let pool = (threads > 1).then(|| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .thread_name(|i| format!("sdkre-env-{i}"))
                .build()
                .expect("building the env thread pool")
        });
        let obs = vec![0.0; n_envs * spec.obs_width()];
        let mut t = VecTask {
            agg,
            spec,
            slots,
            obs,
            pool,
            tracker: TpsTracker::new(100),
            blowups: 0,
            running: None,
        };
        t.reset(0);
        t
    }

    /// Keeps IsaacGymEnvs' running average of consecutive successes: after every step in which
    /// episodes end, `avg ← 0.1 · mean(their TPS) + 0.9 · avg` (starting at 0).
    pub fn with_running_average(mut self) -> VecTask<E> {
        self.running = Some(0.0);
        self
    }
}

impl<E: Env> Task for VecTask<E> {
    fn spec(&self) -> &TaskSpec {
        &self.spec
    }

    fn num_envs(&self) -> usize {
        self.slots.len()
    }

    fn reset(&mut self, seed: u64) {
        let ow = self.spec.obs_width();
        for (i, (slot, obs)) in self
            .slots
            .iter_mut()
            .zip(self.obs.chunks_mut(ow))
            .enumerate()
        {
            slot.rng = EnvRng::seed_from_u64(seed);
            slot.rng.set_stream(i as u64);
            slot.reset();
            slot.env.observe(&mut slot.fresh);
            obs.copy_from_slice(&slot.fresh[..ow]);
        }
        self.tracker = TpsTracker::new(100);
        self.blowups = 0;
        if self.running.is_some() {
            self.running = Some(0.0);
        }
    }

    fn observations(&self) -> &[f32] {
        &self.obs
    }

    fn step(&mut self, actions: &[f32], out: &mut StepResult) -> Result<(), TaskError> {
        let (n, ad, ow, rw) = (
            self.slots.len(),
            self.spec.act_dim,
            self.spec.obs_width(),
            self.spec.row_width(),
        );
        if actions.len() != n * ad {
            return Err(TaskError::ActionShape {
                got: actions.len(),
                expected: n * ad,
            });
        }
        if let Some(i) = actions.iter().position(|a| !a.is_finite()) {
            return Err(TaskError::NonFiniteAction {
                env: i / ad,
                index: i % ad,
                value: actions[i],
            });
        }
        out.rows.resize(n * rw, 0.0);
        out.dones.resize(n, Done::No);
        let (spec, agg) = (&self.spec, self.agg);
        let work = self
            .slots
            .par_iter_mut()
            .zip(actions.par_chunks(ad))
            .zip(out.rows.par_chunks_mut(rw))
            .zip(self.obs.par_chunks_mut(ow))
            .zip(out.dones.par_iter_mut());
        type Item<'a, E> = (
            (((&'a mut Slot<E>, &'a [f32]), &'a mut [f32]), &'a mut [f32]),
            &'a mut Done,
        );
        let run = |((((slot, a), row), obs), done): Item<'_, E>| {
            *done = slot.step(spec, agg, a, row, obs);
        };
        match &self.pool {
            Some(pool) => pool.install(|| work.with_min_len(8).for_each(run)),
            None => {
                for ((((slot, a), row), obs), done) in self
                    .slots
                    .iter_mut()
                    .zip(actions.chunks(ad))
                    .zip(out.rows.chunks_mut(rw))
                    .zip(self.obs.chunks_mut(ow))
                    .zip(out.dones.iter_mut())
                {
                    *done = slot.step(spec, agg, a, row, obs);
                }
            }
        }
        out.episodes.clear();
        for (i, slot) in self.slots.iter().enumerate() {
            if slot.blown_up {
                self.blowups += 1;
            }
            if let Some(t) = slot.ended {
                self.tracker.push(t);
                out.episodes.push((i, t));
            }
        }
        if let Some(avg) = self.running.as_mut()
            && !out.episodes.is_empty()
        {
            let mean = out.episodes.iter().map(|e| e.1).sum::<f64>() / out.episodes.len() as f64;
            *avg = 0.1 * mean + 0.9 * *avg;
        }
        Ok(())
    }

    fn tps(&self) -> f64 {
        if let Some(t) = self.tracker.mean() {
            return t;
        }
        // No episode has ended yet: the mean of the episodes in progress.
        let sum: f64 = self
            .slots
            .iter()
            .map(|s| {
                s.env
                    .episode_score()
                    .unwrap_or_else(|| s.episode_tps(self.agg))
            })
            .sum();
        sum / self.slots.len().max(1) as f64
    }

    fn stats(&self) -> TaskStats {
        TaskStats {
            episodes: self.tracker.total(),
            blowups: self.blowups,
            running_average: self.running,
        }
    }

    fn scene(&self, env: usize) -> Scene {
        self.slots[env].env.scene()
    }
}
