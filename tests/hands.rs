//! The dexterous hands as built-in tasks, end to end: listed with the paper's sizes, shown, and
//! run through the SD-KRE loop (offline proposer, their `[[offline]]` units), a comparison, and
//! a GIF with the goal drawn.

use crate::util::{ok, root, tmp};

#[test]
fn the_hands_are_listed_with_the_papers_sizes_and_shown() {
    let list = ok(&["task", "list"]).stdout;
    let line = |name: &str| {
        list.lines()
            .find(|l| l.starts_with(&format!("{name} ")))
            .unwrap_or_else(|| panic!("{name} in\n{list}"))
            .split_whitespace()
            .take(5)
            .collect::<Vec<_>>()
            .join(" ")
    };
    assert_eq!(line("shadow-hand"), "shadow-hand obs 42 act 20");
    assert_eq!(line("allegro-hand"), "allegro-hand obs 88 act 16");
    let view = ok(&["task", "show", "shadow-hand", "--view"]).stdout;
    for f in [
        "pub ff_tip: Vec3,",
        "pub cube_rot_diff: Quat,",
        "pub rot_dist: f32,",
    ] {
        assert!(view.contains(f), "{f} in\n{view}");
    }
    let layout = ok(&["task", "show", "allegro-hand", "--layout"]).stdout;
    assert!(layout.contains("row-width   108"), "{layout}");
}

#[test]
fn evolve_runs_on_both_hands_and_compare_on_one() {
    for task in ["shadow-hand", "allegro-hand"] {
        let d = tmp();
        let out = d.path().join("run");
        ok(&[
            "evolve",
            "--task",
            task,
            "--iterations",
            "2",
            "--samples",
            "2",
            "--train-steps",
            "4096",
            "--out",
            out.to_str().unwrap(),
        ]);
        let kb: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("kb.json")).unwrap()).unwrap();
        let recs = kb["records"].as_array().unwrap();
        assert!(!recs.is_empty(), "{task}");
        assert!(recs.iter().all(|r| r["task"] == task));
        let s: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap())
                .unwrap();
        assert!(s["best_tps"].as_f64().unwrap() >= 0.0, "{s}");
    }
    let d = tmp();
    let out = d.path().join("cmp");
    ok(&[
        "compare",
        "--task",
        "allegro-hand",
        "--modes",
        "sdkre,human",
        "--seeds",
        "1",
        "--iterations",
        "1",
        "--samples",
        "2",
        "--train-steps",
        "4096",
        "--envs",
        "16",
        "--retrain",
        "1",
        "--episodes",
        "1",
        "--out",
        out.to_str().unwrap(),
    ]);
    let rows: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("table.json")).unwrap()).unwrap();
    assert_eq!(rows.as_array().unwrap().len(), 2);
}

#[test]
fn a_gif_of_the_shadow_hand_shows_the_hand_the_cube_and_the_goal() {
    let d = tmp();
    let out = d.path().join("train");
    ok(&[
        "train",
        "--task",
        "shadow-hand",
        "--reward",
        "human",
        "--steps",
        "1024",
        "--envs",
        "8",
        "--out",
        out.to_str().unwrap(),
    ]);
    let gif = d.path().join("hand.gif");
    ok(&[
        "play",
        out.to_str().unwrap(),
        "--gif",
        gif.to_str().unwrap(),
        "--frames",
        "3",
        "--size",
        "160x120",
    ]);
    let bytes = std::fs::read(&gif).unwrap();
    assert!(bytes.starts_with(b"GIF89a"), "a GIF");
    // The goal marker's colour is in the frame: the palette index sdkre gives markers.
    let decoder = gif::DecodeOptions::new();
    let mut r = decoder.read_info(std::io::Cursor::new(bytes)).unwrap();
    let frame = r.read_next_frame().unwrap().unwrap();
    let marker = sdkre::render::shades(sdkre_tasks::scene::Tint::Marker);
    assert!(
        frame.buffer.iter().any(|p| marker.contains(p)),
        "the goal's ghost is drawn"
    );
    // The hands' metric (examples/metrics/hand.rs), sandboxed: a rotation distance in [0, pi]
    // whose mean is the total's, a distance to the goal position under the drop limit.
    let o = ok(&[
        "play",
        out.to_str().unwrap(),
        "--episodes",
        "2",
        "--reward",
        root().join("examples/metrics/hand.rs").to_str().unwrap(),
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_str(&o.stdout).unwrap();
    let unit = |n: &str| v["units"][n].as_f64().unwrap();
    assert!(
        (0.0..=std::f64::consts::PI).contains(&unit("rot_dist")),
        "{v}"
    );
    assert_eq!(unit("rot_dist"), unit("total"));
    assert!((0.0..0.24).contains(&unit("goal_distance")), "{v}");
    assert!((0.0..=1.0).contains(&unit("within_tolerance")), "{v}");
}
