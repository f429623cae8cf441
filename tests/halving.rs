//! Successive halving (`[search] schedule = "halving"`): the candidates the rule stops, the
//! trainings that go on continuing exactly as one trained at once, and a run killed between
//! rungs resuming at the right one.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use crate::util::{ok, run, sdkre, tmp};

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(
        &std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display())),
    )
    .unwrap()
}

fn rows(path: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(path.join("log.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// What a row says about learning (not timings).
fn learnt(r: &serde_json::Value) -> (String, String, String, String) {
    (
        r["tps"].to_string(),
        r["total_reward"].to_string(),
        r["losses"].to_string(),
        r["units"].to_string(),
    )
}

/// Four cart-pole candidates, 10 training iterations each at most; rungs at 3, 5 and 10.
fn args(dir: &Path, cfg: &Path) -> Vec<String> {
    [
        "evolve",
        "--task",
        "cart-pole",
        "--iterations",
        "1",
        "--samples",
        "4",
        "--train-steps",
        "40960",
        "--jobs",
        "2",
        "--seed",
        "3",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect()
}

fn cand(dir: &Path, j: u32) -> PathBuf {
    dir.join(format!("iter_01/cand_{j:02}"))
}

#[test]
fn halving_stops_the_candidates_the_rule_says_and_resumes_the_others_exactly() {
    let d = tmp();
    let cfg = d.path().join("run.toml");
    std::fs::write(
        &cfg,
        "[search]\nschedule = \"halving\"\nrungs = [0.25, 0.5, 1.0]\nkeep = 0.5\n",
    )
    .unwrap();
    let whole = d.path().join("whole");
    let o = ok(&args(&whole, &cfg)
        .iter()
        .map(String::as_str)
        .collect::<Vec<_>>());
    assert!(
        o.stdout
            .contains("successive halving: 3 candidate(s) stopped at a rung"),
        "{}",
        o.stdout
    );
    let rungs = json(&whole.join("iter_01/rungs.json"));
    assert_eq!(rungs["done"], 3);
    assert_eq!(rungs["until"], serde_json::json!([3, 5, 10]));
    // At each rung the best half by TPS goes on: 4 -> 2 -> 1.
    let tps_at = |rung: u64| -> Vec<(u32, f64)> {
        rungs["tps"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|t| t[0] == rung)
            .map(|t| (t[1].as_u64().unwrap() as u32, t[2].as_f64().unwrap()))
            .collect()
    };
    let mut going_on: Vec<u32> = (0..4).collect();
    for (rung, kept) in [(1u64, 2usize), (2, 1)] {
        let mut at = tps_at(rung);
        assert_eq!(at.len(), going_on.len(), "rung {rung}: {at:?}");
        at.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
        let (keep, stop) = at.split_at(kept);
        for (j, _) in stop {
            let r = json(&cand(&whole, *j).join("result.json"));
            assert_eq!(r["stopped_at_rung"], rung, "candidate {j}: {r}");
            assert_eq!(
                rows(&cand(&whole, *j)).len() as u64,
                [3, 5][rung as usize - 1]
            );
            assert!(r["fitness"].as_f64().is_some() && !r["units"].as_array().unwrap().is_empty());
        }
        going_on = keep.iter().map(|(j, _)| *j).collect();
    }
    let winner = going_on[0];
    let r = json(&cand(&whole, winner).join("result.json"));
    assert!(r["stopped_at_rung"].is_null(), "{r}");
    let record = json(&whole.join("iter_01/record.json"));
    assert_eq!(
        record["best_candidate"], winner,
        "the best is of the full budget: {record}"
    );
    assert_eq!(record["stopped"], 3);
    assert_eq!(
        record["env_steps"].as_u64().unwrap(),
        (3 + 3 + 5 + 10) * 4096,
        "two candidates to 3 iterations, one to 5, one to 10"
    );
    // The report lists every candidate with the rung it stopped at.
    ok(&["report", whole.to_str().unwrap()]);
    let html = std::fs::read_to_string(whole.join("report/report.html")).unwrap();
    assert!(html.contains("Candidates") && html.contains("3 candidate(s) stopped at a rung"));
    assert_eq!(
        html.matches("stopped after rung 1").count(),
        2,
        "two stop at the first rung"
    );
    assert_eq!(html.matches("stopped after rung 2").count(), 1);
    assert!(html.contains(&format!("{winner} (best)")));

    // The winner's training, advanced rung by rung, is the training of its reward at once.
    let cdir = cand(&whole, winner);
    let at_once = d.path().join("at-once");
    let mut train_cfg = json(&cdir.join("config.json"));
    train_cfg.as_object_mut().unwrap().remove("reward");
    let train_cfg_path = d.path().join("train.json");
    std::fs::write(&train_cfg_path, train_cfg.to_string()).unwrap();
    ok(&[
        "train",
        "--task",
        "cart-pole",
        "--reward",
        cdir.join("reward.wasm").to_str().unwrap(),
        "--config",
        train_cfg_path.to_str().unwrap(),
        "--out",
        at_once.to_str().unwrap(),
    ]);
    let a: Vec<_> = rows(&cdir).iter().map(learnt).collect();
    let b: Vec<_> = rows(&at_once).iter().map(learnt).collect();
    assert_eq!(a.len(), 10);
    assert_eq!(a, b, "the same rows as an uninterrupted training");

    // The same run killed with SIGKILL once the first rung is done, then resumed.
    let cut = d.path().join("cut");
    let mut child = sdkre()
        .args(args(&cut, &cfg))
        .stderr(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while !cut.join("iter_01/rungs.json").exists() {
        assert!(
            start.elapsed() < Duration::from_secs(300),
            "no rung finished"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let at_kill = json(&cut.join("iter_01/rungs.json"));
    assert!(
        at_kill["done"].as_u64().unwrap() < 3 && !cut.join("iter_01/record.json").exists(),
        "the run was killed too late to test resuming: {at_kill}"
    );
    let done_at_kill = at_kill["done"].as_u64().unwrap();
    let stopped: Vec<(PathBuf, Vec<u8>)> = (0..4)
        .map(|j| cand(&cut, j).join("result.json"))
        .filter(|p| p.exists())
        .map(|p| (p.clone(), std::fs::read(&p).unwrap()))
        .collect();
    assert!(!stopped.is_empty(), "the first rung stopped two candidates");
    ok(&["evolve", "--resume", cut.to_str().unwrap()]);
    for (p, bytes) in stopped {
        assert_eq!(
            std::fs::read(&p).unwrap(),
            bytes,
            "{} was redone",
            p.display()
        );
    }
    let after = json(&cut.join("iter_01/rungs.json"));
    assert_eq!(after["done"], 3);
    // The rungs before the kill are as the uninterrupted run had them, so the same candidates
    // went on; the survivors' rows up to the rung done at the kill are the uninterrupted ones.
    let upto = |v: &serde_json::Value, n: u64| -> Vec<serde_json::Value> {
        v["tps"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|t| t[0].as_u64().unwrap() <= n)
            .cloned()
            .collect()
    };
    assert_eq!(upto(&after, done_at_kill), upto(&rungs, done_at_kill));
    let until = [3usize, 5, 10][done_at_kill as usize - 1];
    for j in at_kill["alive"].as_array().unwrap() {
        let j = j.as_u64().unwrap() as u32;
        let resumed: Vec<_> = rows(&cand(&cut, j)).iter().map(learnt).collect();
        let whole_rows: Vec<_> = rows(&cand(&whole, j)).iter().map(learnt).collect();
        assert_eq!(resumed.len(), whole_rows.len());
        assert_eq!(resumed[..until], whole_rows[..until], "candidate {j}");
    }
    assert_eq!(json(&cut.join("summary.json"))["finished"], true);

    // A resume whose going-on candidate has a checkpoint that cannot be read trains it again
    // from zero, and says so in its result, not in silence.
    let dmg = d.path().join("damaged");
    let cp = std::process::Command::new("cp")
        .args(["-a", whole.to_str().unwrap(), dmg.to_str().unwrap()])
        .status()
        .unwrap();
    assert!(cp.success());
    let mut first = tps_at(1);
    first.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
    let alive: Vec<u32> = first[..2].iter().map(|(j, _)| *j).collect();
    let mut r1 = rungs.clone();
    r1["done"] = 1.into();
    r1["alive"] = serde_json::json!(alive);
    r1["tps"] = serde_json::json!(upto(&rungs, 1));
    std::fs::write(dmg.join("iter_01/rungs.json"), r1.to_string()).unwrap();
    for f in ["iter_01/record.json", "summary.json"] {
        std::fs::remove_file(dmg.join(f)).unwrap();
    }
    for j in &alive {
        std::fs::remove_file(cand(&dmg, *j).join("result.json")).unwrap();
    }
    std::fs::write(cand(&dmg, alive[0]).join("state.json"), "{").unwrap();
    let o = ok(&["evolve", "--resume", dmg.to_str().unwrap()]);
    assert!(o.stderr.contains("could not be read"), "{}", o.stderr);
    let warned = |j: u32| {
        json(&cand(&dmg, j).join("result.json"))["warnings"]
            .as_array()
            .is_some_and(|ws| ws.iter().any(|w| w["category"] == "checkpoint"))
    };
    assert!(warned(alive[0]), "the damaged checkpoint is in its result");
    assert!(!warned(alive[1]), "the sound one resumed without a word");
    assert_eq!(json(&dmg.join("summary.json"))["finished"], true);
}

#[test]
fn compare_sets_full_and_halving_searches_side_by_side() {
    let d = tmp();
    let out = d.path().join("cmp");
    let o = ok(&[
        "compare",
        "--task",
        "cart-pole",
        "--modes",
        "sdkre",
        "--schedule",
        "full,halving",
        "--seeds",
        "1",
        "--retrain",
        "1",
        "--episodes",
        "2",
        "--iterations",
        "1",
        "--samples",
        "4",
        "--train-steps",
        "16384",
        "--out",
        out.to_str().unwrap(),
    ]);
    let table = std::fs::read_to_string(out.join("table.md")).unwrap();
    assert!(
        table.contains("| sdkre | 1 |") && table.contains("| sdkre+halving | 1 |"),
        "{table}\n{}",
        o.stdout
    );
    let full = json(&out.join("sdkre-seed1/iter_01/record.json"));
    let halving = json(&out.join("sdkre-halving-seed1/iter_01/record.json"));
    assert_eq!(full["stopped"], 0);
    assert_eq!(halving["stopped"], 3, "4 -> 2 -> 1 over the default rungs");
    assert!(halving["env_steps"].as_u64() < full["env_steps"].as_u64());
    // A mode that names its schedule and --schedule together are refused.
    let e = run(&[
        "compare",
        "--task",
        "cart-pole",
        "--modes",
        "sdkre+halving",
        "--schedule",
        "full",
        "--out",
        d.path().join("x").to_str().unwrap(),
    ]);
    assert_eq!(e.code, 2, "a usage error: {}", e.stderr);
    assert!(e.stderr.contains("use one or the other"), "{}", e.stderr);
}
