//! The rapier backend: everything in sdkre that touches rapier3d.
//!
//! - [`world`]: one rapier world per environment, with the template it is restored from;
//! - [`scenes`]: the built-in scenes written in Rust ([`cart_pole`], [`ball_balance`],
//!   [`quadcopter`]) as a [`crate::backend::Backend`];
//! - [`robot`]: MJCF robots as rapier multibodies, behind [`crate::robot::Physics`];
//! - [`draw`]: a world's colliders as a [`crate::scene::Scene`].

pub mod ball_balance;
pub mod cart_pole;
pub mod draw;
pub mod quadcopter;
pub mod robot;
pub mod scenes;
pub mod world;
