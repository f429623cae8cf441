//! The report as one HTML page: styles inline, plots as inline SVG (so the page needs no other
//! file and no network), with links to the `.svg` and `.png` files beside it.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use super::{Block, Report};

/// Escapes text for HTML.
pub fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            c => out.push(c),
        }
    }
    out
}

const STYLE: &str = "body{font-family:sans-serif;max-width:980px;margin:2em auto;padding:0 1em;\
color:#222}h1{font-size:1.6em}h2{font-size:1.25em;margin-top:2em;border-bottom:1px solid #ddd}\
table{border-collapse:collapse;margin:1em 0;font-size:.9em}td,th{border:1px solid #ccc;\
padding:.25em .6em;text-align:right}td:first-child,th:first-child{text-align:left}\
th{background:#f4f4f4}td.t{text-align:left}figure{margin:1em 0}figcaption{font-size:.85em;color:#555}\
.plot svg{max-width:100%;height:auto}code{font-size:.9em}";

/// The page; `svgs` holds each figure's SVG by name.
pub fn page(r: &Report, svgs: &BTreeMap<String, String>) -> String {
    let mut h = String::new();
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{t}</title>\
         <style>{STYLE}</style></head><body>\n<h1>{t}</h1>\n<p>From <code>{src}</code>, \
         sdkre {v}.</p>\n",
        t = escape(&r.title),
        src = escape(&r.source.display().to_string()),
        v = env!("CARGO_PKG_VERSION"),
    );
    for s in &r.sections {
        let _ = writeln!(h, "<h2>{}</h2>", escape(&s.heading));
        for b in &s.blocks {
            match b {
                Block::Text(t) => {
                    let _ = writeln!(h, "<p>{}</p>", escape(t));
                }
                Block::Table(head, rows) => {
                    h.push_str("<table><tr>");
                    for c in head {
                        let _ = write!(h, "<th>{}</th>", escape(c));
                    }
                    h.push_str("</tr>\n");
                    for row in rows {
                        h.push_str("<tr>");
                        for c in row {
                            // Words read from the left, numbers from the right.
                            let number =
                                c.trim_end_matches(" %").parse::<f64>().is_ok() || c == "-";
                            if number {
                                let _ = write!(h, "<td>{}</td>", escape(c));
                            } else {
                                let _ = write!(h, "<td class=\"t\">{}</td>", escape(c));
                            }
                        }
                        h.push_str("</tr>\n");
                    }
                    h.push_str("</table>\n");
                }
                Block::Figure(f) => {
                    let _ = write!(h, "<figure id=\"{}\"><div class=\"plot\">", escape(&f.name));
                    if f.series.is_empty() {
                        h.push_str("<p>(nothing to plot yet)</p>");
                    } else if let Some(svg) = svgs.get(&f.name) {
                        // The SVG document without its XML prolog, inline.
                        let body = svg.find("<svg").map_or(svg.as_str(), |i| &svg[i..]);
                        h.push_str(body);
                    }
                    let _ = writeln!(
                        h,
                        "</div><figcaption>{} (<a href=\"{n}.svg\">SVG</a>, \
                         <a href=\"{n}.png\">PNG</a>)</figcaption></figure>",
                        escape(&f.title),
                        n = escape(&f.name)
                    );
                }
            }
        }
    }
    h.push_str("</body></html>\n");
    h
}
