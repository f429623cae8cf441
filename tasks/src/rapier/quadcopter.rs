//! Quadcopter: fly to a fixed target 1 m above the origin and hover there.
//!
//! Physics (after Isaac Gym's Quadcopter, 12 actions): a 0.5 kg chassis with four arms in an X
//! layout, each arm 0.15 m long with two actuated revolute joints (arm pitch at the chassis, about
//! the horizontal axis across the arm; rotor roll at the tip, about the arm), and a rotor at the
//! tip. Arm links weigh 0.02 kg, rotors 0.03 kg (0.7 kg in all, 6.9 N weight). The whole craft
//! is one rapier multibody with a free root (6 + 8 DoF); joints are position servos (limits
//! ±30°, acceleration-based gains 20000 s⁻² and 300 s⁻¹, so thrust bends a joint by under 0.02 rad). Each rotor pushes along its own up axis
//! with a thrust of 0..4 N (hover is about 1.7 N per rotor). No rotor drag torque is modelled, so
//! yaw comes from tilting the rotors. Gravity 9.81 m/s² along −z; no ground contact (episodes end
//! below 0.3 m). Control at 50 Hz (dt 0.02 s) with 4 solver substeps.
//!
//! Episodes start at rest, level, at a random point with x, y in [−1, 1] m and z in [0.5, 1.5] m.
//! They fail when the craft is more than 3 m from the target or below 0.3 m, and are truncated
//! after 500 steps. TPS = −(mean distance to the target over the episode), in metres.

use rand::Rng;
use rapier3d::prelude::*;

use super::scenes::{BuiltIn, SceneEnv};
use super::world::{Sets, World};
use crate::backend::EnvRng;
use crate::scene::{Scene, Solid, Tint};
use crate::spec::{Field, TaskSpec};
use crate::tps::TpsAgg;

/// The target position, m.
pub const TARGET: [f32; 3] = [0.0, 0.0, 1.0];
/// Largest thrust of one rotor, N.
pub const MAX_THRUST: f32 = 4.0;
/// Joint limit of the arm servos, rad (30°).
pub const JOINT_LIMIT: f32 = std::f32::consts::PI / 6.0;
const ARM_LENGTH: f32 = 0.15;
const ARM_ROOT: f32 = 0.05;
const SERVO_STIFFNESS: f32 = 20000.0;
const SERVO_DAMPING: f32 = 300.0;
const DT: f32 = 0.02;

/// The horizontal direction of arm `i` (an X layout).
fn arm_dir(i: usize) -> Vector {
    let a = std::f32::consts::FRAC_PI_4 + i as f32 * std::f32::consts::FRAC_PI_2;
    Vector::new(a.cos(), a.sin(), 0.0)
}

/// One quadcopter environment.
pub struct Quadcopter {
    world: World,
    chassis: RigidBodyHandle,
    arms: [RigidBodyHandle; 4],
    rotors: [RigidBodyHandle; 4],
    /// Joint handles: 4 arm-pitch joints then 4 rotor-roll joints.
    joints: [MultibodyJointHandle; 8],
    coords: [f32; 14],
    vels: [f32; 14],
    distance: f32,
}

impl Quadcopter {
    fn read_state(&mut self) {
        self.world
            .multibody_state(self.joints[0], &mut self.coords, &mut self.vels);
        let p = self.world.sets.bodies[self.chassis].translation();
        self.distance = (Vector::from(TARGET) - p).length();
    }

    fn set_targets(&mut self, targets: &[f32]) {
        for (k, h) in self.joints.iter().enumerate() {
            if let Some((mb, link)) = self.world.sets.multibody_joints.get_mut(*h)
                && let Some(l) = mb.link_mut(link)
            {
                l.joint.data.set_motor_position(
                    JointAxis::AngX,
                    targets[k],
                    SERVO_STIFFNESS,
                    SERVO_DAMPING,
                );
            }
        }
    }
}

impl BuiltIn for Quadcopter {
    fn spec() -> TaskSpec {
        TaskSpec {
            name: "quadcopter".into(),
            description: "Fly a quadcopter from its start point to the target 1 m above the origin and hover there, \
                          using four rotor thrusts and two servo joints on each of its four arms.".into(),
            obs: vec![
                Field::vec3(
                    "target_offset",
                    "m",
                    "target position minus chassis position, world frame; the target is (0, 0, 1)",
                ),
                Field::quat(
                    "rot",
                    "chassis orientation; rot.up() is the chassis up axis in the world",
                ),
                Field::vec3("lin_vel", "m/s", "chassis linear velocity, world frame"),
                Field::vec3(
                    "ang_vel",
                    "rad/s",
                    "chassis angular velocity, world frame (ang_vel.z is spin about the vertical)",
                ),
                Field::array(
                    "joint_pos",
                    8,
                    "rad",
                    "arm joint angles: 4 arm pitches then 4 rotor rolls, each within +-0.52",
                ),
            ],
            extra: Vec::new(),
            act_dim: 12,
            act_doc: "actions[0..8]: joint angle targets (4 arm pitches, 4 rotor rolls), -1..1 maps to -30..30 degrees\n\
                      actions[8..12]: rotor thrusts, -1..1 maps to 0..4 N each (about -0.14 each hovers)".into(),
            max_episode_steps: 500,
            control_dt: DT,
            tps_doc: "minus the mean distance to the target over an episode, m (0 is best)".into(),
        }
    }

