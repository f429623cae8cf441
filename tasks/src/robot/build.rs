//! An MJCF model built into one environment's rapier world: a fixed ground, and the robot as one
//! multibody with a free root. A body with several hinges becomes a chain of light links, one
//! hinge each; a body without a joint is welded into its parent (its geoms become colliders of
//! the parent). Masses come from the geoms (density or mass). Collisions follow MuJoCo's rule:
//! two geoms touch when the `contype` of one meets the `conaffinity` of the other; with
//! `self_collisions` off the robot touches only the ground, and parents never touch children.

use std::collections::{HashMap, HashSet};

use rapier3d::prelude::*;

use super::mjcf::{Body, Geom, JointKind, Model, Shape};
use crate::world::Sets;

/// Mass and inertia of a chain link that stands for one hinge of a multi-hinge body.
const LINK_MASS: f32 = 1e-3;
const LINK_INERTIA: f32 = 1e-6;

/// One hinge of the built robot.
#[derive(Clone, Debug)]
pub struct BuiltJoint {
    /// Its name in the model.
    pub name: String,
    /// The multibody joint.
    pub handle: MultibodyJointHandle,
    /// The link it moves.
    pub child: RigidBodyHandle,
    /// The link it moves relative to.
    pub parent: RigidBodyHandle,
    /// Its axis in the child link's frame.
    pub axis: Vector,
    /// Limits, rad.
    pub range: Option<[f32; 2]>,
}

/// The built robot: handles to what the task reads and drives.
#[derive(Clone)]
pub struct Built {
    /// The world's sets.
    pub sets: Sets,
    /// Rigid body of each model body (a welded body: its parent's), by body index.
    pub body_handle: Vec<RigidBodyHandle>,
    /// Every hinge, by name.
    pub joints: HashMap<String, BuiltJoint>,
    /// Colliders of each model body, by body index.
    pub colliders: Vec<Vec<ColliderHandle>>,
    /// The root body's rigid body.
    pub root: RigidBodyHandle,
    /// Pairs of rigid bodies that never collide (parent and child), by handle index.
    pub excluded: HashSet<(u32, u32)>,
}

/// What the build needs besides the model.
pub struct Options {
    /// The root body's index.
    pub root: usize,
    /// The root's start height, when given.
    pub root_height: Option<f32>,
    /// Whether parts of the robot collide with each other.
    pub self_collisions: bool,
    /// Ground friction.
    pub floor_friction: f32,
}

const GROUND_BIT: u32 = 1 << 31;

fn groups(contype: u32, conaffinity: u32) -> InteractionGroups {
    InteractionGroups::new(
        Group::from(contype),
        Group::from(conaffinity),
        InteractionTestMode::Or,
    )
}

fn collider(g: &Geom) -> ColliderBuilder {
    let shape = match g.shape {
        Shape::Sphere { radius } => ColliderBuilder::ball(radius),
        Shape::Capsule {
            radius,
            half_length,
        } => ColliderBuilder::capsule_z(half_length, radius),
        // rapier's cylinder stands along y; MJCF's along z.
        Shape::Cylinder {
            radius,
            half_height,
        } => {
            return ColliderBuilder::cylinder(half_height, radius)
                .position(Pose::from_parts(
                    g.pos,
                    g.rot * Rotation::from_rotation_x(std::f32::consts::FRAC_PI_2),
                ))
                .friction(g.friction);
        }
        Shape::Box { half } => ColliderBuilder::cuboid(half.x, half.y, half.z),
        Shape::Plane => unreachable!("planes are the ground"),
    };
    shape
        .position(Pose::from_parts(g.pos, g.rot))
        .friction(g.friction)
}

/// The world pose of every body at the model's zero configuration.
fn world_poses(model: &Model) -> Vec<Pose> {
    let mut poses = vec![Pose::IDENTITY; model.bodies.len()];
    for (i, b) in model.bodies.iter().enumerate().skip(1) {
        let parent = b.parent.expect("non-world bodies have parents");
        poses[i] = poses[parent] * Pose::from_parts(b.pos, b.rot);
    }
    poses
}

