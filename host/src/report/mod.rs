//! `sdkre report`: a run or comparison directory as a self-contained HTML page with plots (SVG
//! inline, PNG and SVG files beside it) drawn with plotters.
//!
//! - `collect.rs` reads a directory into a [`Report`]: sections of figures, tables and text.
//!   For an evolve run: TPS against env-steps of each iteration's best candidate (Fig. 4 of the
//!   paper for one run), best and mean TPS per loop iteration, knowledge-base growth, the final
//!   knowledge base's scored units (Fig. 2), and the time per stage with SD-KRE's overhead as a
//!   share of the run (Table 4). For a comparison: the Table 5 analogue, TPS against env-steps
//!   of every mode's retrainings as mean ± 95 % confidence bands (Fig. 4), each mode's best TPS
//!   per loop iteration, and each mode's correlation with the human reward (Fig. 5).
//! - `candidates.rs` lists a halving run's candidates: what each trained and the rung it
//!   stopped at.
//! - `plot.rs` draws a [`Figure`] as SVG and PNG.
//! - `html.rs` writes the page.

mod candidates;
mod collect;
mod html;
mod plot;

use std::path::{Path, PathBuf};

pub use collect::{of_compare, of_run};
pub use plot::{find_font, png, svg};

/// Why a report could not be made.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// The directory holds no run or comparison, or a file in it cannot be read.
    #[error("{0}")]
    Input(String),
    /// A plot could not be drawn (no font, a drawing error).
    #[error("{0}")]
    Plot(String),
    /// An output file could not be written.
    #[error("{0}")]
    Io(String),
}

impl ReportError {
    /// The `error[CATEGORY]` name.
    pub fn category(&self) -> &'static str {
        match self {
            ReportError::Input(_) => "input",
            ReportError::Plot(_) => "report",
            ReportError::Io(_) => "io",
        }
    }
}

/// A line of a figure.
#[derive(Clone, Debug, PartialEq)]
pub struct Series {
    /// Legend label.
    pub label: String,
    /// Points (x, y), in x order.
    pub points: Vec<(f64, f64)>,
    /// A band around it: (x, low, high).
    pub band: Vec<(f64, f64, f64)>,
}

/// A plot.
#[derive(Clone, Debug, PartialEq)]
pub struct Figure {
    /// File stem of its `.svg` and `.png`.
    pub name: String,
    /// Caption.
    pub title: String,
    /// X axis label.
    pub x_label: String,
    /// Y axis label.
    pub y_label: String,
    /// Its lines.
    pub series: Vec<Series>,
}

/// A part of a section.
#[derive(Clone, Debug, PartialEq)]
pub enum Block {
    /// A paragraph.
    Text(String),
    /// A plot.
    Figure(Figure),
    /// A table: header and rows of cells.
    Table(Vec<String>, Vec<Vec<String>>),
}

/// A section of the page.
#[derive(Clone, Debug, PartialEq)]
pub struct Section {
    /// Heading.
    pub heading: String,
    /// Contents, in order.
    pub blocks: Vec<Block>,
}

/// A whole report.
#[derive(Clone, Debug, PartialEq)]
pub struct Report {
    /// Page title.
    pub title: String,
    /// What it was made from.
    pub source: PathBuf,
    /// Sections.
    pub sections: Vec<Section>,
}

impl Report {
    /// Every figure of the report.
    pub fn figures(&self) -> impl Iterator<Item = &Figure> {
        self.sections.iter().flat_map(|s| {
            s.blocks.iter().filter_map(|b| match b {
                Block::Figure(f) => Some(f),
                _ => None,
            })
        })
    }
}

/// What [`write`] wrote.
#[derive(Clone, Debug, PartialEq)]
pub struct Written {
    /// The page.
    pub html: PathBuf,
    /// Every plot file, SVG and PNG.
    pub plots: Vec<PathBuf>,
}

/// The report of `dir`: a comparison when it holds `compare.json`, else an evolve run.
pub fn of_dir(dir: &Path) -> Result<Report, ReportError> {
    if dir.join("compare.json").is_file() {
        of_compare(dir)
    } else if dir.join("config.json").is_file() {
        of_run(dir)
    } else {
        Err(ReportError::Input(format!(
            "{} holds neither an evolve run (config.json) nor a comparison (compare.json)",
            dir.display()
        )))
    }
}

/// Writes the page and every plot as `.svg` and `.png`: into the directory `out` (the page as
/// `report.html`), or, when `out` names an `.html` file, the page there and the plots beside it.
pub fn write(report: &Report, out: &Path) -> Result<Written, ReportError> {
    let is_page = out
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("html") || e.eq_ignore_ascii_case("htm"));
    let (out, html) = if is_page {
        let dir = match out.parent() {
            Some(p) if !p.as_os_str().is_empty() => p,
            _ => Path::new("."),
        };
        (dir, out.to_path_buf())
    } else {
        (out, out.join("report.html"))
    };
    if html.is_dir() {
        return Err(ReportError::Input(format!(
            "{} is a directory: name a page (`.html`) that is not one, or a directory without              the extension",
            html.display()
        )));
    }
    std::fs::create_dir_all(out).map_err(|e| ReportError::Io(format!("{}: {e}", out.display())))?;
    plot::ensure_font()?;
    let mut plots = Vec::new();
    let mut inline = std::collections::BTreeMap::new();
    for f in report.figures() {
        let s = svg(f)?;
        let (sp, pp) = (
            out.join(format!("{}.svg", f.name)),
            out.join(format!("{}.png", f.name)),
        );
        crate::util::atomic::write(&sp, s.as_bytes())
            .map_err(|e| ReportError::Io(format!("{}: {e}", sp.display())))?;
        let png = png(f)?;
        crate::util::atomic::write(&pp, &png)
            .map_err(|e| ReportError::Io(format!("{}: {e}", pp.display())))?;
        inline.insert(f.name.clone(), s);
        plots.push(sp);
        plots.push(pp);
    }
    let page = html::page(report, &inline);
    crate::util::atomic::write(&html, page.as_bytes())
        .map_err(|e| ReportError::Io(format!("{}: {e}", html.display())))?;
    Ok(Written { html, plots })
}
