//! Reading a task file: every key checked, every name resolved against the model, errors with
//! the file, the line and the key. Nothing is built until all of it holds.

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use rapier3d::math::{Pose, Rotation, Vector};

use super::build::{self, ObjectShape as BuildShape, ObjectSpec};
use super::drive::Coupling;
use super::file::{ActionMode, ObsField, Source, TaskFile, TpsKind};
use super::manip::{GoalDef, GoalPosition, ObjectDef, Point, SuccessDef};
use super::mjcf::{self, Files, JointKind};
use super::observe::{self, Names};
use super::resolve::{SuccessAt, action, declared_geom, find_root, point_at, world_pose};
use super::{RobotDef, TaskFileError};
use crate::spec::{Field, FieldKind, TaskSpec};

/// Where in the task file's text things are, for messages.
pub(crate) struct Lines<'a> {
    file: String,
    text: &'a str,
}

impl<'a> Lines<'a> {
    /// The text of the file at `path`.
    pub(crate) fn new(path: &Path, text: &'a str) -> Lines<'a> {
        Lines {
            file: path.display().to_string(),
            text,
        }
    }

    /// A TOML error of the whole document, at its line.
    pub(crate) fn toml(&self, e: &toml::de::Error) -> TaskFileError {
        let line = e
            .span()
            .map(|s| {
                self.text[..s.start.min(self.text.len())]
                    .matches('\n')
                    .count() as u32
                    + 1
            })
            .unwrap_or(1);
        self.at(line, e.message().trim().to_string())
    }

    pub(crate) fn at(&self, line: u32, message: String) -> TaskFileError {
        TaskFileError {
            file: self.file.clone(),
            line,
            message,
        }
    }

    /// The line of the first place a value is written (quoted).
    pub(crate) fn of(&self, value: &str) -> u32 {
        let quoted = format!("\"{value}\"");
        self.text
            .find(&quoted)
            .map(|p| self.text[..p].matches('\n').count() as u32 + 1)
            .unwrap_or(1)
    }

    /// The line of the first line starting with `key`.
    pub(crate) fn key(&self, key: &str) -> u32 {
        self.text
            .lines()
            .position(|l| l.trim_start().starts_with(key))
            .map(|i| i as u32 + 1)
            .unwrap_or(1)
    }
}

fn model_error(e: mjcf::MjcfError) -> TaskFileError {
    TaskFileError {
        file: e.file,
        line: e.line,
        message: e.message,
    }
}

/// Parses a task file's text (`path` names it in errors); `model` reads the model it names;
/// its includes and meshes, and the task file's own meshes, come through `files`.
pub fn parse_with(
    text: &str,
    path: &Path,
    files: Files<'_>,
    model: impl FnOnce(&str) -> Result<(String, PathBuf), TaskFileError>,
) -> Result<RobotDef, TaskFileError> {
    let l = Lines {
        file: path.display().to_string(),
        text,
    };
    let file: TaskFile = toml::from_str(text).map_err(|e| {
        let line = e
            .span()
            .map(|s| text[..s.start.min(text.len())].matches('\n').count() as u32 + 1)
            .unwrap_or(1);
        l.at(line, e.message().trim().to_string())
    })?;
    if !valid_task_name(&file.name) {
        return Err(l.at(
            l.of(&file.name),
            format!(
                "name `{}`: a task name is lower-case letters, digits and `-`",
                file.name
            ),
        ));
    }
    for (key, v) in [
        ("control_dt", file.control_dt),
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
    if file.substeps == 0 || file.max_episode_steps == 0 || file.solver_iterations == 0 {
        return Err(l.at(
            l.key("substeps"),
            "substeps, solver_iterations and max_episode_steps must be positive".into(),
        ));
    }
    let (xml, model_path) = model(&file.model)?;
    let mut model = mjcf::parse_with(&xml, &model_path, files).map_err(model_error)?;
    let task_dir = path.parent().unwrap_or(Path::new("."));
    // Objects: bodies of the model, or declared.
    let mut names = HashSet::new();
    let mut object_specs = Vec::new();
    let mut object_defs = Vec::new();
    let mut object_bodies = HashSet::new();
    for o in &file.object {
        if !names.insert(o.name.clone()) {
            return Err(l.at(l.of(&o.name), format!("two objects are named `{}`", o.name)));
        }
        let err = |m: String| l.at(l.of(&o.name), format!("object `{}`: {m}", o.name));
        let frame = match &o.relative_to {
            Some(b) => {
                let i = model
                    .body(b)
                    .ok_or_else(|| err(format!("the model has no body `{b}` to be relative to")))?;
                world_pose(&model, i)
            }
            None => Pose::IDENTITY,
        };
        let q = o.quat;
        let local = Pose::from_parts(
            Vector::from(o.pos),
            Rotation::from_xyzw(q[1], q[2], q[3], q[0]).normalize(),
        );
        let shape = match (&o.body, o.shape) {
            (Some(b), None) => {
                let i = model
                    .body(b)
                    .ok_or_else(|| err(format!("the model has no body `{b}`")))?;
                if !model.bodies[i]
                    .joints
                    .iter()
                    .any(|j| j.kind == JointKind::Free)
                {
                    return Err(err(format!(
                        "body `{b}` has no free joint: an object moves freely"
                    )));
                }
                object_bodies.insert(i);
                BuildShape::Model(i)
            }
            (None, Some(shape)) => BuildShape::Declared {
                geom: Box::new(declared_geom(o, shape, task_dir, files).map_err(err)?),
            },
            _ => {
                return Err(err(
                    "give either `body` (a body of the model) or `shape` (box, sphere, capsule, mesh)"
                        .into(),
                ));
            }
        };
        if !(o.position_noise >= 0.0 && o.position_noise.is_finite()) {
            return Err(err(format!(
                "position_noise {} must be >= 0",
                o.position_noise
            )));
        }
        let start = match shape {
            BuildShape::Model(i) if o.relative_to.is_none() && o.pos == [0.0; 3] => {
                world_pose(&model, i)
            }
            _ => frame * local,
        };
        object_specs.push(ObjectSpec { shape, start });
        object_defs.push(ObjectDef {
            name: o.name.clone(),
            position_noise: o.position_noise,
            orientation: o.orientation,
        });
    }
    let root = find_root(&file, &model, &object_bodies, &l)?;
    // Fixed tendons of one joint narrow its range; two-joint ones couple (after the build).
    let actuated: HashSet<String> = model.motors.iter().map(|m| m.joint.clone()).collect();
    let mut coupled = Vec::new();
    for t in model.tendons.clone() {
        let Some(range) = t.range else { continue };
        if t.joints.len() == 1 {
            let (j, c) = &t.joints[0];
            let (b, k) = model.joint(j).expect("checked by the model");
            let joint = &mut model.bodies[b].joints[k];
            let (a, z) = (range[0] / c, range[1] / c);
            let (lo, hi) = (a.min(z), a.max(z));
            let [jl, jh] = joint.range.unwrap_or([f32::NEG_INFINITY, f32::INFINITY]);
            let (nl, nh) = (jl.max(lo), jh.min(hi));
            if nl > nh {
                return Err(TaskFileError {
                    file: model.file.display().to_string(),
                    line: t.line,
                    message: format!(
                        "tendon `{}` leaves joint `{j}` no range ({lo}..{hi} against {jl}..{jh})",
                        t.name
                    ),
                });
            }
            joint.range = Some([nl, nh]);
        } else {
            let (a, b) = (&t.joints[0], &t.joints[1]);
            // The follower is the joint no actuator drives (the second when both or neither).
            let (leader, follower) = if actuated.contains(&b.0) && !actuated.contains(&a.0) {
                (b.clone(), a.clone())
            } else {
                (a.clone(), b.clone())
            };
            coupled.push((t.name.clone(), leader, follower, range));
        }
    }
    // Actions: every actuator in file order, or the ones listed.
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
            &model,
            &m,
            gear,
            mode.unwrap_or(file.action_mode),
            &l,
        )?);
    }
    if actions.is_empty() {
        return Err(l.at(
            l.key("actions"),
            "the task has no actions: the model has no actuator".into(),
        ));
    }
    // The goal and success.
    let goal = match &file.goal {
        None => None,
        Some(g) => {
            let line = l.key("[goal]");
            let position = match (g.position, g.position_min, g.position_max) {
                (Some(p), None, None) => GoalPosition::Fixed(Vector::from(p)),
                (None, Some(lo), Some(hi)) => {
                    if (0..3).any(|k| lo[k] > hi[k]) {
                        return Err(l.at(line, "goal: position_min is above position_max".into()));
                    }
                    GoalPosition::Box(Vector::from(lo), Vector::from(hi))
                }
                _ => {
                    return Err(l.at(
                        line,
                        "goal: give `position`, or `position_min` and `position_max`".into(),
                    ));
                }
            };
            Some(GoalDef {
                position,
                orientation: g.orientation,
                resample_on_success: g.resample_on_success,
            })
        }
    };
    let object_names: Vec<String> = object_defs.iter().map(|o| o.name.clone()).collect();
    let success = match &file.success {
        None => None,
        Some(s) => {
            let line = l.key("[success]");
            if goal.is_none() {
                return Err(l.at(line, "[success] needs a [goal] to reach".into()));
            }
            let point = match point_at(
                "success",
                &model,
                &object_names,
                &s.object,
                &s.body,
                &s.site,
                &l,
            )? {
                Some(p) => p,
                None if !object_names.is_empty() => SuccessAt::Object(0),
                None => {
                    return Err(l.at(
                        line,
                        "success: name one of `object`, `body` or `site` (the point that must reach the goal)"
                            .into(),
                    ));
                }
            };
            if s.position_tolerance.is_none() && s.rotation_tolerance.is_none() {
                return Err(l.at(
                    line,
                    "success: give position_tolerance, rotation_tolerance or both".into(),
                ));
            }
            if s.rotation_tolerance.is_some() && !matches!(point, SuccessAt::Object(_)) {
                return Err(l.at(
                    line,
                    "success: rotation_tolerance needs an object (a robot point has no orientation goal)"
                        .into(),
                ));
            }
            Some((point, s.position_tolerance, s.rotation_tolerance))
        }
    };
    match file.tps.kind {
        TpsKind::Successes if success.is_none() => {
            return Err(l.at(
                l.key("kind"),
                "tps kind `successes` needs [goal] and [success]".into(),
            ));
        }
        TpsKind::Distance if goal.is_none() => {
            return Err(l.at(l.key("kind"), "tps kind `distance` needs a [goal]".into()));
        }
        TpsKind::Distance if file.tps.last_steps == 0 => {
            return Err(l.at(l.key("last_steps"), "last_steps must be positive".into()));
        }
        _ => {}
    }
    // The point whose distance to the goal is tracked (the `distance` TPS, `goal_distance`).
    let tps = &file.tps;
    let measured_at = match point_at(
        "tps",
        &model,
        &object_names,
        &tps.object,
        &tps.body,
        &tps.site,
        &l,
    )? {
        Some(p) => Some(p),
        None => match &success {
            Some((p, _, _)) => Some(p.clone()),
            None => (!object_names.is_empty()).then_some(SuccessAt::Object(0)),
        },
    };
    if tps.kind == TpsKind::Distance && measured_at.is_none() {
        return Err(l.at(
            l.key("kind"),
            "tps kind `distance` needs a point to measure: `object`, `body` or `site` in [tps], a [success] point or an [[object]]"
                .into(),
        ));
    }
    let t = &file.termination;
    if (t.object_max_distance.is_some() || t.object_min_height.is_some()) && object_names.is_empty()
    {
        return Err(l.at(
            l.key("object_m"),
            "termination: object_max_distance and object_min_height need an [[object]]".into(),
        ));
    }
    if t.object_max_distance.is_some() && goal.is_none() {
        return Err(l.at(
            l.key("object_max_distance"),
            "termination: object_max_distance is measured from the [goal]".into(),
        ));
    }
    // Fields.
    let action_joints: Vec<String> = actions.iter().map(|a| a.joint.clone()).collect();
    let obs_names = Names {
        objects: &object_names,
        goal: goal.is_some(),
    };
    let mut field_names = HashSet::new();
    let mut fields = Vec::new();
    let (mut obs_fields, mut extra_fields) = (Vec::new(), Vec::new());
    for (list, out) in [
        (&file.obs, &mut obs_fields),
        (&file.extra, &mut extra_fields),
    ] {
        for f in list {
            if !valid_field_name(&f.name) {
                return Err(l.at(
                    l.of(&f.name),
                    format!(
                        "field name `{}` must be a Rust identifier other than `actions`",
                        f.name
                    ),
                ));
            }
            if !field_names.insert(f.name.clone()) {
                return Err(l.at(l.of(&f.name), format!("two fields are named `{}`", f.name)));
            }
            let reading = observe::resolve(f, &model, root, &action_joints, &obs_names)
                .map_err(|(value, message)| l.at(l.of(&value), message))?;
            out.push(field_of(f, reading.width()));
            fields.push(reading);
        }
    }
    if obs_fields.is_empty() {
        return Err(l.at(
            l.key("[[obs]]"),
            "the task observes nothing: add [[obs]] fields".into(),
        ));
    }
    let act_doc = actions
        .iter()
        .enumerate()
        .map(|(k, a)| a.doc(k))
        .collect::<Vec<_>>()
        .join("\n");
    let spec = TaskSpec {
        name: file.name.clone().into(),
        description: file.description.clone().into(),
        obs: obs_fields,
        extra: extra_fields,
        act_dim: actions.len(),
        act_doc: act_doc.into(),
        max_episode_steps: file.max_episode_steps,
        control_dt: file.control_dt,
        tps_doc: file.tps.doc.clone().into(),
    };
    let template = build::build(
        &model,
        &build::Options {
            root,
            root_height: file.reset.root_height,
            self_collisions: file.self_collisions,
            floor_friction: file.floor_friction,
            objects: object_specs,
        },
    )
    .map_err(|e| TaskFileError {
        file: model.file.display().to_string(),
        line: e.line,
        message: e.message,
    })?;
    let mut couplings: Vec<Coupling> = coupled
        .into_iter()
        .map(|(name, (lj, lc), (fj, fc), range)| Coupling {
            name,
            leader: template.joints[&lj].clone(),
            c_leader: lc,
            follower: template.joints[&fj].clone(),
            c_follower: fc,
            range,
        })
        .collect();
    couplings.sort_by(|a, b| a.follower.name.cmp(&b.follower.name));
    // Points on the robot, now that the bodies and sites are built.
    let built_point = |at: SuccessAt| match at {
        SuccessAt::Object(k) => Point::Object(k),
        SuccessAt::Body(i) => {
            Point::OnBody(template.body_handle[i], template.body_frame[i].translation)
        }
        SuccessAt::Site(site) => {
            let (h, local) = template.sites[&site];
            Point::OnBody(h, local)
        }
    };
    let success = success.map(|(at, position_tolerance, rotation_tolerance)| SuccessDef {
        point: built_point(at),
        position_tolerance,
        rotation_tolerance,
    });
    let measured = measured_at.map(built_point);
    Ok(RobotDef {
        file,
        model,
        spec,
        root,
        actions,
        couplings,
        fields,
        objects: object_defs,
        goal,
        success,
        measured,
        template,
    })
}

