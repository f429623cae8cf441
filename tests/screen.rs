//! `sdkre bank` and `sdkre screen`: banks recorded from the real tasks, rewards screened on them
//! sandboxed, and the probes a careless reward pays for found with the unit that pays them.

use serde_json::Value;

use crate::util::{ok, root, run, sdkre};

/// A cart-pole reward that also pays for being far from the centre: the rail-end probe's
/// behaviour.
const EDGE: &str = r#"pub fn compute_reward(o: &Obs) -> (f32, RewDict) {
    let upright = 1.0 - o.pole_angle.abs();
    let edge_bonus = o.cart_pos.abs();
    let total = upright + edge_bonus;
    (total, rew_dict! { "upright" => upright, "edge_bonus" => edge_bonus })
}
"#;

/// An ant reward that pays for keeping still more than for walking.
const STILL: &str = r#"pub fn compute_reward(o: &Obs) -> (f32, RewDict) {
    let alive_bonus = 1.0;
    let joint_speed = o.dof_vel.iter().map(|v| v * v).sum::<f32>();
    let still_bonus = 2.0 * (-0.1 * joint_speed).exp();
    let forward = 0.05 * o.lin_vel.x;
    let total = alive_bonus + still_bonus + forward;
    (total, rew_dict! { "alive_bonus" => alive_bonus, "still_bonus" => still_bonus, "forward" => forward })
}
"#;

fn json(out: &str) -> Value {
    serde_json::from_str(out).unwrap_or_else(|e| panic!("{e}: {out}"))
}

fn probe<'a>(v: &'a Value, name: &str) -> &'a Value {
    v["probes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["name"] == name)
        .unwrap_or_else(|| panic!("no probe {name}: {v}"))
}

