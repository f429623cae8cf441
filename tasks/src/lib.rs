//! The task suite of sdkre: rapier3d simulations behind one [`Task`] trait.
//!
//! Every task is vectorised over N environments ([`VecTask`]), seeded, with named observation
//! fields ([`TaskSpec`]), terminations and truncations with auto-reset, and a ground-truth Task
//! Performance Score computed by the task itself. The registry is [`TASKS`]; [`make`] builds one
//! by name.
//!
//! The trait is built for what comes later too (ant, humanoid, dexterous hands): an [`Env`] owns
//! an arbitrary rapier world (multibodies, many actuators, contacts), reports its observation as
//! named fields of any width, and decides its own termination and per-step performance.

pub mod ball_balance;
pub mod cart_pole;
pub mod quadcopter;
pub mod spec;
pub mod tps;
pub mod vec_env;
pub mod world;

pub use spec::{Field, FieldKind, Layout, PlacedField, TaskSpec};
pub use tps::{TpsAgg, TpsTracker};
pub use vec_env::{Env, EnvRng, VecTask};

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
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TaskStats {
    /// Episodes finished.
    pub episodes: u64,
    /// Environments reset because their physics went non-finite.
    pub blowups: u64,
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
    #[error("unknown task `{0}`; known tasks: {known}", known = names().join(", "))]
    Unknown(String),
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
}

/// A registered task.
pub struct TaskEntry {
    /// Task identifier.
    pub name: &'static str,
    /// Its spec.
    pub spec: fn() -> TaskSpec,
    /// Builds `n_envs` environments stepped on `threads` threads.
    pub make: fn(n_envs: usize, threads: usize) -> Box<dyn Task>,
}

fn boxed<E: Env + 'static>(n: usize, threads: usize) -> Box<dyn Task> {
    Box::new(VecTask::<E>::new(n, threads))
}

/// Every task, in order of difficulty.
pub const TASKS: &[TaskEntry] = &[
    TaskEntry {
        name: "cart-pole",
        spec: <cart_pole::CartPole as Env>::spec,
        make: boxed::<cart_pole::CartPole>,
    },
    TaskEntry {
        name: "ball-balance",
        spec: <ball_balance::BallBalance as Env>::spec,
        make: boxed::<ball_balance::BallBalance>,
    },
    TaskEntry {
        name: "quadcopter",
        spec: <quadcopter::Quadcopter as Env>::spec,
        make: boxed::<quadcopter::Quadcopter>,
    },
];

/// The names of every task.
pub fn names() -> Vec<&'static str> {
    TASKS.iter().map(|t| t.name).collect()
}

/// The registry entry of a task.
pub fn entry(name: &str) -> Result<&'static TaskEntry, TaskError> {
    TASKS
        .iter()
        .find(|t| t.name == name)
        .ok_or_else(|| TaskError::Unknown(name.to_string()))
}

/// Builds `n_envs` environments of the named task on `threads` threads.
pub fn make(name: &str, n_envs: usize, threads: usize) -> Result<Box<dyn Task>, TaskError> {
    Ok((entry(name)?.make)(n_envs, threads))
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
