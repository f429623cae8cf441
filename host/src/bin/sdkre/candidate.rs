//! `sdkre candidate DIR ITER CAND`: one candidate of a run from its files (what a Slurm job of
//! `--executor slurm` runs): decouple, compile, train and score it, and write its `result.json`.
//! A candidate that fails is a result too (exit 0); exit 1 only when nothing could be written.

use std::path::PathBuf;

use clap::Args;

use sdkre::compiler::Compiler;
use sdkre::evolve::Run;
use sdkre::sandbox::Sandbox;

use super::common::{Failure, Outcome};

/// Arguments of `sdkre candidate`.
#[derive(Args)]
pub struct CandidateArgs {
    /// The run directory.
    dir: PathBuf,
    /// Iteration (from 1).
    iteration: u32,
    /// Candidate (from 0).
    candidate: u32,
    /// Physics threads.
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// Train from the candidate's checkpoint to this many iterations only (a rung of
    /// successive halving), then checkpoint and write `rung.json`.
    #[arg(long)]
    until: Option<u64>,
}

/// Runs `sdkre candidate`.
pub fn run(a: CandidateArgs) -> Outcome {
    // scancel sends SIGTERM: the training stops, and no result is written.
    sdkre::util::stop::install().map_err(|e| Failure::work("setup", e))?;
    let fail = |e: sdkre::evolve::EvolveError| {
        let category = e.category().to_string();
        Failure::work(&category, e)
    };
    let run = Run::open_unlocked(&a.dir).map_err(fail)?;
    let sandbox = Sandbox::new().map_err(|e| Failure::work("setup", e))?;
    let compiler = Compiler::new().map_err(|e| Failure::work("setup", e))?;
    eprintln!(
        "sdkre candidate: {} iteration {} candidate {} ({} physics thread(s))",
        a.dir.display(),
        a.iteration,
        a.candidate,
        a.threads
    );
    let r = run
        .run_candidate(
            a.iteration,
            a.candidate,
            a.threads,
            a.until,
            sdkre::evolve::Tools {
                compiler: &compiler,
                sandbox: &sandbox,
                // The job's log (Slurm's output file) shows what the run would be told.
                events: &|e| {
                    if let sdkre::evolve::Event::Note(n) = e {
                        eprintln!("note: {n}");
                    }
                },
            },
        )
        .map_err(fail)?;
    let Some(r) = r else {
        println!(
            "candidate {}: trained to iteration {} (a rung)",
            a.candidate,
            a.until.unwrap_or_default()
        );
        return Ok(());
    };
    match (&r.fitness, &r.error) {
        (Some(f), _) => println!("candidate {}: TPS {f:.2}", r.index),
        (None, Some(e)) => println!(
            "candidate {}: failed at {} with error[{}]",
            r.index, e.stage, e.category
        ),
        _ => println!("candidate {}: no result", r.index),
    }
    Ok(())
}
