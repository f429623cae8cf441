//! End-to-end tests of sdkre: the library's sandbox and compiler on real components, and the
//! `sdkre` binary driven the way a user types it. One integration binary, a module per area.

mod util;

mod backends;
mod cli;
mod compare;
mod compiler;
mod embed;
mod evolve;
mod foreign;
mod gymnasium;
mod halving;
mod hands;
mod layout;
mod llm_loop;
mod llm_replies;
mod llm_server;
mod manipulation;
mod physics;
mod play;
mod registry;
mod report;
mod robots;
mod run_lock;
mod sandbox;
mod screen;
mod slurm;
mod streaming;
mod trainer_command;
mod units;
