//! The crate every sdkre reward is compiled against.
//!
//! A reward is plain Rust in one format (see the README): helper `fn`s and `const`s beside
//!
//! ```
//! # use sdkre_sdk::prelude::*;
//! # struct Obs { ball_pos: Vec3, ball_vel: Vec3 }
//! pub fn compute_reward(o: &Obs) -> (f32, RewDict) {
//!     let dist = o.ball_pos.norm();
//!     let distance_reward = 1.0 / (1.0 + dist);
//!     let velocity_penalty = -0.05 * o.ball_vel.norm_squared();
//!     let total = distance_reward + velocity_penalty;
//!     (total, rew_dict! { "distance_reward" => distance_reward, "velocity_penalty" => velocity_penalty })
//! }
//! # let o = Obs { ball_pos: Vec3::new(0.3, 0.4, 0.0), ball_vel: Vec3::ZERO };
//! # let (t, d) = compute_reward(&o);
//! # assert!((t - 1.0 / 1.5).abs() < 1e-6 && d.len() == 2);
//! ```
//!
//! What it provides:
//! - [`Vec3`] and [`Quat`], small `f32` math types (see [`math`] for why not nalgebra);
//! - [`RewDict`] and [`rew_dict!`], the unit dictionary;
//! - [`RewardObs`] and [`compute_batch`], the batch loop shared by the native and wasm builds;
//! - on `wasm32`, [`export_reward!`], which exports a reward as the `reward` world of
//!   `wit/reward.wit`;
//! - [`obs`], the typed observation views of the built-in tasks, for native builds.
//!
//! The same source builds natively (the reference the sandboxed component is checked against,
//! and the benchmark baseline) and for `wasm32-wasip2`.

extern crate self as sdkre_sdk;

mod batch;
mod contract;
mod dict;
pub mod math;
pub mod obs;

#[cfg(target_arch = "wasm32")]
mod export;

pub use batch::{RewardObs, compute_batch};
pub use contract::{ABI_VERSION, MAX_UNIT_NAME_LEN, is_valid_unit_name};
pub use dict::{MAX_UNITS, RewDict};
pub use math::{Quat, Vec3};

#[cfg(target_arch = "wasm32")]
pub use export::{
    RewardBatch, RewardGuest, RewardInfo, UnitGuest, UnitInfo, reward_bindings, unit_bindings,
};

/// Everything a reward source sees without a `use`.
pub mod prelude {
    pub use crate::rew_dict;
    pub use crate::{Quat, RewDict, Vec3};
    pub use core::f32::consts::{E, FRAC_PI_2, FRAC_PI_4, PI, TAU};
}
