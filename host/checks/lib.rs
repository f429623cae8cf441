//! sdkre's PPO networks (`host/src/trainer/nn.rs`, included as they are) for the candle
//! cross-check in `tests/` and the benchmark in `benches/`.

#[path = "../src/trainer/nn.rs"]
pub mod nn;
