//! One rapier3d world per environment, with a template it is restored from on reset.
//!
//! sdkre keeps one small world per environment rather than one shared world: each env steps
//! independently (so envs parallelise across threads with no synchronisation and the result does
//! not depend on the thread count), a reset restores only that env, and no collision filtering
//! between envs is needed. Restoring clones the template's sets and makes a fresh pipeline, so
//! every episode starts bit-identically from its seed.

use rapier3d::prelude::*;

/// The rapier structures of one environment.
#[derive(Clone)]
pub struct Sets {
    /// Rigid bodies.
    pub bodies: RigidBodySet,
    /// Colliders.
    pub colliders: ColliderSet,
    /// Impulse joints.
    pub impulse_joints: ImpulseJointSet,
    /// Multibody joints.
    pub multibody_joints: MultibodyJointSet,
    soft_bodies: SoftBodySet,
    islands: IslandManager,
    broad_phase: BroadPhaseBvh,
    /// Contacts found by the last step.
    pub narrow_phase: NarrowPhase,
}

impl Default for Sets {
    fn default() -> Sets {
        Sets {
            bodies: RigidBodySet::new(),
            colliders: ColliderSet::new(),
            impulse_joints: ImpulseJointSet::new(),
            multibody_joints: MultibodyJointSet::new(),
            soft_bodies: SoftBodySet::new(),
            islands: IslandManager::new(),
            broad_phase: BroadPhaseBvh::new(),
            narrow_phase: NarrowPhase::new(),
        }
    }
}

/// A world: its sets, the pipeline that steps them, and the template restored on reset.
pub struct World {
    /// The live state.
    pub sets: Sets,
    template: Sets,
    pipeline: PhysicsPipeline,
    ccd: CCDSolver,
    /// Integration parameters of one physics step.
    pub params: IntegrationParameters,
    /// Gravity, world frame (z up).
    pub gravity: Vector,
}

impl World {
    /// A world from built sets. Runs one zero-length step so multibody roots settle, then keeps
    /// the result as the template.
    pub fn new(sets: Sets, params: IntegrationParameters) -> World {
        let mut w = World {
            template: sets.clone(),
            sets,
            pipeline: PhysicsPipeline::new(),
            ccd: CCDSolver::new(),
            params,
            gravity: Vector::new(0.0, 0.0, -9.81),
        };
        let dt = w.params.dt;
        w.params.dt = 0.0;
        w.step();
        w.params.dt = dt;
        w.template = w.sets.clone();
        w.pipeline = PhysicsPipeline::new();
        w
    }

    /// Restores the template state.
    pub fn restore(&mut self) {
        self.sets.clone_from(&self.template);
        self.pipeline = PhysicsPipeline::new();
        self.ccd = CCDSolver::new();
    }

    /// Advances one physics step of `params.dt`.
    pub fn step(&mut self) {
        self.step_with(&());
    }

    /// Advances one physics step with contact-pair filtering by `hooks`.
    pub fn step_with(&mut self, hooks: &dyn PhysicsHooks) {
        let s = &mut self.sets;
        self.pipeline.step(
            self.gravity,
            &self.params,
            &mut s.islands,
            &mut s.broad_phase,
            &mut s.narrow_phase,
            &mut s.bodies,
            &mut s.colliders,
            &mut s.impulse_joints,
            &mut s.multibody_joints,
            &mut s.soft_bodies,
            &mut self.ccd,
            hooks,
            &(),
        );
    }

    /// Did the last step meet non-finite state (rapier quarantines such bodies)?
    pub fn quarantined(&self) -> bool {
        !self.pipeline.quarantine().is_empty()
    }

    /// Whether two colliders are touching after the last step.
    pub fn touching(&self, a: ColliderHandle, b: ColliderHandle) -> bool {
        self.sets
            .narrow_phase
            .contact_pair(a, b)
            .is_some_and(|p| p.has_any_active_contact())
    }

    /// Sets the generalized coordinates and velocities of the multibody containing `link`
    /// (indexed by assembly id, as after the template's settling step) and moves the link
    /// bodies to match. Entries beyond the multibody's DoFs are ignored.
    pub fn set_multibody_state(
        &mut self,
        link: MultibodyJointHandle,
        coords: &[f32],
        vels: &[f32],
    ) {
        let bodies = &mut self.sets.bodies;
        let Some((mb, _)) = self.sets.multibody_joints.get_mut(link) else {
            return;
        };
        let n = mb.ndofs();
        let mut disp = vec![0.0; n];
        // The root's pose comes from its rigid body (read by forward kinematics below).
        for l in mb.links().skip(1) {
            let aid = l.assembly_id();
            let free: Vec<usize> = free_axes(l.joint());
            let current = l.joint().coords();
            for (k, axis) in free.iter().enumerate() {
                if aid + k < n && aid + k < coords.len() {
                    disp[aid + k] = coords[aid + k] - current[*axis];
                }
            }
        }
        mb.apply_displacements(&disp);
        {
            let mut v = mb.generalized_velocity_mut();
            for i in 0..n {
                v[i] = vels.get(i).copied().unwrap_or(0.0);
            }
        }
        mb.forward_kinematics(bodies, true);
        let poses: Vec<(RigidBodyHandle, Pose)> = mb
            .links()
            .map(|l| (l.rigid_body_handle(), *l.local_to_world()))
            .collect();
        for (h, p) in poses {
            bodies[h].set_position(p, true);
        }
    }

    /// The generalized coordinates (per free DoF, assembly order) and velocities of the multibody
    /// containing `link`.
    pub fn multibody_state(
        &self,
        link: MultibodyJointHandle,
        coords: &mut [f32],
        vels: &mut [f32],
    ) {
        let Some((mb, _)) = self.sets.multibody_joints.get(link) else {
            return;
        };
        let v = mb.generalized_velocity();
        for l in mb.links() {
            let aid = l.assembly_id();
            let c = l.joint().coords();
            for (k, axis) in free_axes(l.joint()).iter().enumerate() {
                if let Some(slot) = coords.get_mut(aid + k) {
                    *slot = c[*axis];
                }
            }
        }
        for (i, slot) in vels.iter_mut().enumerate().take(v.len()) {
            *slot = v[i];
        }
    }
}

/// The free axes (0..3 linear, 3..6 angular) of a multibody joint, in coordinate order.
fn free_axes(j: &MultibodyJoint) -> Vec<usize> {
    let locked = j.data.locked_axes.bits();
    (0..6).filter(|i| locked & (1 << i) == 0).collect()
}
