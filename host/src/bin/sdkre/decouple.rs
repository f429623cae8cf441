//! `sdkre decouple`: the three-stage unit extraction of a reward.

use std::path::{Path, PathBuf};

use clap::Args;

use super::common::{Failure, Outcome, print_json, read_text};

/// Arguments of `sdkre decouple`.
#[derive(Args)]
pub struct DecoupleArgs {
    /// Reward source file or LLM reply.
    file: PathBuf,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

/// Runs `sdkre decouple`.
pub fn run(a: DecoupleArgs) -> Outcome {
    decouple(&a.file, a.json)
}

fn decouple(file: &Path, json: bool) -> Outcome {
    let text = read_text(file)?;
    let code = sdkre::compiler::unwrap::extract_code(&text)
        .map_err(|e| Failure::work("extract", format!("{}: {e}", file.display())))?;
    let d = sdkre::core::decouple::decouple(&code).map_err(|e| Failure::work("decouple", e))?;
    if json {
        print_json(&serde_json::to_value(&d).expect("json"));
    } else {
        println!("stage {}: {} unit(s)", d.stage, d.units.len());
        for u in &d.units {
            println!("\n== {} = {}\n{}", u.name, u.expr, u.snippet.trim_end());
        }
    }
    Ok(())
}
