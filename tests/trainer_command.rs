//! A task file's `[trainer]` command trains candidates instead of sdkre's PPO: the tests' own
//! trainer (`tests/gymnasium/trainer.py`, which loads the component with `sdkre.load` and writes
//! through `sdkre.TrainingLog`) under `evolve` and `train`, and each way it can fail (crash, hang,
//! no log, a bad row) as its own categorised error with the tail of its stderr, the loop going on.
//! They need the sdkre package in the interpreter: `tests/pyvenv.sh` (run by `.ci/run`).

use std::path::{Path, PathBuf};

use crate::gymnasium::{file, gym, gym_ok, json, log_rows, python};
use crate::util::{root, tmp};

/// `toy-trainer.toml` and `trainer.py` in `dir`, the command given `extra` arguments and the
/// time limit `timeout`.
fn task_in(dir: &Path, extra: &[&str], timeout: u64) -> PathBuf {
    let src = root().join("tests/gymnasium");
    std::fs::copy(src.join("trainer.py"), dir.join("trainer.py")).unwrap();
    let mut args = String::new();
    for a in extra {
        args.push_str(&format!(", \"{a}\""));
    }
    let text = std::fs::read_to_string(src.join("toy-trainer.toml"))
        .unwrap()
        .replace("\"{seed}\"]", &format!("\"{{seed}}\"{args}]"))
        .replace("timeout_secs = 60", &format!("timeout_secs = {timeout}"));
    let p = dir.join("toy-trainer.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn train(task: &Path, out: &Path) -> crate::util::Out {
    gym(&[
        "train",
        "--task",
        task.to_str().unwrap(),
        "--reward",
        &file("tests/gymnasium/toy-reward.rs"),
        "--steps",
        "640",
        "--out",
        out.to_str().unwrap(),
    ])
}

#[test]
#[ignore = "needs the sdkre package and gymnasium: tests/pyvenv.sh"]
fn a_trainer_command_trains_each_candidate_and_its_log_is_scored() {
    python();
    let d = tmp();
    let task = file("tests/gymnasium/toy-trainer.toml");
    let run = d.path().join("run");
    gym_ok(&[
        "evolve",
        "--task",
        &task,
        "--iterations",
        "2",
        "--samples",
        "2",
        "--train-steps",
        "640",
        "--out",
        run.to_str().unwrap(),
    ]);
    for i in 1..=2 {
        for j in 0..2 {
            let c = run.join(format!("iter_{i:02}/cand_{j:02}"));
            let r = json(&c.join("result.json"));
            assert!(r["error"].is_null(), "{c:?}: {r}");
            // The trainer's TPS is its iteration count: 640 env-steps in batches of 64.
            assert_eq!(r["fitness"].as_f64(), Some(10.0), "{r}");
            assert_eq!(r["env_steps"].as_u64(), Some(640), "{r}");
            assert!(!r["units"].as_array().unwrap().is_empty(), "{r}");
            let out = std::fs::read_to_string(c.join("trainer.out")).unwrap();
            assert!(out.contains("640 steps"), "{out}");
            assert_eq!(log_rows(&c).len(), 10);
        }
    }
    let kb = json(&run.join("kb.json"));
    assert!(
        kb["records"]
            .as_array()
            .unwrap()
            .iter()
            .all(|r| r["task"] == "toy-trainer"),
        "{kb}"
    );
    // Halving cannot stop and resume a command.
    let o = gym(&[
        "evolve",
        "--task",
        &task,
        "--schedule",
        "halving",
        "--out",
        d.path().join("halving").to_str().unwrap(),
    ]);
    assert_eq!(o.code, 1);
    assert!(
        o.stderr.contains("trained by its [trainer] command"),
        "{}",
        o.stderr
    );

    // `sdkre train` runs the command too.
    let out = d.path().join("train");
    let o = train(Path::new(&task), &out);
    assert_eq!(o.code, 0, "{}", o.stderr);
    assert!(
        o.stdout
            .contains("with its trainer command for 640 env-steps"),
        "{}",
        o.stdout
    );
    assert!(out.join("reward.wasm").exists());
    assert_eq!(log_rows(&out).len(), 10);
}

#[test]
#[ignore = "needs the sdkre package and gymnasium: tests/pyvenv.sh"]
fn each_way_a_trainer_fails_is_its_own_error_with_its_stderr_and_the_loop_goes_on() {
    python();
    let d = tmp();
    for (mode, timeout, category, says) in [
        (
            "crash",
            60,
            "trainer-crash",
            "RuntimeError: the trainer crashed on purpose",
        ),
        ("hang", 3, "trainer-timeout", "ran past its limit of 3 s"),
        ("nolog", 60, "trainer-log", "exited without writing"),
        (
            "badrow",
            60,
            "trainer-log",
            "units are not the reward's (missing",
        ),
    ] {
        let dir = d.path().join(mode);
        std::fs::create_dir_all(&dir).unwrap();
        let task = task_in(&dir, &["--mode", mode], timeout);
        let o = train(&task, &dir.join("out"));
        assert_eq!(o.code, 1, "{mode}: {}", o.stderr);
        assert!(
            o.stderr.contains(&format!("error[{category}]")) && o.stderr.contains(says),
            "{mode}: {}",
            o.stderr
        );
        if mode != "badrow" {
            // The tail of its stderr (or that it was empty) is in the message.
            assert!(o.stderr.contains("trainer.err"), "{mode}: {}", o.stderr);
        }
    }
    // In an evolve run a crash is each candidate's error, and the run completes.
    let dir = d.path().join("evolve");
    std::fs::create_dir_all(&dir).unwrap();
    let task = task_in(&dir, &["--mode", "crash"], 60);
    let run = dir.join("run");
    gym_ok(&[
        "evolve",
        "--task",
        task.to_str().unwrap(),
        "--iterations",
        "1",
        "--samples",
        "2",
        "--train-steps",
        "640",
        "--out",
        run.to_str().unwrap(),
    ]);
    for j in 0..2 {
        let r = json(&run.join(format!("iter_01/cand_{j:02}/result.json")));
        assert_eq!(r["error"]["category"], "trainer-crash", "{r}");
        let m = r["error"]["message"].as_str().unwrap();
        assert!(
            m.contains("about to fail") && m.contains("crashed on purpose"),
            "{m}"
        );
    }
    assert!(run.join("summary.json").exists());
}

#[test]
#[ignore = "needs the sdkre package and gymnasium: tests/pyvenv.sh"]
fn compare_retrains_the_best_reward_with_the_trainer_the_search_used() {
    // The toy file has only a [trainer] (no environment sdkre could step): the final figures
    // come from the command too, its TPS the log's last (its iteration count, 640 / 64).
    python();
    let d = tmp();
    let task = file("tests/gymnasium/toy-trainer.toml");
    let out = d.path().join("cmp");
    let o = gym_ok(&[
        "compare",
        "--task",
        &task,
        "--modes",
        "sdkre",
        "--seeds",
        "1",
        "--retrain",
        "2",
        "--iterations",
        "1",
        "--samples",
        "2",
        "--train-steps",
        "640",
        "--out",
        out.to_str().unwrap(),
    ]);
    let run = out.join("sdkre-seed1");
    let f = json(&run.join("final.json"));
    assert_eq!(f["tps"], serde_json::json!([10.0, 10.0]), "{f}");
    for r in 1..=2 {
        let dir = run.join(format!("retrain_{r}"));
        let said = std::fs::read_to_string(dir.join("trainer.out")).unwrap();
        assert!(said.contains("640 steps"), "{said}");
        assert_eq!(log_rows(&dir).len(), 10);
        assert!(
            !dir.join("policy.json").exists(),
            "no PPO policy: the command trained it"
        );
    }
    assert!(o.stdout.contains("| sdkre"), "{}", o.stdout);
}
