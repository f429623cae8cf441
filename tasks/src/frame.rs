//! The frame every simulator runs in: what makes a [`Backend`] a [`Task`].
//!
//! It checks the action batch (its length, every value finite) and clamps each value to
//! [-1, 1]; builds the reward rows (the fields after the step, then the applied action); counts
//! steps and ends episodes (the backend's failure, the simulator's own cut, or the task's step
//! limit); keeps each episode's TPS accumulator and the TPS tracker over the last 100 episodes,
//! with IsaacGymEnvs' running average where the task counts successes; resets an environment
//! whose physics blew up (counted, its episode not scored); and splits the batch into shards,
//! one backend each, stepped in parallel on a private thread pool. One rule for every
//! simulator: [`Task::reset`] reseeds every environment and clears the tracker and counters.

use rand::SeedableRng;
use rayon::prelude::*;

use crate::backend::{Backend, EnvRng};
use crate::scene::Scene;
use crate::spec::TaskSpec;
use crate::tps::{EpisodeAcc, TpsAgg, TpsTracker};
use crate::{Done, StepResult, Task, TaskError, TaskStats};

/// What the frame keeps of one environment.
#[derive(Clone, Debug, Default)]
struct Slot {
    steps: u32,
    perf: EpisodeAcc,
    /// TPS of the episode that ended in the last step.
    ended: Option<f64>,
    blown_up: bool,
}

/// A contiguous share of the batch and the backend that steps it.
struct Shard<B> {
    backend: B,
    /// The first env of the task in this shard.
    first: usize,
    slots: Vec<Slot>,
    rngs: Vec<EnvRng>,
    /// The clamped actions of the shard.
    clamped: Vec<f32>,
    /// Envs to reset after the step.
    resets: Vec<usize>,
    /// The fields an env writes after its reset.
    fresh: Vec<f32>,
}

/// The rules a shard's step follows (shared by every shard).
struct Rules<'a> {
    spec: &'a TaskSpec,
    agg: TpsAgg,
}

impl<B: Backend> Shard<B> {
    fn len(&self) -> usize {
        self.slots.len()
    }

    /// Seeds every env's stream and starts its first episode; writes the observations.
    fn reset_all(&mut self, seed: u64, ow: usize, obs: &mut [f32]) -> Result<(), TaskError> {
        for (k, rng) in self.rngs.iter_mut().enumerate() {
            *rng = EnvRng::seed_from_u64(seed);
            rng.set_stream((self.first + k) as u64);
        }
        self.slots.iter_mut().for_each(|s| *s = Slot::default());
        self.backend.reset_all(&mut self.rngs)?;
        for (e, o) in obs.chunks_mut(ow).enumerate() {
            self.backend.observe(e, &mut self.fresh);
            o.copy_from_slice(&self.fresh[..ow]);
        }
        Ok(())
    }

