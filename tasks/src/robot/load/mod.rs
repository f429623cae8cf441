//! Reading a robot task file, stage by stage: the part's values checked ([`check_values`]), the
//! model read, the objects ([`objects`]), the root, the tendons and actions, the goal and its
//! points ([`goal`]), the fields ([`fields`]), then the layout and the physics template built
//! and every name bound to an index ([`build`]). Errors name the file, the line and the key;
//! nothing is built until all of it holds.

mod build;
mod fields;
mod goal;
mod objects;
pub(super) mod resolve;

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use super::RobotDef;
use super::drive::ActionDef;
use super::file::{ActionMode, TaskFile};
use super::mjcf::{self, Files};
use crate::file::{Lines, Split, TaskFileError};
use resolve::{action, find_root};

fn model_error(e: mjcf::MjcfError) -> TaskFileError {
    TaskFileError {
        file: e.file,
        line: e.line,
        message: e.message,
    }
}

/// Parses a task file's text (`path` names it in errors and anchors its relative paths); its
/// model, the model's includes and meshes, and the task file's own meshes come through `files`.
pub fn parse_with(text: &str, path: &Path, files: Files<'_>) -> Result<RobotDef, TaskFileError> {
    let split = crate::file::split(text, path)?;
    parse_split(&split, path, files)
}

/// Reads a robot task file already split into its header and part.
pub fn parse_split(
    s: &Split<'_>,
    path: &Path,
    files: Files<'_>,
) -> Result<RobotDef, TaskFileError> {
    let l = &s.lines;
    let mut file: TaskFile = s.part()?;
    file.control_dt = s.header.control_dt_required(l)?;
    check_values(&file, l)?;
    let task_dir = path.parent().unwrap_or(Path::new("."));
    let mut model = read_model(&file, task_dir, files)?;
    let objects = objects::resolve(&file, &model, task_dir, files, l)?;
    let root = find_root(&file, &model, &objects.bodies, l)?;
    let coupled = build::tendons(&mut model)?;
    let actions = actions(&file, &model, l)?;
    let goals = goal::resolve(&file, &model, &objects.names, l)?;
    let action_joints: Vec<String> = actions.iter().map(|a| a.joint.clone()).collect();
    let fields = fields::resolve(
        &file,
        &model,
        root,
        &action_joints,
        &objects.names,
        goals.goal.is_some(),
        l,
    )?;
    build::build(build::Parts {
        header: &s.header,
        file,
        model,
        root,
        objects,
        coupled,
        actions,
        goals,
        fields,
    })
}

/// The part's numbers: positive where they must be, in range where they have one.
fn check_values(file: &TaskFile, l: &Lines<'_>) -> Result<(), TaskFileError> {
    for (key, v) in [
        ("floor_friction", file.floor_friction),
        ("relative_speed", file.relative_speed),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(l.at(
                l.key(key),
                format!("{key} = {v}: must be a positive number"),
            ));
        }
    }
    if let Some(c) = file.obs_clip
        && !(c.is_finite() && c > 0.0)
    {
        return Err(l.at(
            l.key("obs_clip"),
            format!("obs_clip = {c}: must be a positive number"),
        ));
    }
    if !(file.moving_average > 0.0 && file.moving_average <= 1.0) {
        return Err(l.at(
            l.key("moving_average"),
            format!(
                "moving_average = {}: must be in (0, 1] (1: no smoothing)",
                file.moving_average
            ),
        ));
    }
    if file.substeps == 0 || file.solver_iterations == 0 {
        return Err(l.at(
            l.key("substeps"),
            "substeps and solver_iterations must be positive".into(),
        ));
    }
    Ok(())
}

/// The model the file names, relative to the file.
fn read_model(file: &TaskFile, dir: &Path, files: Files<'_>) -> Result<mjcf::Model, TaskFileError> {
    let p: PathBuf = dir.join(&file.model);
    let cannot = |e: String| TaskFileError {
        file: p.display().to_string(),
        line: 0,
        message: format!("cannot read the model named by `model`: {e}"),
    };
    let bytes = files(&p).map_err(|e| cannot(e.to_string()))?;
    let xml = String::from_utf8(bytes).map_err(|e| cannot(e.to_string()))?;
    mjcf::parse_with(&xml, &p, files).map_err(model_error)
}

/// The actions: every actuator in file order, or the ones listed.
fn actions(
    file: &TaskFile,
    model: &mjcf::Model,
    l: &Lines<'_>,
) -> Result<Vec<ActionDef>, TaskFileError> {
    let listed: Vec<(String, Option<f32>, Option<ActionMode>)> = if file.actions.is_empty() {
        model
            .motors
            .iter()
            .map(|m| (m.name.clone(), None, None))
            .collect()
    } else {
        file.actions
            .iter()
            .map(|a| (a.motor.clone(), a.gear, a.mode))
            .collect()
    };
    let mut actions = Vec::new();
    for (m, gear, mode) in listed {
        actions.push(action(
            model,
            &m,
            gear,
            mode.unwrap_or(file.action_mode),
            l,
        )?);
    }
    if actions.is_empty() {
        return Err(l.at(
            l.key("actions"),
            "the task has no actions: the model has no actuator".into(),
        ));
    }
    Ok(actions)
}

/// The model bodies the task names as objects.
pub(super) type ObjectBodies = HashSet<usize>;
