//! The header every task file shares, whatever simulates it: the task's name and description,
//! its episode length and control period, the training settings (`[train]`), the offline
//! proposer's units (`[[offline]]`) and the command that trains its candidates (`[trainer]`).

use serde::Deserialize;

use super::TaskFileError;
use super::lines::Lines;
use super::names::valid_task_name;

/// The header keys (every other key belongs to the simulator's part).
pub const KEYS: &[&str] = &[
    "name",
    "description",
    "max_episode_steps",
    "control_dt",
    "train",
    "offline",
    "trainer",
    "probe",
];

/// The scripted policies a `[[probe]]` can name (the host's screen runs them).
pub const PROBE_SCRIPTS: &[&str] = &["zero", "shake", "rail_end"];

/// The shared header of a task file, as written.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Header {
    /// Task identifier (lower-case letters, digits and `-`).
    pub name: String,
    /// One or two sentences for the language model: what the agent must do.
    pub description: String,
    /// Steps after which an episode is truncated.
    pub max_episode_steps: u32,
    /// Seconds per control step (a robot needs it; a Gymnasium environment's is only shown).
    pub control_dt: Option<f32>,
    /// Training settings for this task: a partial `sdkre train` config (`envs`, `steps`,
    /// `[train.ppo]`, ...) applied before the user's own.
    pub train: Option<toml::Table>,
    /// The offline proposer's unit library for this task: names and Rust expressions over
    /// `o: &Obs`.
    #[serde(default)]
    pub offline: Vec<OfflineUnit>,
    /// A training command of the user's own that trains each candidate instead of sdkre's PPO.
    pub trainer: Option<TrainerTable>,
    /// Behaviours a careless reward pays for, recorded into the task's trajectory bank.
    #[serde(default)]
    pub probe: Vec<ProbeTable>,
}

/// `[[probe]]`: a scripted policy whose episodes a good reward must pay less than good ones.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProbeTable {
    /// Its name (a unit-name-like identifier).
    pub name: String,
    /// What it shows, in words.
    pub about: String,
    /// The scripted policy: one of [`PROBE_SCRIPTS`].
    pub script: String,
    /// The TPS of the episodes it must be paid less than (default: the median TPS of the human
    /// policy's final episodes in the bank).
    pub below: Option<f64>,
}

/// One unit of the offline proposer's library.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OfflineUnit {
    /// Unit name.
    pub name: String,
    /// A Rust expression over `o: &Obs`.
    pub body: String,
}

/// `[trainer]`: a command that trains one candidate. It gets the candidate's reward component
/// and a directory, and writes `log.jsonl` there through `sdkre.TrainingLog` (Python), one row per
/// iteration with the env-steps, the TPS, the mean total reward and every unit's mean.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainerTable {
    /// The program and its arguments; `{reward}` (the component, `.wasm`), `{out}` (the
    /// directory the log goes to), `{steps}` (the env-step budget), `{seed}`, `{task}` (this
    /// file) and `{python}` (`SDKRE_PYTHON`, else the file's `[gymnasium] python`, else
    /// `python3`: the interpreter its environment's workers use) are replaced in every
    /// argument. Run from this file's directory.
    pub command: Vec<String>,
    /// Seconds after which the command is stopped and the candidate fails (default one hour).
    #[serde(default = "hour")]
    pub timeout_secs: u64,
}

fn hour() -> u64 {
    3600
}

impl Header {
    /// Checks the header's values.
    pub fn check(&self, l: &Lines<'_>) -> Result<(), TaskFileError> {
        if !valid_task_name(&self.name) {
            return Err(l.at(
                l.of(&self.name),
                format!(
                    "name `{}`: a task name is lower-case letters, digits and `-`",
                    self.name
                ),
            ));
        }
        if self.max_episode_steps == 0 {
            return Err(l.at(
                l.key("max_episode_steps"),
                "max_episode_steps must be positive".into(),
            ));
        }
        if let Some(dt) = self.control_dt
            && !(dt.is_finite() && dt >= 0.0)
        {
            return Err(l.at(
                l.key("control_dt"),
                format!("control_dt = {dt}: must be a positive number"),
            ));
        }
        for p in &self.probe {
            let named = |k: &str| l.at(l.of(&p.name), k.to_string());
            if p.name.is_empty()
                || !p
                    .name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '_')
            {
                return Err(named(&format!(
                    "[[probe]] name `{}`: letters, digits and `_`",
                    p.name
                )));
            }
            if !PROBE_SCRIPTS.contains(&p.script.as_str()) {
                return Err(l.at(
                    l.of(&p.script),
                    format!(
                        "[[probe]] `{}`: no scripted policy `{}` (there are: {})",
                        p.name,
                        p.script,
                        PROBE_SCRIPTS.join(", ")
                    ),
                ));
            }
            if p.below.is_some_and(|b| !b.is_finite()) {
                return Err(named(&format!(
                    "[[probe]] `{}`: below must be a number",
                    p.name
                )));
            }
        }
        if let Some(dup) = self
            .probe
            .iter()
            .enumerate()
            .find(|(k, p)| self.probe[..*k].iter().any(|q| q.name == p.name))
        {
            return Err(l.at(
                l.of(&dup.1.name),
                format!("[[probe]] `{}` is declared twice", dup.1.name),
            ));
        }
        match &self.trainer {
            Some(t) if t.command.is_empty() || t.command[0].is_empty() => Err(l.at(
                l.key("command"),
                "[trainer] command = []: give the program and its arguments".into(),
            )),
            Some(t) if t.timeout_secs == 0 => Err(l.at(
                l.key("timeout_secs"),
                "[trainer] timeout_secs must be positive".into(),
            )),
            _ => Ok(()),
        }
    }

    /// The control period a simulator needs: positive, and given.
    pub fn control_dt_required(&self, l: &Lines<'_>) -> Result<f32, TaskFileError> {
        match self.control_dt {
            Some(dt) if dt > 0.0 => Ok(dt),
            Some(dt) => Err(l.at(
                l.key("control_dt"),
                format!("control_dt = {dt}: must be a positive number"),
            )),
            None => Err(l.at(
                1,
                "missing field `control_dt`: the seconds per control step".into(),
            )),
        }
    }
}
