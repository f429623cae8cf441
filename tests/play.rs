//! `sdkre play --gif`: a trained policy's episode as an animated GIF that decodes with the
//! frames, size and timing asked for.

use crate::util::{ok, run, tmp};

fn frames(path: &std::path::Path) -> Vec<(u16, u16, u16, usize)> {
    let mut opts = gif::DecodeOptions::new();
    opts.set_color_output(gif::ColorOutput::Indexed);
    let mut d = opts.read_info(std::fs::File::open(path).unwrap()).unwrap();
    let mut out = Vec::new();
    while let Some(f) = d.read_next_frame().unwrap() {
        let drawn = f.buffer.iter().filter(|&&i| i != 0).count();
        out.push((f.width, f.height, f.delay, drawn));
    }
    out
}

#[test]
fn play_draws_a_cart_pole_episode_into_a_gif() {
    let d = tmp();
    let run_dir = d.path().join("cp");
    ok(&[
        "train",
        "--task",
        "cart-pole",
        "--reward",
        "human",
        "--native",
        "--steps",
        "8192",
        "--envs",
        "16",
        "--out",
        run_dir.to_str().unwrap(),
    ]);
    let gif_path = d.path().join("cp.gif");
    let o = ok(&[
        "play",
        run_dir.to_str().unwrap(),
        "--gif",
        gif_path.to_str().unwrap(),
        "--frames",
        "5",
        "--every",
        "1",
        "--size",
        "64x48",
        "--json",
    ]);
    let rep: serde_json::Value = serde_json::from_str(&o.stdout).unwrap();
    assert_eq!(rep["frames"], 5, "{rep}");
    let f = frames(&gif_path);
    assert_eq!(f.len(), 5);
    for (w, h, delay, drawn) in &f {
        assert_eq!((*w, *h), (64, 48));
        // 0.02 s control steps, one frame each.
        assert_eq!(*delay, 2);
        assert!(*drawn > 10, "the cart and rail are drawn: {drawn} pixels");
    }

    // Played to the episode's end: every step but the last is a frame, after the first.
    let long = d.path().join("long.gif");
    let o = ok(&[
        "play",
        run_dir.to_str().unwrap(),
        "--gif",
        long.to_str().unwrap(),
        "--frames",
        "1000",
        "--every",
        "1",
        "--size",
        "32x24",
        "--json",
    ]);
    let rep: serde_json::Value = serde_json::from_str(&o.stdout).unwrap();
    assert_ne!(rep["ended"], "frames", "{rep}");
    assert_eq!(rep["frames"], rep["steps"], "{rep}");
    assert_eq!(frames(&long).len() as u64, rep["frames"].as_u64().unwrap());

    let bad = run(&[
        "play",
        run_dir.to_str().unwrap(),
        "--gif",
        long.to_str().unwrap(),
        "--size",
        "8x8",
    ]);
    assert_eq!(bad.code, 2, "{}", bad.stderr);
    assert!(bad.stderr.contains("WIDTHxHEIGHT"), "{}", bad.stderr);
}
