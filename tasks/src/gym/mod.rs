//! Gymnasium environments as tasks: a task file ([`file`]) names the environment and describes its
//! observation for the reward; [`GymWorkers`] is a [`Backend`] that steps a share of the batch in
//! one Python worker process ([`worker`]), so the frame, the trainer, the logs, scoring,
//! `evolve`, `compare` and `report` run on it as on any task.
//!
//! The policy sees the `[[obs]]` fields (slices of the environment's observation, in the file's
//! order); the reward row is those fields, the `[[extra]]` fields read from `info`, then the
//! action in [-1, 1]. The environment gets the action scaled to its action space's bounds. The
//! TPS is a per-step value (the environment's reward or an `info` key) aggregated per episode.
//! With `threads` > 1 the frame gives each thread its own worker process, and they step at once.
//! The worker resets an environment as soon as its episode ends (the step's answer carries the
//! next episode's first observation), so the frame's reset of it costs no second round trip.

pub mod file;
pub mod worker;

use rand::Rng;

pub use file::{GymDef, GymFile};
use worker::{Stepped, Worker};

use crate::backend::{Backend, EnvRng};
use crate::frame::Frame;
use crate::{Task, TaskError};

/// The interpreter a task file's environment runs in ([`crate::file::python`]).
pub fn python_of(def: &GymDef) -> String {
    let named = def
        .file
        .gymnasium
        .as_ref()
        .and_then(|g| g.python.as_deref());
    crate::file::python(&def.path, named)
}

fn config(def: &GymDef, envs: usize) -> Result<serde_json::Value, TaskError> {
    let Some(g) = &def.file.gymnasium else {
        return Err(gym_error(
            def,
            "the file has no [gymnasium] environment for sdkre to step: its candidates are \
             trained by its [trainer] command (`sdkre train` and `sdkre evolve` run it)"
                .into(),
        ));
    };
    Ok(serde_json::json!({
        "id": g.id,
        "make": g.make,
        "kwargs": g.kwargs,
        "envs": envs,
        "max_episode_steps": def.header.max_episode_steps,
        "info": def.file.extra.iter().map(|f| (f.info.clone(), f.width)).collect::<Vec<_>>(),
        "tps_info": def.file.tps.info,
        "path": [crate::file::dir_of(&def.path).display().to_string()],
    }))
}

fn gym_error(def: &GymDef, message: String) -> TaskError {
    TaskError::Gym(format!("{}: {message}", def.path.display()))
}

/// Checks what the environment said of itself against the task file.
fn check(def: &GymDef, w: &Worker) -> Result<(), String> {
    let h = &w.hello;
    if w.obs != def.obs_size {
        return Err(format!(
            "the environment observes {} values (shape {:?}); the [[obs]] fields describe {}",
            w.obs, h.obs_shape, def.obs_size
        ));
    }
    if w.act != def.spec.act_dim {
        return Err(format!(
            "the environment takes {} action values (shape {:?}); `actions` has {} lines",
            w.act, h.act_shape, def.spec.act_dim
        ));
    }
    for (k, (lo, hi)) in h.act_low.iter().zip(&h.act_high).enumerate() {
        // An infinite bound arrives as `null`; below it is -inf, above +inf.
        let show = |v: &Option<f64>, inf: &str| v.map_or(inf.to_string(), |x| x.to_string());
        if !matches!((lo, hi), (Some(lo), Some(hi)) if lo < hi) {
            return Err(format!(
                "action {k}'s bounds are [{}, {}]: sdkre scales actions from [-1, 1] to \
                 finite bounds (wrap the environment in gymnasium.wrappers.RescaleAction)",
                show(lo, "-inf"),
                show(hi, "inf")
            ));
        }
    }
    if let Some(m) = h.max_episode_steps
        && m < def.header.max_episode_steps
    {
        return Err(format!(
            "the environment truncates its episodes at {m} steps; the task file says \
             max_episode_steps = {}",
            def.header.max_episode_steps
        ));
    }
    Ok(())
}

/// Starts one worker with one environment and checks it against the file: what `evolve` and
/// `train` do before any training, so a file that does not match its environment is refused
/// with its reason.
pub fn probe(def: &GymDef) -> Result<Option<worker::Hello>, TaskError> {
    if def.file.gymnasium.is_none() {
        return Ok(None);
    }
    let w = Worker::start(&python_of(def), &config(def, 1)?, 1, info_width(def))
        .map_err(|m| gym_error(def, m))?;
    check(def, &w).map_err(|m| gym_error(def, m))?;
    Ok(Some(w.hello.clone()))
}

fn info_width(def: &GymDef) -> usize {
    def.file.extra.iter().map(|f| f.width).sum()
}

/// `n_envs` environments of the file's environment over `threads` worker processes.
pub fn make(def: &GymDef, n_envs: usize, threads: usize) -> Result<Box<dyn Task>, TaskError> {
    let frame = Frame::new(
        def.spec.clone(),
        def.file.tps.agg,
        n_envs,
        threads,
        |_, _, count| GymWorkers::new(def, count),
    )?;
    Ok(Box::new(frame))
}

/// A share of a Gymnasium task's batch, stepped by one Python process.
pub struct GymWorkers {
    slices: Vec<(usize, usize)>,
    worker: Worker,
    stepped: Stepped,
    act_dim: usize,
    /// Scale and offset of each action value: `low + (a + 1) / 2 * (high - low)`.
    scale: Vec<(f32, f32)>,
    /// Each env's observation now (after its step, or after its reset), and its step's `info`.
    current: Vec<f32>,
    info: Vec<f32>,
    /// Whether the worker already reset each env after the last step.
    reset_by_worker: Vec<bool>,
    sent: Vec<f32>,
    buf: Vec<f32>,
}

