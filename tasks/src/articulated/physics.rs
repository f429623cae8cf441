//! A batch of environments of one robot model on the articulated backend, behind the robot's
//! [`Physics`] view: bodies' poses and velocities from the joint-space state, hinges' angles and
//! speeds, contact wrenches from the last step's normal impulses, and the commands (torques,
//! drives, limits, reset poses) as the step of [`super::step`] takes them.

use std::sync::Arc;

use super::Compiled;
use super::m3::{Q, V3};
use super::step::Env;
use super::tree::Kind;
use crate::math::{Pose, Vector};
use crate::robot::{Drive, Physics};
use crate::scene::{Scene, Tint};

/// Solver sweeps per physics step.
pub const ITERATIONS: usize = 30;

/// Environments of one model.
pub struct Articulated {
    c: Arc<Compiled>,
    envs: Vec<Env>,
    dt: f64,
    iterations: usize,
}

impl Articulated {
    /// `n` environments of `c`, physics steps of `dt`.
    pub fn new(c: &Arc<Compiled>, n: usize, dt: f32) -> Articulated {
        Articulated {
            envs: (0..n).map(|_| Env::new(c)).collect(),
            c: c.clone(),
            dt: f64::from(dt),
            iterations: ITERATIONS,
        }
    }

    /// Environment `env` (for tests and inspection).
    pub fn env(&self, env: usize) -> &Env {
        &self.envs[env]
    }

    /// The compiled model.
    pub fn compiled(&self) -> &Compiled {
        &self.c
    }

    fn pose(&self, env: usize, b: usize) -> Pose {
        let d = &self.envs[env].d;
        Pose::from_parts(d.xpos[b].f32(), d.xquat[b].f32())
    }

    fn velocity(&self, env: usize, b: usize) -> (Vector, Vector) {
        let d = &self.envs[env].d;
        let (v, w) = d.point_velocity(b, d.xpos[b]);
        (v.f32(), w.f32())
    }
}

impl Physics for Articulated {
    fn len(&self) -> usize {
        self.envs.len()
    }

    fn block(&self) -> usize {
        1
    }

    fn substep_dt(&self) -> f32 {
        self.dt as f32
    }

    fn body_pose(&self, env: usize, body: usize) -> Pose {
        self.pose(env, self.c.tree.carrier[body])
    }

    fn body_velocity(&self, env: usize, body: usize) -> (Vector, Vector) {
        self.velocity(env, self.c.tree.carrier[body])
    }

    fn object_pose(&self, env: usize, k: usize) -> Pose {
        self.pose(env, self.c.tree.object_body[k])
    }

    fn object_velocity(&self, env: usize, k: usize) -> (Vector, Vector) {
        self.velocity(env, self.c.tree.object_body[k])
    }

    fn joint(&self, env: usize, j: usize) -> (f32, f32) {
        let t = &self.c.tree;
        let joint = &t.joints[t.hinge_joint[j]];
        let d = &self.envs[env].d;
        (d.qpos[joint.qadr] as f32, d.qvel[joint.dadr] as f32)
    }

    fn contact_wrench(&self, env: usize, body: usize) -> (Vector, Vector) {
        let t = &self.c.tree;
        let e = &self.envs[env];
        let origin = e.d.xpos[t.carrier[body]];
        let own = &t.body_geoms[body];
        let (mut force, mut torque) = (V3::ZERO, V3::ZERO);
        for (c, impulse) in e.contacts.iter().zip(&e.normal_impulse) {
            // The contact pushes the first geom against the normal, the second along it.
            let sign = if own.contains(&c.g1) {
                -1.0
            } else if c.g2 != usize::MAX && own.contains(&c.g2) {
                1.0
            } else {
                continue;
            };
            let f = c.normal * (sign * impulse / self.dt);
            force += f;
            torque += (c.point - origin).cross(f);
        }
        (force.f32(), torque.f32())
    }

    fn diverged(&self, env: usize) -> bool {
        self.envs[env].diverged
    }

    fn restore(&mut self, env: usize) {
        self.envs[env].restore(&self.c);
    }

    fn set_joints(&mut self, env: usize, q: &[f32], qd: &[f32]) {
        let t = &self.c.tree;
        let e = &mut self.envs[env];
        for j in &t.joints {
            if j.kind == Kind::Free {
                e.d.qvel[j.dadr..j.dadr + 6].fill(0.0);
            }
        }
        for (h, &ji) in t.hinge_joint.iter().enumerate() {
            let j = &t.joints[ji];
            e.d.qpos[j.qadr] = f64::from(q[h]);
            e.d.qvel[j.dadr] = f64::from(qd[h]);
        }
        e.refresh(t);
    }

    fn place_object(&mut self, env: usize, k: usize, pose: Pose) {
        let t = &self.c.tree;
        let b = t.object_body[k];
        let j = &t.joints[t.bodies[b].joints.start];
        let e = &mut self.envs[env];
        let p = V3::of(pose.translation);
        let q = Q::of(pose.rotation).normalize();
        e.d.qpos[j.qadr..j.qadr + 3].copy_from_slice(&p.0);
        e.d.qpos[j.qadr + 3..j.qadr + 7].copy_from_slice(&q.0);
        e.d.qvel[j.dadr..j.dadr + 6].fill(0.0);
        e.refresh(t);
    }

    fn set_drive(&mut self, env: usize, j: usize, drive: Drive) {
        self.envs[env].drives[j] = Some(drive);
    }

    fn set_limits(&mut self, env: usize, j: usize, lo: f32, hi: f32) {
        self.envs[env].limits[j] = Some([f64::from(lo), f64::from(hi)]);
    }

    fn clear_torques(&mut self, env: usize) {
        self.envs[env].tau.fill(0.0);
    }

    fn add_joint_torque(&mut self, env: usize, j: usize, tau: f32) {
        let k = self.c.tree.hinge_dof[j];
        self.envs[env].tau[k] += f64::from(tau);
    }

    fn substep(&mut self, first: usize, count: usize) {
        for e in &mut self.envs[first..first + count] {
            e.step(&self.c, self.dt, self.iterations);
        }
    }

    fn draw(&self, env: usize, scene: &mut Scene) {
        let t = &self.c.tree;
        let e = &self.envs[env];
        scene.floor = Some(0.0);
        // Moving bodies are tinted in turn, in body order.
        let mut moving = Vec::new();
        for (g, geom) in t.geoms.iter().enumerate() {
            let b = geom.body;
            let tint = if t.body_dof[b].is_some() {
                let k = moving.iter().position(|x| *x == b).unwrap_or_else(|| {
                    moving.push(b);
                    moving.len() - 1
                });
                Tint::Body((k % 256) as u8)
            } else {
                Tint::Fixed
            };
            let (p, q) = super::contact::geom_pose(t, &e.d, g);
            scene.add_shape(
                geom.shape.as_ref(),
                &Pose::from_parts(p.f32(), q.f32()),
                tint,
            );
        }
    }

    fn draw_object(&self, k: usize, pose: &Pose, tint: Tint, scene: &mut Scene) -> bool {
        let t = &self.c.tree;
        let Some(&g) = t.body_geoms[t.object_body[k]].first() else {
            return false;
        };
        let geom = &t.geoms[g];
        let local = Pose::from_parts(geom.pos.f32(), geom.quat.f32());
        scene.add_shape(geom.shape.as_ref(), &(*pose * local), tint);
        true
    }
}
