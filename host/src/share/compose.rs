//! Compositions: a task and weighted unit components, a reward like any other. Each unit runs in
//! its own sandbox instance; the total is the weighted sum, and the dictionary holds every unit's
//! weighted value.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::{UnitError, open_unit};
use crate::reward::{RewardError, RewardFn, RewardOutput, check_output};
use crate::sandbox::{Sandbox, SandboxLimits, UnitInstance};

/// A composition file: a task and weighted unit components.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Composition {
    /// Task identifier.
    pub task: String,
    /// The units.
    pub unit: Vec<ComposedUnit>,
}

/// One unit of a composition.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ComposedUnit {
    /// The unit component (its manifest beside it); relative paths are relative to the file.
    pub path: PathBuf,
    /// Its weight in the total.
    pub weight: f32,
}

/// A reward made of unit plugins.
pub struct Composed {
    task: String,
    names: Vec<String>,
    parts: Vec<(UnitInstance, f32)>,
    row_width: usize,
    scratch: Vec<f32>,
}

impl Composed {
    /// Opens every unit of a composition (`base` resolves relative paths).
    pub fn open(
        c: &Composition,
        base: &Path,
        sandbox: &Sandbox,
        limits: SandboxLimits,
    ) -> Result<Composed, UnitError> {
        if c.unit.is_empty() {
            return Err(UnitError::Io(
                "a composition needs at least one unit".into(),
            ));
        }
        let mut names: Vec<String> = Vec::new();
        let mut parts = Vec::new();
        for u in &c.unit {
            if !u.weight.is_finite() {
                return Err(UnitError::Io(format!(
                    "the weight of {} is not finite",
                    u.path.display()
                )));
            }
            let path = if u.path.is_absolute() {
                u.path.clone()
            } else {
                base.join(&u.path)
            };
            let (plugin, _) = open_unit(&path, &c.task, sandbox, limits.clone())?;
            let mut name = plugin.info().name.clone();
            let mut k = 2;
            while names.contains(&name) {
                name = format!("{}_{k}", plugin.info().name);
                k += 1;
            }
            names.push(name);
            parts.push((plugin.instance(), u.weight));
        }
        let row_width = parts[0].0.plugin().info().row_width;
        Ok(Composed {
            task: c.task.clone(),
            names,
            parts,
            row_width,
            scratch: Vec::new(),
        })
    }

    /// Reads a composition file and opens it.
    pub fn open_file(
        path: &Path,
        sandbox: &Sandbox,
        limits: SandboxLimits,
    ) -> Result<Composed, UnitError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| UnitError::Io(format!("cannot read {}: {e}", path.display())))?;
        let c: Composition = toml::from_str(&text)
            .map_err(|e| UnitError::Io(format!("{} is not a composition: {e}", path.display())))?;
        Composed::open(&c, path.parent().unwrap_or(Path::new(".")), sandbox, limits)
    }
}

impl Composed {
    /// The task the units are for.
    pub fn task(&self) -> &str {
        &self.task
    }
}

impl RewardFn for Composed {
    fn units(&self) -> &[String] {
        &self.names
    }

    fn row_width(&self) -> usize {
        self.row_width
    }

    fn compute(
        &mut self,
        obs: &[f32],
        n_envs: usize,
        out: &mut RewardOutput,
    ) -> Result<(), RewardError> {
        out.n_envs = n_envs;
        out.total.clear();
        out.total.resize(n_envs, 0.0);
        out.units.clear();
        out.units.reserve(self.parts.len() * n_envs);
        for (inst, w) in &mut self.parts {
            inst.compute(obs, n_envs, &mut self.scratch)?;
            for (t, v) in out.total.iter_mut().zip(&self.scratch) {
                *t += *w * v;
            }
            out.units.extend(self.scratch.iter().map(|v| *w * v));
        }
        check_output(&self.names, n_envs, &out.total, &out.units)
    }
}
