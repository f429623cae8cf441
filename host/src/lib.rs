//! sdkre: reward design by SD-KRE with every reward run in a WebAssembly sandbox.
//!
//! # Embedding the sandboxed reward runtime
//!
//! A program of its own needs four things: a [`sandbox::Sandbox`] (one engine per process), a
//! [`sandbox::RewardPlugin`] loaded from component bytes (or a path) under
//! [`sandbox::SandboxLimits`] and checked against the task's layout, one
//! [`sandbox::RewardInstance`] per thread, and a caller-owned [`reward::RewardOutput`] that each
//! call fills with the totals and unit values. Failures are typed [`reward::RewardError`]s with a
//! category; a trapped instance makes a fresh store for its next call.
//!
//! ```
//! use sdkre::compile::{Compiler, Target};
//! use sdkre::reward::{RewardFn, RewardOutput};
//! use sdkre::sandbox::{Sandbox, SandboxLimits};
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let spec = (sdkre_tasks::entry("cart-pole")?.spec)();
//! let source = sdkre::native::human::source("cart-pole").unwrap();
//! let wasm = Compiler::new()?.compile(source, &Target::of(&spec))?.wasm; // or std::fs::read("r.wasm")
//!
//! let plugin = Sandbox::new()?.load(&wasm, SandboxLimits::default())?;
//! let layout = spec.layout();
//! plugin.check_layout(&layout.task, &layout.hash, layout.row_width)?;
//!
//! let mut instance = plugin.instance();
//! let obs = vec![0.0f32; 4 * layout.row_width]; // 4 envs, upright and centred
//! let mut out = RewardOutput::default();
//! instance.compute(&obs, 4, &mut out)?;
//! assert_eq!(out.total, vec![1.0; 4]);
//! let upright = plugin.info().units.iter().position(|u| u == "upright_reward").unwrap();
//! assert_eq!(out.unit(upright), &[1.0; 4]);
//!
//! // A batch of the wrong shape is refused before the guest runs.
//! let err = instance.compute(&obs[..7], 4, &mut out).unwrap_err();
//! assert_eq!(err.category(), "shape");
//! # Ok(()) }
//! ```
//!
//! `host/examples/embed.rs` is the same as a whole program, calling one plugin from two threads.

pub mod atomic;
pub mod compile;
pub mod decouple;
pub mod evolve;
mod fuzz;
mod hash;
mod jail;
pub mod kb;
pub mod llm;
pub mod native;
pub mod ppo;
pub mod prompt;
pub mod propose;
pub mod reward;
pub mod rewards;
pub mod sandbox;
mod scan;
pub mod score;
pub mod source;
pub mod toolchain;
pub mod units;
pub mod validate;
