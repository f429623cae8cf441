//! The Gymnasium task file: a TOML document that makes a Gymnasium environment a task. It names
//! the environment (a registered id and its keyword arguments, or a `module:callable`), the
//! interpreter that can import it, the observation fields the reward sees (slices of the
//! environment's observation, each with its unit and the line the language model sees), the
//! reward-only fields read from `info`, one line per action value, the episode length and the
//! TPS. Unknown keys are refused with the file, line and key, as in robot task files; what can
//! only be checked against the live environment (sizes, bounds) is checked when it starts.

use std::path::Path;

use serde::Deserialize;

use crate::robot::TaskFileError;
use crate::robot::file::OfflineUnit;
use crate::robot::load::{Lines, valid_field_name, valid_task_name};
use crate::spec::{Field, FieldKind, TaskSpec};
use crate::tps::TpsAgg;

/// A Gymnasium task file as written.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GymFile {
    /// Task identifier (lower-case letters, digits and `-`).
    pub name: String,
    /// One or two sentences for the language model: what the agent must do.
    pub description: String,
    /// The environment sdkre's PPO steps (optional when `[trainer]` trains it).
    pub gymnasium: Option<Environment>,
    /// A training command of the user's own that trains each candidate instead of sdkre's PPO.
    pub trainer: Option<Trainer>,
    /// Steps after which an episode is truncated (passed to `gymnasium.make`).
    pub max_episode_steps: u32,
    /// Seconds per step, as the language model sees it (default: the environment's `dt`, when
    /// it has one, is only checked against this; 0 when unknown).
    #[serde(default)]
    pub control_dt: f32,
    /// The observation fields, in order: what the policy sees and the reward reads. Together
    /// they cover every value of the environment's observation.
    pub obs: Vec<ObsSlice>,
    /// Fields only the reward sees, read from each step's `info`.
    #[serde(default)]
    pub extra: Vec<InfoField>,
    /// One line per action value, in order: what it drives. Actions in [-1, 1] are scaled to
    /// the action space's bounds.
    pub actions: Vec<String>,
    /// The task's performance score.
    pub tps: Tps,
    /// Training settings for this task: a partial `sdkre train` config.
    pub train: Option<toml::Table>,
    /// The offline proposer's unit library for this task.
    #[serde(default)]
    pub offline: Vec<OfflineUnit>,
}

/// `[gymnasium]`: how the environment is made.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Environment {
    /// A registered id, for `gymnasium.make(id, **kwargs)`.
    pub id: Option<String>,
    /// Or `module:callable`, called with `kwargs`, that returns one environment.
    pub make: Option<String>,
    /// Keyword arguments.
    #[serde(default)]
    pub kwargs: toml::Table,
    /// The Python interpreter (a command on PATH, or a path relative to this file); the
    /// environment variable `SDKRE_PYTHON` overrides it. Default `python3`.
    pub python: Option<String>,
}

/// `[trainer]`: a command that trains one candidate. It gets the candidate's reward component
/// and a directory, and writes `log.jsonl` there through `sdkre.TrainingLog` (Python), one row per
/// iteration with the env-steps, the TPS, the mean total reward and every unit's mean.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Trainer {
    /// The program and its arguments; `{reward}` (the component, `.wasm`), `{out}` (the
    /// directory the log goes to), `{steps}` (the env-step budget), `{seed}`, `{task}` (this
    /// file) and `{python}` (`SDKRE_PYTHON`, else `python3`) are replaced in every argument. Run
    /// from this file's directory.
    pub command: Vec<String>,
    /// Seconds after which the command is stopped and the candidate fails (default one hour).
    #[serde(default = "hour")]
    pub timeout_secs: u64,
}

fn hour() -> u64 {
    3600
}

/// `[[obs]]`: values of the environment's observation.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObsSlice {
    /// The field's name in `Obs`: a Rust identifier.
    pub name: String,
    /// One value: its index in the observation.
    pub index: Option<usize>,
    /// Several: `[start, end)` in the observation.
    pub slice: Option<[usize; 2]>,
    /// `scalar`, `vec3`, `quat` or `array` (default: `scalar` for one value, else `array`).
    pub kind: Option<String>,
    /// Physical unit, as the language model sees it.
    #[serde(default)]
    pub unit: String,
    /// The line the language model sees.
    pub doc: String,
}

