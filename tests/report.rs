//! `sdkre report` on real directories: an evolve run and a comparison, each written as
//! `report.html` with every plot as a valid SVG and PNG holding the expected series.

use std::path::Path;

use crate::util::{ok, run, tmp};

/// Width and height from a PNG's IHDR, after checking its signature.
fn png_size(bytes: &[u8]) -> (u32, u32) {
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "PNG signature");
    assert_eq!(&bytes[12..16], b"IHDR");
    let be = |b: &[u8]| u32::from_be_bytes([b[0], b[1], b[2], b[3]]);
    (be(&bytes[16..20]), be(&bytes[20..24]))
}

/// Checks one plot's files; returns the SVG text.
fn plot(out: &Path, name: &str) -> String {
    let svg = std::fs::read_to_string(out.join(format!("{name}.svg")))
        .unwrap_or_else(|e| panic!("{name}.svg: {e}"));
    assert!(
        svg.contains("<svg") && svg.trim_end().ends_with("</svg>"),
        "{name}.svg"
    );
    let png = std::fs::read(out.join(format!("{name}.png"))).unwrap();
    assert_eq!(png_size(&png), (900, 480), "{name}.png");
    // The PNG decodes: the png crate reads every row.
    let decoder = png::Decoder::new(std::io::Cursor::new(&png[..]));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    reader.next_frame(&mut buf).unwrap();
    assert!(buf.iter().any(|&b| b < 128), "{name}.png is not blank");
    svg
}

#[test]
fn a_runs_report_has_its_curves_unit_table_and_stage_times() {
    let d = tmp();
    let dir = d.path().join("run");
    ok(&[
        "evolve",
        "--task",
        "cart-pole",
        "--iterations",
        "2",
        "--samples",
        "2",
        "--train-steps",
        "8192",
        "--envs",
        "32",
        "--out",
        dir.to_str().unwrap(),
    ]);
    let o = ok(&["report", dir.to_str().unwrap()]);
    let out = dir.join("report");
    assert!(o.stdout.contains("report.html"), "{}", o.stdout);
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    for want in [
        "Training curves",
        "Knowledge base",
        "Time per stage",
        "SD-KRE overhead",
        "<svg",
        "tier",
        "iteration 1, candidate",
        "iteration 2, candidate",
    ] {
        assert!(html.contains(want), "report.html lacks {want:?}");
    }
    assert!(
        !html.contains("http://") || html.contains("http://www.w3.org"),
        "no network links"
    );
    // One line per iteration's best candidate, the loop's two lines, the growth line.
    let training = plot(&out, "training");
    assert!(
        training.contains("iteration 1, candidate") && training.contains("iteration 2, candidate")
    );
    assert!(training.matches("<polyline").count() >= 2, "{training}");
    let lp = plot(&out, "loop");
    assert!(lp.contains("best candidate") && lp.contains("mean of trained candidates"));
    plot(&out, "kb_growth");
    // Every unit of the knowledge base that is shown has its tier.
    let kb: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("kb.json")).unwrap()).unwrap();
    let first = kb["records"][0]["name"].as_str().unwrap();
    assert!(
        html.contains(&format!("<td class=\"t\">{first}</td>")),
        "unit {first} in the table"
    );
}

#[test]
fn a_comparisons_report_has_bands_per_mode_and_the_table() {
    let d = tmp();
    let out = d.path().join("cmp");
    ok(&[
        "compare",
        "--task",
        "cart-pole",
        "--modes",
        "sdkre,human",
        "--seeds",
        "2",
        "--iterations",
        "1",
        "--samples",
        "2",
        "--train-steps",
        "12288",
        "--envs",
        "32",
        "--retrain",
        "2",
        "--episodes",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]);
    let rep = d.path().join("rep");
    ok(&["report", out.to_str().unwrap(), "-o", rep.to_str().unwrap()]);
    let html = std::fs::read_to_string(rep.join("report.html")).unwrap();
    assert!(
        html.contains("<td class=\"t\">sdkre</td>") && html.contains("<td class=\"t\">human</td>")
    );
    assert!(html.contains("p vs sdkre"));
    let retrain = plot(&rep, "retrain");
    // Two modes, each with 2 runs x 2 retrainings: a mean line and a band each.
    assert!(
        retrain.contains("sdkre (n = 4)") && retrain.contains("human (n = 4)"),
        "{retrain}"
    );
    assert!(retrain.matches("<polygon").count() >= 2, "bands: {retrain}");
    plot(&rep, "loop");
    let corr = plot(&rep, "correlation");
    // One curve per mode but the human reference, over the two runs' loop iterations.
    assert!(corr.contains("sdkre (n = 2)"), "{corr}");
    assert!(!corr.contains("human (n ="), "{corr}");
    // `-o` naming a page writes that file, with the plots beside it, not a directory.
    let page = d.path().join("pages").join("cmp.html");
    let o = ok(&[
        "report",
        out.to_str().unwrap(),
        "-o",
        page.to_str().unwrap(),
    ]);
    assert!(page.is_file(), "{}", o.stdout);
    assert!(o.stdout.contains("cmp.html"), "{}", o.stdout);
    assert_eq!(
        std::fs::read_to_string(&page).unwrap(),
        html,
        "the same page as in a directory"
    );
    assert!(d.path().join("pages").join("retrain.svg").is_file());
}

#[test]
fn a_directory_without_a_run_is_an_input_error() {
    let d = tmp();
    let o = run(&["report", d.path().to_str().unwrap()]);
    assert_eq!(o.code, 1);
    assert!(o.stderr.starts_with("error[input]:"), "{}", o.stderr);
}
