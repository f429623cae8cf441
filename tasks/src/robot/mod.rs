//! Tasks defined as data: an MJCF model (`mjcf.rs`) and a TOML task file (`file.rs`) beside it
//! make a robot a task with the whole of sdkre behind it (the `Obs` view, the language-model
//! context, the layout hash, training and the SD-KRE loop). The model is built into one rapier
//! world per environment (`build.rs`); actions are joint torques; observations are read from
//! named bodies, joints and contacts (`observe.rs`).
//!
//! The built-in `ant` and `humanoid` are such files (`tasks/models/`), compiled into the binary.

mod build;
pub mod file;
pub mod mjcf;
mod observe;

use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use rand::Rng;
use rapier3d::prelude::*;

use crate::scene::Scene;
use crate::spec::{Field, FieldKind, TaskSpec};
use crate::tps::TpsAgg;
use crate::vec_env::{Env, EnvRng};
use crate::world::World;
use build::{Built, BuiltJoint};
use file::{ObsField, Source, TaskFile, TpsKind};
use observe::Reading;

/// A task file or its model that cannot be used: the file, the line and what is wrong. Nothing
/// of it is built.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{file}:{line}: {message}")]
pub struct TaskFileError {
    /// The file (the task file, or its model).
    pub file: String,
    /// 1-based line (0 when the file could not be read).
    pub line: u32,
    /// What is wrong, naming the key or element.
    pub message: String,
}

/// A loaded robot task: its file, its model, and everything resolved against the model.
pub struct RobotDef {
    /// The task file, as written.
    pub file: TaskFile,
    /// The model.
    pub model: mjcf::Model,
    /// The spec derived from them.
    pub spec: TaskSpec,
    /// The root body's index in the model.
    pub root: usize,
    /// The actions: joint name, gear, control range.
    actions: Vec<(String, f32, [f32; 2])>,
    /// Every observation and reward-only field, in row order.
    fields: Vec<Reading>,
    /// The template world every environment is made from.
    template: Built,
}

/// Loads the task file at `path` and its model.
pub fn load(path: &Path) -> Result<RobotDef, TaskFileError> {
    let text = std::fs::read_to_string(path).map_err(|e| TaskFileError {
        file: path.display().to_string(),
        line: 0,
        message: format!("cannot read the task file: {e}"),
    })?;
    let dir = path.parent().unwrap_or(Path::new("."));
    parse(&text, path, |model| {
        let p = dir.join(model);
        let xml = std::fs::read_to_string(&p).map_err(|e| TaskFileError {
            file: p.display().to_string(),
            line: 0,
            message: format!("cannot read the model named by `model`: {e}"),
        })?;
        Ok((xml, p))
    })
}