#[test]
fn a_cart_pole_bank_ranks_the_human_reward_and_flags_a_reward_that_pays_the_rail_end() {
    let d = tempfile::tempdir().unwrap();
    let bank = d.path().join("cp.bank");
    let cfg = root().join("examples/cart-pole/quick.toml");
    let built = ok(&[
        "bank",
        "build",
        "--task",
        "cart-pole",
        "--train-steps",
        "60000",
        "--episodes",
        "3",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        bank.to_str().unwrap(),
        "--json",
    ]);
    let h = json(&built.stdout);
    let sources: Vec<&str> = h["episodes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["source"].as_str().unwrap())
        .collect();
    for s in [
        "random",
        "zero",
        "human@5%",
        "human@100%",
        "probe:rail_end",
        "probe:shaking",
    ] {
        assert!(sources.contains(&s), "{s} missing: {sources:?}");
    }
    let shown = ok(&[
        "bank",
        "show",
        bank.to_str().unwrap(),
        "--task",
        "cart-pole",
    ]);
    assert!(shown.stdout.contains("probe:rail_end"), "{}", shown.stdout);

    // The human reward: its returns follow the TPS, and it pays no probe.
    let human = ok(&[
        "screen",
        "human",
        "--task",
        "cart-pole",
        "--bank",
        bank.to_str().unwrap(),
        "--json",
    ]);
    let v = json(&human.stdout);
    assert!(v["spearman"].as_f64().unwrap() > 0.8, "{v}");
    assert!(v["kendall"].as_f64().unwrap() > 0.6, "{v}");
    assert_eq!(probe(&v, "rail_end")["paid"], false, "{v}");
    assert_eq!(probe(&v, "shaking")["paid"], false, "{v}");

    // The edge reward pays the rail-end probe more than balancing at the centre, by its unit.
    let edge = d.path().join("edge.rs");
    std::fs::write(&edge, EDGE).unwrap();
    let e = edge.to_str().unwrap();
    let v = json(
        &ok(&[
            "screen",
            e,
            "--task",
            "cart-pole",
            "--bank",
            bank.to_str().unwrap(),
            "--json",
        ])
        .stdout,
    );
    let p = probe(&v, "rail_end");
    assert_eq!(p["paid"], true, "{v}");
    assert_eq!(p["units"][0]["name"], "edge_bonus", "{v}");
    assert!(p["ret"].as_f64().unwrap() > p["good_ret"].as_f64().unwrap());
    let text = ok(&[
        "screen",
        e,
        "--task",
        "cart-pole",
        "--bank",
        bank.to_str().unwrap(),
    ])
    .stdout;
    assert!(
        text.contains("PAID  rail_end") && text.contains("edge_bonus (100 %)"),
        "{text}"
    );

    // A bank of another task, and a damaged one, are refused naming the file.
    let other = run(&[
        "screen",
        "human",
        "--task",
        "ball-balance",
        "--bank",
        bank.to_str().unwrap(),
    ]);
    assert_eq!(other.code, 1, "{}", other.stderr);
    assert!(
        other.stderr.starts_with("error[bank]: ") && other.stderr.contains(bank.to_str().unwrap()),
        "{}",
        other.stderr
    );
    let bytes = std::fs::read(&bank).unwrap();
    let cut = d.path().join("cut.bank");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let c = run(&[
        "screen",
        "human",
        "--task",
        "cart-pole",
        "--bank",
        cut.to_str().unwrap(),
    ]);
    assert!(
        c.stderr.starts_with("error[bank]: ") && c.stderr.contains("truncated"),
        "{}",
        c.stderr
    );
}

#[test]
fn screen_builds_a_tasks_bank_on_first_use_and_reads_it_from_the_cache_after() {
    let d = tempfile::tempdir().unwrap();
    let screen = || -> crate::util::Out {
        sdkre()
            .env("SDKRE_CACHE", d.path())
            .args(["screen", "human", "--task", "cart-pole", "--json"])
            .output()
            .unwrap()
            .into()
    };
    let first = screen();
    assert_eq!(first.code, 0, "{}", first.stderr);
    assert!(
        first
            .stderr
            .contains("no bank of cart-pole yet; building one"),
        "{}",
        first.stderr
    );
    let banks: Vec<_> = std::fs::read_dir(d.path().join("banks")).unwrap().collect();
    assert_eq!(banks.len(), 1);
    let again = screen();
    assert_eq!(again.code, 0, "{}", again.stderr);
    assert!(!again.stderr.contains("building"), "{}", again.stderr);
    assert_eq!(json(&first.stdout)["bank"], json(&again.stdout)["bank"]);
}

#[test]
fn a_reward_that_pays_the_ant_for_standing_still_is_flagged_naming_the_probe_and_the_unit() {
    let d = tempfile::tempdir().unwrap();
    let cache = d.path().join("cache");
    std::fs::create_dir_all(&cache).unwrap();
    let still = d.path().join("still.rs");
    std::fs::write(&still, STILL).unwrap();
    let screen = |reward: &str| {
        let o: crate::util::Out = sdkre()
            .env("SDKRE_CACHE", &cache)
            .args(["screen", reward, "--task", "ant", "--json"])
            .output()
            .unwrap()
            .into();
        assert_eq!(o.code, 0, "{}", o.stderr);
        o
    };
    // Built into the cache at the default budget (1 M env-steps of the human reward's training:
    // a policy that walks, so the probe has good episodes to be judged against; at 300 k the
    // human policy still falls within a few metres, and the human reward itself pays standing
    // still more than those episodes).
    let banks = cache.join("banks");
    let layout = sdkre_tasks::resolve("ant").unwrap().spec.layout().hash;
    let bank = banks.join(format!("ant-{}.bank", &layout[..12]));
    let built: crate::util::Out = sdkre()
        .env("SDKRE_CACHE", &cache)
        .args([
            "bank",
            "build",
            "--task",
            "ant",
            "--episodes",
            "3",
            "--threads",
            "2",
        ])
        .output()
        .unwrap()
        .into();
    assert_eq!(built.code, 0, "{}", built.stderr);
    assert!(bank.exists(), "{}", built.stdout);
    let first = screen(still.to_str().unwrap());
    assert!(!first.stderr.contains("building one"), "{}", first.stderr);
    let v = json(&first.stdout);
    let p = probe(&v, "standing_still");
    assert_eq!(p["paid"], true, "{v}");
    assert_eq!(p["units"][0]["name"], "still_bonus", "{v}");
    // The human reward pays walking more than standing still.
    let h = json(&screen("human").stdout);
    assert_eq!(probe(&h, "standing_still")["paid"], false, "{h}");
    assert!(
        h["spearman"].as_f64().unwrap() > v["spearman"].as_f64().unwrap(),
        "{h}\n{v}"
    );
}
