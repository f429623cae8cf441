//! `--executor slurm` against a real single-node Slurm (`tests/slurm/up.sh` starts one; `.ci/run`
//! does, then runs these with `--ignored`): the same per-candidate fitness as the local
//! executor, a cancelled job as the candidate's `executor` error, and `kill -9` of `evolve`
//! followed by `--resume` re-attaching to the jobs instead of submitting them again.

use std::path::Path;
use std::process::Command;

use crate::run_lock::{holder_pid, results, signal, spawn, wait_for};
use crate::util::{ok, run, tmp};

fn json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{p:?}: {e}")))
        .unwrap()
}

fn fitness(dir: &Path, j: u32) -> Option<f64> {
    json(&dir.join(format!("iter_01/cand_{j:02}/result.json")))["fitness"].as_f64()
}

fn job_id(dir: &Path, j: u32) -> Option<String> {
    let p = dir.join(format!("iter_01/cand_{j:02}/slurm.json"));
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(p).ok()?).ok()?;
    v["job_id"].as_str().map(String::from)
}

fn submissions(dir: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(dir.join("jobs.jsonl"))
        .unwrap_or_default()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

fn evolve_args<'a>(dir: &'a str, steps: &'a str, executor: &'a str) -> Vec<&'a str> {
    vec![
        "evolve",
        "--task",
        "cart-pole",
        "--iterations",
        "1",
        "--samples",
        "2",
        "--seed",
        "7",
        "--train-steps",
        steps,
        "--executor",
        executor,
        "--out",
        dir,
    ]
}

#[test]
#[ignore = "needs a Slurm cluster: tests/slurm/up.sh"]
fn slurm_jobs_give_the_fitness_the_local_executor_gives() {
    let d = tmp();
    let (local, slurm) = (d.path().join("local"), d.path().join("slurm"));
    ok(&evolve_args(local.to_str().unwrap(), "20000", "local"));
    let out = ok(&evolve_args(slurm.to_str().unwrap(), "20000", "slurm"));
    assert!(
        out.stderr.contains("submitted as Slurm job"),
        "{}",
        out.stderr
    );
    for j in 0..2 {
        let (l, s) = (fitness(&local, j), fitness(&slurm, j));
        assert!(l.is_some(), "candidate {j} trained locally");
        assert_eq!(l, s, "candidate {j}: local {l:?}, slurm {s:?}");
        assert!(
            job_id(&slurm, j).is_some(),
            "candidate {j}'s job id is recorded"
        );
        assert!(
            slurm
                .join(format!("iter_01/cand_{j:02}/slurm.err"))
                .exists()
        );
    }
    assert_eq!(submissions(&slurm).len(), 2);
    assert!(!local.join("jobs.jsonl").exists());
}

#[test]
#[ignore = "needs a Slurm cluster: tests/slurm/up.sh"]
fn a_cancelled_job_is_the_candidates_executor_error_and_the_run_completes() {
    let d = tmp();
    let dir = d.path().join("run");
    let dir_s = dir.to_str().unwrap();
    let mut child = spawn(
        &evolve_args(dir_s, "2000000", "slurm"),
        &d.path().join("log"),
    );
    wait_for("candidate 0's job", || job_id(&dir, 0).is_some());
    let id = job_id(&dir, 0).unwrap();
    assert!(Command::new("scancel").arg(&id).status().unwrap().success());
    // Candidate 1 trains on: stop it early too, but by cancelling it after the first is
    // recorded, so the run ends in reasonable time with one executor error of each kind.
    wait_for("candidate 0's result", || results(&dir, 1) == 1);
    let id1 = job_id(&dir, 1).unwrap();
    assert!(
        Command::new("scancel")
            .arg(&id1)
            .status()
            .unwrap()
            .success()
    );
    let st = child.wait().unwrap();
    let log = std::fs::read_to_string(d.path().join("log")).unwrap();
    assert!(st.success(), "{log}");
    for (j, id) in [(0, id), (1, id1)] {
        let r = json(&dir.join(format!("iter_01/cand_{j:02}/result.json")));
        assert_eq!(r["error"]["category"], "executor", "{r}");
        assert_eq!(r["error"]["stage"], "executor", "{r}");
        let msg = r["error"]["message"].as_str().unwrap();
        assert!(
            msg.starts_with(&format!("Slurm job {id} ended CANCELLED")),
            "{msg}"
        );
    }
    assert!(
        log.contains("failed at executor with error[executor]"),
        "{log}"
    );
    assert!(dir.join("summary.json").exists());
}

