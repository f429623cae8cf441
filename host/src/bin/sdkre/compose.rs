//! `sdkre compose`: a reward made of unit plugins, written as a `.toml` composition.

use std::path::{Path, PathBuf};

use clap::Args;

use super::common::{Failure, Outcome, spec_of};
use sdkre::sandbox::{Sandbox, SandboxLimits};

/// Arguments of `sdkre compose`.
#[derive(Args)]
pub struct ComposeArgs {
    /// Task.
    #[arg(long)]
    task: String,
    /// A unit component, optionally with a weight: `u.wasm` or `u.wasm=0.5` (repeatable).
    #[arg(long = "unit", required = true)]
    units: Vec<String>,
    /// Where to write the composition (TOML); printed when left out.
    #[arg(short, long)]
    out: Option<PathBuf>,
}

/// Runs `sdkre compose`.
pub fn run(a: ComposeArgs) -> Outcome {
    compose(&a.task, &a.units, a.out.as_deref())
}

fn compose(task: &str, units: &[String], out: Option<&Path>) -> Outcome {
    spec_of(task)?;
    let mut parts = Vec::new();
    for u in units {
        let (path, weight) = match u.rsplit_once('=') {
            Some((p, w)) => (
                p,
                w.parse::<f32>().map_err(|_| {
                    Failure::usage(format!("--unit {u}: the weight after `=` must be a number"))
                })?,
            ),
            None => (u.as_str(), 1.0),
        };
        let path = std::fs::canonicalize(path)
            .map_err(|e| Failure::work("input", format!("cannot read {path}: {e}")))?;
        parts.push(sdkre::share::ComposedUnit { path, weight });
    }
    let c = sdkre::share::Composition {
        task: super::common::canonical_task(task),
        unit: parts,
    };
    let sandbox = Sandbox::new().map_err(|e| Failure::work(e.category(), e))?;
    let composed =
        sdkre::share::Composed::open(&c, Path::new("."), &sandbox, SandboxLimits::default())
            .map_err(|e| Failure::work(e.category(), e))?;
    let text = toml::to_string(&c).expect("composition serialises");
    match out {
        Some(p) => {
            sdkre::util::atomic::write(p, text.as_bytes())
                .map_err(|e| Failure::work("io", format!("cannot write {}: {e}", p.display())))?;
            use sdkre::reward::RewardFn;
            println!(
                "composed {} unit(s) for {task}: {}; use it as `--reward {}`",
                c.unit.len(),
                composed.units().join(", "),
                p.display()
            );
        }
        None => print!("{text}"),
    }
    Ok(())
}
