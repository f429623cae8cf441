//! An MJCF model built into the template of an environment's rapier world: a fixed ground, the
//! robot as one multibody, and the objects it acts on as free rigid bodies, at the poses of the
//! model's [`Layout`].
//!
//! - A body with a free joint is a free rigid body (a walker's root, or an object).
//! - A body without joints is welded to its parent: its geoms become colliders of the parent's
//!   rigid body. Under `<worldbody>` that parent is the world: the body is a fixed rigid body, a
//!   fixed base whose pose never changes, and the multibody of the hinges below it is rooted on
//!   it.
//! - A body with hinges hangs from its parent's rigid body by a multibody joint per hinge (a
//!   body with several hinges becomes a chain of light links, one hinge each); a hinge straight
//!   under `<worldbody>` hangs from a fixed anchor of its own.
//! - Masses come from a body's `<inertial>` when it has one (its geoms then weigh nothing), else
//!   from its geoms (density or mass).
//! - Which geoms collide is [`super::collide`]'s rule; geoms with both collision bits zero are
//!   visual only and are not built (unless a `<pair>` names them). Friction combines as MuJoCo's
//!   does: the larger of the two.

use std::collections::{HashMap, HashSet};

use rapier3d::prelude::*;

use super::collide::{Filter, GeomInfo};
use crate::rapier::world::Sets;
use crate::robot::layout::{Layout, ObjectShape};
use crate::robot::mjcf::{Body, Geom, JointKind, Model, Shape};

/// Mass and inertia of a chain link that stands for one hinge of a multi-hinge body, and of a
/// free body that has nothing else to weigh.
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
    /// The objects' rigid bodies, in the task file's order.
    pub objects: Vec<RigidBodyHandle>,
    /// The collision rule.
    pub filter: Filter,
}

/// What the build needs besides the model and its layout.
pub struct Options {
    /// Whether parts of the robot collide with each other.
    pub self_collisions: bool,
    /// Ground friction.
    pub floor_friction: f32,
}

/// A geom that cannot be built: its line and why.
#[derive(Clone, Debug)]
pub struct BuildError {
    /// The geom's line in the model.
    pub line: u32,
    /// What is wrong.
    pub message: String,
}

fn collider(g: &Geom) -> Result<ColliderBuilder, BuildError> {
    let shape = match &g.shape {
        Shape::Sphere { radius } => ColliderBuilder::ball(*radius),
        Shape::Capsule {
            radius,
            half_length,
        } => ColliderBuilder::capsule_z(*half_length, *radius),
        // rapier's cylinder stands along y; MJCF's along z.
        Shape::Cylinder {
            radius,
            half_height,
        } => {
            return Ok(ColliderBuilder::cylinder(*half_height, *radius).position(
                Pose::from_parts(
                    g.pos,
                    g.rot * Rotation::from_rotation_x(std::f32::consts::FRAC_PI_2),
                ),
            ));
        }
        Shape::Box { half } => ColliderBuilder::cuboid(half.x, half.y, half.z),
        Shape::Mesh { points } => ColliderBuilder::convex_hull(points).ok_or_else(|| BuildError {
            line: g.line,
            message: format!(
                "the mesh of geom `{}` has no convex hull (its {} vertices do not span a volume)",
                g.name.as_deref().unwrap_or("?"),
                points.len()
            ),
        })?,
        Shape::Plane => unreachable!("planes are the ground"),
    };
    Ok(shape.position(Pose::from_parts(g.pos, g.rot)))
}

/// The hinge's frame in the body's frame: at the joint's anchor, x along its axis.
fn hinge_frame(anchor: Vector, axis: Vector) -> Pose {
    Pose::from_parts(anchor, Rotation::from_rotation_arc(Vector::X, axis))
}

/// The build in progress: the sets and everything known so far about what was put in them.
struct Builder<'a> {
    model: &'a Model,
    layout: &'a Layout,
    sets: Sets,
    filter: Filter,
    /// Rigid body of each model body.
    body_handle: Vec<RigidBodyHandle>,
    /// Each rigid body's pose at the start.
    rb_pose: HashMap<RigidBodyHandle, Pose>,
    colliders: Vec<Vec<ColliderHandle>>,
    joints: HashMap<String, BuiltJoint>,
    /// Mass properties from `<inertial>`, summed per rigid body.
    mass: HashMap<RigidBodyHandle, MassProperties>,
    /// Rigid bodies something gives a mass.
    weighed: HashSet<RigidBodyHandle>,
    /// Geoms a `<pair>` names.
    in_pairs: HashSet<&'a str>,
}

