//! One environment of a robot task on rapier, driven step by step as the tests do.

use std::sync::Arc;

use rapier3d::prelude::*;

use super::{Robot, RobotDef};
use crate::backend::{Backend, EnvRng};
use crate::math::{Rotation, Vector};
use crate::rapier::robot::RapierRobot;
use crate::rapier::world::World;

/// A batch of one environment.
pub struct One {
    pub robot: Robot<RapierRobot>,
}

impl RobotDef {
    /// One environment of this task (reset it before use).
    pub fn env(self: &Arc<Self>) -> One {
        One {
            robot: Robot::new(self, RapierRobot::new(&self.rapier, 1)),
        }
    }
}

impl One {
    pub fn reset(&mut self, rng: &mut EnvRng) {
        self.robot
            .reset(&[0], std::slice::from_mut(rng))
            .expect("a robot resets");
    }

    /// One control step with actions in [-1, 1].
    pub fn step(&mut self, action: &[f32]) {
        self.robot.step(action).expect("a robot steps");
    }

    pub fn observe(&self, out: &mut [f32]) {
        Backend::observe(&self.robot, 0, out);
    }

    pub fn terminated(&self) -> bool {
        self.robot.terminated(0)
    }

    pub fn perf(&self) -> f64 {
        self.robot.perf(0)
    }

    pub fn healthy(&self) -> bool {
        self.robot.healthy(0)
    }

    pub fn episode_score(&self) -> Option<f64> {
        self.robot.episode_score(0)
    }

    pub fn world(&self) -> &World {
        self.robot.physics().world(0)
    }

    pub fn world_mut(&mut self) -> &mut World {
        self.robot.physics_mut().world_mut(0)
    }

    pub fn body_handle(&self, name: &str) -> Option<RigidBodyHandle> {
        let i = self.robot.def.model.body(name)?;
        Some(self.robot.physics().body_handles()[i])
    }

    pub fn object_handle(&self, k: usize) -> Option<RigidBodyHandle> {
        self.robot.physics().object_handle(k)
    }

    pub fn joint_state(&self, name: &str) -> Option<(f32, f32)> {
        self.robot.joint_state(0, name)
    }

    pub fn goal(&self) -> (Vector, Rotation) {
        self.robot.goal(0)
    }

    pub fn successes(&self) -> u32 {
        self.robot.envs[0].successes
    }

    pub fn goal_distance(&self) -> f32 {
        self.robot.envs[0].goal_distance
    }

    pub fn targets(&self) -> &[f32] {
        &self.robot.envs[0].targets
    }
}

/// Parses a task file whose model, whatever the file names it, is `xml`; every other file comes
/// through `files`.
pub fn parse_with_model(
    text: &str,
    path: &std::path::Path,
    xml: &str,
    files: super::mjcf::Files<'_>,
) -> Result<RobotDef, crate::TaskFileError> {
    let split = crate::file::split(text, path)?;
    let file: super::file::TaskFile = split.part()?;
    let model = path
        .parent()
        .unwrap_or(std::path::Path::new(""))
        .join(&file.model);
    let read = |p: &std::path::Path| {
        if p == model {
            Ok(xml.as_bytes().to_vec())
        } else {
            files(p)
        }
    };
    super::load::parse_split(&split, path, &read)
}
