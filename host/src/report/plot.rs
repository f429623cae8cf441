//! Drawing a [`Figure`] with plotters: the same chart as an SVG document and as a PNG image.
//! Text needs a TrueType font, read once from `SDKRE_FONT` or the usual system places (Debian's
//! `fonts-dejavu-core`).

use std::path::PathBuf;
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{Figure, ReportError};

/// Size of every plot, in pixels.
pub const SIZE: (u32, u32) = (900, 480);

/// Line colours, in series order (distinct for colour-blind readers as far as 8 go).
const COLOURS: [RGBColor; 8] = [
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(230, 159, 0),
    RGBColor(86, 180, 233),
    RGBColor(120, 120, 120),
    RGBColor(0, 0, 0),
];

const FONT_PLACES: [&str; 4] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
];

/// The font file plots are drawn with: `$SDKRE_FONT`, else the first of the usual places.
pub fn find_font() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("SDKRE_FONT") {
        return Some(PathBuf::from(p));
    }
    FONT_PLACES.iter().map(PathBuf::from).find(|p| p.is_file())
}

/// Registers the font as plotters' `sans-serif` (once per process).
pub(super) fn ensure_font() -> Result<(), ReportError> {
    static DONE: OnceLock<Result<(), String>> = OnceLock::new();
    DONE.get_or_init(|| {
        let path = find_font().ok_or_else(|| {
            "no font to draw plots with: install a TrueType font (Debian: apt-get install \
             fonts-dejavu-core) or set SDKRE_FONT to a .ttf file"
                .to_string()
        })?;
        let bytes = std::fs::read(&path).map_err(|e| format!("{}: {e}", path.display()))?;
        // plotters keeps fonts for the process's lifetime.
        let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
        plotters::style::register_font("sans-serif", FontStyle::Normal, bytes)
            .map_err(|_| format!("{} is not a TrueType font", path.display()))
    })
    .clone()
    .map_err(ReportError::Plot)
}

/// An axis label: whole numbers without decimals, thousands as `k` and millions as `M`.
fn number(v: f64) -> String {
    let a = v.abs();
    if a < 1e-9 {
        // Ticks at zero come out as tiny negatives (-1e-17): not "-0".
        "0".into()
    } else if a >= 1e6 && (v / 1e5).fract().abs() < 1e-9 {
        format!("{}M", v / 1e6)
    } else if a >= 1e4 && (v / 100.0).fract().abs() < 1e-9 {
        format!("{}k", v / 1e3)
    } else if v.fract().abs() < 1e-9 {
        format!("{v:.0}")
    } else if a >= 10.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.2}")
    }
}

fn err(e: impl std::fmt::Display) -> ReportError {
    ReportError::Plot(format!("drawing a plot: {e}"))
}

/// The ranges of the axes: every point and band, with a margin.
fn ranges(f: &Figure) -> ((f64, f64), (f64, f64)) {
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for s in &f.series {
        for &(x, y) in &s.points {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
        for &(x, lo, hi) in &s.band {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(lo);
            y1 = y1.max(hi);
        }
    }
    if x0 > x1 {
        return ((0.0, 1.0), (0.0, 1.0));
    }
    if x1 - x0 < 1e-9 {
        x1 = x0 + 1.0;
    }
    let pad = ((y1 - y0) * 0.05).max(1e-6);
    ((x0, x1), (y0 - pad, y1 + pad))
}

fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, f: &Figure) -> Result<(), ReportError> {
    root.fill(&WHITE).map_err(err)?;
    let ((x0, x1), (y0, y1)) = ranges(f);
    let mut chart = ChartBuilder::on(root)
        .caption(&f.title, ("sans-serif", 22))
        .margin(14)
        .x_label_area_size(48)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(err)?;
    // Loop iterations and the like: one tick per whole number, and markers on the lines.
    let whole = f
        .series
        .iter()
        .flat_map(|s| s.points.iter())
        .all(|p| p.0.fract() == 0.0)
        && x1 - x0 <= 30.0;
    let x_ticks = if whole { (x1 - x0) as usize + 1 } else { 10 };
    chart
        .configure_mesh()
        .x_labels(x_ticks)
        .x_desc(&f.x_label)
        .y_desc(&f.y_label)
        .x_label_formatter(&|x| {
            if whole && x.fract() != 0.0 {
                String::new()
            } else {
                number(*x)
            }
        })
        .y_label_formatter(&|y| number(*y))
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 16))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(err)?;
    for (i, s) in f.series.iter().enumerate() {
        let c = COLOURS[i % COLOURS.len()];
        if s.band.len() >= 2 {
            let mut poly: Vec<(f64, f64)> = s.band.iter().map(|&(x, _, hi)| (x, hi)).collect();
            poly.extend(s.band.iter().rev().map(|&(x, lo, _)| (x, lo)));
            chart
                .draw_series(std::iter::once(Polygon::new(poly, c.mix(0.18).filled())))
                .map_err(err)?;
        }
        if whole && s.points.len() > 1 {
            chart
                .draw_series(s.points.iter().map(|&p| Circle::new(p, 3, c.filled())))
                .map_err(err)?;
        }
        let style = c.stroke_width(2);
        let drawn = if s.points.len() == 1 {
            chart.draw_series(s.points.iter().map(|&p| Circle::new(p, 4, c.filled())))
        } else {
            chart.draw_series(LineSeries::new(s.points.iter().copied(), style))
        }
        .map_err(err)?;
        drawn
            .label(&s.label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 22, y)], c.stroke_width(3)));
    }
    if f.series.iter().any(|s| !s.label.is_empty()) {
        chart
            .configure_series_labels()
            .label_font(("sans-serif", 14))
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(160, 160, 160))
            .position(SeriesLabelPosition::LowerRight)
            .draw()
            .map_err(err)?;
    }
    root.present().map_err(err)
}

/// The figure as an SVG document.
pub fn svg(f: &Figure) -> Result<String, ReportError> {
    ensure_font()?;
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, SIZE).into_drawing_area();
        draw(&root, f)?;
    }
    Ok(out)
}

/// The figure as a PNG image.
pub fn png(f: &Figure) -> Result<Vec<u8>, ReportError> {
    ensure_font()?;
    let (w, h) = SIZE;
    let mut rgb = vec![0u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, SIZE).into_drawing_area();
        draw(&root, f)?;
    }
    let mut out = Vec::new();
    let mut enc = png::Encoder::new(&mut out, w, h);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut writer = enc.write_header().map_err(err)?;
    writer.write_image_data(&rgb).map_err(err)?;
    writer.finish().map_err(err)?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    #[test]
    fn axis_numbers_are_short() {
        use super::number;
        assert_eq!(number(20000.0), "20k");
        assert_eq!(number(12500.0), "12.5k");
        assert_eq!(number(3_000_000.0), "3M");
        assert_eq!(number(500.0), "500");
        assert_eq!(number(92.5), "92.5");
        assert_eq!(number(0.25), "0.25");
        assert_eq!(number(-2.0), "-2");
        assert_eq!(number(-1e-17), "0");
    }
}
