//! `sdkre compare` on a tiny budget: two modes x two seeds, the three tables, and a resumed
//! comparison that finishes only what was missing.

use crate::util::{ok, run, tmp};

#[test]
fn compare_writes_the_tables_and_a_resume_finishes_only_what_is_missing() {
    let d = tmp();
    let out = d.path().join("cmp");
    let args = [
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
        "4096",
        "--envs",
        "32",
        "--retrain",
        "1",
        "--episodes",
        "2",
        "--out",
        out.to_str().unwrap(),
    ];
    let first = ok(&args);
    assert!(first.stdout.contains("| sdkre | 2 |"), "{}", first.stdout);
    let rows: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("table.json")).unwrap()).unwrap();
    let rows = rows.as_array().unwrap();
    assert_eq!(rows.len(), 2);
    assert_eq!(rows[0]["mode"], "sdkre");
    assert_eq!(rows[1]["mode"], "human");
    for r in rows {
        assert_eq!(r["n"], 2, "{r}");
        assert_eq!(r["values"].as_array().unwrap().len(), 2);
    }
    assert!(rows[0]["vs_sdkre"].is_null());
    // The correlation with the human reward on visited states: exactly 1 for the human reward
    // itself, a correlation for SD-KRE's rewards.
    let r_human = rows[1]["corr_human"].as_f64().unwrap();
    assert!((r_human - 1.0).abs() < 1e-9, "{r_human}");
    let r_sdkre = rows[0]["corr_human"].as_f64().unwrap();
    assert!((-1.0..=1.0).contains(&r_sdkre), "{r_sdkre}");
    assert!(
        out.join("sdkre-seed1/retrain_1/log.jsonl").exists(),
        "retrainings keep their logs"
    );
    let csv = std::fs::read_to_string(out.join("table.csv")).unwrap();
    assert_eq!(csv.lines().count(), 3, "{csv}");
    assert!(
        csv.starts_with(
            "mode,n,mean,std,t_vs_sdkre,df_vs_sdkre,p_vs_sdkre,corr_human,normalized\n"
        )
    );
    assert!(
        std::fs::read_to_string(out.join("table.md"))
            .unwrap()
            .contains("| human | 2 |")
    );
    // Each run's figure is a retraining, seeded apart from the search.
    let f: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("sdkre-seed1/final.json")).unwrap())
            .unwrap();
    assert_eq!(f["tps"].as_array().unwrap().len(), 1);
    // Fig. 5's curve: one correlation per loop iteration, of that iteration's best candidate;
    // the human mode's candidates are the human reward, so its r is 1.
    let by_it = f["corr_by_iteration"].as_array().unwrap();
    assert_eq!(by_it.len(), 1, "{f}");
    assert!((-1.0..=1.0).contains(&by_it[0].as_f64().unwrap()), "{f}");
    let h: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("human-seed2/final.json")).unwrap())
            .unwrap();
    let r = h["corr_by_iteration"][0].as_f64().unwrap();
    assert!((r - 1.0).abs() < 1e-9, "{h}");

    // A crash mid-comparison: one run's search and figure are gone.
    let kept = std::fs::read_to_string(out.join("sdkre-seed1/final.json")).unwrap();
    std::fs::remove_file(out.join("human-seed2/summary.json")).unwrap();
    std::fs::remove_file(out.join("human-seed2/final.json")).unwrap();
    let again = ok(&["compare", "--resume", out.to_str().unwrap()]);
    assert!(
        again
            .stderr
            .contains("sdkre seed 1: search finished before, kept"),
        "{}",
        again.stderr
    );
    assert!(
        again.stderr.contains("human seed 2: resuming the search"),
        "{}",
        again.stderr
    );
    assert_eq!(
        again.stderr.matches("retraining").count(),
        1,
        "only the missing figure is made again: {}",
        again.stderr
    );
    assert_eq!(
        std::fs::read_to_string(out.join("sdkre-seed1/final.json")).unwrap(),
        kept
    );
    assert!(out.join("human-seed2/final.json").exists());

    // A figure that cannot be read is made again, and said so.
    std::fs::write(out.join("human-seed2/final.json"), "{\"tps\": [1.0").unwrap();
    let again = ok(&["compare", "--resume", out.to_str().unwrap()]);
    assert!(
        again.stderr.contains("human seed 2: ")
            && again.stderr.contains("final.json cannot be read")
            && again.stderr.matches("retraining").count() == 1,
        "{}",
        again.stderr
    );
    let f: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("human-seed2/final.json")).unwrap())
            .unwrap();
    assert!(f["tps"].is_array(), "{f}");

    // The same directory cannot start a second comparison; an unknown mode is refused.
    assert_eq!(run(&args).code, 2);
    let bad = run(&["compare", "--task", "cart-pole", "--modes", "sdkre,fancy"]);
    assert!(
        bad.stderr.contains("unknown mode `fancy`"),
        "{}",
        bad.stderr
    );
}

