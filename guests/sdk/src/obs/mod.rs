//! Typed observation views of the built-in tasks, for native builds of reward sources.
//!
//! Each file, and this list, is generated from the built-in tasks' specs by
//! `SDKRE_BLESS=1 cargo test -p sdkre-tasks`; a test of the tasks crate fails when a file
//! here no longer matches its task.

// Generated files: formatted by their generator, not by rustfmt.
#[rustfmt::skip]
pub mod allegro_hand;
#[rustfmt::skip]
pub mod ant;
#[rustfmt::skip]
pub mod ball_balance;
#[rustfmt::skip]
pub mod cart_pole;
#[rustfmt::skip]
pub mod humanoid;
#[rustfmt::skip]
pub mod quadcopter;
#[rustfmt::skip]
pub mod shadow_hand;
