//! The one boundary every simulator sits behind: a [`Backend`] steps a batch of environments at
//! once and says, per environment, what the frame ([`crate::frame`]) needs to know: the fields
//! of the reward row, whether the episode failed or the simulator cut it short, the step's
//! contribution to the TPS, and whether its physics stayed sound.
//!
//! Backends: the built-in rapier scenes (one rapier world per environment,
//! [`crate::rapier::scenes`]); robots from MJCF task files ([`crate::robot::Robot`], over a
//! physics engine that shows its state through [`crate::robot::Physics`]); Gymnasium
//! environments in Python worker processes ([`crate::gym`]); and an analytic point mass
//! ([`crate::point_mass`]). A backend never sees threads: the frame splits a batch into shards,
//! one backend each, and steps the shards in parallel.

use crate::TaskError;
use crate::scene::Scene;

/// Random number generator of one environment: ChaCha8, stream = the env's index in the task,
/// so a trajectory depends on the seed and the actions, not on how the batch is split.
pub type EnvRng = rand_chacha::ChaCha8Rng;

/// A simulator of a batch of environments of one task.
pub trait Backend: Send {
    /// Environments in the batch.
    fn len(&self) -> usize;

    /// Whether the batch is empty.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Starts a new episode in each environment of `envs` (indices into the batch, ascending);
    /// environment `e` draws from `rngs[e]` (`rngs` holds one stream per environment).
    fn reset(&mut self, envs: &[usize], rngs: &mut [EnvRng]) -> Result<(), TaskError>;

    /// Starts a new episode in every environment (the task's reset, with freshly seeded
    /// streams); by default [`Backend::reset`] of them all.
    fn reset_all(&mut self, rngs: &mut [EnvRng]) -> Result<(), TaskError> {
        let all: Vec<usize> = (0..self.len()).collect();
        self.reset(&all, rngs)
    }

    /// Advances every environment one control step; `actions` holds the task's action width
    /// per environment, each value already clamped to [-1, 1].
    fn step(&mut self, actions: &[f32]) -> Result<(), TaskError>;

    /// Writes environment `env`'s fields (the observation, then the reward-only fields:
    /// [`crate::TaskSpec::fields_width`] values) as they are now: after a step, the state it
    /// reached; after a reset, the new episode's start.
    fn observe(&self, env: usize, out: &mut [f32]);

    /// Whether the last step failed the episode (the frame resets it).
    fn terminated(&self, env: usize) -> bool;

    /// Whether the simulator itself ended the episode at the last step without a failure (a
    /// Gymnasium environment's own time limit); the frame truncates at the task's step limit
    /// on its own.
    fn truncated(&self, _env: usize) -> bool {
        false
    }

    /// The last step's contribution to the episode's TPS.
    fn perf(&self, env: usize) -> f64;

    /// The episode's TPS when it is not an aggregate of [`Backend::perf`] (asked as the
    /// episode ends, before the reset): for example the mean distance over its last steps.
    fn episode_score(&self, _env: usize) -> Option<f64> {
        None
    }

    /// Whether the physical state is finite and the simulator saw nothing non-finite.
    fn healthy(&self, env: usize) -> bool;

    /// What environment `env` looks like now.
    fn scene(&self, _env: usize) -> Scene {
        Scene::default()
    }
}
