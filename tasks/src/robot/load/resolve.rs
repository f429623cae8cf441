//! What the task file names, resolved against the model: the robot's root, each action's
//! drive, a declared object's geom, and the points that must reach the goal.

use std::collections::HashSet;
use std::path::Path;

use crate::math::{Pose, Rotation, Vector};

use crate::file::{Lines, TaskFileError};
use crate::robot::drive::{ActionDef, ActionKind};
use crate::robot::file::{ActionMode, ObjectShape, TaskFile};
use crate::robot::mjcf::{self, Drive, Files, Geom, JointKind, Shape};

/// The point named by one of `object`, `body` or `site` (at most one), when one is.
pub(in crate::robot) fn point_at(
    what: &str,
    model: &mjcf::Model,
    objects: &[String],
    object: &Option<String>,
    body: &Option<String>,
    site: &Option<String>,
    l: &Lines<'_>,
) -> Result<Option<SuccessAt>, TaskFileError> {
    match (object, body, site) {
        (None, None, None) => Ok(None),
        (Some(o), None, None) => objects
            .iter()
            .position(|n| n == o)
            .map(|k| Some(SuccessAt::Object(k)))
            .ok_or_else(|| l.at(l.of(o), format!("{what}: no object `{o}`"))),
        (None, Some(b), None) => model
            .body(b)
            .map(|i| Some(SuccessAt::Body(i)))
            .ok_or_else(|| l.at(l.of(b), format!("{what}: the model has no body `{b}`"))),
        (None, None, Some(s)) => match model.site(s) {
            Some(_) => Ok(Some(SuccessAt::Site(s.clone()))),
            None => Err(l.at(l.of(s), format!("{what}: the model has no site `{s}`"))),
        },
        _ => Err(l.at(
            l.key("object").max(l.key("body")).max(l.key("site")),
            format!("{what}: name one point: `object`, `body` or `site`"),
        )),
    }
}

/// What must reach the goal, before the build gives it a rigid body.
#[derive(Clone)]
pub(in crate::robot) enum SuccessAt {
    Object(usize),
    Body(usize),
    Site(String),
}

/// A body's world pose at the model's zero configuration.
pub(in crate::robot) fn world_pose(model: &mjcf::Model, i: usize) -> Pose {
    let b = &model.bodies[i];
    match b.parent {
        None => Pose::IDENTITY,
        Some(p) => world_pose(model, p) * Pose::from_parts(b.pos, b.rot),
    }
}

/// The robot's body: as named, or the first body with a free joint that is not an object, or
/// the first body under `<worldbody>` (not an object) with joints in its subtree.
pub(in crate::robot) fn find_root(
    file: &TaskFile,
    model: &mjcf::Model,
    objects: &HashSet<usize>,
    l: &Lines<'_>,
) -> Result<usize, TaskFileError> {
    if let Some(r) = &file.root {
        return model
            .body(r)
            .ok_or_else(|| l.at(l.of(r), format!("root: the model has no body `{r}`")));
    }
    let free = model.bodies.iter().enumerate().position(|(i, b)| {
        !objects.contains(&i) && b.joints.iter().any(|j| j.kind == JointKind::Free)
    });
    if let Some(i) = free {
        return Ok(i);
    }
    let has_joints_below = |i: usize| {
        model
            .bodies
            .iter()
            .enumerate()
            .any(|(k, b)| !b.joints.is_empty() && descends(model, k, i))
    };
    model
        .bodies
        .iter()
        .enumerate()
        .position(|(i, b)| b.parent == Some(0) && !objects.contains(&i) && has_joints_below(i))
        .ok_or_else(|| {
            l.at(
                l.key("model"),
                "the model has no robot: no body with a free joint, and none under <worldbody> with joints below it; name the robot's body with `root`"
                    .into(),
            )
        })
}

/// Whether body `k` is `i` or below it.
fn descends(model: &mjcf::Model, mut k: usize, i: usize) -> bool {
    loop {
        if k == i {
            return true;
        }
        match model.bodies[k].parent {
            Some(p) => k = p,
            None => return false,
        }
    }
}