pub(crate) fn valid_task_name(n: &str) -> bool {
    !n.is_empty()
        && n.len() <= 64
        && n.bytes()
            .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == b'-')
}

pub(crate) fn valid_field_name(n: &str) -> bool {
    const KEYWORDS: &[&str] = &[
        "as", "break", "const", "continue", "crate", "else", "enum", "extern", "false", "fn",
        "for", "if", "impl", "in", "let", "loop", "match", "mod", "move", "mut", "pub", "ref",
        "return", "self", "static", "struct", "super", "trait", "true", "type", "unsafe", "use",
        "where", "while", "async", "await", "dyn", "actions",
    ];
    n.chars()
        .next()
        .is_some_and(|c| c.is_ascii_lowercase() || c == '_')
        && n.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
        && !KEYWORDS.contains(&n)
}

fn field_of(f: &ObsField, width: usize) -> Field {
    let kind = match (f.source, width) {
        (
            Source::Position
            | Source::LinVel
            | Source::LinVelLocal
            | Source::AngVel
            | Source::AngVelLocal
            | Source::ToTarget
            | Source::SitePosition
            | Source::RelativePosition
            | Source::ObjectPosition
            | Source::ObjectLinVel
            | Source::ObjectAngVel
            | Source::GoalPosition
            | Source::ToGoal,
            3,
        ) => FieldKind::Vec3,
        (
            Source::Rotation
            | Source::ObjectRotation
            | Source::GoalRotation
            | Source::RotationDifference,
            4,
        ) => FieldKind::Quat,
        (_, 1) => FieldKind::Scalar,
        _ => FieldKind::Array,
    };
    Field {
        name: f.name.clone().into(),
        width,
        kind,
        unit: f.unit.clone().into(),
        doc: f.doc.clone().into(),
    }
}
