//! The `sdkre` binary's commands, as a user types them.

use std::path::Path;

use crate::util::{fixture, ok, root, run, tmp};

fn human(task: &str) -> String {
    root()
        .join(format!("guests/human/{}.rs", task.replace('-', "_")))
        .display()
        .to_string()
}

fn p(path: &Path) -> &str {
    path.to_str().unwrap()
}

#[test]
fn tasks_are_listed_and_shown() {
    let o = ok(&["task", "list"]);
    for t in ["cart-pole", "ball-balance", "quadcopter"] {
        assert!(o.stdout.contains(t), "{}", o.stdout);
    }
    let line = |name: &str| {
        o.stdout
            .lines()
            .find(|l| l.starts_with(&format!("{name} ")))
            .unwrap_or_else(|| panic!("{name} in\n{}", o.stdout))
            .split_whitespace()
            .take(5)
            .collect::<Vec<_>>()
            .join(" ")
    };
    assert_eq!(line("ant"), "ant obs 60 act 8");
    assert_eq!(line("humanoid"), "humanoid obs 108 act 21");
    let view = ok(&["task", "show", "humanoid", "--view"]).stdout;
    assert!(view.contains("pub dof_force: [f32; 21],"), "{view}");
    let layout = ok(&["task", "show", "ant", "--layout"]).stdout;
    assert!(layout.contains("row-width   72"), "{layout}");
    assert!(
        ok(&["task", "show", "cart-pole", "--view"])
            .stdout
            .contains("pub pole_angle: f32,")
    );
    assert!(
        ok(&["task", "show", "ball-balance", "--layout"])
            .stdout
            .contains("row-width   26")
    );
    let j: serde_json::Value =
        serde_json::from_str(&ok(&["task", "show", "quadcopter", "--json"]).stdout).unwrap();
    assert_eq!(j["act_dim"], 12);
    assert_eq!(
        ok(&["task", "show", "--task", "cart-pole", "--view"]).stdout,
        ok(&["task", "show", "cart-pole", "--view"]).stdout
    );
    let both = run(&["task", "show", "cart-pole", "--task", "ant"]);
    assert_eq!(both.code, 2, "{}", both.stderr);
    let none = run(&["task", "show"]);
    assert_eq!(none.code, 2, "{}", none.stderr);
    assert!(none.stderr.contains("TASK"), "{}", none.stderr);
    let bad = run(&["task", "show", "pendulum"]);
    assert_eq!(bad.code, 2);
    assert!(
        bad.stderr
            .starts_with("error[usage]: unknown task `pendulum`"),
        "{}",
        bad.stderr
    );
    let bad = run(&["frobnicate"]);
    assert_eq!(bad.code, 2);
    assert!(bad.stderr.starts_with("error[usage]:"), "{}", bad.stderr);
}

#[test]
fn build_then_eval_matches_the_native_reward() {
    let d = tmp();
    let wasm = d.path().join("cp.wasm");
    let o = ok(&[
        "build",
        &human("cart-pole"),
        "--task",
        "cart-pole",
        "-o",
        p(&wasm),
    ]);
    assert!(o.stdout.contains("upright_reward"), "{}", o.stdout);
    let args = [
        "--task",
        "cart-pole",
        "--envs",
        "16",
        "--steps",
        "30",
        "--json",
    ];
    let sandboxed: serde_json::Value =
        serde_json::from_str(&ok(&[&["eval", p(&wasm)][..], &args].concat()).stdout).unwrap();
    let native: serde_json::Value =
        serde_json::from_str(&ok(&[&["eval", "human", "--native"][..], &args].concat()).stdout)
            .unwrap();
    assert_eq!(
        sandboxed["values"], native["values"],
        "sandboxed and native rewards must agree"
    );
    // The statistics are those of the reward over the same random rollouts, computed here.
    let mut roll = sdkre_tasks::RandomRollout::new("cart-pole", 16, 0).unwrap();
    let mut reward = sdkre::compiler::native::human::native("cart-pole").unwrap();
    let names = reward.units().to_vec();
    let mut out = sdkre::reward::RewardOutput::default();
    let mut stats = vec![(0.0f64, f64::INFINITY, f64::NEG_INFINITY); names.len() + 1];
    for _ in 0..30 {
        let rows = roll.step().unwrap().rows.clone();
        reward.compute(&rows, 16, &mut out).unwrap();
        for (u, st) in stats.iter_mut().enumerate() {
            let vals = if u == 0 {
                &out.total[..]
            } else {
                out.unit(u - 1)
            };
            for &v in vals {
                st.0 += v as f64;
                st.1 = st.1.min(v as f64);
                st.2 = st.2.max(v as f64);
            }
        }
    }
    for (name, st) in std::iter::once("total")
        .chain(names.iter().map(String::as_str))
        .zip(&stats)
    {
        let got = &sandboxed["values"][name];
        assert!(
            (got["mean"].as_f64().unwrap() - st.0 / 480.0).abs() < 1e-9,
            "{name}: {got}"
        );
        // (JSON keeps 17 digits; serde_json's parser may miss the last bit.)
        assert!(
            (got["min"].as_f64().unwrap() - st.1).abs() < 1e-12,
            "{name}: {got}"
        );
        assert!(
            (got["max"].as_f64().unwrap() - st.2).abs() < 1e-12,
            "{name}: {got}"
        );
    }
    // A component built for one task is refused by another.
    let o = run(&["eval", p(&wasm), "--task", "ball-balance"]);
    assert_eq!(o.code, 1);
    assert!(
        o.stderr.starts_with("error[load]:") && o.stderr.contains("built for task `cart-pole`"),
        "{}",
        o.stderr
    );
}