/// Parses a task file's text (`path` names it in errors); `model` reads the model it names.
pub fn parse(
    text: &str,
    path: &Path,
    model: impl FnOnce(&str) -> Result<(String, PathBuf), TaskFileError>,
) -> Result<RobotDef, TaskFileError> {
    let name = path.display().to_string();
    let at = |line: u32, message: String| TaskFileError {
        file: name.clone(),
        line,
        message,
    };
    let file: TaskFile = toml::from_str(text).map_err(|e| {
        let line = e
            .span()
            .map(|s| text[..s.start.min(text.len())].matches('\n').count() as u32 + 1)
            .unwrap_or(1);
        at(line, e.message().trim().to_string())
    })?;
    // The line of the first place a value is written, for messages about it.
    let line_of = |value: &str| -> u32 {
        let quoted = format!("\"{value}\"");
        text.find(&quoted)
            .map(|p| text[..p].matches('\n').count() as u32 + 1)
            .unwrap_or(1)
    };
    let key_line = |key: &str| -> u32 {
        text.lines()
            .position(|l| l.trim_start().starts_with(key))
            .map(|i| i as u32 + 1)
            .unwrap_or(1)
    };
    if !valid_task_name(&file.name) {
        return Err(at(
            line_of(&file.name),
            format!(
                "name `{}`: a task name is lower-case letters, digits and `-`",
                file.name
            ),
        ));
    }
    for (key, v) in [
        ("control_dt", file.control_dt),
        ("floor_friction", file.floor_friction),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(at(
                key_line(key),
                format!("{key} = {v}: must be a positive number"),
            ));
        }
    }
    if file.substeps == 0 || file.max_episode_steps == 0 || file.solver_iterations == 0 {
        return Err(at(
            key_line("substeps"),
            "substeps, solver_iterations and max_episode_steps must be positive".into(),
        ));
    }
    let (xml, model_path) = model(&file.model)?;
    let model = mjcf::parse(&xml, &model_path).map_err(|e| TaskFileError {
        file: e.file,
        line: e.line,
        message: e.message,
    })?;
    let root = match &file.root {
        Some(r) => model
            .body(r)
            .ok_or_else(|| at(line_of(r), format!("root: the model has no body `{r}`")))?,
        None => model
            .bodies
            .iter()
            .position(|b| b.joints.iter().any(|j| j.kind == mjcf::JointKind::Free))
            .ok_or_else(|| {
                at(
                    key_line("model"),
                    "the model has no body with a free joint; name the robot's body with `root`"
                        .into(),
                )
            })?,
    };
    // Actions: every motor in file order, or the ones listed.
    let mut actions = Vec::new();
    let listed: Vec<(String, Option<f32>)> = if file.actions.is_empty() {
        model
            .motors
            .iter()
            .map(|m| (m.name.clone(), None))
            .collect()
    } else {
        file.actions
            .iter()
            .map(|a| (a.motor.clone(), a.gear))
            .collect()
    };
    for (m, gear) in listed {
        let motor = model
            .motors
            .iter()
            .find(|x| x.name == m || x.joint == m)
            .ok_or_else(|| {
                at(
                    line_of(&m),
                    format!("actions: the model has no <motor> `{m}`"),
                )
            })?;
        let Some((b, k)) = model.joint(&motor.joint) else {
            return Err(TaskFileError {
                file: model_path.display().to_string(),
                line: motor.line,
                message: format!(
                    "<motor {}> drives `{}`, which is not a joint of the model",
                    motor.name, motor.joint
                ),
            });
        };
        if model.bodies[b].joints[k].kind != mjcf::JointKind::Hinge {
            return Err(at(
                line_of(&m),
                format!("actions: `{m}` drives a free joint; motors drive hinges"),
            ));
        }
        let gear = gear.unwrap_or(motor.gear);
        if !(gear.is_finite() && gear > 0.0) {
            return Err(at(
                line_of(&m),
                format!("actions: gear {gear} of `{m}` must be positive"),
            ));
        }
        actions.push((
            motor.joint.clone(),
            gear,
            motor.ctrlrange.unwrap_or([-1.0, 1.0]),
        ));
    }
    if actions.is_empty() {
        return Err(at(
            key_line("actions"),
            "the task has no actions: the model has no <motor>".into(),
        ));
    }
    let action_joints: Vec<String> = actions.iter().map(|a| a.0.clone()).collect();
    let mut names = HashSet::new();
    let mut fields = Vec::new();
    let (mut obs_fields, mut extra_fields) = (Vec::new(), Vec::new());
    for (list, out, policy) in [
        (&file.obs, &mut obs_fields, true),
        (&file.extra, &mut extra_fields, false),
    ] {
        for f in list {
            if !valid_field_name(&f.name) {
                return Err(at(
                    line_of(&f.name),
                    format!(
                        "field name `{}` must be a Rust identifier other than `actions`",
                        f.name
                    ),
                ));
            }
            if !names.insert(f.name.clone()) {
                return Err(at(
                    line_of(&f.name),
                    format!("two fields are named `{}`", f.name),
                ));
            }
            let reading = observe::resolve(f, &model, root, &action_joints)
                .map_err(|(value, message)| at(line_of(&value), message))?;
            out.push(field_of(f, reading.width()));
            let _ = policy;
            fields.push(reading);
        }
    }
    if obs_fields.is_empty() {
        return Err(at(
            key_line("[[obs]]"),
            "the task observes nothing: add [[obs]] fields".into(),
        ));
    }
    let act_doc = actions
        .iter()
        .enumerate()
        .map(|(k, (j, g, _))| format!("actions[{k}]: torque on `{j}`, -1..1 maps to -{g}..{g} N m"))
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
        },
    );
    Ok(RobotDef {
        file,
        model,
        spec,
        root,
        actions,
        fields,
        template,
    })
}

