//! sdkre: reward design by SD-KRE with every reward run in a WebAssembly sandbox.

pub mod atomic;
pub mod compile;
pub mod decouple;
pub mod evolve;
mod fuzz;
pub mod hash;
pub mod jail;
pub mod kb;
pub mod llm;
pub mod native;
pub mod ppo;
pub mod prompt;
pub mod propose;
pub mod reward;
pub mod rewards;
pub mod sandbox;
pub mod scan;
pub mod score;
pub mod source;
pub mod toolchain;
pub mod validate;
