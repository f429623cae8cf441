//! Finding a task: the built-in ones from one table (`tasks/models/index.toml`, with every file
//! of `tasks/models/` compiled into the binary), or a task file by its path. Either way the
//! result is a [`TaskDef`]: the spec, what its file says besides (`[train]`, `[[offline]]`,
//! `[trainer]`), and how to make batches of it.

use std::path::{Path, PathBuf};
use std::sync::{Arc, OnceLock};

use serde::Deserialize;

use crate::file::{Header, Simulator, TaskFileError};
use crate::gym::GymDef;
use crate::point_mass::PointDef;
use crate::rapier::scenes;
use crate::robot::RobotDef;
use crate::spec::TaskSpec;
use crate::{Task, TaskError};

include!(concat!(env!("OUT_DIR"), "/models.rs"));

/// A task file's `[trainer]`: the command (placeholders unreplaced), its time limit, and the
/// directory it runs in (the task file's).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Trainer {
    /// Program and arguments, with `{reward}`, `{out}`, `{steps}`, `{seed}`, `{task}`.
    pub command: Vec<String>,
    /// Seconds before the command is stopped.
    pub timeout_secs: u64,
    /// Where it runs: the task file's directory, absolute.
    pub dir: PathBuf,
    /// What `{python}` becomes: the file's interpreter ([`crate::file::python`]).
    pub python: String,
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
    /// The probes its file declares (`[[probe]]`), for the task's trajectory bank.
    pub probes: Vec<crate::file::header::ProbeTable>,
    pub(crate) maker: Maker,
}

#[derive(Clone)]
pub(crate) enum Maker {
    Scene(scenes::MakeFn),
    Robot(Arc<RobotDef>),
    Gym(Arc<GymDef>),
    Point(Arc<PointDef>),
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
        match &self.maker {
            Maker::Scene(f) => Ok(f(n_envs, threads)),
            Maker::Robot(def) => Ok(def.make(n_envs, threads)),
            Maker::Gym(def) => crate::gym::make(def, n_envs, threads),
            Maker::Point(def) => def.make(n_envs, threads),
        }
    }

    /// For a Gymnasium task, starts its environment once and checks it against the task file
    /// (sizes, bounds, episode length), so a mismatch is refused before any training; other
    /// tasks have nothing to check.
    pub fn probe(&self) -> Result<(), TaskError> {
        match &self.maker {
            Maker::Gym(def) => crate::gym::probe(def).map(|_| ()),
            _ => Ok(()),
        }
    }

    /// Whether it is a Gymnasium environment (stepped in Python, not drawn by `render`).
    pub fn is_gym(&self) -> bool {
        matches!(self.maker, Maker::Gym(_))
    }

    /// The robot behind it, when it is one.
    pub fn robot(&self) -> Option<&Arc<RobotDef>> {
        match &self.maker {
            Maker::Robot(r) => Some(r),
            _ => None,
        }
    }

    /// A task of a file's header, with its spec and maker.
    fn of_file(
        header: &Header,
        path: &Path,
        source: String,
        spec: TaskSpec,
        maker: Maker,
    ) -> TaskDef {
        TaskDef {
            spec,
            source,
            train: header.train.clone(),
            offline: header
                .offline
                .iter()
                .map(|u| (u.name.clone(), u.body.clone()))
                .collect(),
            probes: header.probe.clone(),
            trainer: header.trainer.as_ref().map(|t| Trainer {
                command: t.command.clone(),
                timeout_secs: t.timeout_secs,
                dir: crate::file::dir_of(path),
                python: match &maker {
                    Maker::Gym(g) => crate::gym::python_of(g),
                    _ => crate::file::python(path, None),
                },
            }),
            maker,
        }
    }
}

/// Loads the task file at `path` (named `source` in the definition) whose files come through
/// `files`.
fn load_file(
    path: &Path,
    source: String,
    files: crate::robot::mjcf::Files<'_>,
) -> Result<TaskDef, TaskFileError> {
    let bytes = files(path).map_err(|e| TaskFileError {
        file: path.display().to_string(),
        line: 0,
        message: format!("cannot read the task file: {e}"),
    })?;
    let text = String::from_utf8(bytes).map_err(|e| TaskFileError {
        file: path.display().to_string(),
        line: 0,
        message: format!("the task file is not UTF-8: {e}"),
    })?;
    let split = crate::file::split(&text, path)?;
    let h = &split.header;
    Ok(match split.simulator {
        Simulator::Robot => {
            let def = Arc::new(crate::robot::load::parse_split(&split, path, files)?);
            TaskDef::of_file(h, path, source, def.spec.clone(), Maker::Robot(def))
        }
        Simulator::Gymnasium | Simulator::TrainerOnly => {
            let def = Arc::new(crate::gym::file::parse_split(&split, path)?);
            TaskDef::of_file(h, path, source, def.spec.clone(), Maker::Gym(def))
        }
        Simulator::PointMass => {
            let def = Arc::new(crate::point_mass::parse_split(&split)?);
            TaskDef::of_file(h, path, source, def.spec.clone(), Maker::Point(def))
        }
    })
}