/// `[[extra]]`: a reward-only field read from `info[key]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InfoField {
    /// The field's name in `Obs`.
    pub name: String,
    /// The `info` key.
    pub info: String,
    /// Number of values.
    #[serde(default = "one")]
    pub width: usize,
    /// As for `[[obs]]`.
    pub kind: Option<String>,
    /// Physical unit.
    #[serde(default)]
    pub unit: String,
    /// The line the language model sees.
    pub doc: String,
}

fn one() -> usize {
    1
}

/// `[tps]`: a per-step value aggregated over each episode.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Tps {
    /// The `info` key of the per-step value; without it, the environment's own reward.
    pub info: Option<String>,
    /// `sum`, `mean`, `last` or `max` over the episode's steps.
    pub agg: TpsAgg,
    /// What the TPS means, for the language model and the tables.
    pub doc: String,
}

/// A loaded Gymnasium task: its file, where it is, and the spec derived from it.
#[derive(Clone, Debug)]
pub struct GymDef {
    /// The file, as written.
    pub file: GymFile,
    /// The file's path.
    pub path: std::path::PathBuf,
    /// The spec.
    pub spec: TaskSpec,
    /// The observation slices, in field order: `[start, end)`.
    pub slices: Vec<(usize, usize)>,
    /// The observation's size the fields cover (the largest end).
    pub obs_size: usize,
}

fn kind_of(
    l: &Lines<'_>,
    name: &str,
    kind: Option<&str>,
    width: usize,
) -> Result<FieldKind, TaskFileError> {
    let k = match kind {
        None if width == 1 => FieldKind::Scalar,
        None | Some("array") => FieldKind::Array,
        Some("scalar") => FieldKind::Scalar,
        Some("vec3") => FieldKind::Vec3,
        Some("quat") => FieldKind::Quat,
        Some(k) => {
            return Err(l.at(
                l.of(k),
                format!("field `{name}`: kind = \"{k}\" is not one of scalar, vec3, quat, array"),
            ));
        }
    };
    let fits = match k {
        FieldKind::Scalar => width == 1,
        FieldKind::Vec3 => width == 3,
        FieldKind::Quat => width == 4,
        FieldKind::Array => width >= 1,
    };
    if !fits {
        return Err(l.at(
            l.of(name),
            format!("field `{name}`: a {k:?} has the wrong number of values ({width})"),
        ));
    }
    Ok(k)
}

