//! `sdkre build`: validate and compile a reward source into a component.

use std::path::{Path, PathBuf};

use clap::Args;
use serde_json::json;

use super::common::{Failure, Outcome, compiler, print_json, read_text, spec_of};
use sdkre::compiler::Target;

/// Arguments of `sdkre build`.
#[derive(Args)]
pub struct BuildArgs {
    /// Reward source file (or an LLM reply holding a fenced block).
    source: PathBuf,
    /// Task the reward is for.
    #[arg(long)]
    task: String,
    /// Where to write the component.
    #[arg(short, long)]
    out: PathBuf,
    /// Print the result as JSON.
    #[arg(long)]
    json: bool,
}

/// Runs `sdkre build`.
pub fn run(a: BuildArgs) -> Outcome {
    build(&a.source, &a.task, &a.out, a.json)
}

fn build(source: &Path, task: &str, out: &Path, json: bool) -> Outcome {
    let spec = spec_of(task)?;
    let text = read_text(source)?;
    let c = compiler().map_err(|e| Failure::work(e.category(), e))?;
    // The path every candidate takes: a reply's code block, the rewrites with one clear meaning.
    let reply = sdkre::evolve::ReplyText {
        text,
        truncated: false,
    };
    let built = sdkre::evolve::build_reply(&reply, &[], &Target::of(&spec), &c)
        .map_err(|e| Failure::work(&e.category, e.message))?;
    let edits = built.edits;
    let compiled = built.result.map_err(|e| {
        let mut m = e.message;
        if !edits.is_empty() {
            m.push_str(&format!("\n(after these rewrites: {})", edits.join("; ")));
        }
        Failure::work(&e.category, m)
    })?;
    sdkre::util::atomic::write(out, &compiled.wasm)
        .map_err(|e| Failure::work("io", format!("cannot write {}: {e}", out.display())))?;
    if json {
        print_json(
            &json!({"out": out, "bytes": compiled.wasm.len(), "units": compiled.units, "cached": compiled.cached, "rustc_secs": compiled.rustc_time.as_secs_f64(), "key": compiled.key, "edits": edits}),
        );
    } else {
        let how = if compiled.cached {
            "from cache".to_string()
        } else {
            format!("rustc {:.2} s", compiled.rustc_time.as_secs_f64())
        };
        println!(
            "built {} ({} bytes, {how}) for {task}; units: {}",
            out.display(),
            compiled.wasm.len(),
            compiled.units.join(", ")
        );
        for e in &edits {
            println!("  rewrote: {e}");
        }
    }
    Ok(())
}
