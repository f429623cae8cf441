//! The robot's parts as every physics backend lays them out, derived from the model alone: the
//! start pose of every body (the root lifted to the task file's `root_height`), which rigid body
//! carries each model body (MuJoCo's rule: a body without joints is welded to its parent), each
//! body's frame within its carrier, the hinges in model order, the sites, the objects and their
//! start poses, and whether the robot's base is fixed to the world.

use std::collections::HashMap;

use super::mjcf::{Geom, JointKind, Model};
use crate::math::{Pose, Rotation, Vector};

/// A shape an object is declared with.
#[derive(Clone, Debug)]
pub enum ObjectShape {
    /// A body of the model (with a free joint).
    Model(usize),
    /// A collider built from the task file's description.
    Declared {
        /// Its shape, as a model geom would have it (pose in the object's frame).
        geom: Box<Geom>,
    },
}

/// An object the robot acts on.
#[derive(Clone, Debug)]
pub struct ObjectSpec {
    /// What it is made of.
    pub shape: ObjectShape,
    /// Its start pose (world), before reset noise.
    pub start: Pose,
}

/// One hinge of the robot.
#[derive(Clone, Debug)]
pub struct Hinge {
    /// Its name in the model.
    pub name: String,
    /// The model body it moves.
    pub body: usize,
    /// Its index among that body's joints.
    pub k: usize,
    /// Its axis in the body frame.
    pub axis: Vector,
    /// Limits, rad.
    pub range: Option<[f32; 2]>,
}

/// The model's parts, as the physics lays them out.
#[derive(Clone, Debug)]
pub struct Layout {
    /// World pose of every body at the start.
    pub poses: Vec<Pose>,
    /// The model body whose rigid body carries each body (itself when it has joints or is
    /// welded to the world; its parent's carrier when welded to a moving parent; 0, the
    /// ground, for the world).
    pub carrier: Vec<usize>,
    /// Each body's frame in its carrier's frame (identity unless welded to a moving parent).
    pub body_frame: Vec<Pose>,
    /// Every hinge, in model order.
    pub hinges: Vec<Hinge>,
    /// Hinge index by name.
    pub hinge_index: HashMap<String, usize>,
    /// Every site: the body it is on and its position in that body's carrier's frame.
    pub sites: HashMap<String, (usize, Vector)>,
    /// The objects, in the task file's order.
    pub objects: Vec<ObjectSpec>,
    /// The robot's root body.
    pub root: usize,
    /// Whether the root's rigid body is welded to the world.
    pub fixed_base: bool,
}

/// The world pose of every body at the model's zero configuration.
pub fn world_poses(model: &Model) -> Vec<Pose> {
    let mut poses = vec![Pose::IDENTITY; model.bodies.len()];
    for (i, b) in model.bodies.iter().enumerate().skip(1) {
        let parent = b.parent.expect("non-world bodies have parents");
        poses[i] = poses[parent] * Pose::from_parts(b.pos, b.rot);
    }
    poses
}

impl Layout {
    /// The layout of `model` with its robot at `root` (lifted so the root starts at
    /// `root_height` when given) and `objects`. A model object's start is its body's start pose.
    pub fn new(
        model: &Model,
        root: usize,
        root_height: Option<f32>,
        mut objects: Vec<ObjectSpec>,
    ) -> Layout {
        let mut poses = world_poses(model);
        if let Some(h) = root_height {
            // Lift (or lower) the whole robot so its root starts at this height.
            let dz = h - poses[root].translation.z;
            for (i, p) in poses.iter_mut().enumerate() {
                if i != 0 {
                    p.translation.z += dz;
                }
            }
        }
        let n = model.bodies.len();
        let mut carrier = vec![0; n];
        let mut body_frame = vec![Pose::IDENTITY; n];
        let mut hinges = Vec::new();
        for (i, b) in model.bodies.iter().enumerate().skip(1) {
            let parent = b.parent.expect("parent");
            if b.joints.is_empty() && parent != 0 {
                body_frame[i] = body_frame[parent] * Pose::from_parts(b.pos, b.rot);
                carrier[i] = carrier[parent];
            } else {
                carrier[i] = i;
            }
            for (k, j) in b.joints.iter().enumerate() {
                if j.kind == JointKind::Hinge {
                    hinges.push(Hinge {
                        name: j.name.clone(),
                        body: i,
                        k,
                        axis: j.axis,
                        range: j.range,
                    });
                }
            }
        }
        let mut sites = HashMap::new();
        for (i, b) in model.bodies.iter().enumerate() {
            for s in &b.sites {
                sites.insert(s.name.clone(), (i, body_frame[i].transform_point(s.pos)));
            }
        }
        for o in &mut objects {
            if let ObjectShape::Model(b) = o.shape {
                o.start = poses[b];
            }
        }
        let c = carrier[root];
        let fixed_base = model.bodies[c].joints.is_empty();
        Layout {
            hinge_index: hinges
                .iter()
                .enumerate()
                .map(|(k, h)| (h.name.clone(), k))
                .collect(),
            poses,
            carrier,
            body_frame,
            hinges,
            sites,
            objects,
            root,
            fixed_base,
        }
    }

    /// Hinge `name`'s index.
    pub fn hinge(&self, name: &str) -> Option<usize> {
        self.hinge_index.get(name).copied()
    }
}

/// A pose from a task file's position and (w, x, y, z) quaternion.
pub fn pose_of(pos: [f32; 3], wxyz: [f32; 4]) -> Pose {
    let q = wxyz;
    Pose::from_parts(
        Vector::from(pos),
        Rotation::from_xyzw(q[1], q[2], q[3], q[0]).normalize(),
    )
}