/// Parses a Gymnasium task file's text (`path` names it in errors and anchors relative paths).
pub fn parse(text: &str, path: &Path) -> Result<GymDef, TaskFileError> {
    let l = Lines::new(path, text);
    let file: GymFile = toml::from_str(text).map_err(|e| l.toml(&e))?;
    if !valid_task_name(&file.name) {
        return Err(l.at(
            l.of(&file.name),
            format!(
                "name `{}`: a task name is lower-case letters, digits and `-`",
                file.name
            ),
        ));
    }
    if let Some(env) = &file.gymnasium {
        match (&env.id, &env.make) {
            (Some(_), None) | (None, Some(_)) => {}
            _ => {
                return Err(l.at(
                    l.key("[gymnasium]"),
                    "[gymnasium]: give either `id` (a registered environment) or `make` \
                     (`module:callable`), not both or neither"
                        .into(),
                ));
            }
        }
        if let Some(m) = &env.make
            && !m
                .split_once(':')
                .is_some_and(|(a, b)| !a.is_empty() && !b.is_empty())
        {
            return Err(l.at(
                l.key("make"),
                format!("make = \"{m}\": write `module:callable`"),
            ));
        }
    }
    match &file.trainer {
        None if file.gymnasium.is_none() => {
            return Err(l.at(
                1,
                "the file names no environment: add a [gymnasium] table (an environment \
                 sdkre's PPO steps) or a [trainer] table (a command that trains each candidate)"
                    .into(),
            ));
        }
        Some(t) if t.command.is_empty() || t.command[0].is_empty() => {
            return Err(l.at(
                l.key("command"),
                "[trainer] command = []: give the program and its arguments".into(),
            ));
        }
        Some(t) if t.timeout_secs == 0 => {
            return Err(l.at(
                l.key("timeout_secs"),
                "[trainer] timeout_secs must be positive".into(),
            ));
        }
        _ => {}
    }
    if file.max_episode_steps == 0 {
        return Err(l.at(
            l.key("max_episode_steps"),
            "max_episode_steps must be positive".into(),
        ));
    }
    if !(file.control_dt.is_finite() && file.control_dt >= 0.0) {
        return Err(l.at(
            l.key("control_dt"),
            format!(
                "control_dt = {}: must be a positive number",
                file.control_dt
            ),
        ));
    }
    if file.obs.is_empty() {
        return Err(l.at(1, "the task observes nothing: add [[obs]] fields".into()));
    }
    if file.actions.is_empty() {
        return Err(l.at(
            l.key("actions"),
            "actions = []: write one line per action value".into(),
        ));
    }
    let mut names = std::collections::HashSet::new();
    let mut check_name = |name: &str| {
        if !valid_field_name(name) {
            return Err(l.at(
                l.of(name),
                format!(
                    "field `{name}`: a field name is a lower-case Rust identifier (not a \
                     keyword, not `actions`)"
                ),
            ));
        }
        if !names.insert(name.to_string()) {
            return Err(l.at(l.of(name), format!("field `{name}` is defined twice")));
        }
        Ok(())
    };
    let mut obs = Vec::new();
    let mut slices = Vec::new();
    for f in &file.obs {
        check_name(&f.name)?;
        let (a, b) = match (f.index, f.slice) {
            (Some(i), None) => (i, i + 1),
            (None, Some([a, b])) if a < b => (a, b),
            (None, Some([a, b])) => {
                return Err(l.at(
                    l.of(&f.name),
                    format!(
                        "field `{}`: slice = [{a}, {b}] is empty (write [start, end), end > start)",
                        f.name
                    ),
                ));
            }
            _ => {
                return Err(l.at(
                    l.of(&f.name),
                    format!(
                        "field `{}`: give either `index` (one value) or `slice` ([start, end))",
                        f.name
                    ),
                ));
            }
        };
        let width = b - a;
        obs.push(Field {
            name: f.name.clone().into(),
            width,
            kind: kind_of(&l, &f.name, f.kind.as_deref(), width)?,
            unit: f.unit.clone().into(),
            doc: f.doc.clone().into(),
        });
        slices.push((a, b));
    }
    let obs_size = slices.iter().map(|s| s.1).max().unwrap_or(0);
    let mut covered = vec![false; obs_size];
    for &(a, b) in &slices {
        covered[a..b].iter_mut().for_each(|c| *c = true);
    }
    if let Some(gap) = covered.iter().position(|c| !c) {
        let end = covered[gap..]
            .iter()
            .position(|c| *c)
            .map_or(obs_size, |k| gap + k);
        return Err(l.at(
            l.key("[[obs]]"),
            format!(
                "the [[obs]] fields leave observation values {gap}..{end} undescribed: the \
                 policy sees every value and the reward may read any, so give each a field \
                 (an `array` field may take several)"
            ),
        ));
    }
    let mut extra = Vec::new();
    for f in &file.extra {
        check_name(&f.name)?;
        if f.width == 0 {
            return Err(l.at(
                l.of(&f.name),
                format!("field `{}`: width must be positive", f.name),
            ));
        }
        extra.push(Field {
            name: f.name.clone().into(),
            width: f.width,
            kind: kind_of(&l, &f.name, f.kind.as_deref(), f.width)?,
            unit: f.unit.clone().into(),
            doc: f.doc.clone().into(),
        });
    }
    let act_doc = file
        .actions
        .iter()
        .enumerate()
        .map(|(k, a)| format!("actions[{k}]: {a}"))
        .collect::<Vec<_>>()
        .join("\n");
    let source = match &file.tps.info {
        Some(k) => format!("info[\"{k}\"]"),
        None => "the environment's reward".into(),
    };
    let agg = match file.tps.agg {
        TpsAgg::Sum => "summed",
        TpsAgg::Mean => "averaged",
        TpsAgg::Last => "its last value",
        TpsAgg::Max => "its largest value",
    };
    let spec = TaskSpec {
        name: file.name.clone().into(),
        description: file.description.clone().into(),
        obs,
        extra,
        act_dim: file.actions.len(),
        act_doc: act_doc.into(),
        max_episode_steps: file.max_episode_steps,
        control_dt: file.control_dt,
        tps_doc: format!(
            "{} ({source} per step, {agg} over the episode)",
            file.tps.doc
        )
        .into(),
    };
    Ok(GymDef {
        file,
        path: path.to_path_buf(),
        spec,
        slices,
        obs_size,
    })
}

/// Loads the Gymnasium task file at `path`.
pub fn load(path: &Path) -> Result<GymDef, TaskFileError> {
    let text = std::fs::read_to_string(path).map_err(|e| TaskFileError {
        file: path.display().to_string(),
        line: 0,
        message: format!("cannot read the task file: {e}"),
    })?;
    parse(&text, path)
}
