//! What a robot's rules ask of a physics engine: the neutral state view they read (bodies'
//! poses and velocities, hinges' angles and speeds, contact wrenches, objects) and the commands
//! they give (joint torques, drive targets, joint limits, reset poses), for a batch of
//! environments of one model.
//!
//! Bodies are the model's, by index (`mjcf::Model::bodies`); a body welded to its parent is
//! carried by its parent's rigid body and reads as that body (its own frame within it is the
//! layout's [`super::layout::Layout::body_frame`]). Hinges are the layout's, by index; objects
//! are the task file's, in its order. Observation, drive, goal and success code read this view
//! and nothing of an engine; [`crate::rapier::robot`] implements it with rapier multibodies.

use crate::math::{Pose, Vector};
use crate::scene::{Scene, Tint};

/// A joint drive solved by the engine with its constraints (an implicit spring-damper).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Drive {
    /// Towards an angle: `kp·(target − q) − kv·q̇`, within ±`max_force`.
    Position {
        /// Target angle, rad.
        target: f32,
        /// Stiffness, N·m/rad.
        kp: f32,
        /// Damping, N·m·s/rad.
        kv: f32,
        /// Torque limit, N·m.
        max_force: f32,
    },
    /// Towards a speed: `kv·(speed − q̇)`, within ±`max_force`.
    Velocity {
        /// Target speed, rad/s.
        speed: f32,
        /// Gain, N·m·s/rad.
        kv: f32,
        /// Torque limit, N·m.
        max_force: f32,
    },
}

/// A physics engine stepping a batch of one robot model's environments.
pub trait Physics: Send {
    /// Environments in the batch.
    fn len(&self) -> usize;

    /// Whether the batch is empty.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// How many environments the engine steps together in [`Physics::substep`]: the rules
    /// prepare that many environments, step them, and go on to the next block (1: each
    /// environment's substeps run back to back while its state is in cache).
    fn block(&self) -> usize;

    /// Length of one physics step, s.
    fn substep_dt(&self) -> f32;

    /// The world pose of the rigid body carrying model body `body` (the ground for body 0).
    fn body_pose(&self, env: usize, body: usize) -> Pose;

    /// Its linear and angular velocity, world frame.
    fn body_velocity(&self, env: usize, body: usize) -> (Vector, Vector);

    /// Object `k`'s pose.
    fn object_pose(&self, env: usize, k: usize) -> Pose;

    /// Object `k`'s linear and angular velocity.
    fn object_velocity(&self, env: usize, k: usize) -> (Vector, Vector);

    /// Hinge `j`'s angle and angular velocity.
    fn joint(&self, env: usize, j: usize) -> (f32, f32);

    /// The contact force and torque (about the origin of the rigid body carrying `body`) on
    /// model body `body`'s own geoms during the last physics step, world frame.
    fn contact_wrench(&self, env: usize, body: usize) -> (Vector, Vector);

    /// Whether the engine met non-finite state in the last step.
    fn diverged(&self, env: usize) -> bool;

    /// Puts environment `env` back in the model's start state.
    fn restore(&mut self, env: usize);

    /// Sets every hinge's angle and velocity (`q[j]`, `qd[j]`); the floating base keeps its
    /// start pose, at rest.
    fn set_joints(&mut self, env: usize, q: &[f32], qd: &[f32]);

    /// Puts object `k` at `pose`, at rest.
    fn place_object(&mut self, env: usize, k: usize, pose: Pose);

    /// Sets hinge `j`'s drive.
    fn set_drive(&mut self, env: usize, j: usize, drive: Drive);

    /// Sets hinge `j`'s limits (a fixed tendon moves them).
    fn set_limits(&mut self, env: usize, j: usize, lo: f32, hi: f32);

    /// Removes every joint torque of environment `env`.
    fn clear_torques(&mut self, env: usize);

    /// Adds `tau` about hinge `j`'s axis (equal and opposite on its two sides).
    fn add_joint_torque(&mut self, env: usize, j: usize, tau: f32);

    /// Advances environments `first..first + count` one physics step.
    fn substep(&mut self, first: usize, count: usize);

    /// Adds environment `env`'s solids (the floor, the robot, the objects) to `scene`.
    fn draw(&self, env: usize, scene: &mut Scene);

    /// Adds object `k`'s shape at `pose` (the goal's ghost); false when it has none to draw.
    fn draw_object(&self, k: usize, pose: &Pose, tint: Tint, scene: &mut Scene) -> bool;
}