/// One action: the actuator it drives, resolved.
pub(in crate::robot) fn action(
    model: &mjcf::Model,
    m: &str,
    gear: Option<f32>,
    mode: ActionMode,
    l: &Lines<'_>,
) -> Result<ActionDef, TaskFileError> {
    let motor = model
        .motors
        .iter()
        .find(|x| x.name == m || x.joint == m)
        .ok_or_else(|| l.at(l.of(m), format!("actions: the model has no actuator `{m}`")))?;
    let at_model = |message: String| TaskFileError {
        file: model.file.display().to_string(),
        line: motor.line,
        message,
    };
    let Some((b, k)) = model.joint(&motor.joint) else {
        return Err(at_model(format!(
            "<{}> drives `{}`, which is not a joint of the model",
            motor.name, motor.joint
        )));
    };
    let joint = &model.bodies[b].joints[k];
    if joint.kind != JointKind::Hinge {
        return Err(l.at(
            l.of(m),
            format!("actions: `{m}` drives a free joint; actuators drive hinges"),
        ));
    }
    let symmetric = |r: Option<[f32; 2]>| -> Result<f32, TaskFileError> {
        match r {
            None => Ok(f32::MAX),
            Some([lo, hi]) if (lo + hi).abs() <= 1e-6 * (hi - lo).abs().max(1.0) => Ok(hi),
            Some([lo, hi]) => Err(at_model(format!(
                "<{}> forcerange {lo} {hi}: drives clamp their force by magnitude, so the range must be symmetric",
                motor.name
            ))),
        }
    };
    let kind = match motor.drive {
        Drive::Motor { gear: g } => {
            if mode != ActionMode::Torque {
                return Err(l.at(
                    l.of(m),
                    format!(
                        "actions: `{m}` is a <motor> (a torque); `position` and `relative` modes need a <position> actuator with kp"
                    ),
                ));
            }
            let gear = gear.unwrap_or(g);
            if !(gear.is_finite() && gear > 0.0) {
                return Err(l.at(
                    l.of(m),
                    format!("actions: gear {gear} of `{m}` must be positive"),
                ));
            }
            ActionKind::Torque {
                gear,
                ctrl: motor.ctrlrange.unwrap_or([-1.0, 1.0]),
            }
        }
        Drive::Position { kp, kv } => {
            if gear.is_some() {
                return Err(l.at(
                    l.of(m),
                    format!("actions: `{m}` is a position drive; gear is for <motor>s"),
                ));
            }
            let range = joint.range.or(motor.ctrlrange).ok_or_else(|| {
                at_model(format!(
                    "<{}>: a position drive needs a range to map actions onto (the joint's range or ctrlrange)",
                    motor.name
                ))
            })?;
            ActionKind::Position {
                kp,
                kv,
                range,
                max_force: symmetric(motor.forcerange)?,
                mode: if mode == ActionMode::Torque {
                    ActionMode::Position
                } else {
                    mode
                },
            }
        }
        Drive::Velocity { kv } => {
            if mode != ActionMode::Torque {
                return Err(l.at(
                    l.of(m),
                    format!("actions: `{m}` is a <velocity> drive; `position` and `relative` modes need a <position> actuator"),
                ));
            }
            ActionKind::Velocity {
                kv,
                ctrl: motor.ctrlrange.unwrap_or([-1.0, 1.0]),
                max_force: symmetric(motor.forcerange)?,
            }
        }
    };
    Ok(ActionDef {
        joint: motor.joint.clone(),
        hinge: usize::MAX,
        kind,
    })
}

/// The geom a declared object is made of.
pub(in crate::robot) fn declared_geom(
    o: &crate::robot::file::Object,
    shape: ObjectShape,
    dir: &Path,
    files: Files<'_>,
) -> Result<Geom, String> {
    let need = |n: usize| -> Result<(), String> {
        if o.size.len() != n || o.size.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
            Err(format!(
                "a {shape:?} takes {n} positive size value(s), got {:?}",
                o.size
            )
            .to_lowercase())
        } else {
            Ok(())
        }
    };
    let shape = match shape {
        ObjectShape::Box => {
            need(3)?;
            Shape::Box {
                half: Vector::new(o.size[0], o.size[1], o.size[2]),
            }
        }
        ObjectShape::Sphere => {
            need(1)?;
            Shape::Sphere { radius: o.size[0] }
        }
        ObjectShape::Capsule => {
            need(2)?;
            Shape::Capsule {
                radius: o.size[0],
                half_length: o.size[1],
            }
        }
        ObjectShape::Mesh => {
            let m = o
                .mesh
                .as_ref()
                .ok_or("a mesh object needs `mesh` (an STL file)")?;
            let points = mjcf::mesh_points(files, &dir.join(m), Vector::ONE)?;
            Shape::Mesh {
                points: std::sync::Arc::new(points),
            }
        }
    };
    if let Some(m) = o.mass
        && !(m.is_finite() && m > 0.0)
    {
        return Err(format!("mass {m} must be positive"));
    }
    if !(o.density.is_finite() && o.density > 0.0 && o.friction.is_finite() && o.friction >= 0.0) {
        return Err("density must be positive and friction non-negative".into());
    }
    Ok(Geom {
        name: Some(o.name.clone()),
        shape,
        pos: Vector::ZERO,
        rot: Rotation::IDENTITY,
        density: o.density,
        mass: o.mass,
        friction: o.friction,
        contype: 1,
        conaffinity: 1,
        line: 0,
    })
}
