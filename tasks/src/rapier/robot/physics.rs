//! A batch of rapier worlds of one robot model behind [`Physics`]: the robot is one multibody
//! per world (reduced coordinates), its objects free rigid bodies; each world is restored from
//! the template on reset and stepped on its own (a block of one environment).
//!
//! - Torques are equal and opposite torques on a hinge's two links, applied every physics step.
//! - A drive is a rapier joint motor, force-based and limited to its torque: rapier solves it as
//!   an implicit spring-damper at the end of each solver step.
//! - Hinge limits are rapier joint limits (a fixed tendon moves them before each step).

use std::collections::HashMap;
use std::sync::Arc;

use rapier3d::prelude::*;

use super::build::{self, BuildError, Built, BuiltJoint, Options};
use crate::rapier::world::World;
use crate::robot::layout::Layout;
use crate::robot::mjcf::Model;
use crate::robot::{Drive, Physics};
use crate::scene::{Scene, Tint};

/// What every world of a model is made from.
pub struct Template {
    built: Built,
    /// The hinges, in the layout's order.
    joints: Vec<BuiltJoint>,
    /// Every multibody of the robot, by one of its joints, with its degrees of freedom (in the
    /// order the hinges' names first reach them).
    roots: Vec<(MultibodyJointHandle, usize)>,
    /// Where each hinge's coordinate sits: (multibody, degree of freedom).
    place: Vec<Option<(usize, usize)>>,
    params: IntegrationParameters,
}

impl Template {
    /// Builds `model` laid out by `layout`; physics steps of `dt` with `solver_iterations`.
    pub fn new(
        model: &Model,
        layout: &Layout,
        opts: &Options,
        dt: f32,
        solver_iterations: usize,
    ) -> Result<Template, BuildError> {
        let built = build::build(model, layout, opts)?;
        let joints: Vec<BuiltJoint> = layout
            .hinges
            .iter()
            .map(|h| built.joints[&h.name].clone())
            .collect();
        let mut order: Vec<usize> = (0..joints.len()).collect();
        order.sort_by(|a, b| joints[*a].name.cmp(&joints[*b].name));
        let mut roots: Vec<(MultibodyJointHandle, RigidBodyHandle, usize)> = Vec::new();
        let mut place = vec![None; joints.len()];
        for j in order {
            let Some((mb, link)) = built.sets.multibody_joints.get(joints[j].handle) else {
                continue;
            };
            let root = mb.root().rigid_body_handle();
            let k = match roots.iter().position(|(_, r, _)| *r == root) {
                Some(k) => k,
                None => {
                    roots.push((joints[j].handle, root, mb.ndofs()));
                    roots.len() - 1
                }
            };
            if let Some(aid) = mb.link(link).map(|l| l.assembly_id()) {
                place[j] = Some((k, aid));
            }
        }
        let mut params = IntegrationParameters {
            dt,
            ..IntegrationParameters::default()
        };
        params.num_solver_iterations = solver_iterations;
        Ok(Template {
            built,
            joints,
            roots: roots.into_iter().map(|(h, _, n)| (h, n)).collect(),
            place,
            params,
        })
    }

    /// The built template (for tests and inspection).
    pub fn built(&self) -> &Built {
        &self.built
    }
}

/// A batch of environments of one model, one rapier world each.
pub struct RapierRobot {
    t: Arc<Template>,
    worlds: Vec<World>,
}

impl RapierRobot {
    /// `n` worlds of the template.
    pub fn new(t: &Arc<Template>, n: usize) -> RapierRobot {
        RapierRobot {
            worlds: (0..n)
                .map(|_| World::new(t.built.sets.clone(), t.params))
                .collect(),
            t: t.clone(),
        }
    }

    /// Environment `env`'s world (for tests and inspection).
    pub fn world(&self, env: usize) -> &World {
        &self.worlds[env]
    }

    /// Environment `env`'s world, to move things by hand in tests.
    pub fn world_mut(&mut self, env: usize) -> &mut World {
        &mut self.worlds[env]
    }

    /// The rigid body of each model body.
    pub fn body_handles(&self) -> &[RigidBodyHandle] {
        &self.t.built.body_handle
    }

    /// The rigid body of object `k`.
    pub fn object_handle(&self, k: usize) -> Option<RigidBodyHandle> {
        self.t.built.objects.get(k).copied()
    }

    /// Every hinge, by name.
    pub fn joints(&self) -> &HashMap<String, BuiltJoint> {
        &self.t.built.joints
    }

    fn body(&self, env: usize, h: RigidBodyHandle) -> &RigidBody {
        &self.worlds[env].sets.bodies[h]
    }

    fn link_mut(&mut self, env: usize, j: usize) -> Option<&mut rapier3d::dynamics::MultibodyLink> {
        let (mb, link) = self.worlds[env]
            .sets
            .multibody_joints
            .get_mut(self.t.joints[j].handle)?;
        mb.link_mut(link)
    }
}

impl Physics for RapierRobot {
    fn len(&self) -> usize {
        self.worlds.len()
    }

    fn block(&self) -> usize {
        1
    }

    fn substep_dt(&self) -> f32 {
        self.t.params.dt
    }

    fn body_pose(&self, env: usize, body: usize) -> Pose {
        *self.body(env, self.t.built.body_handle[body]).position()
    }

    fn body_velocity(&self, env: usize, body: usize) -> (Vector, Vector) {
        let b = self.body(env, self.t.built.body_handle[body]);
        (b.linvel(), b.angvel())
    }

    fn object_pose(&self, env: usize, k: usize) -> Pose {
        *self.body(env, self.t.built.objects[k]).position()
    }