#[test]
fn rejected_and_trapping_rewards_fail_with_their_category() {
    let d = tmp();
    let bad = d.path().join("bad.rs");
    std::fs::write(&bad, "pub fn compute_reward(o: &Obs) -> (f32, RewDict) { let f = std::fs::read(\"/etc/passwd\"); (0.0, rew_dict!{}) }").unwrap();
    let o = run(&[
        "build",
        p(&bad),
        "--task",
        "cart-pole",
        "-o",
        p(&d.path().join("x.wasm")),
    ]);
    assert_eq!(o.code, 1);
    assert!(o.stderr.starts_with("error[validate]:"), "{}", o.stderr);
    assert!(!d.path().join("x.wasm").exists());
    let panic = root().join("guests/examples/hostile/panic.rs");
    let o = run(&["eval", p(&panic), "--task", "cart-pole", "--steps", "3"]);
    assert_eq!(o.code, 1);
    assert!(
        o.stderr.starts_with("error[panic]:") && o.stderr.contains("reward exploded"),
        "{}",
        o.stderr
    );
}

#[test]
fn decouple_prints_units_and_refuses_rewards_without_any() {
    let d = tmp();
    let f = d.path().join("r.rs");
    std::fs::write(&f, fixture("guests/human/ball_balance.rs")).unwrap();
    let j: serde_json::Value =
        serde_json::from_str(&ok(&["decouple", p(&f), "--json"]).stdout).unwrap();
    assert_eq!(j["stage"], 1);
    assert_eq!(j["units"][0]["name"], "pos_reward");
    assert!(
        j["units"][0]["snippet"]
            .as_str()
            .unwrap()
            .contains("fn pos_reward(o: &Obs) -> f32")
    );
    std::fs::write(
        &f,
        "pub fn compute_reward(o: &Obs) -> (f32, RewDict) { (1.0, RewDict::empty()) }",
    )
    .unwrap();
    let o = run(&["decouple", p(&f)]);
    assert_eq!(o.code, 1);
    assert!(o.stderr.starts_with("error[decouple]:"), "{}", o.stderr);
}

