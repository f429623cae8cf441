//! `sdkre bank` and `sdkre screen`: banks recorded from the real tasks, rewards screened on them
//! sandboxed, and the probes a careless reward pays for found with the unit that pays them.

use serde_json::Value;

use std::path::Path;

use crate::util::{Out, ok, root, run, sdkre};

/// `sdkre ARGS` with its banks cached in `banks` (the compile cache stays the shared one).
fn with_banks(banks: &Path, args: &[&str]) -> Out {
    sdkre()
        .env("SDKRE_BANK_CACHE", banks)
        .args(args)
        .output()
        .unwrap()
        .into()
}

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
    let screen = || -> Out {
        with_banks(
            d.path(),
            &["screen", "human", "--task", "cart-pole", "--json"],
        )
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
    let banks: Vec<_> = std::fs::read_dir(d.path()).unwrap().collect();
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
        let o = with_banks(&cache, &["screen", reward, "--task", "ant", "--json"]);
        assert_eq!(o.code, 0, "{}", o.stderr);
        o
    };
    // Built into the cache at the default budget (1 M env-steps of the human reward's training:
    // a policy that walks, so the probe has good episodes to be judged against; at 300 k the
    // human policy still falls within a few metres, and the human reward itself pays standing
    // still more than those episodes).
    let layout = sdkre_tasks::resolve("ant").unwrap().spec.layout().hash;
    let bank = cache.join(format!("ant-{}.bank", &layout[..12]));
    let built = with_banks(
        &cache,
        &[
            "bank",
            "build",
            "--task",
            "ant",
            "--episodes",
            "3",
            "--threads",
            "2",
        ],
    );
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

