//! Gymnasium environments as tasks, through the `sdkre` binary: Gymnasium's MuJoCo
//! InvertedPendulum-v5 from `examples/gymnasium/` under `evolve` (offline proposer) and `train`,
//! and the test environment `tests/gymnasium/toy.py` for what sdkre sends and reads (scaled
//! actions, `info` fields, an `info` TPS and its aggregation) and for each refusal and failure.
//! They need an interpreter with `gymnasium[mujoco]` and the sdkre package: `SDKRE_PYTHON`, or
//! the venv that `tests/pyvenv.sh` makes (`.ci/run` runs it, then these with `--ignored`).

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::util::{Out, root, sdkre, tmp};

pub fn python() -> PathBuf {
    let p = std::env::var_os("SDKRE_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| root().join("target/pyvenv/bin/python"));
    let ready = Command::new(&p)
        .args(["-c", "import gymnasium, mujoco"])
        .status()
        .is_ok_and(|s| s.success());
    assert!(
        ready,
        "{} cannot import gymnasium and mujoco: run tests/pyvenv.sh (or set SDKRE_PYTHON)",
        p.display()
    );
    p
}

pub fn gym(args: &[&str]) -> Out {
    let o = sdkre()
        .env("SDKRE_PYTHON", python())
        .args(args)
        .output()
        .expect("run sdkre");
    Out {
        code: o.status.code().unwrap_or(-1),
        stdout: String::from_utf8_lossy(&o.stdout).into(),
        stderr: String::from_utf8_lossy(&o.stderr).into(),
    }
}

pub fn gym_ok(args: &[&str]) -> Out {
    let o = gym(args);
    assert_eq!(
        o.code, 0,
        "sdkre {args:?} failed\nstdout:\n{}\nstderr:\n{}",
        o.stdout, o.stderr
    );
    o
}

pub fn file(rel: &str) -> String {
    root().join(rel).display().to_string()
}

pub fn json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{p:?}: {e}")))
        .unwrap()
}