/// The hinge's frame in the body's frame: at the joint's anchor, x along its axis.
fn hinge_frame(anchor: Vector, axis: Vector) -> Pose {
    Pose::from_parts(anchor, Rotation::from_rotation_arc(Vector::X, axis))
}

/// Builds the robot of `model` with `opts`.
pub fn build(model: &Model, opts: &Options) -> Built {
    let mut sets = Sets::default();
    let mut poses = world_poses(model);
    if let Some(h) = opts.root_height {
        // Lift (or lower) the whole robot so its root starts at this height.
        let dz = h - poses[opts.root].translation.z;
        for (i, p) in poses.iter_mut().enumerate() {
            if i != 0 {
                p.translation.z += dz;
            }
        }
    }
    let ground_body = sets.bodies.insert(RigidBodyBuilder::fixed());
    sets.colliders.insert_with_parent(
        ColliderBuilder::halfspace(rapier3d::na::Unit::new_unchecked(Vector::Z))
            .friction(opts.floor_friction)
            .collision_groups(groups(GROUND_BIT | 1, u32::MAX)),
        ground_body,
        &mut sets.bodies,
    );
    let n = model.bodies.len();
    let mut body_handle = vec![ground_body; n];
    let mut colliders = vec![Vec::new(); n];
    let mut joints = HashMap::new();
    let mut excluded = HashSet::new();
    // The robot's own collision bit: everything of the robot is a member; with self-collisions
    // off, a part's filter holds only the ground.
    for (i, b) in model.bodies.iter().enumerate().skip(1) {
        let parent = b.parent.expect("parent");
        let welded = b.joints.is_empty() && parent != 0;
        let handle = if welded {
            body_handle[parent]
        } else if b.joints.iter().any(|j| j.kind == JointKind::Free) || parent == 0 {
            sets.bodies.insert(
                RigidBodyBuilder::dynamic()
                    .pose(poses[i])
                    .angular_damping(0.0)
                    .linear_damping(0.0),
            )
        } else {
            add_hinges(
                model,
                i,
                b,
                &poses,
                &mut body_handle,
                &mut sets,
                &mut joints,
                &mut excluded,
            )
        };
        body_handle[i] = handle;
        // A welded body's geoms sit in its parent's frame through its relative pose.
        let (frame, owner) = if welded {
            let mut owner = parent;
            while model.bodies[owner].joints.is_empty()
                && model.bodies[owner].parent.is_some_and(|p| p != 0)
            {
                owner = model.bodies[owner].parent.expect("parent");
            }
            (poses[owner].inverse() * poses[i], owner)
        } else {
            (Pose::IDENTITY, i)
        };
        for g in &b.geoms {
            if g.shape == Shape::Plane {
                continue;
            }
            let (member, filter) = if opts.self_collisions {
                (
                    g.contype,
                    g.conaffinity | if g.contype != 0 { 1 } else { 0 },
                )
            } else {
                // Touch the ground only (the ground's conaffinity covers every bit).
                (g.contype & !GROUND_BIT, 1)
            };
            let mut c = collider(g);
            let local = frame * c.position;
            c = c.position(local).collision_groups(groups(member, filter));
            c = match g.mass {
                Some(m) => c.mass(m),
                None => c.density(g.density),
            };
            if opts.self_collisions {
                c = c.active_hooks(ActiveHooks::FILTER_CONTACT_PAIRS);
            }
            let h = sets
                .colliders
                .insert_with_parent(c, body_handle[owner], &mut sets.bodies);
            colliders[i].push(h);
        }
    }
    // Parents and children (through welds and hinge chains) never collide.
    for (i, b) in model.bodies.iter().enumerate().skip(1) {
        if let Some(p) = b.parent.filter(|p| *p != 0) {
            let (a, c) = (
                body_handle[p].0.into_raw_parts().0,
                body_handle[i].0.into_raw_parts().0,
            );
            excluded.insert((a.min(c), a.max(c)));
        }
    }
    let root = body_handle[opts.root];
    // Multibody per-DoF damping: rapier's default (0.1 on free angular DoFs, the root's
    // included) replaced by the model's; armature added to the joint's inertia.
    if let Some(j) = joints.values().next() {
        let j: &BuiltJoint = j;
        if let Some((mb, _)) = sets.multibody_joints.get_mut(j.handle) {
            mb.damping_mut().fill(0.0);
        }
    }
    for (i, b) in model.bodies.iter().enumerate() {
        for jm in &b.joints {
            let Some(bj) = joints.get(&jm.name) else {
                continue;
            };
            let _ = i;
            if let Some((mb, link_id)) = sets.multibody_joints.get_mut(bj.handle) {
                let dof = mb.link(link_id).map(|l| l.assembly_id());
                if let Some(d) = dof {
                    mb.damping_mut()[d] = jm.damping;
                    mb.armature_mut()[d] = jm.armature;
                }
                if jm.stiffness > 0.0
                    && let Some(l) = mb.link_mut(link_id)
                {
                    l.joint.set_spring(3, jm.stiffness, 0.0);
                }
            }
        }
    }
    Built {
        sets,
        body_handle,
        joints,
        colliders,
        root,
        excluded,
    }
}

