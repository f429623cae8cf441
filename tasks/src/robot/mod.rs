//! Tasks defined as data: an MJCF model (`mjcf/`) and a TOML task file (`file.rs`) beside it
//! make a robot a task with the whole of sdkre behind it (the `Obs` view, the language-model
//! context, the layout hash, training and the SD-KRE loop).
//!
//! - `load/` reads the task file's robot part and checks every name against the model
//!   (`resolve.rs`: the root, the actions' drives, declared objects, the goal's points);
//! - `layout.rs` lays the model out as every physics engine sees it (carriers of welded bodies,
//!   start poses, hinges, sites, objects);
//! - `physics.rs` is the neutral state view and the commands the rules below use; the engines
//!   behind it live in their backends ([`crate::rapier::robot`]);
//! - `drive.rs` is how actions move joints (torques, position and velocity drives) and how fixed
//!   tendons couple them;
//! - `manip.rs` holds the objects, the goal and success;
//! - `observe.rs` reads the observation fields;
//! - `env.rs` is a batch of environments: reset, step, termination and the TPS.
//!
//! The built-in robots are such files (`tasks/models/`), compiled into the binary.

mod drive;
mod env;
pub mod file;
pub mod layout;
pub(crate) mod load;
mod manip;
pub mod mjcf;
mod observe;
mod physics;

use std::path::Path;
use std::sync::Arc;

use drive::{ActionDef, Coupling};
use file::{TaskFile, TpsKind};
use layout::Layout;
use manip::{GoalDef, ObjectDef, SuccessDef};
use observe::Reading;

pub use crate::file::TaskFileError;
pub use env::Robot;
pub use physics::{Drive, Physics};

use crate::frame::Frame;
use crate::rapier::robot::{RapierRobot, Template};
use crate::spec::TaskSpec;
use crate::tps::TpsAgg;
use crate::{Task, TaskError};

/// A loaded robot task: its file, its model, and everything resolved against the model.
pub struct RobotDef {
    /// The task file's shared header.
    pub header: crate::file::Header,
    /// The task file's robot part, as written.
    pub file: TaskFile,
    /// The model.
    pub model: mjcf::Model,
    /// The spec derived from them.
    pub spec: TaskSpec,
    /// The model laid out for the physics.
    pub layout: Layout,
    /// The actions, in order.
    actions: Vec<ActionDef>,
    /// The two-joint fixed tendons, grouped by follower.
    couplings: Vec<Coupling>,
    /// Every observation and reward-only field, in row order.
    fields: Vec<Reading>,
    /// The objects, in the task file's order.
    objects: Vec<ObjectDef>,
    /// The goal.
    goal: Option<GoalDef>,
    /// What reaching the goal is.
    success: Option<SuccessDef>,
    /// The point whose distance to the goal is tracked (the `distance` TPS).
    measured: Option<manip::Point>,
    /// The hinges in the order resets draw their angles (by name).
    reset_order: Vec<usize>,
    /// The rapier template every environment's world is made from.
    rapier: Arc<Template>,
    /// The model compiled for the articulated backend, or why it cannot be.
    articulated: Result<Arc<crate::articulated::Compiled>, TaskFileError>,
    /// The engine the task steps on.
    pub engine: file::Engine,
}

impl RobotDef {
    /// How the task's per-step performance makes an episode's TPS.
    pub fn tps_agg(&self) -> TpsAgg {
        TpsAgg::Sum
    }

    /// Whether the TPS counts successes (the log then carries IsaacGymEnvs' running average of
    /// consecutive successes).
    pub fn counts_successes(&self) -> bool {
        self.file.tps.kind == TpsKind::Successes
    }

    /// `n_envs` environments stepped on `threads` threads by the engine `make` builds for
    /// each shard (`make(count)`).
    fn frame_of<P: Physics>(
        self: &Arc<Self>,
        n_envs: usize,
        threads: usize,
        make: impl Fn(usize) -> P,
    ) -> Frame<Robot<P>> {
        let f = Frame::new(
            self.spec.clone(),
            self.tps_agg(),
            n_envs,
            threads,
            |_, _, count| Ok::<_, TaskError>(Robot::new(self, make(count))),
        )
        .expect("building a robot's engine cannot fail");
        if self.counts_successes() {
            f.with_running_average()
        } else {
            f
        }
    }

    /// `n_envs` environments stepped on `threads` threads, on rapier.
    pub fn frame(self: &Arc<Self>, n_envs: usize, threads: usize) -> Frame<Robot<RapierRobot>> {
        self.frame_of(n_envs, threads, |n| RapierRobot::new(&self.rapier, n))
    }

    /// `n_envs` environments on the articulated backend (when the model compiles for it).
    pub fn articulated_frame(
        self: &Arc<Self>,
        n_envs: usize,
        threads: usize,
    ) -> Result<Frame<Robot<crate::articulated::Articulated>>, TaskFileError> {
        let c = self.articulated.clone()?;
        let dt = self.file.control_dt / self.file.substeps as f32;
        Ok(self.frame_of(n_envs, threads, |n| {
            crate::articulated::Articulated::new(&c, n, dt)
        }))
    }

    /// The model compiled for the articulated backend, or why it cannot be.
    pub fn articulated(&self) -> Result<&Arc<crate::articulated::Compiled>, &TaskFileError> {
        self.articulated.as_ref()
    }

    /// `n_envs` environments as a task, on the task's engine.
    pub fn make(self: &Arc<Self>, n_envs: usize, threads: usize) -> Box<dyn Task> {
        match self.engine {
            file::Engine::Rapier => Box::new(self.frame(n_envs, threads)),
            file::Engine::Articulated => Box::new(
                self.articulated_frame(n_envs, threads)
                    .expect("the loader chose the articulated engine only for a model it compiles"),
            ),
        }
    }

    /// The rapier template (for tests and inspection).
    pub fn rapier(&self) -> &Template {
        &self.rapier
    }
}

/// Loads the task file at `path` and its model (its includes and meshes from the file system).
pub fn load(path: &Path) -> Result<RobotDef, TaskFileError> {
    let text = crate::file::read(path)?;
    load::parse_with(&text, path, &mjcf::disk)
}

#[cfg(test)]
mod tests;
#[cfg(test)]
mod tests_hands;
#[cfg(test)]
mod tests_manip;
#[cfg(test)]
mod tests_objects;
#[cfg(test)]
mod tests_one;