fn valid_task_name(n: &str) -> bool {
    !n.is_empty()
        && n.len() <= 64
        && n.bytes()
            .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == b'-')
}

fn valid_field_name(n: &str) -> bool {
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
            | Source::ToTarget,
            3,
        ) => FieldKind::Vec3,
        (Source::Rotation, 4) => FieldKind::Quat,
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

impl RobotDef {
    /// How the task's per-step performance makes an episode's TPS.
    pub fn tps_agg(&self) -> TpsAgg {
        TpsAgg::Sum
    }

    /// A new environment of this task.
    pub fn env(self: &Arc<Self>) -> Robot {
        let mut params = IntegrationParameters {
            dt: self.file.control_dt / self.file.substeps as f32,
            ..IntegrationParameters::default()
        };
        params.num_solver_iterations = self.file.solver_iterations;
        let world = World::new(self.template.sets.clone(), params);
        let joints: Vec<BuiltJoint> = self
            .actions
            .iter()
            .map(|(j, _, _)| self.template.joints[j].clone())
            .collect();
        let target = rapier3d::math::Vector::from(self.file.target.position);
        Robot {
            def: self.clone(),
            world,
            action_joints: joints,
            last_action: vec![0.0; self.actions.len()],
            torques: vec![0.0; self.actions.len()],
            target,
            prev_dist: 0.0,
            dist: 0.0,
            coords: Vec::new(),
            vels: Vec::new(),
        }
    }
}

/// One environment of a robot task.
pub struct Robot {
    def: Arc<RobotDef>,
    world: World,
    action_joints: Vec<BuiltJoint>,
    last_action: Vec<f32>,
    torques: Vec<f32>,
    target: rapier3d::math::Vector,
    prev_dist: f32,
    dist: f32,
    coords: Vec<f32>,
    vels: Vec<f32>,
}

/// Contact pairs between a parent and a child part of the robot are never computed.
struct Exclude<'a>(&'a HashSet<(u32, u32)>);

impl PhysicsHooks for Exclude<'_> {
    fn filter_contact_pair(&self, c: &PairFilterContext) -> Option<SolverFlags> {
        if let (Some(a), Some(b)) = (c.rigid_body1, c.rigid_body2) {
            let (a, b) = (a.into_raw_parts().0, b.into_raw_parts().0);
            if self.0.contains(&(a.min(b), a.max(b))) {
                return None;
            }
        }
        Some(SolverFlags::COMPUTE_RIGID_IMPULSES)
    }
}

impl Robot {
    fn planar_distance(&self) -> f32 {
        let p = self.world.sets.bodies[self.def.template.root].translation();
        let d = self.target - p;
        (d.x * d.x + d.y * d.y).sqrt()
    }

    /// The environment's world (for tests and inspection).
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The rigid body of a model body.
    pub fn body_handle(&self, name: &str) -> Option<RigidBodyHandle> {
        self.def
            .model
            .body(name)
            .map(|i| self.def.template.body_handle[i])
    }

    /// A hinge's angle and angular velocity.
    pub fn joint_state(&self, name: &str) -> Option<(f32, f32)> {
        let j = self.def.template.joints.get(name)?;
        observe::joint_state(&self.world, j)
    }
}