/// Adds the chain of hinges of body `i` under its parent; returns the body's own link.
#[allow(clippy::too_many_arguments)]
fn add_hinges(
    model: &Model,
    i: usize,
    b: &Body,
    poses: &[Pose],
    body_handle: &mut [RigidBodyHandle],
    sets: &mut Sets,
    joints: &mut HashMap<String, BuiltJoint>,
    excluded: &mut HashSet<(u32, u32)>,
) -> RigidBodyHandle {
    let parent = b.parent.expect("parent");
    // The body a hinge is anchored on: the nearest ancestor that is not welded.
    let mut owner = parent;
    while model.bodies[owner].joints.is_empty()
        && model.bodies[owner].parent.is_some_and(|p| p != 0)
    {
        owner = model.bodies[owner].parent.expect("parent");
    }
    let mut prev = body_handle[owner];
    let mut prev_pose = poses[owner];
    let count = b.joints.len();
    let mut last = prev;
    for (k, j) in b.joints.iter().enumerate() {
        let is_body = k + 1 == count;
        let link = if is_body {
            sets.bodies
                .insert(RigidBodyBuilder::dynamic().pose(poses[i]))
        } else {
            sets.bodies.insert(
                RigidBodyBuilder::dynamic()
                    .pose(poses[i])
                    .additional_mass_properties(MassProperties::new(
                        Vector::ZERO,
                        LINK_MASS,
                        Vector::splat(LINK_INERTIA),
                    )),
            )
        };
        // The hinge frame in the new link's frame (which is the body's frame at zero), and in
        // the previous link's frame.
        let frame2 = hinge_frame(j.pos, j.axis);
        let frame1 = prev_pose.inverse() * poses[i] * frame2;
        let mut data = GenericJointBuilder::new(JointAxesMask::LOCKED_REVOLUTE_AXES)
            .local_frame1(frame1)
            .local_frame2(frame2)
            .contacts_enabled(false)
            .build();
        if let Some([lo, hi]) = j.range {
            data.set_limits(JointAxis::AngX, [lo, hi]);
        }
        let handle = sets
            .multibody_joints
            .insert(prev, link, data, true)
            .expect("a tree inserts without loops");
        joints.insert(
            j.name.clone(),
            BuiltJoint {
                name: j.name.clone(),
                handle,
                child: link,
                parent: prev,
                axis: j.axis,
                range: j.range,
            },
        );
        let (a, c) = (prev.0.into_raw_parts().0, link.0.into_raw_parts().0);
        excluded.insert((a.min(c), a.max(c)));
        prev = link;
        prev_pose = poses[i];
        last = link;
    }
    last
}
