//! MJCF robots on rapier: the model built into one template world ([`build`]), MuJoCo's rule
//! for which geoms touch ([`collide`]), and a batch of worlds made from it that implements the
//! robot's [`crate::robot::Physics`] ([`physics`]).

pub mod build;
pub mod collide;
pub mod physics;

pub use physics::{RapierRobot, Template};