#[test]
#[ignore = "needs a Slurm cluster: tests/slurm/up.sh"]
fn kill_9_of_evolve_then_resume_reattaches_to_its_jobs_and_trains_nothing_twice() {
    let d = tmp();
    let dir = d.path().join("run");
    let dir_s = dir.to_str().unwrap();
    let mut child = spawn(
        &evolve_args(dir_s, "300000", "slurm"),
        &d.path().join("log"),
    );
    wait_for("both jobs", || {
        job_id(&dir, 0).is_some() && job_id(&dir, 1).is_some()
    });
    assert_eq!(holder_pid(&dir), Some(child.id()));
    // A second writer on a run whose candidates are on the cluster is refused too.
    let busy = run(&["evolve", "--resume", dir_s]);
    assert_eq!(busy.code, 1);
    assert!(busy.stderr.contains("error[busy]"), "{}", busy.stderr);

    signal(&child, "-KILL");
    child.wait().unwrap();
    let ids = (job_id(&dir, 0).unwrap(), job_id(&dir, 1).unwrap());
    let resumed = ok(&["evolve", "--resume", dir_s]);
    assert!(
        resumed.stderr.contains("took over the lock of pid"),
        "{}",
        resumed.stderr
    );
    // Each job was either still running (re-attached) or had finished while nobody watched.
    let reattached = resumed.stderr.matches("re-attached to Slurm job").count();
    assert!(reattached <= 2, "{}", resumed.stderr);
    assert!(
        !resumed.stderr.contains("submitted as Slurm job"),
        "{}",
        resumed.stderr
    );
    let subs = submissions(&dir);
    assert_eq!(subs.len(), 2, "one submission per candidate: {subs:?}");
    assert_eq!((job_id(&dir, 0).unwrap(), job_id(&dir, 1).unwrap()), ids);
    for j in 0..2 {
        assert!(fitness(&dir, j).is_some(), "candidate {j} trained");
    }
    assert!(dir.join("summary.json").exists());
}

#[test]
#[ignore = "needs a Slurm cluster: tests/slurm/up.sh"]
fn ctrl_c_cancels_the_runs_jobs_and_a_resume_submits_them_again() {
    let d = tmp();
    let dir = d.path().join("run");
    let dir_s = dir.to_str().unwrap();
    let mut child = spawn(
        &evolve_args(dir_s, "2000000", "slurm"),
        &d.path().join("log"),
    );
    wait_for("both jobs", || {
        job_id(&dir, 0).is_some() && job_id(&dir, 1).is_some()
    });
    let ids = [job_id(&dir, 0).unwrap(), job_id(&dir, 1).unwrap()];
    signal(&child, "-INT");
    let st = child.wait().unwrap();
    let log = std::fs::read_to_string(d.path().join("log")).unwrap();
    assert_eq!(st.code(), Some(1), "{log}");
    assert!(
        log.contains(&format!("cancelled Slurm job(s) {}, {}", ids[0], ids[1])),
        "{log}"
    );
    assert!(
        log.trim_end()
            .ends_with(&format!("`sdkre evolve --resume {dir_s}`")),
        "{log}"
    );
    for id in &ids {
        let out = Command::new("scontrol")
            .args(["-o", "show", "job", id])
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(
            text.contains("JobState=CANCELLED") || text.contains("JobState=COMPLETING"),
            "job {id}: {text}"
        );
    }
    assert_eq!(results(&dir, 2), 0, "cancelled candidates keep no result");
    assert!(job_id(&dir, 0).is_none(), "a cancelled job is forgotten");

    // Resumed, both are submitted anew (then stopped again, to keep the test short).
    let mut again = spawn(&["evolve", "--resume", dir_s], &d.path().join("again"));
    wait_for("new jobs", || {
        job_id(&dir, 0).is_some() && job_id(&dir, 1).is_some()
    });
    let new = [job_id(&dir, 0).unwrap(), job_id(&dir, 1).unwrap()];
    assert_ne!(new, ids);
    assert_eq!(submissions(&dir).len(), 4);
    signal(&again, "-INT");
    assert_eq!(again.wait().unwrap().code(), Some(1));
}