    /// One step of the shard: its actions, reward rows, next observations and dones.
    fn step(
        &mut self,
        rules: &Rules<'_>,
        actions: &[f32],
        rows: &mut [f32],
        obs: &mut [f32],
        dones: &mut [Done],
    ) -> Result<(), TaskError> {
        let spec = rules.spec;
        let (ad, ow, fw, rw) = (
            spec.act_dim,
            spec.obs_width(),
            spec.fields_width(),
            spec.row_width(),
        );
        self.clamped.clear();
        self.clamped
            .extend(actions.iter().map(|x| x.clamp(-1.0, 1.0)));
        self.backend.step(&self.clamped)?;
        self.resets.clear();
        for e in 0..self.len() {
            let slot = &mut self.slots[e];
            let row = &mut rows[e * rw..(e + 1) * rw];
            slot.ended = None;
            slot.blown_up = false;
            if !self.backend.healthy(e) {
                // A physics blow-up: reset, count it, and report the fresh state so nothing
                // non-finite leaves the task. The episode does not count towards TPS.
                slot.blown_up = true;
                dones[e] = Done::Terminated;
                self.resets.push(e);
                continue;
            }
            self.backend.observe(e, &mut row[..fw]);
            row[fw..].copy_from_slice(&self.clamped[e * ad..(e + 1) * ad]);
            slot.steps += 1;
            slot.perf.push(self.backend.perf(e));
            let done = if self.backend.terminated(e) {
                Done::Terminated
            } else if self.backend.truncated(e) || slot.steps >= spec.max_episode_steps {
                Done::Truncated
            } else {
                Done::No
            };
            dones[e] = done;
            if done == Done::No {
                obs[e * ow..(e + 1) * ow].copy_from_slice(&row[..ow]);
            } else {
                slot.ended = Some(
                    self.backend
                        .episode_score(e)
                        .unwrap_or_else(|| slot.perf.value(rules.agg)),
                );
                self.resets.push(e);
            }
        }
        if self.resets.is_empty() {
            return Ok(());
        }
        self.backend.reset(&self.resets, &mut self.rngs)?;
        for &e in &self.resets {
            let slot = &mut self.slots[e];
            slot.steps = 0;
            slot.perf = EpisodeAcc::default();
            let o = &mut obs[e * ow..(e + 1) * ow];
            if slot.blown_up {
                let row = &mut rows[e * rw..(e + 1) * rw];
                self.backend.observe(e, &mut row[..fw]);
                row[fw..].copy_from_slice(&self.clamped[e * ad..(e + 1) * ad]);
                o.copy_from_slice(&row[..ow]);
            } else {
                self.backend.observe(e, &mut self.fresh);
                o.copy_from_slice(&self.fresh[..ow]);
            }
        }
        Ok(())
    }
}

/// A batch of environments of one task: the frame around its backends.
pub struct Frame<B: Backend> {
    spec: TaskSpec,
    agg: TpsAgg,
    shards: Vec<Shard<B>>,
    n: usize,
    obs: Vec<f32>,
    pool: Option<rayon::ThreadPool>,
    tracker: TpsTracker,
    blowups: u64,
    /// IsaacGymEnvs' running average of the TPS of the episodes ending each step, when kept.
    running: Option<f64>,
    /// Why the last reset failed (`reset` cannot fail: the message comes with the next step).
    broken: Option<TaskError>,
}

impl<B: Backend> Frame<B> {
    /// `n_envs` environments of the task `spec`, whose episodes' TPS aggregates by `agg`, split
    /// into `threads` shards (at most one per env) stepped on as many threads; `make(k, first,
    /// count)` builds shard `k`'s backend for envs `first..first + count`. Every env is reset
    /// with seed 0.
    pub fn new(
        spec: TaskSpec,
        agg: TpsAgg,
        n_envs: usize,
        threads: usize,
        mut make: impl FnMut(usize, usize, usize) -> Result<B, TaskError>,
    ) -> Result<Frame<B>, TaskError> {
        let n = n_envs.max(1);
        let k = threads.clamp(1, n);
        let mut shards = Vec::with_capacity(k);
        let mut first = 0;
        for i in 0..k {
            let count = n / k + usize::from(i < n % k);
            let backend = make(i, first, count)?;
            debug_assert_eq!(backend.len(), count);
            shards.push(Shard {
                backend,
                first,
                slots: vec![Slot::default(); count],
                rngs: vec![EnvRng::seed_from_u64(0); count],
                clamped: Vec::with_capacity(count * spec.act_dim),
                resets: Vec::with_capacity(count),
                fresh: vec![0.0; spec.fields_width()],
            });
            first += count;
        }
        let pool = (k > 1).then(|| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(k)
                .thread_name(|i| format!("sdkre-env-{i}"))
                .build()
                .expect("building the env thread pool")
        });
        let mut f = Frame {
            obs: vec![0.0; n * spec.obs_width()],
            spec,
            agg,
            shards,
            n,
            pool,
            tracker: TpsTracker::new(100),
            blowups: 0,
            running: None,
            broken: None,
        };
        f.reset(0);
        if let Some(e) = f.broken.take() {
            return Err(e);
        }
        Ok(f)
    }

    /// Keeps IsaacGymEnvs' running average of consecutive successes: after every step in which
    /// episodes end, `avg ← 0.1 · mean(their TPS) + 0.9 · avg` (starting at 0).
    pub fn with_running_average(mut self) -> Frame<B> {
        self.running = Some(0.0);
        self
    }

    /// The backend of the shard holding env `env`, and the env's index in it.
    pub fn backend(&self, env: usize) -> (&B, usize) {
        let s = self
            .shards
            .iter()
            .find(|s| env < s.first + s.len())
            .expect("env in range");
        (&s.backend, env - s.first)
    }

    /// Mutable access to the backend of the shard holding env `env`, and the env's index in it.
    pub fn backend_mut(&mut self, env: usize) -> (&mut B, usize) {
        let s = self
            .shards
            .iter_mut()
            .find(|s| env < s.first + s.len())
            .expect("env in range");
        let first = s.first;
        (&mut s.backend, env - first)
    }
}