impl GymWorkers {
    /// A worker process with `envs` environments, checked against the file.
    pub fn new(def: &GymDef, envs: usize) -> Result<GymWorkers, TaskError> {
        let w = Worker::start(&python_of(def), &config(def, envs)?, envs, info_width(def))
            .map_err(|m| gym_error(def, m))?;
        check(def, &w).map_err(|m| gym_error(def, m))?;
        let h = &w.hello;
        let scale = h
            .act_low
            .iter()
            .zip(&h.act_high)
            .map(|(lo, hi)| {
                let (lo, hi) = (lo.unwrap_or_default(), hi.unwrap_or_default());
                (((hi - lo) / 2.0) as f32, ((hi + lo) / 2.0) as f32)
            })
            .collect();
        Ok(GymWorkers {
            slices: def.slices.clone(),
            act_dim: def.spec.act_dim,
            current: vec![0.0; envs * w.obs],
            info: vec![0.0; envs * w.info],
            reset_by_worker: vec![false; envs],
            worker: w,
            stepped: Stepped::default(),
            scale,
            sent: Vec::new(),
            buf: Vec::new(),
        })
    }

    fn finite(what: &str, env: usize, v: &[f32]) -> Result<(), TaskError> {
        match v.iter().position(|x| !x.is_finite()) {
            None => Ok(()),
            Some(k) => Err(TaskError::Gym(format!(
                "environment {env} returned {} as value {k} of its {what}; a task's values \
                 must be finite",
                v[k]
            ))),
        }
    }
}

/// The Python side's seed for an environment's reset: from its stream, below 2^62.
fn seed_of(rng: &mut EnvRng) -> u64 {
    rng.random::<u64>() % (1 << 62)
}

impl Backend for GymWorkers {
    fn len(&self) -> usize {
        self.worker.envs
    }

    fn reset_all(&mut self, rngs: &mut [EnvRng]) -> Result<(), TaskError> {
        let seeds: Vec<u64> = rngs.iter_mut().map(seed_of).collect();
        self.worker.send_reset(&seeds).map_err(TaskError::Gym)?;
        self.worker
            .take_reset(&mut self.buf)
            .map_err(TaskError::Gym)?;
        self.current.copy_from_slice(&self.buf);
        self.reset_by_worker.fill(false);
        Ok(())
    }

    fn reset(&mut self, envs: &[usize], rngs: &mut [EnvRng]) -> Result<(), TaskError> {
        let o = self.worker.obs;
        let mut left = Vec::new();
        for &e in envs {
            if self.reset_by_worker[e] {
                self.current[e * o..(e + 1) * o]
                    .copy_from_slice(&self.stepped.next[e * o..(e + 1) * o]);
                self.reset_by_worker[e] = false;
            } else {
                left.push((e, seed_of(&mut rngs[e])));
            }
        }
        if !left.is_empty() {
            self.worker.send_reset_some(&left).map_err(TaskError::Gym)?;
            self.worker
                .take_reset_some(left.len(), &mut self.buf)
                .map_err(TaskError::Gym)?;
            for (k, (e, _)) in left.iter().enumerate() {
                self.current[e * o..(e + 1) * o].copy_from_slice(&self.buf[k * o..(k + 1) * o]);
            }
        }
        Ok(())
    }

    fn step(&mut self, actions: &[f32]) -> Result<(), TaskError> {
        self.sent.clear();
        for (i, a) in actions.iter().enumerate() {
            let (s, o) = self.scale[i % self.act_dim];
            self.sent.push(o + s * a);
        }
        self.worker.send_step(&self.sent).map_err(TaskError::Gym)?;
        self.worker
            .take_step(&mut self.stepped)
            .map_err(TaskError::Gym)?;
        let (o, w) = (self.worker.obs, self.worker.info);
        let s = &self.stepped;
        for e in 0..self.len() {
            Self::finite("observation", e, &s.last[e * o..(e + 1) * o])?;
            Self::finite(
                "observation after its reset",
                e,
                &s.next[e * o..(e + 1) * o],
            )?;
            Self::finite("info fields", e, &s.info[e * w..(e + 1) * w])?;
            self.reset_by_worker[e] = s.terminated[e] != 0 || s.truncated[e] != 0;
        }
        self.current.copy_from_slice(&s.last);
        self.info.copy_from_slice(&s.info);
        Ok(())
    }

    fn observe(&self, env: usize, out: &mut [f32]) {
        let (o, w) = (self.worker.obs, self.worker.info);
        let full = &self.current[env * o..(env + 1) * o];
        let mut at = 0;
        for &(a, b) in &self.slices {
            out[at..at + b - a].copy_from_slice(&full[a..b]);
            at += b - a;
        }
        out[at..at + w].copy_from_slice(&self.info[env * w..(env + 1) * w]);
    }

    fn terminated(&self, env: usize) -> bool {
        self.stepped.terminated.get(env).is_some_and(|t| *t != 0)
    }

    fn truncated(&self, env: usize) -> bool {
        self.stepped.truncated.get(env).is_some_and(|t| *t != 0)
    }

    fn perf(&self, env: usize) -> f64 {
        f64::from(self.stepped.tps[env])
    }

    fn healthy(&self, _env: usize) -> bool {
        true
    }
}

#[cfg(test)]
mod tests;
