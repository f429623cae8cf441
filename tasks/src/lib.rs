//! The task suite of sdkre: every simulator behind one boundary, every task behind one
//! [`Task`] trait.
//!
//! - [`file`]: the one task-file front end (the shared header, one part per simulator);
//! - [`registry`]: the built-in tasks from one table, or a task file by path ([`resolve`]);
//! - [`backend`]: the batched [`backend::Backend`] every simulator implements;
//! - [`frame`]: what makes a backend a [`Task`] (action checks, reward rows, episodes, the TPS
//!   and its tracker, blow-ups, threads);
//! - the simulators: [`rapier`] (the built-in scenes, and robots as rapier multibodies),
//!   [`robot`] (MJCF robots' rules over any physics engine's neutral state view), [`gym`]
//!   (Gymnasium environments in Python workers), [`point_mass`] (an analytic point mass);
//! - [`spec`] (the named fields of a task's rows, its `Obs` view), [`tps`] (the Task
//!   Performance Score), [`scene`] (what a frame of a rollout shows), [`math`].
//!
//! Every task is a batch of N environments, seeded, with terminations and truncations and
//! auto-reset, and a ground-truth TPS computed by the task itself, never by the reward.

pub mod articulated;
pub mod backend;
pub mod file;
pub mod frame;
pub mod gym;
pub mod math;
pub mod point_mass;
pub mod rapier;
pub mod registry;
pub mod robot;
pub mod scene;
pub mod spec;
pub mod tps;

pub use backend::{Backend, EnvRng};
pub use file::TaskFileError;
pub use frame::Frame;
pub use registry::{TaskDef, Trainer, built_ins, make, names, resolve};
pub use scene::Scene;
pub use spec::{Field, FieldKind, Layout, PlacedField, TaskSpec, Text};
pub use tps::{TpsAgg, TpsTracker};

/// How an environment's step ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Done {
    /// The episode goes on.
    #[default]
    No,
    /// The episode failed (or the physics blew up); the env was reset.
    Terminated,
    /// The episode reached its step limit; the env was reset.
    Truncated,
}

/// The result of stepping a batch, owned by the caller and reused.
#[derive(Clone, Debug, Default)]
pub struct StepResult {
    /// Reward rows, `row_width` values per env: the post-step observation (before any reset)
    /// followed by the applied (clamped) action.
    pub rows: Vec<f32>,
    /// How each env's step ended.
    pub dones: Vec<Done>,
    /// Episodes that ended in this step: (env, episode TPS).
    pub episodes: Vec<(usize, f64)>,
}

/// Counters of a task's life so far.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TaskStats {
    /// Episodes finished.
    pub episodes: u64,
    /// Environments reset because their physics went non-finite.
    pub blowups: u64,
    /// IsaacGymEnvs' running average of consecutive successes, for tasks that count them.
    pub running_average: Option<f64>,
}

/// Bad input to a task.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum TaskError {
    /// The action batch has the wrong length.
    #[error("action batch has {got} values, expected {expected}")]
    ActionShape {
        /// Values given.
        got: usize,
        /// Values expected (envs x action width).
        expected: usize,
    },
    /// An action is NaN or infinite. Finite actions outside [-1, 1] are clamped instead.
    #[error(
        "action {index} of env {env} is {value}; actions must be finite (finite values are clamped to [-1, 1])"
    )]
    NonFiniteAction {
        /// Environment.
        env: usize,
        /// Action index.
        index: usize,
        /// The value.
        value: f32,
    },
    /// No task of that name.
    #[error("unknown task `{0}`; known tasks: {known} (or a path to a task file, `.toml`)", known = names().join(", "))]
    Unknown(String),
    /// A task file (or its model) that cannot be used.
    #[error("{0}")]
    File(#[from] TaskFileError),
    /// A Gymnasium environment that cannot be started, does not match its task file, or failed.
    #[error("{0}")]
    Gym(String),
}

/// A batch of environments of one task.
pub trait Task: Send {
    /// The task's spec.
    fn spec(&self) -> &TaskSpec;
    /// Number of environments.
    fn num_envs(&self) -> usize;
    /// Resets every environment; env `i` draws from stream `i` of the seed.
    fn reset(&mut self, seed: u64);
    /// The current policy observations, `obs_width` values per env.
    fn observations(&self) -> &[f32];
    /// Steps every env with its action (`act_dim` values per env).
    fn step(&mut self, actions: &[f32], out: &mut StepResult) -> Result<(), TaskError>;
    /// The task's TPS: the mean over the last 100 finished episodes (before any finished, the
    /// mean of the episodes in progress).
    fn tps(&self) -> f64;
    /// Counters.
    fn stats(&self) -> TaskStats;
    /// What environment `env` looks like now (for rendering a rollout).
    fn scene(&self, env: usize) -> scene::Scene;
}

/// A task stepped with actions drawn uniformly from [-1, 1]: the rollouts `sdkre eval`, the
/// tests and the benchmarks feed rewards with. Deterministic per seed (the task is reset with
/// it and the actions come from a ChaCha8 stream of it); one physics thread.
pub struct RandomRollout {
    task: Box<dyn Task>,
    rng: rand_chacha::ChaCha8Rng,
    actions: Vec<f32>,
    out: StepResult,
}

impl RandomRollout {
    /// `n_envs` environments of the named task, reset with `seed`.
    pub fn new(name: &str, n_envs: usize, seed: u64) -> Result<RandomRollout, TaskError> {
        use rand::SeedableRng;
        let mut task = make(name, n_envs, 1)?;
        task.reset(seed);
        let len = n_envs * task.spec().act_dim;
        Ok(RandomRollout {
            task,
            rng: rand_chacha::ChaCha8Rng::seed_from_u64(seed),
            actions: vec![0.0; len],
            out: StepResult::default(),
        })
    }

    /// One step with fresh random actions; its result (reward rows included).
    pub fn step(&mut self) -> Result<&StepResult, TaskError> {
        use rand::Rng;
        for a in &mut self.actions {
            *a = self.rng.random_range(-1.0..1.0);
        }
        self.task.step(&self.actions, &mut self.out)?;
        Ok(&self.out)
    }

    /// The reward rows after `steps` steps.
    pub fn rows_after(&mut self, steps: usize) -> Result<Vec<f32>, TaskError> {
        for _ in 0..steps {
            self.step()?;
        }
        Ok(self.out.rows.clone())
    }
}