#[test]
#[ignore = "needs a Slurm cluster: tests/slurm/up.sh"]
fn compare_fans_its_runs_out_as_slurm_jobs() {
    let d = tmp();
    let out = d.path().join("cmp");
    let o = ok(&[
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
        "--executor",
        "slurm",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.stdout.contains("| human | 2 |"), "{}", o.stdout);
    for run in ["sdkre-seed1", "sdkre-seed2", "human-seed1", "human-seed2"] {
        let subs = submissions(&out.join(run));
        assert_eq!(subs.len(), 2, "{run}: every candidate a job: {subs:?}");
    }
    assert!(!out.join("lock").exists());
}

#[test]
#[ignore = "needs a Slurm cluster and the Python venv: tests/slurm/up.sh, tests/pyvenv.sh"]
fn a_gymnasium_tasks_candidates_train_as_slurm_jobs() {
    // The job runs `sdkre candidate`, which starts the task's Python side itself: the
    // interpreter reaches it through the job's environment (SDKRE_PYTHON).
    let d = tmp();
    let dir = d.path().join("run");
    let task = crate::gymnasium::file("tests/gymnasium/toy.toml");
    let o = crate::gymnasium::gym_ok(&[
        "evolve",
        "--task",
        &task,
        "--iterations",
        "1",
        "--samples",
        "2",
        "--train-steps",
        "2048",
        "--executor",
        "slurm",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(o.stderr.contains("submitted as Slurm job"), "{}", o.stderr);
    for j in 0..2 {
        assert!(job_id(&dir, j).is_some());
        // Every 10-step episode of the toy scores 10.
        assert_eq!(fitness(&dir, j), Some(10.0), "candidate {j}");
    }
}

#[test]
#[ignore = "needs a Slurm cluster: tests/slurm/up.sh"]
fn halving_on_slurm_is_one_job_per_rung_and_candidate_and_stops_by_the_rule() {
    let d = tmp();
    let cfg = d.path().join("halving.toml");
    std::fs::write(
        &cfg,
        "[search]\nschedule = \"halving\"\nrungs = [0.25, 0.5, 1.0]\nkeep = 0.5\n",
    )
    .unwrap();
    let (local, slurm) = (d.path().join("local"), d.path().join("slurm"));
    let args = |dir: &Path, executor: &str| {
        let mut a = evolve_args(dir.to_str().unwrap(), "40960", executor);
        a[6] = "4"; // --samples
        let mut a: Vec<String> = a.iter().map(|s| s.to_string()).collect();
        a.extend(["--config".into(), cfg.display().to_string()]);
        a
    };
    let l = args(&local, "local");
    ok(&l.iter().map(String::as_str).collect::<Vec<_>>());
    let s = args(&slurm, "slurm");
    let out = ok(&s.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(out.stderr.contains("(to iteration 3)"), "{}", out.stderr);
    let (lr, sr) = (
        json(&local.join("iter_01/rungs.json")),
        json(&slurm.join("iter_01/rungs.json")),
    );
    let at = |r: &serde_json::Value, rung: u64| -> Vec<(u32, f64)> {
        let mut v: Vec<(u32, f64)> = r["tps"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|t| t[0] == rung)
            .map(|t| (t[1].as_u64().unwrap() as u32, t[2].as_f64().unwrap()))
            .collect();
        v.sort_by_key(|t| t.0);
        v
    };
    // The first rung is the same training from the same seeds. Later rungs resume from the
    // checkpoint with fresh episodes (as any resumed training), so their TPS may differ from
    // the local schedule's in-memory continuation; the rule is the same.
    assert_eq!(at(&lr, 1), at(&sr, 1));
    assert_eq!(sr["done"], 3);
    let mut going: Vec<u32> = (0..4).collect();
    for (rung, kept) in [(1u64, 2usize), (2, 1)] {
        let mut tps = at(&sr, rung);
        assert_eq!(
            tps.iter().map(|t| t.0).collect::<Vec<_>>(),
            going,
            "rung {rung}"
        );
        tps.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
        for (j, _) in &tps[kept..] {
            let r = json(&slurm.join(format!("iter_01/cand_{j:02}/result.json")));
            assert_eq!(r["stopped_at_rung"], rung, "candidate {j}: {r}");
            assert!(r["fitness"].as_f64().is_some(), "{r}");
            assert_eq!(
                r["env_steps"].as_u64(),
                Some([3u64, 5][rung as usize - 1] * 4096),
                "{r}"
            );
        }
        going = tps[..kept].iter().map(|t| t.0).collect();
        going.sort_unstable();
    }
    let w = json(&slurm.join(format!("iter_01/cand_{:02}/result.json", going[0])));
    assert!(
        w["stopped_at_rung"].is_null() && w["env_steps"] == 10 * 4096,
        "{w}"
    );
    // One job per rung and candidate: 4 at the first rung, 2 at the second, 1 at the last.
    let subs = submissions(&slurm);
    assert_eq!(subs.len(), 7, "{subs:?}");
    let at = |u: u64| subs.iter().filter(|s| s["until"] == u).count();
    assert_eq!((at(3), at(5), at(10)), (4, 2, 1), "{subs:?}");
}

#[test]
#[ignore = "needs a Slurm cluster: tests/slurm/up.sh"]
fn kill_9_during_a_slurm_halving_rung_then_resume_goes_on_at_that_rung() {
    let d = tmp();
    let cfg = d.path().join("halving.toml");
    std::fs::write(
        &cfg,
        "[search]\nschedule = \"halving\"\nrungs = [0.25, 0.5, 1.0]\nkeep = 0.5\n",
    )
    .unwrap();
    let dir = d.path().join("run");
    let dir_s = dir.to_str().unwrap();
    let mut a = evolve_args(dir_s, "40960", "slurm");
    a[6] = "4"; // --samples
    let cfg_s = cfg.display().to_string();
    a.extend(["--config", &cfg_s]);
    let mut child = spawn(&a, &d.path().join("log"));
    wait_for("the second rung's jobs", || {
        submissions(&dir).iter().any(|s| s["until"] == 5)
    });
    signal(&child, "-KILL");
    child.wait().unwrap();
    let resumed = ok(&["evolve", "--resume", dir_s]);
    let rungs: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("iter_01/rungs.json")).unwrap())
            .unwrap();
    assert_eq!(rungs["done"], 3, "{rungs}");
    // No job was submitted twice: 4 at the first rung, 2 at the second, 1 at the last.
    let subs = submissions(&dir);
    let at = |u: u64| subs.iter().filter(|s| s["until"] == u).count();
    assert_eq!(
        (at(3), at(5), at(10)),
        (4, 2, 1),
        "{subs:?}\n{}",
        resumed.stderr
    );
    assert_eq!(results(&dir, 4), 4);
    assert!(dir.join("summary.json").exists());
}

#[test]
#[ignore = "needs a Slurm cluster: tests/slurm/up.sh"]
fn slurm_jobs_screen_on_the_bank_the_coordinator_built_and_record_the_same_verdict() {
    let d = tmp();
    let (local, slurm) = (d.path().join("local"), d.path().join("slurm"));
    let mut a = evolve_args(local.to_str().unwrap(), "20000", "local");
    a.extend(["--screen", "report"]);
    ok(&a);
    let mut b = evolve_args(slurm.to_str().unwrap(), "20000", "slurm");
    b.extend(["--screen", "report"]);
    ok(&b);
    let cfg = json(&slurm.join("config.json"));
    let bank = cfg["search"]["bank"].as_str().unwrap();
    assert!(
        Path::new(bank).is_absolute() && Path::new(bank).exists(),
        "{bank}"
    );
    for j in 0..2 {
        let r = |dir: &Path| {
            json(&dir.join(format!("iter_01/cand_{j:02}/result.json")))["screen"].clone()
        };
        let (l, s) = (r(&local), r(&slurm));
        assert!(l["spearman"].is_number(), "{l}");
        assert_eq!(l, s, "candidate {j}");
    }
}