/// Builds the robot of `model`, laid out by `layout`, with `opts`.
pub fn build(model: &Model, layout: &Layout, opts: &Options) -> Result<Built, BuildError> {
    let mut b = Builder::new(model, layout, opts);
    let object_bodies: HashSet<usize> = layout
        .objects
        .iter()
        .filter_map(|o| match o.shape {
            ObjectShape::Model(b) => Some(b),
            ObjectShape::Declared { .. } => None,
        })
        .collect();
    for i in 1..model.bodies.len() {
        b.body(i);
        b.inertial(i);
        b.geoms(i, !object_bodies.contains(&i))?;
    }
    b.pairs();
    b.exclusions();
    let objects = b.objects()?;
    b.masses();
    b.joint_properties();
    Ok(Built {
        sets: b.sets,
        body_handle: b.body_handle,
        joints: b.joints,
        colliders: b.colliders,
        objects,
        filter: b.filter,
    })
}

/// Whether a geom is built: not the floor plane, and colliding by its bits or named in a pair.
fn built(g: &Geom, in_pairs: &HashSet<&str>) -> bool {
    let named_in_pair = g.name.as_deref().is_some_and(|n| in_pairs.contains(n));
    g.shape != Shape::Plane && (g.collides() || named_in_pair)
}

impl<'a> Builder<'a> {
    /// The sets with the ground in them: a halfspace with the model's floor plane's bits
    /// (MuJoCo's defaults without one).
    fn new(model: &'a Model, layout: &'a Layout, opts: &Options) -> Builder<'a> {
        let mut sets = Sets::default();
        let mut filter = Filter {
            self_collisions: opts.self_collisions,
            ..Filter::default()
        };
        let floor = model.bodies[0]
            .geoms
            .iter()
            .find(|g| g.shape == Shape::Plane);
        let ground_info = filter.add(GeomInfo {
            contype: floor.map_or(1, |g| g.contype),
            conaffinity: floor.map_or(1, |g| g.conaffinity),
            robot: false,
        });
        let ground_body = sets.bodies.insert(RigidBodyBuilder::fixed());
        sets.colliders.insert_with_parent(
            ColliderBuilder::halfspace(rapier3d::na::Unit::new_unchecked(Vector::Z))
                .friction(opts.floor_friction)
                .friction_combine_rule(CoefficientCombineRule::Max)
                .active_hooks(ActiveHooks::FILTER_CONTACT_PAIRS)
                .user_data(ground_info as u128),
            ground_body,
            &mut sets.bodies,
        );
        let n = model.bodies.len();
        Builder {
            model,
            layout,
            sets,
            filter,
            body_handle: vec![ground_body; n],
            rb_pose: HashMap::from([(ground_body, Pose::IDENTITY)]),
            colliders: vec![Vec::new(); n],
            joints: HashMap::new(),
            mass: HashMap::new(),
            weighed: HashSet::new(),
            in_pairs: model
                .pairs
                .iter()
                .flat_map(|(a, b, _)| [a.as_str(), b.as_str()])
                .collect(),
        }
    }

    /// Body `i`'s rigid body: a free body, a fixed base, its parent's (welded), or the last
    /// link of its hinges.
    fn body(&mut self, i: usize) {
        let b = &self.model.bodies[i];
        let pose = self.layout.poses[i];
        let parent = b.parent.expect("parent");
        let free = b.joints.iter().any(|j| j.kind == JointKind::Free);
        let handle = if free {
            let h = self.sets.bodies.insert(
                RigidBodyBuilder::dynamic()
                    .pose(pose)
                    .angular_damping(0.0)
                    .linear_damping(0.0),
            );
            self.rb_pose.insert(h, pose);
            h
        } else if b.joints.is_empty() {
            if parent == 0 {
                // Welded to the world: a fixed base.
                let h = self
                    .sets
                    .bodies
                    .insert(RigidBodyBuilder::fixed().pose(pose));
                self.rb_pose.insert(h, pose);
                h
            } else {
                self.body_handle[parent]
            }
        } else {
            let anchor = if parent == 0 {
                let h = self.sets.bodies.insert(RigidBodyBuilder::fixed());
                self.rb_pose.insert(h, Pose::IDENTITY);
                h
            } else {
                self.body_handle[parent]
            };
            self.hinges(i, anchor)
        };
        self.body_handle[i] = handle;
    }

    /// Body `i`'s `<inertial>`, in its rigid body's frame.
    fn inertial(&mut self, i: usize) {
        let Some(inertial) = &self.model.bodies[i].inertial else {
            return;
        };
        let handle = self.body_handle[i];
        let mp = MassProperties::with_principal_inertia_frame(
            inertial.pos,
            inertial.mass,
            inertial.diag,
            inertial.rot,
        )
        .transform_by(&self.layout.body_frame[i]);
        *self.mass.entry(handle).or_default() += mp;
        self.weighed.insert(handle);
    }

    /// Body `i`'s geoms as colliders of its rigid body (`robot`: part of the robot, not an
    /// object).
    fn geoms(&mut self, i: usize, robot: bool) -> Result<(), BuildError> {
        let b = &self.model.bodies[i];
        let handle = self.body_handle[i];
        let frame = self.layout.body_frame[i];
        for g in &b.geoms {
            if !built(g, &self.in_pairs) {
                continue;
            }
            let mut c = collider(g)?;
            let local = frame * c.position;
            let info = self.filter.add(GeomInfo {
                contype: g.contype,
                conaffinity: g.conaffinity,
                robot,
            });
            c = c
                .position(local)
                .friction(g.friction)
                .friction_combine_rule(CoefficientCombineRule::Max)
                .active_hooks(ActiveHooks::FILTER_CONTACT_PAIRS)
                .user_data(info as u128);
            c = if b.inertial.is_some() {
                c.density(0.0)
            } else {
                match g.mass {
                    Some(m) => c.mass(m),
                    None => c.density(g.density),
                }
            };
            if b.inertial.is_none() && g.mass.is_none_or(|m| m > 0.0) && g.density > 0.0 {
                self.weighed.insert(handle);
            }
            let h = self
                .sets
                .colliders
                .insert_with_parent(c, handle, &mut self.sets.bodies);
            self.colliders[i].push(h);
        }
        Ok(())
    }

    /// The `<pair>`s, by the colliders' table entries.
    fn pairs(&mut self) {
        let mut entry_of_geom: HashMap<&str, u32> = HashMap::new();
        for (i, b) in self.model.bodies.iter().enumerate() {
            let built_geoms = b.geoms.iter().filter(|g| built(g, &self.in_pairs));
            for (g, h) in built_geoms.zip(&self.colliders[i]) {
                if let Some(name) = g.name.as_deref() {
                    entry_of_geom.insert(name, self.sets.colliders[*h].user_data as u32);
                }
            }
        }
        for (a, b, _) in &self.model.pairs {
            if let (Some(x), Some(y)) =
                (entry_of_geom.get(a.as_str()), entry_of_geom.get(b.as_str()))
            {
                self.filter.pairs.insert((*x.min(y), *x.max(y)));
            }
        }
    }

    /// Parents and children (through welds and hinge chains) never collide, nor do excluded
    /// bodies.
    fn exclusions(&mut self) {
        let h = &self.body_handle;
        for (i, b) in self.model.bodies.iter().enumerate().skip(1) {
            if let Some(p) = b.parent.filter(|p| *p != 0)
                && h[p] != h[i]
            {
                self.filter.exclude(h[p], h[i]);
            }
        }
        for (a, b, _) in &self.model.excludes {
            if let (Some(x), Some(y)) = (self.model.body(a), self.model.body(b)) {
                self.filter.exclude(h[x], h[y]);
            }
        }
    }

    /// The objects' rigid bodies: the model's bodies the task names, and declared ones built.
    fn objects(&mut self) -> Result<Vec<RigidBodyHandle>, BuildError> {
        let mut objects = Vec::new();
        for o in &self.layout.objects {
            match &o.shape {
                ObjectShape::Model(b) => objects.push(self.body_handle[*b]),
                ObjectShape::Declared { geom } => {
                    let h = self.sets.bodies.insert(
                        RigidBodyBuilder::dynamic()
                            .pose(o.start)
                            .angular_damping(0.0)
                            .linear_damping(0.0),
                    );
                    let info = self.filter.add(GeomInfo {
                        contype: geom.contype,
                        conaffinity: geom.conaffinity,
                        robot: false,
                    });
                    let c = collider(geom)?
                        .friction(geom.friction)
                        .friction_combine_rule(CoefficientCombineRule::Max)
                        .active_hooks(ActiveHooks::FILTER_CONTACT_PAIRS)
                        .user_data(info as u128);
                    let c = match geom.mass {
                        Some(m) => c.mass(m),
                        None => c.density(geom.density),
                    };
                    self.sets
                        .colliders
                        .insert_with_parent(c, h, &mut self.sets.bodies);
                    self.weighed.insert(h);
                    objects.push(h);
                }
            }
        }
        Ok(objects)
    }

    /// The summed `<inertial>`s, and a token mass for a dynamic body with nothing to weigh (a
    /// free body of visual geoms only).
    fn masses(&mut self) {
        for (h, mp) in std::mem::take(&mut self.mass) {
            self.sets.bodies[h].set_additional_mass_properties(mp, false);
        }
        let light: Vec<RigidBodyHandle> = self
            .sets
            .bodies
            .iter()
            .filter(|(h, rb)| rb.is_dynamic() && !self.weighed.contains(h) && rb.mass() == 0.0)
            .map(|(h, _)| h)
            .collect();
        for h in light {
            self.sets.bodies[h].set_additional_mass_properties(
                MassProperties::new(Vector::ZERO, LINK_MASS, Vector::splat(LINK_INERTIA)),
                false,
            );
        }
    }

    /// Per-DoF damping: rapier's default (0.1 on free angular DoFs, the root's included)
    /// replaced by the model's; armature added to the joint's inertia; frictionloss as the
    /// DoF's dry friction; stiffness as a spring towards 0.
    fn joint_properties(&mut self) {
        let mut cleared = HashSet::new();
        for b in &self.model.bodies {
            for jm in &b.joints {
                let Some(bj) = self.joints.get(&jm.name) else {
                    continue;
                };
                let Some((mb, link_id)) = self.sets.multibody_joints.get_mut(bj.handle) else {
                    continue;
                };
                let root_link = mb.root().rigid_body_handle();
                if cleared.insert(root_link) {
                    mb.forward_kinematics(&self.sets.bodies, true);
                    mb.damping_mut().fill(0.0);
                }
                if let Some(d) = mb.link(link_id).map(|l| l.assembly_id()) {
                    mb.damping_mut()[d] = jm.damping;
                    mb.armature_mut()[d] = jm.armature;
                    mb.frictions_mut()[d] = jm.frictionloss;
                }
                if jm.stiffness > 0.0
                    && let Some(l) = mb.link_mut(link_id)
                {
                    l.joint.set_spring(3, jm.stiffness, 0.0);
                }
            }
        }
    }

    /// Adds the chain of hinges of body `i` under the rigid body `anchor`; returns the body's
    /// own link.
    fn hinges(&mut self, i: usize, anchor: RigidBodyHandle) -> RigidBodyHandle {
        let b: &Body = &self.model.bodies[i];
        let pose = self.layout.poses[i];
        let mut prev = anchor;
        let mut prev_pose = self.rb_pose[&anchor];
        let count = b.joints.len();
        for (k, j) in b.joints.iter().enumerate() {
            let mut rb = RigidBodyBuilder::dynamic().pose(pose).can_sleep(false);
            if k + 1 < count {
                rb = rb.additional_mass_properties(MassProperties::new(
                    Vector::ZERO,
                    LINK_MASS,
                    Vector::splat(LINK_INERTIA),
                ));
            }
            let link = self.sets.bodies.insert(rb);
            self.rb_pose.insert(link, pose);
            // The hinge frame in the new link's frame (which is the body's frame at zero), and
            // in the previous link's frame.
            let frame2 = hinge_frame(j.pos, j.axis);
            let frame1 = prev_pose.inverse() * pose * frame2;
            let mut data = GenericJointBuilder::new(JointAxesMask::LOCKED_REVOLUTE_AXES)
                .local_frame1(frame1)
                .local_frame2(frame2)
                .contacts_enabled(false)
                .build();
            if let Some([lo, hi]) = j.range {
                data.set_limits(JointAxis::AngX, [lo, hi]);
            }
            let handle = self
                .sets
                .multibody_joints
                .insert(prev, link, data, true)
                .expect("a tree inserts without loops");
            self.joints.insert(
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
            self.filter.exclude(prev, link);
            prev = link;
            prev_pose = pose;
        }
        prev
    }
}