#[test]
fn evolve_screens_every_candidate_and_drop_trains_only_those_above_screen_min() {
    let d = tempfile::tempdir().unwrap();
    let cfg = d.path().join("run.toml");
    let quick = std::fs::read_to_string(root().join("examples/cart-pole/quick.toml")).unwrap();
    std::fs::write(
        &cfg,
        format!("{quick}\n[search]\nscreen = \"drop\"\nscreen_min = 0.5\n"),
    )
    .unwrap();
    let out = d.path().join("run");
    let o = with_banks(
        &d.path().join("banks"),
        &[
            "evolve",
            "--task",
            "cart-pole",
            "--iterations",
            "2",
            "--samples",
            "4",
            "--train-steps",
            "40000",
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
    );
    assert_eq!(o.code, 0, "{}\n{}", o.stdout, o.stderr);
    let said = format!("{}{}", o.stdout, o.stderr);
    assert!(said.contains("screen: no bank of cart-pole yet"), "{said}");
    let (mut dropped, mut trained) = (0, 0);
    for i in 1..=2 {
        for j in 0..4 {
            let f = out.join(format!("iter_{i:02}/cand_{j:02}/result.json"));
            let r: Value = serde_json::from_str(&std::fs::read_to_string(&f).unwrap()).unwrap();
            let s = &r["screen"];
            let rho = s["spearman"].as_f64().unwrap_or(f64::NEG_INFINITY);
            if rho < 0.5 {
                dropped += 1;
                assert_eq!(s["dropped"], true, "{r}");
                assert_eq!(r["error"]["category"], "screened", "{r}");
                assert_eq!(r["error"]["stage"], "screen", "{r}");
                assert_eq!(r["env_steps"], 0, "{r}");
            } else {
                trained += 1;
                assert_eq!(s["dropped"], false, "{r}");
                assert!(r["env_steps"].as_u64().unwrap() > 0, "{r}");
                assert!(r["fitness"].as_f64().is_some(), "{r}");
            }
        }
    }
    // The offline proposer's first iteration has a candidate whose returns barely follow the
    // TPS (Spearman 0.13 on this bank) beside ones that do (0.99).
    assert!(
        dropped >= 1 && trained >= 1,
        "dropped {dropped}, trained {trained}"
    );
}

#[test]
fn a_task_files_own_probe_goes_into_its_bank_and_is_judged() {
    let d = tempfile::tempdir().unwrap();
    let bank = d.path().join("reach.bank");
    let task = root().join("examples/point-mass/reach.toml");
    let reward = root().join("examples/point-mass/reach-reward.rs");
    let (task, reward) = (task.to_str().unwrap(), reward.to_str().unwrap());
    let built = ok(&[
        "bank",
        "build",
        "--task",
        task,
        "--reward",
        reward,
        "--train-steps",
        "40000",
        "--out",
        bank.to_str().unwrap(),
        "--json",
    ]);
    let h = json(&built.stdout);
    let probe_eps: Vec<&Value> = h["episodes"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["source"] == "probe:staying_put")
        .collect();
    assert_eq!(probe_eps.len(), 4, "{h}");
    assert!(
        probe_eps[0]["probe"]["about"]
            .as_str()
            .unwrap()
            .contains("never moves")
    );
    let v = json(
        &ok(&[
            "screen",
            reward,
            "--task",
            task,
            "--bank",
            bank.to_str().unwrap(),
            "--json",
        ])
        .stdout,
    );
    let p = probe(&v, "staying_put");
    assert!(p["good_ret"].as_f64().is_some(), "judged: {v}");
    assert_eq!(p["paid"], false, "{v}");
}

#[test]
fn a_bank_records_the_policies_of_training_runs_given_with_from() {
    let d = tempfile::tempdir().unwrap();
    let run_dir = d.path().join("pole");
    ok(&[
        "train",
        "--task",
        "cart-pole",
        "--reward",
        "human",
        "--steps",
        "16384",
        "--envs",
        "16",
        "--out",
        run_dir.to_str().unwrap(),
    ]);
    let bank = d.path().join("b.bank");
    let h = json(
        &ok(&[
            "bank",
            "build",
            "--task",
            "cart-pole",
            "--from",
            run_dir.to_str().unwrap(),
            "--out",
            bank.to_str().unwrap(),
            "--json",
        ])
        .stdout,
    );
    let sources: Vec<&str> = h["episodes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["source"].as_str().unwrap())
        .collect();
    assert!(
        sources.iter().any(|s| s.starts_with("run:pole@")),
        "{sources:?}"
    );
    assert!(
        !sources.iter().any(|s| s.starts_with("human@")),
        "{sources:?}"
    );
    assert_eq!(h["built"]["train_steps"], 0, "{h}");
    // A run of another task, and --from beside --reward, are refused.
    let other = run(&[
        "bank",
        "build",
        "--task",
        "ball-balance",
        "--from",
        run_dir.to_str().unwrap(),
        "--out",
        bank.to_str().unwrap(),
    ]);
    assert!(
        other.stderr.starts_with("error[input]: ") && other.stderr.contains("not of ball-balance"),
        "{}",
        other.stderr
    );
    let both = run(&[
        "bank",
        "build",
        "--task",
        "cart-pole",
        "--from",
        "x",
        "--reward",
        "human",
    ]);
    assert_eq!(both.code, 2, "{}", both.stderr);
}

#[test]
fn a_bank_that_ranks_nothing_is_refused_by_drop_and_told_by_report() {
    use sdkre::screen::bank::{Bank, EpisodeInfo, Header, Provenance};
    let d = tempfile::tempdir().unwrap();
    let spec = sdkre_tasks::resolve("cart-pole").unwrap().spec;
    let layout = spec.layout();
    let ep = |source: &str| EpisodeInfo {
        source: source.into(),
        tps: 7.0,
        steps: 3,
        probe: None,
    };
    let mut flat = Bank {
        header: Header {
            task: "cart-pole".into(),
            layout: layout.hash.clone(),
            row_width: layout.row_width,
            built: Provenance {
                sdkre: "test".into(),
                train_steps: 0,
                seed: 0,
                seconds: 0.0,
            },
            episodes: vec![ep("random"), ep("zero")],
            hash: String::new(),
        },
        rows: vec![0.0; 6 * layout.row_width],
    };
    let path = d.path().join("flat.bank");
    flat.write(&path).unwrap();
    let evolve = |mode: &str, out: &str| {
        run(&[
            "evolve",
            "--task",
            "cart-pole",
            "--iterations",
            "1",
            "--samples",
            "2",
            "--train-steps",
            "4096",
            "--screen",
            mode,
            "--bank",
            path.to_str().unwrap(),
            "--out",
            d.path().join(out).to_str().unwrap(),
        ])
    };
    let dropped = evolve("drop", "a");
    assert_eq!(dropped.code, 1, "{}", dropped.stderr);
    assert!(
        dropped
            .stderr
            .contains("error[config]: search.screen: the bank of cart-pole cannot rank rewards"),
        "{}",
        dropped.stderr
    );
    let reported = evolve("report", "b");
    assert_eq!(reported.code, 0, "{}", reported.stderr);
    assert!(format!("{}{}", reported.stdout, reported.stderr).contains("cannot rank rewards"));
}