pub fn log_rows(dir: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(dir.join("log.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

#[test]
#[ignore = "needs gymnasium[mujoco]: tests/pyvenv.sh"]
fn evolve_on_gymnasiums_inverted_pendulum_trains_scores_and_fills_the_kb() {
    let d = tmp();
    let out = d.path().join("run");
    let task = file("examples/gymnasium/inverted-pendulum.toml");
    let o = gym_ok(&[
        "evolve",
        "--task",
        &task,
        "--iterations",
        "2",
        "--samples",
        "2",
        "--train-steps",
        "8192",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.stdout.contains("best TPS"), "{}", o.stdout);
    for i in 1..=2 {
        for j in 0..2 {
            let c = out.join(format!("iter_{i:02}/cand_{j:02}"));
            let r = json(&c.join("result.json"));
            assert!(r["error"].is_null(), "{c:?}: {r}");
            let f = r["fitness"].as_f64().unwrap();
            // Episodes of a barely trained policy: more than a step, at most 1000.
            assert!(f > 1.0 && f <= 1000.0, "{c:?}: {f}");
            assert!(!r["units"].as_array().unwrap().is_empty(), "{r}");
            let rows = log_rows(&c);
            assert!(!rows.is_empty());
            assert!(
                rows[0]["units"].as_object().unwrap().len() >= 2,
                "{}",
                rows[0]
            );
        }
    }
    let kb = json(&out.join("kb.json"));
    let records = kb["records"].as_array().unwrap();
    assert!(!records.is_empty());
    assert!(
        records.iter().all(|r| r["task"] == "inverted-pendulum"),
        "{kb}"
    );
    assert!(
        records
            .iter()
            .all(|r| r["mean"]["score"].as_f64().is_some()),
        "{kb}"
    );
    let cfg = json(&out.join("config.json"));
    assert!(
        cfg["run_id"]
            .as_str()
            .unwrap()
            .starts_with("inverted-pendulum-"),
        "{cfg}"
    );
}

#[test]
#[ignore = "needs gymnasium[mujoco]: tests/pyvenv.sh"]
fn sdkres_ppo_balances_the_inverted_pendulum_past_gymnasiums_threshold_in_300k_steps() {
    let d = tmp();
    let out = d.path().join("train");
    let o = gym_ok(&[
        "train",
        "--task",
        &file("examples/gymnasium/inverted-pendulum.toml"),
        "--reward",
        &file("examples/gymnasium/inverted-pendulum-reward.rs"),
        "--steps",
        "300000",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]);
    let report: serde_json::Value = serde_json::from_str(&o.stdout).unwrap();
    let tps = report["final_tps"].as_f64().unwrap();
    // InvertedPendulum-v5 is registered with reward_threshold 950 (of at most 1000 steps).
    assert!(tps >= 950.0, "TPS {tps}: {}", o.stdout);
    let play = gym_ok(&["play", out.to_str().unwrap(), "--episodes", "4", "--json"]);
    let p: serde_json::Value = serde_json::from_str(&play.stdout).unwrap();
    assert!(p["tps"].as_f64().unwrap() >= 950.0, "{p}");
}

#[test]
#[ignore = "needs gymnasium[mujoco]: tests/pyvenv.sh"]
fn the_reward_row_holds_the_fields_info_and_the_action_the_env_got_scaled() {
    let d = tmp();
    let out = d.path().join("toy");
    gym_ok(&[
        "train",
        "--task",
        &file("tests/gymnasium/toy.toml"),
        "--reward",
        &file("tests/gymnasium/toy-reward.rs"),
        "--steps",
        "4096",
        "--envs",
        "4",
        "--threads",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]);
    for row in log_rows(&out) {
        let u = &row["units"];
        // info["secret"] is 2.5 at every step.
        assert_eq!(u["secret_unit"].as_f64(), Some(2.5), "{row}");
        // The environment got the action scaled from [-1, 1] to its bounds [-2, 2].
        let (applied, action) = (
            u["applied_unit"].as_f64().unwrap(),
            u["action_unit"].as_f64().unwrap(),
        );
        assert!(action != 0.0);
        assert!(
            (applied - 2.0 * action).abs() < 1e-6 * action.abs().max(1.0),
            "{row}"
        );
        // The TPS is the largest info["score"] (the step count) of 10-step episodes.
        assert_eq!(row["tps"].as_f64(), Some(10.0), "{row}");
    }
}

#[test]
#[ignore = "needs gymnasium[mujoco]: tests/pyvenv.sh"]
fn the_tps_aggregates_the_episode_as_the_file_says() {
    let d = tmp();
    let base = std::fs::read_to_string(root().join("tests/gymnasium/toy.toml")).unwrap();
    // Episodes of 10 steps with score 1, 2, ..., 10.
    for (agg, want) in [("sum", 55.0), ("mean", 5.5), ("last", 10.0), ("max", 10.0)] {
        let f = d.path().join(format!("toy-{agg}.toml"));
        let text = base
            .replace("agg = \"max\"", &format!("agg = \"{agg}\""))
            .replace(
                "make = \"toy:make\"",
                &format!("make = \"toy:make\"\npython = \"{}\"", python().display()),
            );
        std::fs::write(&f, text).unwrap();
        std::fs::copy(
            root().join("tests/gymnasium/toy.py"),
            d.path().join("toy.py"),
        )
        .unwrap();
        let out = d.path().join(agg);
        gym_ok(&[
            "train",
            "--task",
            f.to_str().unwrap(),
            "--reward",
            &file("tests/gymnasium/toy-reward.rs"),
            "--steps",
            "2048",
            "--envs",
            "2",
            "--out",
            out.to_str().unwrap(),
        ]);
        let rows = log_rows(&out);
        assert_eq!(rows.last().unwrap()["tps"].as_f64(), Some(want), "{agg}");
    }
}

#[test]
#[ignore = "needs gymnasium[mujoco]: tests/pyvenv.sh"]
fn a_file_that_does_not_match_its_environment_is_refused_before_training() {
    let d = tmp();
    let out = d.path().join("narrow");
    let o = gym(&[
        "train",
        "--task",
        &file("tests/gymnasium/toy-narrow.toml"),
        "--reward",
        &file("tests/gymnasium/toy-reward.rs"),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.code, 1, "{}", o.stderr);
    assert!(
        o.stderr.contains("error[task]")
            && o.stderr.contains(
                "the environment observes 4 values (shape [4]); the [[obs]] fields describe 3"
            ),
        "{}",
        o.stderr
    );
    assert!(!out.join("log.jsonl").exists());
    // evolve refuses it before any candidate.
    let run = d.path().join("run");
    let o = gym(&[
        "evolve",
        "--task",
        &file("tests/gymnasium/toy-narrow.toml"),
        "--out",
        run.to_str().unwrap(),
    ]);
    assert_eq!(o.code, 1, "{}", o.stderr);
    assert!(o.stderr.contains("observes 4 values"), "{}", o.stderr);
    assert!(!run.join("iter_01").exists());
    // An interpreter that is not there is named.
    let o = sdkre()
        .env("SDKRE_PYTHON", "/nonexistent/python")
        .args(["train", "--task", &file("tests/gymnasium/toy.toml")])
        .args(["--reward", &file("tests/gymnasium/toy-reward.rs"), "--out"])
        .arg(d.path().join("nopy"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("cannot start the Python interpreter `/nonexistent/python`")
            && err.contains("SDKRE_PYTHON"),
        "{err}"
    );
    // An id gymnasium does not know.
    let f = d.path().join("unknown.toml");
    std::fs::write(
        &f,
        std::fs::read_to_string(root().join("examples/gymnasium/inverted-pendulum.toml"))
            .unwrap()
            .replace("InvertedPendulum-v5", "NoSuchEnv-v9"),
    )
    .unwrap();
    let o = gym(&[
        "train",
        "--task",
        f.to_str().unwrap(),
        "--reward",
        &file("examples/gymnasium/inverted-pendulum-reward.rs"),
        "--out",
        d.path().join("unknown").to_str().unwrap(),
    ]);
    assert!(
        o.stderr.contains("the environment could not be made") && o.stderr.contains("NoSuchEnv"),
        "{}",
        o.stderr
    );
    // Infinite action bounds (JSON has no infinities: the worker sends null) are the README's
    // rule, not a protocol error.
    let o = gym(&[
        "train",
        "--task",
        &file("tests/gymnasium/toy-unbounded.toml"),
        "--reward",
        &file("tests/gymnasium/toy-reward.rs"),
        "--out",
        d.path().join("unbounded").to_str().unwrap(),
    ]);
    assert_eq!(o.code, 1, "{}", o.stderr);
    assert!(
        o.stderr.contains("error[task]")
            && o.stderr.contains("action 0's bounds are [-inf, inf]")
            && o.stderr.contains("RescaleAction"),
        "{}",
        o.stderr
    );
}

#[test]
#[ignore = "needs gymnasium[mujoco]: tests/pyvenv.sh"]
fn an_environment_that_raises_is_the_candidates_error_and_the_run_goes_on() {
    let d = tmp();
    let out = d.path().join("train");
    let o = gym(&[
        "train",
        "--task",
        &file("tests/gymnasium/toy-fails.toml"),
        "--reward",
        &file("tests/gymnasium/toy-reward.rs"),
        "--envs",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.code, 1);
    assert!(
        o.stderr.contains("error[task]")
            && o.stderr
                .contains("the environment failed while stepping: RuntimeError: boom at step 30"),
        "{}",
        o.stderr
    );
    let run = d.path().join("run");
    let o = gym_ok(&[
        "evolve",
        "--task",
        &file("tests/gymnasium/toy-fails.toml"),
        "--iterations",
        "1",
        "--samples",
        "2",
        "--out",
        run.to_str().unwrap(),
    ]);
    for j in 0..2 {
        let r = json(&run.join(format!("iter_01/cand_{j:02}/result.json")));
        assert_eq!(r["error"]["stage"], "train", "{r}");
        assert!(
            r["error"]["message"]
                .as_str()
                .unwrap()
                .contains("boom at step 30"),
            "{r}"
        );
    }
    assert!(run.join("summary.json").exists(), "{}", o.stderr);
}

#[test]
#[ignore = "needs gymnasium[mujoco]: tests/pyvenv.sh"]
fn a_gymnasium_tasks_bank_is_recorded_through_its_worker_and_screens_a_reward() {
    let d = tmp();
    let bank = d.path().join("ip.bank");
    let task = file("examples/gymnasium/inverted-pendulum.toml");
    let reward = file("examples/gymnasium/inverted-pendulum-reward.rs");
    let b = bank.to_str().unwrap();
    let built = gym_ok(&[
        "bank",
        "build",
        "--task",
        &task,
        "--reward",
        &reward,
        "--train-steps",
        "20000",
        "--episodes",
        "2",
        "--out",
        b,
        "--json",
    ]);
    let h: serde_json::Value = serde_json::from_str(&built.stdout).unwrap();
    let eps = h["episodes"].as_array().unwrap();
    assert_eq!(eps.len(), 12, "{h}");
    assert!(
        eps.iter()
            .any(|e| e["source"] == "inverted-pendulum-reward@100%"),
        "{h}"
    );
    // TPS is the environment's reward summed, 1 a step and 0 on the step that fails (v5): an
    // episode's steps, or one less when it failed.
    for e in eps {
        let (tps, steps) = (e["tps"].as_f64().unwrap(), e["steps"].as_f64().unwrap());
        assert!(tps == steps || tps == steps - 1.0, "{e}");
    }
    let v = gym_ok(&["screen", &reward, "--task", &task, "--bank", b, "--json"]);
    let v: serde_json::Value = serde_json::from_str(&v.stdout).unwrap();
    assert_eq!(v["episodes"].as_array().unwrap().len(), 12, "{v}");
    assert!(v["spearman"].as_f64().unwrap() > 0.5, "{v}");
}