    fn object_velocity(&self, env: usize, k: usize) -> (Vector, Vector) {
        let b = self.body(env, self.t.built.objects[k]);
        (b.linvel(), b.angvel())
    }

    fn joint(&self, env: usize, j: usize) -> (f32, f32) {
        let w = &self.worlds[env];
        let Some((mb, link)) = w.sets.multibody_joints.get(self.t.joints[j].handle) else {
            return (0.0, 0.0);
        };
        match mb.link(link) {
            Some(l) => (l.joint().coords()[3], mb.joint_velocity(l)[0]),
            None => (0.0, 0.0),
        }
    }

    fn contact_wrench(&self, env: usize, body: usize) -> (Vector, Vector) {
        let w = &self.worlds[env];
        let origin = self.body(env, self.t.built.body_handle[body]).translation();
        let (mut force, mut torque) = (Vector::ZERO, Vector::ZERO);
        let colliders = &w.sets.colliders;
        let dt = self.t.params.dt;
        for &ch in &self.t.built.colliders[body] {
            for pair in w.sets.narrow_phase.contact_pairs_with(ch) {
                let ours_first = pair.collider1 == ch;
                let (Some(c1), Some(c2)) =
                    (colliders.get(pair.collider1), colliders.get(pair.collider2))
                else {
                    continue;
                };
                for m in pair.manifolds() {
                    let normal = m.data.normal;
                    for pt in &m.points {
                        // The normal points from the first collider to the second; the contact
                        // pushes the first against it. Impulses are per physics step.
                        let f = normal * (pt.data.impulse / dt);
                        let (f, at) = if ours_first {
                            (-f, c1.position().transform_point(pt.local_p1))
                        } else {
                            (f, c2.position().transform_point(pt.local_p2))
                        };
                        force += f;
                        torque += (at - origin).cross(f);
                    }
                }
            }
        }
        (force, torque)
    }

    fn diverged(&self, env: usize) -> bool {
        self.worlds[env].quarantined()
    }

    fn restore(&mut self, env: usize) {
        self.worlds[env].restore();
    }

    fn set_joints(&mut self, env: usize, q: &[f32], qd: &[f32]) {
        let mut states: Vec<(Vec<f32>, Vec<f32>)> = self
            .t
            .roots
            .iter()
            .map(|(_, n)| (vec![0.0; *n], vec![0.0; *n]))
            .collect();
        for (j, place) in self.t.place.iter().enumerate() {
            if let Some((k, aid)) = *place {
                let (coords, vels) = &mut states[k];
                if aid < coords.len() {
                    coords[aid] = q[j];
                    vels[aid] = qd[j];
                }
            }
        }
        for ((h, _), (coords, vels)) in self.t.roots.iter().zip(&states) {
            self.worlds[env].set_multibody_state(*h, coords, vels);
        }
    }

    fn place_object(&mut self, env: usize, k: usize, pose: Pose) {
        let h = self.t.built.objects[k];
        if let Some(b) = self.worlds[env].sets.bodies.get_mut(h) {
            b.set_position(pose, true);
            b.set_linvel(Vector::ZERO, true);
            b.set_angvel(Vector::ZERO, true);
        }
    }

    fn set_drive(&mut self, env: usize, j: usize, drive: Drive) {
        let Some(l) = self.link_mut(env, j) else {
            return;
        };
        let data = l
            .joint
            .data
            .set_motor_model(JointAxis::AngX, MotorModel::ForceBased);
        match drive {
            Drive::Position {
                target,
                kp,
                kv,
                max_force,
            } => data
                .set_motor_position(JointAxis::AngX, target, kp, kv)
                .set_motor_max_force(JointAxis::AngX, max_force),
            Drive::Velocity {
                speed,
                kv,
                max_force,
            } => data
                .set_motor_velocity(JointAxis::AngX, speed, kv)
                .set_motor_max_force(JointAxis::AngX, max_force),
        };
    }

    fn set_limits(&mut self, env: usize, j: usize, lo: f32, hi: f32) {
        if let Some(l) = self.link_mut(env, j) {
            l.joint.data.set_limits(JointAxis::AngX, [lo, hi]);
        }
    }

    fn clear_torques(&mut self, env: usize) {
        let bodies = &mut self.worlds[env].sets.bodies;
        for h in &self.t.built.body_handle {
            if let Some(b) = bodies.get_mut(*h) {
                b.reset_torques(false);
            }
        }
    }

    fn add_joint_torque(&mut self, env: usize, j: usize, tau: f32) {
        let joint = &self.t.joints[j];
        let bodies = &mut self.worlds[env].sets.bodies;
        let axis = bodies[joint.child].rotation() * joint.axis;
        let t = axis * tau;
        bodies[joint.child].add_torque(t, true);
        bodies[joint.parent].add_torque(-t, true);
    }

    fn substep(&mut self, first: usize, count: usize) {
        for w in &mut self.worlds[first..first + count] {
            w.step_with(&self.t.built.filter);
        }
    }

    fn draw(&self, env: usize, scene: &mut Scene) {
        crate::rapier::draw::colliders(scene, &self.worlds[env]);
    }

    fn draw_object(&self, k: usize, pose: &Pose, tint: Tint, scene: &mut Scene) -> bool {
        let Some(&h) = self.t.built.objects.get(k) else {
            return false;
        };
        let w = &self.worlds[0];
        let Some(c) = w.sets.bodies[h].colliders().first() else {
            return false;
        };
        scene.add_shape(w.sets.colliders[*c].shared_shape().as_ref(), pose, tint);
        true
    }
}