    fn tps_agg() -> TpsAgg {
        TpsAgg::Mean
    }

    fn new() -> Quadcopter {
        let mut sets = Sets::default();
        let chassis = sets.bodies.insert(
            RigidBodyBuilder::dynamic()
                .translation(Vector::from(TARGET))
                .additional_mass_properties(MassProperties::new(
                    Vector::ZERO,
                    0.5,
                    Vector::new(4.8e-4, 4.8e-4, 8.3e-4),
                ))
                .can_sleep(false),
        );
        // Arms first, then rotors, so the multibody's coordinates run: 4 arm pitches, 4 rotor rolls.
        let servo = |axis: Vector, anchor: Vector| {
            RevoluteJointBuilder::new(axis)
                .local_anchor1(anchor)
                .local_anchor2(Vector::ZERO)
                .limits([-JOINT_LIMIT, JOINT_LIMIT])
                .motor_position(0.0, SERVO_STIFFNESS, SERVO_DAMPING)
                .contacts_enabled(false)
        };
        let dirs: [Vector; 4] = std::array::from_fn(arm_dir);
        let mut arms = Vec::new();
        let mut pitch = Vec::new();
        for dir in dirs {
            let base = Vector::from(TARGET) + dir * ARM_ROOT;
            let arm = sets.bodies.insert(
                RigidBodyBuilder::dynamic()
                    .translation(base)
                    .additional_mass_properties(MassProperties::new(
                        dir * (ARM_LENGTH / 2.0),
                        0.02,
                        Vector::splat(4e-5),
                    ))
                    .can_sleep(false),
            );
            let across = Vector::Z.cross(dir);
            pitch.push(
                sets.multibody_joints
                    .insert(chassis, arm, servo(across, dir * ARM_ROOT), true)
                    .expect("arm joint"),
            );
            arms.push(arm);
        }
        let mut rotors = [chassis; 4];
        let mut roll = Vec::new();
        for (i, dir) in dirs.into_iter().enumerate() {
            let tip = Vector::from(TARGET) + dir * (ARM_ROOT + ARM_LENGTH);
            rotors[i] = sets.bodies.insert(
                RigidBodyBuilder::dynamic()
                    .translation(tip)
                    .additional_mass_properties(MassProperties::new(
                        Vector::ZERO,
                        0.03,
                        Vector::splat(3e-5),
                    ))
                    .can_sleep(false),
            );
            roll.push(
                sets.multibody_joints
                    .insert(arms[i], rotors[i], servo(dir, dir * ARM_LENGTH), true)
                    .expect("rotor joint"),
            );
        }
        let joints = [
            pitch[0], pitch[1], pitch[2], pitch[3], roll[0], roll[1], roll[2], roll[3],
        ];
        if let Some((mb, _)) = sets.multibody_joints.get_mut(joints[0]) {
            mb.set_self_contacts_enabled(false);
        }
        let params = IntegrationParameters {
            dt: DT,
            num_solver_iterations: 4,
            max_ccd_substeps: 0,
            ..IntegrationParameters::default()
        };
        let mut q = Quadcopter {
            world: World::new(sets, params),
            chassis,
            arms: [arms[0], arms[1], arms[2], arms[3]],
            rotors,
            joints,
            coords: [0.0; 14],
            vels: [0.0; 14],
            distance: 0.0,
        };
        if let Some((mb, _)) = q.world.sets.multibody_joints.get_mut(joints[0]) {
            mb.damping_mut().fill(0.0);
        }
        q.read_state();
        q
    }
}

