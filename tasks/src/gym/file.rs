//! The Gymnasium task file: a TOML document that makes a Gymnasium environment a task. It names
//! the environment (a registered id and its keyword arguments, or a `module:callable`), the
//! interpreter that can import it, the observation fields the reward sees (slices of the
//! environment's observation, each with its unit and the line the language model sees), the
//! reward-only fields read from `info`, one line per action value, the episode length and the
//! TPS. Unknown keys are refused with the file, line and key, as in robot task files; what can
//! only be checked against the live environment (sizes, bounds) is checked when it starts.

use std::path::Path;

use serde::Deserialize;

use crate::file::fields::{FieldNames, kind_of};
use crate::file::{Header, Lines, Simulator, Split, TaskFileError};
use crate::spec::{Field, TaskSpec};
use crate::tps::TpsAgg;

/// A Gymnasium task file's part (beside the shared header), as written.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GymFile {
    /// The environment sdkre's PPO steps (absent when the header's `[trainer]` trains it).
    pub gymnasium: Option<Environment>,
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
    /// The file's shared header.
    pub header: Header,
    /// The file's part, as written.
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

/// Parses a Gymnasium task file's text (`path` names it in errors and anchors relative paths).
pub fn parse(text: &str, path: &Path) -> Result<GymDef, TaskFileError> {
    parse_split(&crate::file::split(text, path)?, path)
}

/// Reads a Gymnasium (or trainer-only) task file already split into its header and part.
pub fn parse_split(s: &Split<'_>, path: &Path) -> Result<GymDef, TaskFileError> {
    let l = &s.lines;
    let file: GymFile = s.part()?;
    debug_assert!(matches!(
        s.simulator,
        Simulator::Gymnasium | Simulator::TrainerOnly
    ));
    if let Some(env) = &file.gymnasium {
        check_environment(env, l)?;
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
    let mut names = FieldNames::default();
    let (obs, slices) = obs_fields(&file, &mut names, l)?;
    let obs_size = slices.iter().map(|s| s.1).max().unwrap_or(0);
    covered(&slices, obs_size, l)?;
    let extra = extra_fields(&file, &mut names, l)?;
    let spec = spec(&s.header, &file, obs, extra);
    Ok(GymDef {
        header: s.header.clone(),
        file,
        path: path.to_path_buf(),
        spec,
        slices,
        obs_size,
    })
}

/// `[start, end)` of the environment's observation.
type Slice = (usize, usize);

/// The `[[obs]]` fields and the slice of the observation each reads.
fn obs_fields(
    file: &GymFile,
    names: &mut FieldNames,
    l: &Lines<'_>,
) -> Result<(Vec<Field>, Vec<Slice>), TaskFileError> {
    let mut obs = Vec::new();
    let mut slices = Vec::new();
    for f in &file.obs {
        names.take(l, &f.name)?;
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
            kind: kind_of(l, &f.name, f.kind.as_deref(), width)?,
            unit: f.unit.clone().into(),
            doc: f.doc.clone().into(),
        });
        slices.push((a, b));
    }
    Ok((obs, slices))
}

/// Every value of the observation is some field's.
fn covered(slices: &[(usize, usize)], size: usize, l: &Lines<'_>) -> Result<(), TaskFileError> {
    let mut covered = vec![false; size];
    for &(a, b) in slices {
        covered[a..b].iter_mut().for_each(|c| *c = true);
    }
    let Some(gap) = covered.iter().position(|c| !c) else {
        return Ok(());
    };
    let end = covered[gap..]
        .iter()
        .position(|c| *c)
        .map_or(size, |k| gap + k);
    Err(l.at(
        l.key("[[obs]]"),
        format!(
            "the [[obs]] fields leave observation values {gap}..{end} undescribed: the \
             policy sees every value and the reward may read any, so give each a field \
             (an `array` field may take several)"
        ),
    ))
}

/// The `[[extra]]` fields, read from `info`.
fn extra_fields(
    file: &GymFile,
    names: &mut FieldNames,
    l: &Lines<'_>,
) -> Result<Vec<Field>, TaskFileError> {
    let mut extra = Vec::new();
    for f in &file.extra {
        names.take(l, &f.name)?;
        if f.width == 0 {
            return Err(l.at(
                l.of(&f.name),
                format!("field `{}`: width must be positive", f.name),
            ));
        }
        extra.push(Field {
            name: f.name.clone().into(),
            width: f.width,
            kind: kind_of(l, &f.name, f.kind.as_deref(), f.width)?,
            unit: f.unit.clone().into(),
            doc: f.doc.clone().into(),
        });
    }
    Ok(extra)
}

/// The spec: the header's, the fields, one line per action, the TPS in words.
fn spec(h: &Header, file: &GymFile, obs: Vec<Field>, extra: Vec<Field>) -> TaskSpec {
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
    TaskSpec {
        name: h.name.clone().into(),
        description: h.description.clone().into(),
        obs,
        extra,
        act_dim: file.actions.len(),
        act_doc: act_doc.into(),
        max_episode_steps: h.max_episode_steps,
        control_dt: h.control_dt.unwrap_or(0.0),
        tps_doc: format!(
            "{} ({source} per step, {agg} over the episode)",
            file.tps.doc
        )
        .into(),
    }
}

/// `[gymnasium]`: an `id` or a `make`, not both.
fn check_environment(env: &Environment, l: &Lines<'_>) -> Result<(), TaskFileError> {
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
    Ok(())
}

/// Loads the Gymnasium task file at `path`.
pub fn load(path: &Path) -> Result<GymDef, TaskFileError> {
    parse(&crate::file::read(path)?, path)
}
