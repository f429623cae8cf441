//! Gymnasium environments as tasks: a task file ([`file`]) names the environment and describes its
//! observation for the reward; [`GymTask`] steps a batch of it in Python worker processes
//! ([`worker`]) and is a [`Task`] like the rapier ones, so the trainer, the logs, scoring,
//! `evolve`, `compare` and `report` run on it unchanged.
//!
//! The policy sees the `[[obs]]` fields (slices of the environment's observation, in the file's
//! order); the reward row is those fields, the `[[extra]]` fields read from `info`, then the
//! action in [-1, 1]. The environment gets the action scaled to its action space's bounds. The
//! TPS is a per-step value (the environment's reward or an `info` key) aggregated per episode.
//! With `threads` > 1 the batch is split over as many worker processes, which step at once.

pub mod file;
pub mod worker;

use std::path::Path;

pub use file::{GymDef, GymFile};
use worker::{Stepped, Worker};

use crate::scene::Scene;
use crate::spec::TaskSpec;
use crate::tps::{EpisodeAcc, TpsTracker};
use crate::{Done, StepResult, Task, TaskError, TaskStats};

/// The interpreter a task file's environment runs in: `SDKRE_PYTHON`, else the file's
/// `python` (a path relative to the file when it has a `/`), else `python3`.
pub fn python_of(def: &GymDef) -> String {
    if let Some(p) = std::env::var_os("SDKRE_PYTHON") {
        return p.to_string_lossy().into_owned();
    }
    match def.file.gymnasium.as_ref().and_then(|g| g.python.as_ref()) {
        Some(p) if p.contains('/') && !Path::new(p).is_absolute() => def
            .path
            .parent()
            .unwrap_or(Path::new("."))
            .join(p)
            .display()
            .to_string(),
        Some(p) => p.clone(),
        None => "python3".into(),
    }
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
    let dir = def.path.parent().unwrap_or(Path::new("."));
    let dir = std::fs::canonicalize(dir).unwrap_or_else(|_| dir.to_path_buf());
    Ok(serde_json::json!({
        "id": g.id,
        "make": g.make,
        "kwargs": g.kwargs,
        "envs": envs,
        "max_episode_steps": def.file.max_episode_steps,
        "info": def.file.extra.iter().map(|f| (f.info.clone(), f.width)).collect::<Vec<_>>(),
        "tps_info": def.file.tps.info,
        "path": [dir.display().to_string()],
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
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err(format!(
                "action {k}'s bounds are [{lo}, {hi}]: sdkre scales actions from [-1, 1] to \
                 finite bounds (wrap the environment in gymnasium.wrappers.RescaleAction)"
            ));
        }
    }
    if let Some(m) = h.max_episode_steps
        && m < def.file.max_episode_steps
    {
        return Err(format!(
            "the environment truncates its episodes at {m} steps; the task file says \
             max_episode_steps = {}",
            def.file.max_episode_steps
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

/// A batch of a Gymnasium environment.
pub struct GymTask {
    spec: TaskSpec,
    slices: Vec<(usize, usize)>,
    agg: crate::tps::TpsAgg,
    workers: Vec<Worker>,
    /// Per worker: its last answer.
    stepped: Vec<Stepped>,
    n: usize,
    /// Scale and offset of each action value: `low + (a + 1) / 2 * (high - low)`.
    scale: Vec<(f32, f32)>,
    obs: Vec<f32>,
    full: Vec<f32>,
    sent: Vec<f32>,
    episodes: Vec<EpisodeAcc>,
    tracker: TpsTracker,
    /// Why the last reset failed (`reset` cannot fail: the message comes with the next step).
    broken: Option<String>,
}

impl GymTask {
    /// `n_envs` environments over `threads` worker processes.
    pub fn new(def: &GymDef, n_envs: usize, threads: usize) -> Result<GymTask, TaskError> {
        let n = n_envs.max(1);
        let k = threads.clamp(1, n);
        let python = python_of(def);
        let mut workers = Vec::with_capacity(k);
        for i in 0..k {
            let envs = n / k + usize::from(i < n % k);
            let w = Worker::start(&python, &config(def, envs)?, envs, info_width(def))
                .map_err(|m| gym_error(def, m))?;
            check(def, &w).map_err(|m| gym_error(def, m))?;
            workers.push(w);
        }
        let h = &workers[0].hello;
        let scale = h
            .act_low
            .iter()
            .zip(&h.act_high)
            .map(|(lo, hi)| (((hi - lo) / 2.0) as f32, ((hi + lo) / 2.0) as f32))
            .collect();
        Ok(GymTask {
            spec: def.spec.clone(),
            slices: def.slices.clone(),
            agg: def.file.tps.agg,
            stepped: workers.iter().map(|_| Stepped::default()).collect(),
            workers,
            n,
            scale,
            obs: vec![0.0; n * def.spec.obs_width()],
            full: Vec::new(),
            sent: Vec::new(),
            episodes: vec![EpisodeAcc::default(); n],
            tracker: TpsTracker::new(100),
            broken: None,
        })
    }

    /// Writes the `[[obs]]` fields of one environment's full observation.
    fn fields(slices: &[(usize, usize)], full: &[f32], out: &mut [f32]) {
        let mut at = 0;
        for &(a, b) in slices {
            out[at..at + b - a].copy_from_slice(&full[a..b]);
            at += b - a;
        }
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

impl Task for GymTask {
    fn spec(&self) -> &TaskSpec {
        &self.spec
    }

    fn num_envs(&self) -> usize {
        self.n
    }

    fn reset(&mut self, seed: u64) {
        let ow = self.spec.obs_width();
        let mut env = 0;
        let mut failed = None;
        for w in &mut self.workers {
            // Env `i` of the batch gets its own seed of the run's, whatever worker steps it.
            let seeds: Vec<u64> = (env..env + w.envs)
                .map(|i| seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (i as u64 + 1))
                .map(|s| s % (1 << 62))
                .collect();
            env += w.envs;
            if let Err(e) = w.send_reset(&seeds) {
                failed = Some(e);
            }
        }
        let mut env = 0;
        for w in &mut self.workers {
            if let Err(e) = w.take_reset(&mut self.full) {
                failed.get_or_insert(e);
                break;
            }
            for i in 0..w.envs {
                let full = &self.full[i * w.obs..(i + 1) * w.obs];
                let o = &mut self.obs[(env + i) * ow..(env + i + 1) * ow];
                Self::fields(&self.slices, full, o);
            }
            env += w.envs;
        }
        self.episodes
            .iter_mut()
            .for_each(|e| *e = EpisodeAcc::default());
        self.broken = failed;
    }

    fn observations(&self) -> &[f32] {
        &self.obs
    }

    fn step(&mut self, actions: &[f32], out: &mut StepResult) -> Result<(), TaskError> {
        let (ad, ow) = (self.spec.act_dim, self.spec.obs_width());
        if let Some(msg) = &self.broken {
            return Err(TaskError::Gym(format!(
                "the task could not be reset: {msg}"
            )));
        }
        if actions.len() != self.n * ad {
            return Err(TaskError::ActionShape {
                got: actions.len(),
                expected: self.n * ad,
            });
        }
        if let Some(k) = actions.iter().position(|a| !a.is_finite()) {
            return Err(TaskError::NonFiniteAction {
                env: k / ad,
                index: k % ad,
                value: actions[k],
            });
        }
        let rw = self.spec.row_width();
        let fw = self.spec.fields_width();
        out.rows.resize(self.n * rw, 0.0);
        out.dones.clear();
        out.dones.resize(self.n, Done::No);
        out.episodes.clear();
        let mut env = 0;
        for w in &mut self.workers {
            self.sent.clear();
            for a in &actions[env * ad..(env + w.envs) * ad] {
                let k = self.sent.len() % ad;
                let (s, o) = self.scale[k];
                self.sent.push(o + s * a.clamp(-1.0, 1.0));
            }
            env += w.envs;
            w.send_step(&self.sent).map_err(TaskError::Gym)?;
        }
        let mut env = 0;
        for (w, s) in self.workers.iter_mut().zip(&mut self.stepped) {
            w.take_step(s).map_err(TaskError::Gym)?;
            for i in 0..w.envs {
                let e = env + i;
                let last = &s.last[i * w.obs..(i + 1) * w.obs];
                let next = &s.next[i * w.obs..(i + 1) * w.obs];
                let info = &s.info[i * w.info..(i + 1) * w.info];
                Self::finite("observation", e, last)?;
                Self::finite("observation after its reset", e, next)?;
                Self::finite("info fields", e, info)?;
                let row = &mut out.rows[e * rw..(e + 1) * rw];
                Self::fields(&self.slices, last, &mut row[..ow]);
                row[ow..fw].copy_from_slice(info);
                for (r, a) in row[fw..].iter_mut().zip(&actions[e * ad..(e + 1) * ad]) {
                    *r = a.clamp(-1.0, 1.0);
                }
                Self::fields(&self.slices, next, &mut self.obs[e * ow..(e + 1) * ow]);
                self.episodes[e].push(f64::from(s.tps[i]));
                let done = if s.terminated[i] != 0 {
                    Done::Terminated
                } else if s.truncated[i] != 0 {
                    Done::Truncated
                } else {
                    Done::No
                };
                if done != Done::No {
                    let tps = self.episodes[e].value(self.agg);
                    out.episodes.push((e, tps));
                    self.tracker.push(tps);
                    self.episodes[e] = EpisodeAcc::default();
                }
                out.dones[e] = done;
            }
            env += w.envs;
        }
        Ok(())
    }

    fn tps(&self) -> f64 {
        self.tracker.mean().unwrap_or_else(|| {
            let sum: f64 = self.episodes.iter().map(|e| e.value(self.agg)).sum();
            sum / self.n as f64
        })
    }

    fn stats(&self) -> TaskStats {
        TaskStats {
            episodes: self.tracker.total(),
            blowups: 0,
            running_average: None,
        }
    }

    fn scene(&self, _env: usize) -> Scene {
        Scene::default()
    }
}

#[cfg(test)]
mod tests;
