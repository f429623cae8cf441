//! sdkre: reward design by SD-KRE with every reward run in a WebAssembly sandbox.
//!
//! # Embedding the sandboxed reward runtime
//!
//! A program of its own needs four things: a [`Sandbox`] (one engine per process), a
//! [`RewardPlugin`] loaded from component bytes (or a path) under [`SandboxLimits`] and checked
//! against the task's layout, one [`RewardInstance`] per thread, and a caller-owned
//! [`RewardOutput`] that each call fills with the totals and unit values. Failures are typed
//! [`RewardError`]s with a category; a trapped instance makes a fresh store for its next call.
//!
//! ```
//! use sdkre::compiler::{Compiler, Target};
//! use sdkre::reward::{RewardFn, RewardOutput};
//! use sdkre::sandbox::{Sandbox, SandboxLimits};
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let spec = sdkre_tasks::resolve("cart-pole")?.spec;
//! let source = sdkre::compiler::native::human::source("cart-pole").unwrap();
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
//!
//! # Parts
//!
//! | module | owns |
//! |---|---|
//! | [`reward`] | the contract every reward meets wherever it runs: [`RewardFn`], outputs, errors, unit names |
//! | [`sandbox`] | the only part that runs WebAssembly: engine, limits, linking, traps, reward and unit plugins |
//! | [`compiler`] | untrusted text → component: reply unwrapping, validation, the rustc jail, SDK, cache |
//! | [`trainer`] | PPO on a task with any [`RewardFn`], and its training log |
//! | [`core`] | SD-KRE's pure parts: decoupling, unit scoring, the knowledge base |
//! | [`proposers`] | where candidates come from: the offline proposer, the LLM client, prompts |
//! | [`evolve`] | the SD-KRE loop as named stages, its run directory and resume |
//! | [`share`] | rewards as they travel: opening any reward, unit plugins, compositions |
//! | [`report`] | run and comparison directories as an HTML page with plots |
//! | [`render`] | a trained policy's episode drawn from the task's shapes into an animated GIF |
//! | [`util`] | atomic file writes, hashing, a comment-aware source scanner, config files |

pub mod compiler;
pub mod core;
pub mod evolve;
pub mod proposers;
pub mod render;
pub mod report;
pub mod reward;
pub mod sandbox;
pub mod screen;
pub mod share;
pub mod trainer;
pub mod util;

#[cfg(test)]
mod proptests;

pub use reward::{RewardError, RewardFn, RewardOutput};
pub use sandbox::{RewardInstance, RewardPlugin, Sandbox, SandboxLimits};
