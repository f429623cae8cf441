//! The task file's objects: bodies of the model with a free joint, or shapes declared in the
//! file, each with its start pose and reset noise.

use std::collections::HashSet;
use std::path::Path;

use super::ObjectBodies;
use super::resolve::{declared_geom, world_pose};
use crate::file::{Lines, TaskFileError};
use crate::math::Pose;
use crate::robot::file::TaskFile;
use crate::robot::layout::{ObjectShape, ObjectSpec, pose_of};
use crate::robot::manip::ObjectDef;
use crate::robot::mjcf::{Files, JointKind, Model};

/// The objects, resolved.
pub struct Objects {
    /// What to build, in the file's order.
    pub specs: Vec<ObjectSpec>,
    /// How each resets.
    pub defs: Vec<ObjectDef>,
    /// Their names.
    pub names: Vec<String>,
    /// The model bodies that are objects.
    pub bodies: ObjectBodies,
}

/// Resolves the file's `[[object]]`s against `model` (meshes relative to `dir`).
pub fn resolve(
    file: &TaskFile,
    model: &Model,
    dir: &Path,
    files: Files<'_>,
    l: &Lines<'_>,
) -> Result<Objects, TaskFileError> {
    let mut names = HashSet::new();
    let mut out = Objects {
        specs: Vec::new(),
        defs: Vec::new(),
        names: Vec::new(),
        bodies: HashSet::new(),
    };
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
                world_pose(model, i)
            }
            None => Pose::IDENTITY,
        };
        let local = pose_of(o.pos, o.quat);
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
                out.bodies.insert(i);
                ObjectShape::Model(i)
            }
            (None, Some(shape)) => ObjectShape::Declared {
                geom: Box::new(declared_geom(o, shape, dir, files).map_err(err)?),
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
        out.specs.push(ObjectSpec {
            shape,
            start: frame * local,
        });
        out.defs.push(ObjectDef {
            position_noise: o.position_noise,
            orientation: o.orientation,
        });
        out.names.push(o.name.clone());
    }
    Ok(out)
}