/// Splits `v` into consecutive pieces of `lens[i] * width` values.
fn split<'a, T>(mut v: &'a mut [T], lens: &[usize], width: usize) -> Vec<&'a mut [T]> {
    let mut out = Vec::with_capacity(lens.len());
    for &l in lens {
        let (a, b) = v.split_at_mut(l * width);
        out.push(a);
        v = b;
    }
    out
}

impl<B: Backend> Task for Frame<B> {
    fn spec(&self) -> &TaskSpec {
        &self.spec
    }

    fn num_envs(&self) -> usize {
        self.n
    }

    fn reset(&mut self, seed: u64) {
        let ow = self.spec.obs_width();
        let lens: Vec<usize> = self.shards.iter().map(Shard::len).collect();
        let mut failed = None;
        for (shard, obs) in self.shards.iter_mut().zip(split(&mut self.obs, &lens, ow)) {
            if let Err(e) = shard.reset_all(seed, ow, obs) {
                failed.get_or_insert(e);
            }
        }
        self.broken = failed;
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
        if let Some(e) = &self.broken {
            return Err(match e {
                TaskError::Gym(m) => TaskError::Gym(format!("the task could not be reset: {m}")),
                e => e.clone(),
            });
        }
        let (n, ad, ow, rw) = (
            self.n,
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
        out.dones.clear();
        out.dones.resize(n, Done::No);
        let lens: Vec<usize> = self.shards.iter().map(Shard::len).collect();
        let rules = Rules {
            spec: &self.spec,
            agg: self.agg,
        };
        let work: Vec<_> = self
            .shards
            .iter_mut()
            .zip(split_ref(actions, &lens, ad))
            .zip(split(&mut out.rows, &lens, rw))
            .zip(split(&mut self.obs, &lens, ow))
            .zip(split(&mut out.dones, &lens, 1))
            .collect();
        let results: Vec<Result<(), TaskError>> = match &self.pool {
            Some(pool) => pool.install(|| {
                work.into_par_iter()
                    .map(|((((s, a), r), o), d)| s.step(&rules, a, r, o, d))
                    .collect()
            }),
            None => work
                .into_iter()
                .map(|((((s, a), r), o), d)| s.step(&rules, a, r, o, d))
                .collect(),
        };
        results.into_iter().collect::<Result<(), TaskError>>()?;
        out.episodes.clear();
        for s in &self.shards {
            for (k, slot) in s.slots.iter().enumerate() {
                if slot.blown_up {
                    self.blowups += 1;
                }
                if let Some(t) = slot.ended {
                    self.tracker.push(t);
                    out.episodes.push((s.first + k, t));
                }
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
            .shards
            .iter()
            .flat_map(|s| {
                s.slots.iter().enumerate().map(|(e, slot)| {
                    s.backend
                        .episode_score(e)
                        .unwrap_or_else(|| slot.perf.value(self.agg))
                })
            })
            .sum();
        sum / self.n as f64
    }

    fn stats(&self) -> TaskStats {
        TaskStats {
            episodes: self.tracker.total(),
            blowups: self.blowups,
            running_average: self.running,
        }
    }

    fn scene(&self, env: usize) -> Scene {
        let (b, e) = self.backend(env);
        b.scene(e)
    }
}

/// Splits `v` into consecutive pieces of `lens[i] * width` values.
fn split_ref<'a, T>(mut v: &'a [T], lens: &[usize], width: usize) -> Vec<&'a [T]> {
    let mut out = Vec::with_capacity(lens.len());
    for &l in lens {
        let (a, b) = v.split_at(l * width);
        out.push(a);
        v = b;
    }
    out
}
