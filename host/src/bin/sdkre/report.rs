//! `sdkre report`: a run or comparison directory as `report.html` with its plots.

use std::path::PathBuf;

use clap::Args;

use super::common::{Failure, Outcome};

/// Arguments of `sdkre report`.
#[derive(Args)]
pub struct ReportArgs {
    /// An evolve run directory or a comparison directory.
    dir: PathBuf,
    /// Where to write: a directory (the page as `report.html`, the plots beside it; default
    /// DIR/report), or a page's path ending in `.html` (the plots beside it).
    #[arg(short, long)]
    out: Option<PathBuf>,
}

/// Runs `sdkre report`.
pub fn run(a: ReportArgs) -> Outcome {
    let fail = |e: sdkre::report::ReportError| Failure::work(e.category(), e);
    let report = sdkre::report::of_dir(&a.dir).map_err(fail)?;
    let out = a.out.unwrap_or_else(|| a.dir.join("report"));
    let w = sdkre::report::write(&report, &out).map_err(fail)?;
    println!(
        "report: {} ({} plot file(s) beside it)",
        w.html.display(),
        w.plots.len()
    );
    Ok(())
}
