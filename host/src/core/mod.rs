//! SD-KRE's pure parts (paper §3.1–3.3): structural decoupling of a reward into units, the
//! four-dimension scoring of every unit from a training log, and the knowledge base that keeps
//! scored units across iterations, runs and tasks. Nothing here runs a reward.

pub mod decouple;
pub mod kb;
pub mod score;
pub mod snippet;
pub mod stats;