#[test]
fn a_comparison_under_a_relative_directory_finds_its_best_rewards() {
    let d = tmp();
    let o = crate::util::sdkre()
        .current_dir(d.path())
        .args([
            "compare",
            "--task",
            "cart-pole",
            "--modes",
            "sdkre",
            "--seeds",
            "1",
            "--iterations",
            "1",
            "--samples",
            "1",
            "--train-steps",
            "4096",
            "--envs",
            "32",
            "--retrain",
            "1",
            "--episodes",
            "1",
            "--out",
            "runs/cmp",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(d.path().join("runs/cmp/table.md").exists());
}

#[test]
fn compare_with_the_sparse_baseline_gives_each_mode_a_human_normalised_score() {
    let d = tmp();
    let out = d.path().join("cmp");
    let o = ok(&[
        "compare",
        "--task",
        "cart-pole",
        "--modes",
        "sdkre,eureka,human,sparse",
        "--seeds",
        "2",
        "--iterations",
        "1",
        "--samples",
        "2",
        "--train-steps",
        "8192",
        "--envs",
        "32",
        "--retrain",
        "1",
        "--episodes",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]);
    let rows: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("table.json")).unwrap()).unwrap();
    let rows = rows.as_array().unwrap();
    let mean = |m: &str| {
        rows.iter().find(|r| r["mode"] == m).unwrap()["mean"]
            .as_f64()
            .unwrap()
    };
    let (human, sparse) = (mean("human"), mean("sparse"));
    // The sparse run trained the task's own signal: its reply is the sparse source.
    let reply = std::fs::read_to_string(out.join("sparse-seed1/iter_01/cand_00/reply.md")).unwrap();
    assert!(reply.contains("\"step\" => step"), "{reply}");
    for r in rows {
        let want = ((human - sparse).abs() > 0.0)
            .then(|| (r["mean"].as_f64().unwrap() - sparse) / (human - sparse).abs());
        match want {
            Some(w) => {
                let got = r["normalized"].as_f64().unwrap();
                assert!((got - w).abs() < 1e-12, "{r}: {got} vs {w}");
            }
            None => assert!(r["normalized"].is_null(), "{r}"),
        }
    }
    if (human - sparse).abs() > 0.0 {
        assert!(o.stdout.contains("norm."), "{}", o.stdout);
    }
}

#[test]
fn every_built_in_tasks_sparse_reward_compiles_and_pays_what_its_tps_counts() {
    use sdkre::reward::{RewardFn, RewardOutput};
    for task in sdkre_tasks::names() {
        let src = sdkre::evolve::compare::sparse::source(task).unwrap();
        let plugin = crate::util::plugin(src, task);
        let rows = crate::util::rollout_rows(task, 4, 3, 1).pop().unwrap();
        let mut out = RewardOutput::default();
        plugin.instance().compute(&rows, 4, &mut out).unwrap();
        assert_eq!(out.total.len(), 4, "{task}");
        assert!(
            out.total.iter().all(|v| v.is_finite()),
            "{task}: {:?}",
            out.total
        );
        if task == "cart-pole" || task == "ball-balance" {
            assert_eq!(out.total, [1.0; 4], "{task}: one per step");
        }
    }
}