impl Env for Robot {
    fn reset(&mut self, rng: &mut EnvRng) {
        self.world.restore();
        let r = &self.def.file.reset;
        let first = match self.def.template.joints.values().next() {
            Some(j) => j.handle,
            None => return,
        };
        self.coords.clear();
        self.vels.clear();
        let n = self
            .world
            .sets
            .multibody_joints
            .get(first)
            .map(|(mb, _)| mb.ndofs())
            .unwrap_or(0);
        self.coords.resize(n, 0.0);
        self.vels.resize(n, 0.0);
        // Joints at 0 clamped into their limits, plus noise (then clamped again).
        let mut joints: Vec<&BuiltJoint> = self.def.template.joints.values().collect();
        joints.sort_by(|a, b| a.name.cmp(&b.name));
        for j in joints {
            let Some((mb, link)) = self.world.sets.multibody_joints.get(j.handle) else {
                continue;
            };
            let Some(aid) = mb.link(link).map(|l| l.assembly_id()) else {
                continue;
            };
            let (lo, hi) = j
                .range
                .map_or((f32::NEG_INFINITY, f32::INFINITY), |[l, h]| (l, h));
            let noise = if r.joint_noise > 0.0 {
                rng.random_range(-r.joint_noise..r.joint_noise)
            } else {
                0.0
            };
            let vel = if r.joint_velocity_noise > 0.0 {
                rng.random_range(-r.joint_velocity_noise..r.joint_velocity_noise)
            } else {
                0.0
            };
            if aid < n {
                self.coords[aid] = (0.0f32.clamp(lo, hi) + noise).clamp(lo, hi);
                self.vels[aid] = vel;
            }
        }
        let (coords, vels) = (
            std::mem::take(&mut self.coords),
            std::mem::take(&mut self.vels),
        );
        self.world.set_multibody_state(first, &coords, &vels);
        self.coords = coords;
        self.vels = vels;
        self.last_action.fill(0.0);
        self.torques.fill(0.0);
        self.dist = self.planar_distance();
        self.prev_dist = self.dist;
    }

    fn step(&mut self, action: &[f32]) {
        for (k, a) in action.iter().enumerate() {
            let (_, gear, [lo, hi]) = self.def.actions[k];
            // [-1, 1] onto the motor's control range, times its gear.
            let ctrl = lo + (a + 1.0) * 0.5 * (hi - lo);
            self.torques[k] = ctrl * gear;
        }
        self.last_action.copy_from_slice(action);
        self.prev_dist = self.dist;
        let bodies: Vec<RigidBodyHandle> = self.def.template.body_handle.clone();
        for _ in 0..self.def.file.substeps {
            for h in &bodies {
                if let Some(b) = self.world.sets.bodies.get_mut(*h) {
                    b.reset_torques(false);
                }
            }
            for (k, j) in self.action_joints.iter().enumerate() {
                let axis = self.world.sets.bodies[j.child].rotation() * j.axis;
                let t = axis * self.torques[k];
                self.world.sets.bodies[j.child].add_torque(t, true);
                self.world.sets.bodies[j.parent].add_torque(-t, true);
            }
            let hooks = Exclude(&self.def.template.excluded);
            self.world.step_with(&hooks);
        }
        self.dist = self.planar_distance();
    }

    fn observe(&self, obs: &mut [f32]) {
        let mut at = 0;
        let ctx = observe::Context {
            world: &self.world,
            built: &self.def.template,
            target: self.target,
            last_action: &self.last_action,
            torques: &self.torques,
            progress: (self.prev_dist - self.dist) / self.def.file.control_dt,
            substep_dt: self.def.file.control_dt / self.def.file.substeps as f32,
        };
        for r in &self.def.fields {
            let w = r.width();
            r.read(&ctx, &mut obs[at..at + w]);
            at += w;
        }
    }

    fn terminated(&self) -> bool {
        let h = self.world.sets.bodies[self.def.template.root]
            .translation()
            .z;
        self.def.file.termination.min_height.is_some_and(|m| h < m)
    }

    fn perf(&self) -> f64 {
        match self.def.file.tps.kind {
            TpsKind::Progress => f64::from(self.prev_dist - self.dist),
            TpsKind::Steps => 1.0,
        }
    }

    fn healthy(&self) -> bool {
        let cap = self
            .def
            .file
            .termination
            .max_body_speed
            .unwrap_or(f32::INFINITY);
        !self.world.quarantined()
            && self.def.template.body_handle.iter().all(|h| {
                let b = &self.world.sets.bodies[*h];
                b.translation().is_finite() && b.linvel().length() <= cap
            })
    }

    fn scene(&self) -> Scene {
        let mut s = Scene {
            focus: self.world.sets.bodies[self.def.template.root]
                .translation()
                .to_array(),
            follow: true,
            ..Scene::default()
        };
        s.add_colliders(&self.world);
        s
    }
}

#[cfg(test)]
mod tests;
