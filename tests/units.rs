//! KB units shared as `unit` plugins, and rewards composed from them.

use std::path::Path;

use sdkre::core::kb::{Finding, KnowledgeBase, Origin};
use sdkre::core::score::{Tier, UnitScore};
use sdkre::reward::{RewardFn, RewardOutput};
use sdkre::sandbox::SandboxLimits;
use sdkre::share::{Composed, ComposedUnit, Composition};

use crate::util::{ok, rollout_rows, run, sandbox, tmp};

pub(crate) fn kb_with_two_units(path: &Path) {
    let mut kb = KnowledgeBase::default();
    let s = UnitScore {
        s1: 0.9,
        s2: 0.8,
        s3: 0.7,
        s4: 0.6,
        score: 0.82,
        tier: Tier::Core,
    };
    for (name, snippet) in [
        (
            "upright",
            "const K: f32 = 1.0;\n\nfn upright(o: &Obs) -> f32 {\n    K - o.pole_angle * o.pole_angle\n}\n",
        ),
        (
            "cart_vel_penalty",
            "fn cart_vel_penalty(o: &Obs) -> f32 {\n    -0.1 * o.cart_vel.abs()\n}\n",
        ),
    ] {
        let origin = Origin {
            run: "r1".into(),
            iteration: 2,
            candidate: Some(3),
            at: 0,
        };
        kb.upsert(&Finding {
            name,
            task: "cart-pole",
            snippet,
            expr: "e",
            score: &s,
            origin,
        });
    }
    kb.save(path).unwrap();
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn exported_units_compose_into_their_weighted_sum_and_travel_between_kbs() {
    let d = tmp();
    let kb = d.path().join("kb.json");
    kb_with_two_units(&kb);
    let (a, b) = (d.path().join("upright.wasm"), d.path().join("vel.wasm"));
    ok(&["kb", "export-unit", "upright", "--kb", s(&kb), "-o", s(&a)]);
    ok(&[
        "kb",
        "export-unit",
        "cart_vel_penalty",
        "--kb",
        s(&kb),
        "-o",
        s(&b),
    ]);
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.path().join("upright.json")).unwrap())
            .unwrap();
    assert_eq!(m["name"], "upright");
    assert_eq!(m["first_found"]["iteration"], 2);
    assert!(m["snippet"].as_str().unwrap().contains("const K"));

    // Each unit alone, then the composition, on the same real rows.
    let rows = &rollout_rows("cart-pole", 16, 3, 7)[2];
    let limits = SandboxLimits::default();
    let mut alone = Vec::new();
    for p in [&a, &b] {
        let (plugin, _) =
            sdkre::share::open_unit(p, "cart-pole", sandbox(), limits.clone()).unwrap();
        let mut v = Vec::new();
        plugin.instance().compute(rows, 16, &mut v).unwrap();
        alone.push(v);
    }
    let c = Composition {
        task: "cart-pole".into(),
        unit: vec![
            ComposedUnit {
                path: a.clone(),
                weight: 2.0,
            },
            ComposedUnit {
                path: b.clone(),
                weight: 0.5,
            },
        ],
    };
    let mut composed = Composed::open(&c, d.path(), sandbox(), limits).unwrap();
    assert_eq!(
        composed.units(),
        &["upright".to_string(), "cart_vel_penalty".to_string()]
    );
    let mut out = RewardOutput::default();
    composed.compute(rows, 16, &mut out).unwrap();
    for e in 0..16 {
        let want = 2.0 * alone[0][e] + 0.5 * alone[1][e];
        assert!(
            (out.total[e] - want).abs() < 1e-6,
            "env {e}: {} vs {want}",
            out.total[e]
        );
        assert_eq!(out.unit(0)[e], 2.0 * alone[0][e]);
        assert_eq!(out.unit(1)[e], 0.5 * alone[1][e]);
        let angle = rows[e * 5 + 2];
        assert!(
            (alone[0][e] - (1.0 - angle * angle)).abs() < 1e-6,
            "the unit computes its snippet"
        );
    }

    // The composition through the CLI: a reward like any other.
    let toml = d.path().join("c.toml");
    ok(&[
        "compose",
        "--task",
        "cart-pole",
        "--unit",
        &format!("{}=2", s(&a)),
        "--unit",
        &format!("{}=0.5", s(&b)),
        "-o",
        s(&toml),
    ]);
    let eval: serde_json::Value = serde_json::from_str(
        &ok(&[
            "eval",
            s(&toml),
            "--task",
            "cart-pole",
            "--envs",
            "8",
            "--steps",
            "5",
            "--json",
        ])
        .stdout,
    )
    .unwrap();
    assert!(eval["values"]["upright"]["mean"].as_f64().unwrap() > 1.5);
    let out_dir = d.path().join("train");
    ok(&[
        "train",
        "--task",
        "cart-pole",
        "--reward",
        s(&toml),
        "--steps",
        "4096",
        "--envs",
        "32",
        "--out",
        s(&out_dir),
    ]);
    assert!(
        std::fs::read_to_string(out_dir.join("log.jsonl"))
            .unwrap()
            .contains("cart_vel_penalty")
    );

    // The composition as the human-mode baseline of the loop.
    let ev = d.path().join("evolve");
    ok(&[
        "evolve",
        "--task",
        "cart-pole",
        "--mode",
        "human",
        "--reward",
        s(&toml),
        "--samples",
        "2",
        "--train-steps",
        "4096",
        "--envs",
        "32",
        "--out",
        s(&ev),
    ]);
    let r: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(ev.join("iter_01/cand_01/result.json")).unwrap(),
    )
    .unwrap();
    assert!(r["fitness"].as_f64().is_some(), "{r}");
    assert!(
        r["units"]
            .as_array()
            .unwrap()
            .iter()
            .any(|u| u["name"] == "upright"),
        "{r}"
    );
    assert!(
        std::fs::read_to_string(ev.join("iter_01/cand_00/reply.md"))
            .unwrap()
            .contains("c.toml")
    );
    let o = run(&[
        "evolve",
        "--task",
        "cart-pole",
        "--reward",
        s(&toml),
        "--out",
        s(&d.path().join("x")),
    ]);
    assert_eq!(o.code, 2, "{}", o.stderr);

    // Import into another knowledge base: the same record, hash and origin.
    let other = d.path().join("other.json");
    ok(&["kb", "import-unit", s(&a), "--kb", s(&other)]);
    let imported = KnowledgeBase::load(&other).unwrap();
    let original = KnowledgeBase::load(&kb).unwrap();
    assert_eq!(
        imported.records[0].hash,
        original
            .get("upright")
            .map(|r| r.hash.clone())
            .unwrap_or_else(|| original.records[0].hash.clone())
    );
    assert_eq!(imported.records[0].first_found.run, "r1");
}

