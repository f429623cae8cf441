//! `sdkre`: the command-line face of the library. Every failure prints one line
//! `error[CATEGORY]: message` first, then detail; exit status 1 for a failure of the work, 2 for
//! bad usage. One file per command; `common.rs` holds what they share.

mod bank;
mod build;
mod candidate;
mod common;
mod compare;
mod compose;
mod decouple;
mod eval;
mod evolve;
mod kb;
mod llm;
mod play;
mod report;
mod score;
mod share;
mod task;
mod train;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

use common::Outcome;

#[derive(Parser)]
#[command(
    name = "sdkre",
    version,
    about = "Reward design by SD-KRE, with every reward run in a WebAssembly sandbox"
)]
struct Cli {
    /// The physics engine of robot (MJCF) tasks: `articulated` (sdkre's own joint-space
    /// dynamics) or `rapier` (rapier3d's multibodies); overrides a task file's `physics`, and
    /// reaches every process the command starts (as `SDKRE_PHYSICS`).
    #[arg(long, global = true, value_parser = ["articulated", "rapier"])]
    physics: Option<String>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// List the tasks or show one: its observation view, layout and LLM context.
    #[command(subcommand)]
    Task(task::TaskCmd),
    /// Validate and compile a reward source into a `reward` component.
    Build(build::BuildArgs),
    /// Run a reward in the sandbox on rollouts with random actions and summarise its units.
    Eval(eval::EvalArgs),
    /// Extract a reward's structural units (the paper's three-stage decoupling).
    Decouple(decouple::DecoupleArgs),
    /// Score every unit of a training log on the four SD-KRE dimensions.
    Score(score::ScoreArgs),
    /// Inspect and maintain a knowledge base.
    #[command(subcommand)]
    Kb(kb::KbCmd),
    /// Make signing keys for shared units and manage the keys you trust.
    #[command(subcommand)]
    Key(share::KeyCmd),
    /// A task's trajectory bank: episodes recorded from the task with their TPS, and probes of
    /// known-bad behaviour, that rewards are screened on before any RL.
    #[command(subcommand)]
    Bank(bank::BankCmd),
    /// Screen a reward on a task's trajectory bank: its returns ranked against the episodes' TPS,
    /// and the probes it pays for, with the units that do it.
    Screen(bank::ScreenArgs),
    /// Train a PPO policy on a task with a sandboxed reward.
    Train(train::TrainArgs),
    /// Evaluate a trained policy.
    Play(play::PlayArgs),
    /// Run the SD-KRE loop: propose, decouple, compile, train, score, remember, repeat.
    Evolve(evolve::EvolveArgs),
    /// Compare methods and ablations on a task: every mode x seed an evolve run, each run's best
    /// reward retrained with fresh seeds, a table with Welch's t-tests against SD-KRE.
    Compare(compare::CompareArgs),
    /// Write a run's or comparison's report: an HTML page with plots (SVG and PNG), the unit
    /// table, stage times and, for comparisons, the table with t-tests.
    Report(report::ReportArgs),
    /// Compose a reward from unit plugins (`kb export-unit`), usable wherever a reward is.
    Compose(compose::ComposeArgs),
    /// Check the configured language-model endpoint.
    #[command(subcommand)]
    Llm(llm::LlmCmd),
    /// One candidate of a run from its files (what the Slurm executor's jobs run).
    #[command(hide = true)]
    Candidate(candidate::CandidateArgs),
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            if code == 2 {
                let text = e.to_string();
                let first = text
                    .lines()
                    .next()
                    .unwrap_or("")
                    .trim_start_matches("error: ")
                    .to_string();
                eprintln!("error[usage]: {first}");
                for line in text.lines().skip(1) {
                    eprintln!("{line}");
                }
            } else {
                let _ = e.print();
            }
            return ExitCode::from(code);
        }
    };
    if let Some(engine) = &cli.physics {
        // SAFETY: nothing else runs yet (no thread has been started), so no other code can be
        // reading the environment while it changes; children of the command inherit it.
        #[allow(unsafe_code)]
        unsafe {
            std::env::set_var("SDKRE_PHYSICS", engine);
        }
    }
    match run(cli.command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(f) => {
            eprintln!("error[{}]: {}", f.category, f.message);
            if !f.detail.trim().is_empty() {
                eprintln!("{}", f.detail.trim_end());
            }
            ExitCode::from(f.code)
        }
    }
}

fn run(command: Command) -> Outcome {
    match command {
        Command::Task(t) => task::run(t),
        Command::Build(a) => build::run(a),
        Command::Eval(a) => eval::run(a),
        Command::Decouple(a) => decouple::run(a),
        Command::Score(a) => score::run(a),
        Command::Kb(k) => kb::run(k),
        Command::Key(k) => share::key(k),
        Command::Bank(c) => bank::run(c),
        Command::Screen(a) => bank::screen(a),
        Command::Train(a) => train::run(a),
        Command::Play(a) => play::run(a),
        Command::Evolve(a) => evolve::run(a),
        Command::Compare(a) => compare::run(a),
        Command::Report(a) => report::run(a),
        Command::Compose(a) => compose::run(a),
        Command::Llm(c) => llm::run(c),
        Command::Candidate(a) => candidate::run(a),
    }
}