#[test]
fn score_reads_a_log_and_reports_bad_lines() {
    let d = tmp();
    let log = d.path().join("log.jsonl");
    let rows: Vec<String> = (0..10)
        .map(|i| format!(r#"{{"iteration": {i}, "env_steps": {}, "tps": {}, "total_reward": 1.0, "units": {{"up": {}, "flat": 0.5}}}}"#, i * 100, i * 10, 0.1 * i as f64))
        .collect();
    std::fs::write(&log, rows.join("\n")).unwrap();
    let j: serde_json::Value =
        serde_json::from_str(&ok(&["score", p(&log), "--json"]).stdout).unwrap();
    assert!((j["up"]["s1"].as_f64().unwrap() - 1.0).abs() < 1e-9, "{j}");
    assert_eq!(j["flat"]["s1"], 0.0);
    let dropped: serde_json::Value =
        serde_json::from_str(&ok(&["score", p(&log), "--json", "--drop", "s1"]).stdout).unwrap();
    assert_ne!(dropped["up"]["score"], j["up"]["score"]);
    std::fs::write(&log, format!("{}\nnot json\n", rows[0])).unwrap();
    let o = run(&["score", p(&log)]);
    assert_eq!(o.code, 1);
    assert!(
        o.stderr.starts_with("error[log]:") && o.stderr.contains("line 2"),
        "{}",
        o.stderr
    );
    assert_eq!(run(&["score", p(&log), "--drop", "s9"]).code, 2);
}

#[test]
fn kb_commands_round_trip_and_refuse_malformed_files() {
    let d = tmp();
    let kb = d.path().join("kb.json");
    let mut base = sdkre::core::kb::KnowledgeBase::default();
    for (i, (name, s)) in [("up", 0.9), ("mid", 0.6), ("low", 0.2)].iter().enumerate() {
        let score = sdkre::core::score::UnitScore {
            s1: *s,
            s2: *s,
            s3: *s,
            s4: *s,
            score: *s,
            tier: sdkre::core::score::Tier::of(*s),
        };
        let snippet = format!("fn {name}(o: &Obs) -> f32 {{ {i}.0 }}");
        let origin = sdkre::core::kb::Origin {
            run: "t".into(),
            iteration: 1,
            candidate: Some(i as u32),
            at: 0,
        };
        base.upsert(&sdkre::core::kb::Finding {
            name,
            task: "cart-pole",
            snippet: &snippet,
            expr: "e",
            score: &score,
            origin,
        });
    }
    base.save(&kb).unwrap();
    let list = ok(&["kb", "list", "--kb", p(&kb)]).stdout;
    // Neither a knowledge base nor a registry repository: told what it takes.
    let o = run(&["kb", "list"]);
    assert_eq!(o.code, 2, "{}", o.stderr);
    assert!(
        o.stderr.contains("--kb FILE") && o.stderr.contains("REGISTRY/REPO"),
        "{}",
        o.stderr
    );
    assert!(
        list.find("up").unwrap() < list.find("mid").unwrap(),
        "{list}"
    );
    assert!(
        ok(&["kb", "show", "mid", "--kb", p(&kb)])
            .stdout
            .contains("fn mid(o: &Obs)")
    );
    let exported = d.path().join("copy.json");
    ok(&["kb", "export", "--kb", p(&kb), "-o", p(&exported)]);
    let pruned: serde_json::Value = serde_json::from_str(
        &ok(&["kb", "prune", "--kb", p(&kb), "--below", "0.4", "--json"]).stdout,
    )
    .unwrap();
    assert_eq!(pruned["removed"], 1);
    let imported: serde_json::Value =
        serde_json::from_str(&ok(&["kb", "import", p(&exported), "--kb", p(&kb), "--json"]).stdout)
            .unwrap();
    assert_eq!(imported["added"], 1);
    assert_eq!(imported["merged"], 2);
    std::fs::write(&kb, "{ not a kb").unwrap();
    let o = run(&["kb", "prune", "--kb", p(&kb)]);
    assert_eq!(o.code, 1);
    assert!(
        o.stderr.starts_with("error[kb]:") && o.stderr.contains("left untouched"),
        "{}",
        o.stderr
    );
    assert_eq!(std::fs::read_to_string(&kb).unwrap(), "{ not a kb");
}

fn log_rows(dir: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(dir.join("log.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

#[test]
fn train_writes_log_config_and_policy_and_play_evaluates_it() {
    let d = tmp();
    let out = d.path().join("run");
    let o = ok(&[
        "train",
        "--task",
        "cart-pole",
        "--reward",
        "human",
        "--steps",
        "8192",
        "--envs",
        "32",
        "--seed",
        "3",
        "--out",
        p(&out),
        "--json",
    ]);
    let report: serde_json::Value = serde_json::from_str(&o.stdout).unwrap();
    assert_eq!(report["env_steps"], 8192);
    let rows = log_rows(&out);
    assert_eq!(rows.len(), 2);
    for key in [
        "iteration",
        "env_steps",
        "tps",
        "total_reward",
        "units",
        "losses",
        "approx_kl",
        "clipfrac",
        "explained_variance",
        "fps",
    ] {
        assert!(
            rows[1].get(key).is_some(),
            "log row lacks {key}: {}",
            rows[1]
        );
    }
    // Unit means land under their own names: upright is 1 - angle^2 near 1, the velocity
    // penalties are small negatives, the fail penalty is -2 times the share of failed steps.
    let units = rows[1]["units"].as_object().unwrap();
    let mut names: Vec<&str> = units.keys().map(String::as_str).collect();
    names.sort();
    assert_eq!(
        names,
        [
            "cart_vel_penalty",
            "fail_penalty",
            "pole_vel_penalty",
            "upright_reward"
        ]
    );
    let unit = |n: &str| units[n].as_f64().unwrap();
    assert!((0.9..=1.0).contains(&unit("upright_reward")), "{units:?}");
    assert!((-0.1..0.0).contains(&unit("cart_vel_penalty")), "{units:?}");
    assert!((-0.1..0.0).contains(&unit("pole_vel_penalty")), "{units:?}");
    assert!((-2.0..0.0).contains(&unit("fail_penalty")), "{units:?}");
    // A mean half squared error, and a share of explained variance.
    assert!(rows[1]["losses"]["value"].as_f64().unwrap() > 0.0);
    assert!(rows[1]["explained_variance"].as_f64().unwrap() <= 1.0);
    let cfg: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("config.json")).unwrap()).unwrap();
    assert_eq!(cfg["ppo"]["clip"].as_f64().unwrap(), 0.2f32 as f64);
    let play: serde_json::Value =
        serde_json::from_str(&ok(&["play", p(&out), "--episodes", "3", "--json"]).stdout).unwrap();
    // Cart-pole's TPS is the steps the pole stayed up: whole numbers from 1 to 500, whose mean
    // play reports; deterministic actions make a second play the same.
    let eps: Vec<f64> = play["episodes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert_eq!(eps.len(), 3);
    for e in &eps {
        assert!(e.fract() == 0.0 && (1.0..=500.0).contains(e), "{eps:?}");
    }
    assert_eq!(play["tps"].as_f64().unwrap(), eps.iter().sum::<f64>() / 3.0);
    let replay: serde_json::Value =
        serde_json::from_str(&ok(&["play", p(&out), "--episodes", "3", "--json"]).stdout).unwrap();
    assert_eq!(replay, play);
    assert!(play.get("units").is_none(), "{play}");
    // Scored by a reward (here the human one) as a metric: the same episodes, and the mean per
    // step of its total and every unit.
    let scored_args = [
        "play",
        p(&out),
        "--episodes",
        "3",
        "--reward",
        "human",
        "--native",
    ];
    let scored: serde_json::Value =
        serde_json::from_str(&ok(&[&scored_args[..], &["--json"]].concat()).stdout).unwrap();
    assert_eq!(scored["episodes"], play["episodes"]);
    let units = scored["units"].as_object().unwrap();
    assert_eq!(units.len(), 5, "{units:?}");
    let upright = units["upright_reward"].as_f64().unwrap();
    assert!(upright > 0.0 && upright <= 1.0, "{units:?}");
    // The total is upright_reward less small penalties, or -2 at the failing step.
    let total = units["total"].as_f64().unwrap();
    assert!(total < upright && total > upright - 0.1, "{units:?}");
    let text = ok(&scored_args).stdout;
    assert!(
        text.contains("human, mean per step over the counted episodes:"),
        "{text}"
    );
    assert!(text.contains("upright_reward"), "{text}");
    // Same seed, one thread: the same run, bit for bit (timings aside).
    let again = d.path().join("again");
    ok(&[
        "train",
        "--task",
        "cart-pole",
        "--reward",
        "human",
        "--steps",
        "8192",
        "--envs",
        "32",
        "--seed",
        "3",
        "--out",
        p(&again),
    ]);
    for (a, b) in rows.iter().zip(log_rows(&again)) {
        for key in ["tps", "total_reward", "units", "losses", "approx_kl"] {
            assert_eq!(a[key], b[key], "{key} differs between identical runs");
        }
    }
    assert_eq!(
        std::fs::read(out.join("policy.json")).unwrap(),
        std::fs::read(again.join("policy.json")).unwrap()
    );
    // An existing run is not overwritten unless asked.
    let o = run(&[
        "train",
        "--task",
        "cart-pole",
        "--reward",
        "human",
        "--steps",
        "4096",
        "--out",
        p(&out),
    ]);
    assert_eq!(o.code, 2);
    assert!(
        o.stderr.contains("already holds a training run"),
        "{}",
        o.stderr
    );
    assert_eq!(log_rows(&out).len(), 2, "the old log is intact");
    ok(&[
        "train",
        "--task",
        "cart-pole",
        "--reward",
        "human",
        "--steps",
        "4096",
        "--out",
        p(&out),
        "--force",
    ]);
    assert_eq!(log_rows(&out).len(), 1);
}

#[test]
fn a_reward_that_traps_mid_training_stops_it_cleanly() {
    let d = tmp();
    let src = d.path().join("late_panic.rs");
    // Fine while the pole is near upright; panics once a falling pole passes 0.15 rad.
    std::fs::write(
        &src,
        "pub fn compute_reward(o: &Obs) -> (f32, RewDict) {\n    if o.pole_angle.abs() > 0.15 { panic!(\"pole at {}\", o.pole_angle); }\n    (1.0, rew_dict! { \"alive\" => 1.0 })\n}\n",
    )
    .unwrap();
    let out = d.path().join("run");
    let o = run(&[
        "train",
        "--task",
        "cart-pole",
        "--reward",
        p(&src),
        "--steps",
        "8192",
        "--envs",
        "16",
        "--out",
        p(&out),
    ]);
    assert_eq!(o.code, 1, "{}", o.stderr);
    assert!(
        o.stderr
            .starts_with("error[panic]: training stopped: iteration 1"),
        "{}",
        o.stderr
    );
    assert!(o.stderr.contains("pole at"), "{}", o.stderr);
    assert!(out.join("log.jsonl").exists() && out.join("config.json").exists());
    let o = run(&[
        "train",
        "--task",
        "cart-pole",
        "--reward",
        "human",
        "--envs",
        "0",
    ]);
    assert_eq!(o.code, 2, "{}", o.stderr);
}