#[test]
fn tampered_mismatched_and_wrong_world_plugins_are_refused() {
    let d = tmp();
    let kb = d.path().join("kb.json");
    kb_with_two_units(&kb);
    let a = d.path().join("u.wasm");
    ok(&["kb", "export-unit", "upright", "--kb", s(&kb), "-o", s(&a)]);
    let limits = SandboxLimits::default();
    // Another task.
    let e = sdkre::share::open_unit(&a, "ball-balance", sandbox(), limits.clone()).unwrap_err();
    assert_eq!(e.category(), "load");
    assert!(e.to_string().contains("built for task `cart-pole`"), "{e}");
    // A changed snippet in the manifest.
    let mp = d.path().join("u.json");
    let manifest = std::fs::read_to_string(&mp).unwrap();
    std::fs::write(
        &mp,
        manifest.replace("K - o.pole_angle", "K + o.pole_angle"),
    )
    .unwrap();
    let e = sdkre::share::open_unit(&a, "cart-pole", sandbox(), limits.clone()).unwrap_err();
    assert!(e.to_string().contains("content hash (tampered)"), "{e}");
    std::fs::write(&mp, &manifest).unwrap();
    // A changed component.
    let mut bytes = std::fs::read(&a).unwrap();
    let last = bytes.len() - 1;
    bytes[last] ^= 1;
    std::fs::write(&a, &bytes).unwrap();
    let e = sdkre::share::open_unit(&a, "cart-pole", sandbox(), limits.clone()).unwrap_err();
    assert!(e.to_string().contains("tampered or replaced"), "{e}");
    bytes[last] ^= 1;
    std::fs::write(&a, &bytes).unwrap();
    assert!(sdkre::share::open_unit(&a, "cart-pole", sandbox(), limits.clone()).is_ok());
    // No manifest.
    std::fs::remove_file(&mp).unwrap();
    assert!(
        sdkre::share::open_unit(&a, "cart-pole", sandbox(), limits.clone())
            .unwrap_err()
            .to_string()
            .contains("needs its manifest")
    );
    // Wrong worlds both ways.
    let reward = crate::util::compiler()
        .compile(
            &crate::util::fixture("guests/human/cart_pole.rs"),
            &crate::util::target("cart-pole"),
        )
        .unwrap()
        .wasm;
    let e = sandbox().load_unit(&reward, limits.clone()).unwrap_err();
    assert!(
        e.to_string().contains("does not export the `unit` world"),
        "{e}"
    );
    let e = sandbox().load(&bytes, limits).unwrap_err();
    assert!(
        e.to_string().contains("does not export the `reward` world"),
        "{e}"
    );
    // A composition of a missing unit fails with a clear error through the CLI.
    let o = run(&["compose", "--task", "cart-pole", "--unit", s(&a)]);
    assert_eq!(o.code, 1);
    assert!(
        o.stderr.starts_with("error[load]:") && o.stderr.contains("manifest"),
        "{}",
        o.stderr
    );
}