/// One entry of `tasks/models/index.toml`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Entry {
    name: String,
    scene: Option<String>,
    file: Option<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Index {
    task: Vec<Entry>,
}

/// Where the built-in files are said to be.
const BASE: &str = "tasks/models";

/// The registry's entries, in order.
fn index() -> &'static [Entry] {
    static INDEX: OnceLock<Vec<Entry>> = OnceLock::new();
    INDEX.get_or_init(|| {
        let (_, text) = MODEL_FILES
            .iter()
            .find(|(p, _)| *p == "index.toml")
            .expect("tasks/models/index.toml is embedded");
        let text = std::str::from_utf8(text).expect("index.toml is UTF-8");
        toml::from_str::<Index>(text)
            .expect("tasks/models/index.toml is a list of [[task]] entries")
            .task
    })
}

/// A file built into the binary, by its path under `tasks/models`.
fn built_in_file(path: &Path) -> std::io::Result<Vec<u8>> {
    MODEL_FILES
        .iter()
        .find(|(f, _)| Path::new(BASE).join(f) == path)
        .map(|(_, b)| b.to_vec())
        .ok_or_else(|| {
            std::io::Error::new(
                std::io::ErrorKind::NotFound,
                "not among the built-in models' files",
            )
        })
}

/// A built-in task file's task, loaded once.
fn built_in_file_task(k: usize, file: &str) -> Result<TaskDef, TaskError> {
    static CACHE: OnceLock<Vec<OnceLock<Result<TaskDef, TaskFileError>>>> = OnceLock::new();
    let cache = CACHE.get_or_init(|| index().iter().map(|_| OnceLock::new()).collect());
    cache[k]
        .get_or_init(|| {
            let path = Path::new(BASE).join(file);
            load_file(&path, "built-in".into(), &built_in_file)
        })
        .clone()
        .map_err(TaskError::File)
}

/// The names of every built-in task, in order of difficulty.
pub fn names() -> Vec<&'static str> {
    index().iter().map(|e| e.name.as_str()).collect()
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
    if name.ends_with(".toml") {
        let path = Path::new(name);
        return load_file(path, path.display().to_string(), &crate::robot::mjcf::disk)
            .map_err(TaskError::File);
    }
    let Some(k) = index().iter().position(|e| e.name == name) else {
        return Err(TaskError::Unknown(name.to_string()));
    };
    let e = &index()[k];
    match (&e.scene, &e.file) {
        (Some(scene), None) => {
            let (spec, make) = scenes::by_name(scene)
                .unwrap_or_else(|| panic!("index.toml names an unknown scene `{scene}`"));
            Ok(TaskDef {
                spec,
                source: "built-in".into(),
                train: None,
                offline: Vec::new(),
                probes: Vec::new(),
                trainer: None,
                maker: Maker::Scene(make),
            })
        }
        (None, Some(file)) => built_in_file_task(k, file),
        _ => panic!("index.toml: task `{name}` needs one of `scene` or `file`"),
    }
}

/// Builds `n_envs` environments of the named task on `threads` threads.
pub fn make(name: &str, n_envs: usize, threads: usize) -> Result<Box<dyn Task>, TaskError> {
    resolve(name)?.make(n_envs, threads)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_registry_entry_loads_under_its_own_name_and_every_robot_file_is_registered() {
        let names = names();
        assert_eq!(&names[..3], ["cart-pole", "ball-balance", "quadcopter"]);
        for e in index() {
            let d = resolve(&e.name).unwrap_or_else(|err| panic!("{}: {err}", e.name));
            assert_eq!(
                d.spec.name, e.name,
                "index.toml names {:?} by another name",
                e.file
            );
            assert_eq!(d.source, "built-in");
        }
        // Every task file at the top of tasks/models is a built-in task.
        for (path, _) in MODEL_FILES {
            if !path.contains('/') && path.ends_with(".toml") && *path != "index.toml" {
                assert!(
                    index().iter().any(|e| e.file.as_deref() == Some(path)),
                    "tasks/models/{path} has no entry in index.toml"
                );
            }
        }
        let e = resolve("no-such-task").err().unwrap();
        assert!(
            e.to_string()
                .contains("known tasks: cart-pole, ball-balance"),
            "{e}"
        );
    }
}