impl SceneEnv for Quadcopter {
    fn reset(&mut self, rng: &mut EnvRng) {
        self.world.restore();
        if let Some((mb, _)) = self.world.sets.multibody_joints.get_mut(self.joints[0]) {
            mb.damping_mut().fill(0.0);
        }
        let start = Vector::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(0.5..1.5),
        );
        self.world.sets.bodies[self.chassis].set_position(Pose::from_translation(start), true);
        self.world
            .set_multibody_state(self.joints[0], &[0.0; 14], &[0.0; 14]);
        self.read_state();
    }

    fn step(&mut self, action: &[f32]) {
        let targets: [f32; 8] = std::array::from_fn(|k| action[k] * JOINT_LIMIT);
        self.set_targets(&targets);
        for (k, h) in self.rotors.iter().enumerate() {
            let rotor = &mut self.world.sets.bodies[*h];
            let thrust = 0.5 * (action[8 + k] + 1.0) * MAX_THRUST;
            let up = *rotor.rotation() * Vector::Z;
            let at = rotor.translation();
            rotor.reset_forces(false);
            rotor.add_force_at_point(up * thrust, at, true);
        }
        self.world.step();
        self.read_state();
    }

    fn observe(&self, obs: &mut [f32]) {
        let b = &self.world.sets.bodies[self.chassis];
        let p = b.translation();
        let q = *b.rotation();
        let (v, w) = (b.linvel(), b.angvel());
        let off = Vector::from(TARGET) - p;
        obs[..13].copy_from_slice(&[
            off.x, off.y, off.z, q.x, q.y, q.z, q.w, v.x, v.y, v.z, w.x, w.y, w.z,
        ]);
        obs[13..21].copy_from_slice(&self.coords[6..14]);
    }

    fn terminated(&self) -> bool {
        self.distance > 3.0 || self.world.sets.bodies[self.chassis].translation().z < 0.3
    }

    fn perf(&self) -> f64 {
        -f64::from(self.distance)
    }

    fn healthy(&self) -> bool {
        let b = &self.world.sets.bodies[self.chassis];
        self.coords.iter().chain(&self.vels).all(|v| v.is_finite())
            && b.translation().is_finite()
            && b.linvel().is_finite()
            && !self.world.quarantined()
    }

    fn scene(&self) -> Scene {
        // No ground collider, but episodes end near the ground: draw it as a reference.
        let mut s = Scene {
            focus: TARGET,
            floor: Some(0.0),
            ..Scene::default()
        };
        s.add(
            Solid::Ball(0.03),
            &Pose::from_translation(Vector::from(TARGET)),
            Tint::Marker,
        );
        let bodies = &self.world.sets.bodies;
        s.add(
            Solid::Box(Vector::new(ARM_ROOT, ARM_ROOT, 0.015)),
            bodies[self.chassis].position(),
            Tint::Body(0),
        );
        // Arm and rotor frames start aligned with the world, at the arm's root and tip.
        for i in 0..4 {
            let dir = arm_dir(i);
            s.add(
                Solid::Rod(Vector::ZERO, dir * ARM_LENGTH, 0.008),
                bodies[self.arms[i]].position(),
                Tint::Body(1),
            );
            s.add(
                Solid::Cylinder(0.004, 0.045),
                bodies[self.rotors[i]].position(),
                Tint::Body(2),
            );
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hover_thrust_action() -> f32 {
        // Total weight over four rotors, mapped into [-1, 1].
        let per_rotor = 0.7 * 9.81 / 4.0;
        2.0 * per_rotor / MAX_THRUST - 1.0
    }

    fn at_target() -> Quadcopter {
        let mut q = Quadcopter::new();
        q.world.restore();
        q.world.sets.bodies[q.chassis]
            .set_position(Pose::from_translation(Vector::from(TARGET)), true);
        q.world
            .set_multibody_state(q.joints[0], &[0.0; 14], &[0.0; 14]);
        q.read_state();
        q
    }

    #[test]
    fn hover_thrust_holds_altitude() {
        // Open loop a quadcopter is unstable in attitude, so only altitude is checked, over 1 s.
        let mut q = at_target();
        let mut a = [0.0f32; 12];
        a[8..].fill(hover_thrust_action());
        for _ in 0..50 {
            q.step(&a);
        }
        let p = q.world.sets.bodies[q.chassis].translation();
        assert!((p.z - 1.0).abs() < 0.02, "altitude drifted to {p:?}");
        assert!(q.distance < 0.1, "{p:?}");
        assert!(q.healthy());
    }

    #[test]
    fn no_thrust_falls_and_full_thrust_climbs() {
        let mut q = at_target();
        for _ in 0..25 {
            q.step(&[
                0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0, -1.0, -1.0, -1.0,
            ]);
        }
        let z = q.world.sets.bodies[q.chassis].translation().z;
        // Free fall for 0.5 s: 1.2 m down, minus what the substeps lose.
        assert!((1.0 - z - 0.5 * 9.81 * 0.25).abs() < 0.1, "z = {z}");
        let mut q = at_target();
        for _ in 0..25 {
            q.step(&[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0]);
        }
        assert!(q.world.sets.bodies[q.chassis].translation().z > 1.5);
    }

    #[test]
    fn servos_reach_their_targets() {
        let mut q = at_target();
        let mut a = [0.5f32; 12];
        a[8..].fill(hover_thrust_action());
        for _ in 0..50 {
            q.step(&a);
        }
        let mut o = [0.0; 21];
        q.observe(&mut o);
        for j in &o[13..21] {
            assert!(
                (j - 0.5 * JOINT_LIMIT).abs() < 0.05,
                "joint {j} vs target {}",
                0.5 * JOINT_LIMIT
            );
        }
    }

    #[test]
    fn tilting_rotors_moves_sideways() {
        let mut q = at_target();
        // Roll every rotor the same way about its arm; the horizontal thrust components add up
        // to a yaw torque, so the chassis spins.
        let mut a = [0.0f32; 12];
        a[4..8].fill(0.5);
        a[8..].fill(hover_thrust_action() + 0.05);
        for _ in 0..30 {
            q.step(&a);
        }
        let w = q.world.sets.bodies[q.chassis].angvel();
        assert!(w.z.abs() > 0.5, "spin {w:?}");
    }
}
