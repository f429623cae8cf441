//! The task suite of sdkre: rapier3d simulations behind one [`Task`] trait.
//!
//! Every task is vectorised over N environments ([`VecTask`]), seeded, with named observation
//! fields ([`TaskSpec`]), terminations and truncations with auto-reset, and a ground-truth Task
//! Performance Score computed by the task itself. [`resolve`] finds a task by name, or loads one
//! from a task file; [`make`] builds a batch of it.
//!
//! Cart-pole, ball-balance and the quadcopter are written in Rust ([`BuiltIn`]); the ant, the
//! humanoid and any robot a user brings are data: an MJCF model and a TOML task file
//! ([`robot`]), the built-in ones compiled into the binary from `tasks/models/`.

pub mod ball_balance;
pub mod cart_pole;
pub mod gym;
pub mod quadcopter;
pub mod robot;
pub mod scene;
pub mod spec;
pub mod tps;
pub mod vec_env;
pub mod world;

pub use robot::TaskFileError;
pub use scene::Scene;
pub use spec::{Field, FieldKind, Layout, PlacedField, TaskSpec, Text};
pub use tps::{TpsAgg, TpsTracker};
pub use vec_env::{BuiltIn, Env, EnvRng, VecTask};

use std::path::Path;
use std::sync::{Arc, OnceLock};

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

/// A task file's `[trainer]`: the command (placeholders unreplaced), its time limit, and the
/// directory it runs in (the task file's).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Trainer {
    /// Program and arguments, with `{reward}`, `{out}`, `{steps}`, `{seed}`, `{task}`.
    pub command: Vec<String>,
    /// Seconds before the command is stopped.
    pub timeout_secs: u64,
    /// Where it runs: the task file's directory.
    pub dir: std::path::PathBuf,
}

/// A task ready to be built: its spec, what its file says besides, and how to make batches.
#[derive(Clone)]
pub struct TaskDef {
    /// The spec.
    pub spec: TaskSpec,
    /// Where it is defined: `built-in`, or the task file's path.
    pub source: String,
    /// The training settings of its task file (`[train]`): a partial `sdkre train` config.
    pub train: Option<toml::Table>,
    /// The offline proposer's unit library of its task file: (name, expression).
    pub offline: Vec<(String, String)>,
    /// The task file's own training command, which trains its candidates instead of sdkre's PPO.
    pub trainer: Option<Trainer>,
    maker: Maker,
}

#[derive(Clone)]
enum Maker {
    BuiltIn(fn(usize, usize) -> Box<dyn Task>),
    Robot(Arc<robot::RobotDef>),
    Gym(Arc<gym::GymDef>),
}

impl std::fmt::Debug for TaskDef {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TaskDef")
            .field("name", &self.spec.name)
            .field("source", &self.source)
            .finish()
    }
}

impl TaskDef {
    /// `n_envs` environments stepped on `threads` threads (a Gymnasium task: in as many
    /// Python processes, which can fail to start).
    pub fn make(&self, n_envs: usize, threads: usize) -> Result<Box<dyn Task>, TaskError> {
        Ok(match &self.maker {
            Maker::BuiltIn(f) => f(n_envs, threads),
            Maker::Gym(def) => Box::new(gym::GymTask::new(def, n_envs, threads)?),
            Maker::Robot(def) => {
                let def = def.clone();
                let t = VecTask::with(def.spec.clone(), def.tps_agg(), n_envs, threads, || {
                    def.env()
                });
                if def.counts_successes() {
                    Box::new(t.with_running_average())
                } else {
                    Box::new(t)
                }
            }
        })
    }

    /// For a Gymnasium task, starts its environment once and checks it against the task file
    /// (sizes, bounds, episode length), so a mismatch is refused before any training; other
    /// tasks have nothing to check.
    pub fn probe(&self) -> Result<(), TaskError> {
        match &self.maker {
            Maker::Gym(def) => gym::probe(def).map(|_| ()),
            _ => Ok(()),
        }
    }

    /// Whether it is a Gymnasium environment (stepped in Python, not drawn by `render`).
    pub fn is_gym(&self) -> bool {
        matches!(self.maker, Maker::Gym(_))
    }

    fn gym(def: gym::GymDef) -> TaskDef {
        let dir = def.path.parent().unwrap_or(Path::new(".")).to_path_buf();
        let dir = std::fs::canonicalize(&dir).unwrap_or(dir);
        TaskDef {
            trainer: def.file.trainer.as_ref().map(|t| Trainer {
                command: t.command.clone(),
                timeout_secs: t.timeout_secs,
                dir,
            }),
            spec: def.spec.clone(),
            source: def.path.display().to_string(),
            train: def.file.train.clone(),
            offline: def
                .file
                .offline
                .iter()
                .map(|u| (u.name.clone(), u.body.clone()))
                .collect(),
            maker: Maker::Gym(Arc::new(def)),
        }
    }

    fn robot(def: Arc<robot::RobotDef>, source: String) -> TaskDef {
        TaskDef {
            spec: def.spec.clone(),
            source,
            train: def.file.train.clone(),
            offline: def
                .file
                .offline
                .iter()
                .map(|u| (u.name.clone(), u.body.clone()))
                .collect(),
            trainer: None,
            maker: Maker::Robot(def),
        }
    }
}

