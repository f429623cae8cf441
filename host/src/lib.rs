//! sdkre: reward design by SD-KRE with every reward run in a WebAssembly sandbox.

pub mod atomic;
pub mod decouple;
pub mod hash;
pub mod reward;
pub mod sandbox;
pub mod scan;
pub mod score;
pub mod source;
pub mod validate;