fn built_in<E: BuiltIn + 'static>() -> TaskDef {
    TaskDef {
        spec: E::spec(),
        source: "built-in".into(),
        train: None,
        offline: Vec::new(),
        trainer: None,
        maker: Maker::BuiltIn(|n, threads| Box::new(VecTask::<E>::new(n, threads))),
    }
}

/// A built-in robot: its name, its task file, its model (path under `tasks/models`, text), and
/// the files its model includes or names (path under `tasks/models`, bytes).
struct BuiltInModel {
    name: &'static str,
    task: &'static str,
    model: (&'static str, &'static str),
    files: &'static [(&'static str, &'static [u8])],
}

/// The built-in robots, their files compiled into the binary.
const MODELS: &[BuiltInModel] = &[
    BuiltInModel {
        name: "ant",
        task: include_str!("../models/ant.toml"),
        model: ("ant.xml", include_str!("../models/ant.xml")),
        files: &[],
    },
    BuiltInModel {
        name: "humanoid",
        task: include_str!("../models/humanoid.toml"),
        model: ("humanoid.xml", include_str!("../models/humanoid.xml")),
        files: &[],
    },
    BuiltInModel {
        name: "shadow-hand",
        task: include_str!("../models/shadow-hand.toml"),
        model: (
            "shadow_hand/shadow_hand.xml",
            include_str!("../models/shadow_hand/shadow_hand.xml"),
        ),
        files: &[
            (
                "shadow_hand/shared.xml",
                include_bytes!("../models/shadow_hand/shared.xml"),
            ),
            (
                "shadow_hand/shared_asset.xml",
                include_bytes!("../models/shadow_hand/shared_asset.xml"),
            ),
            (
                "shadow_hand/robot.xml",
                include_bytes!("../models/shadow_hand/robot.xml"),
            ),
            (
                "shadow_hand/forearm_electric_cvx.stl",
                include_bytes!("../models/shadow_hand/forearm_electric_cvx.stl"),
            ),
        ],
    },
    BuiltInModel {
        name: "allegro-hand",
        task: include_str!("../models/allegro-hand.toml"),
        model: (
            "allegro_hand/allegro_hand.xml",
            include_str!("../models/allegro_hand/allegro_hand.xml"),
        ),
        files: &[],
    },
];

/// A built-in robot, parsed once.
fn model_task(name: &str) -> Option<Result<TaskDef, TaskError>> {
    static CACHE: OnceLock<Vec<Result<Arc<robot::RobotDef>, TaskFileError>>> = OnceLock::new();
    let base = Path::new("tasks/models");
    let all = CACHE.get_or_init(|| {
        MODELS
            .iter()
            .map(|m| {
                let path = base.join(format!("{}.toml", m.name));
                let files = |p: &Path| -> std::io::Result<Vec<u8>> {
                    m.files
                        .iter()
                        .find(|(f, _)| base.join(f) == p)
                        .map(|(_, b)| b.to_vec())
                        .ok_or_else(|| {
                            std::io::Error::new(
                                std::io::ErrorKind::NotFound,
                                "not among the built-in model's files",
                            )
                        })
                };
                robot::parse_with(m.task, &path, &files, |_| {
                    Ok((m.model.1.to_string(), base.join(m.model.0)))
                })
                .map(Arc::new)
            })
            .collect()
    });
    let k = MODELS.iter().position(|m| m.name == name)?;
    Some(match &all[k] {
        Ok(def) => Ok(TaskDef::robot(def.clone(), "built-in".into())),
        Err(e) => Err(TaskError::File(e.clone())),
    })
}

/// The names of every built-in task, in order of difficulty.
pub fn names() -> Vec<&'static str> {
    vec![
        "cart-pole",
        "ball-balance",
        "quadcopter",
        "ant",
        "humanoid",
        "shadow-hand",
        "allegro-hand",
    ]
}

/// Every built-in task, in order of difficulty.
pub fn built_ins() -> Vec<TaskDef> {
    names()
        .into_iter()
        .map(|n| resolve(n).expect("built-in tasks load"))
        .collect()
}

/// A task by its built-in name, or the task file at that path (`.toml`).
pub fn resolve(name: &str) -> Result<TaskDef, TaskError> {
    match name {
        "cart-pole" => Ok(built_in::<cart_pole::CartPole>()),
        "ball-balance" => Ok(built_in::<ball_balance::BallBalance>()),
        "quadcopter" => Ok(built_in::<quadcopter::Quadcopter>()),
        n if n.ends_with(".toml") => {
            let path = Path::new(n);
            if is_gym_file(path) {
                return Ok(TaskDef::gym(gym::file::load(path)?));
            }
            let def = robot::load(path)?;
            Ok(TaskDef::robot(Arc::new(def), path.display().to_string()))
        }
        n => model_task(n).unwrap_or_else(|| Err(TaskError::Unknown(n.to_string()))),
    }
}

/// Whether the task file at `path` describes a Gymnasium environment or a trainer of the user's
/// own (it has a `[gymnasium]` or `[trainer]` table); a file that cannot be read or parsed is
/// left to the robot loader's messages.
fn is_gym_file(path: &Path) -> bool {
    std::fs::read_to_string(path)
        .ok()
        .and_then(|t| t.parse::<toml::Table>().ok())
        .is_some_and(|t| t.contains_key("gymnasium") || t.contains_key("trainer"))
}

/// Builds `n_envs` environments of the named task on `threads` threads.
pub fn make(name: &str, n_envs: usize, threads: usize) -> Result<Box<dyn Task>, TaskError> {
    resolve(name)?.make(n_envs, threads)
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
