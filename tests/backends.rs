//! The simulator boundary from the outside: a simulator that is not rapier (the analytic point
//! mass) trains through the same frame, CLI and trainer as every task, and a robot task file
//! with a `[trainer]` runs its command (given as a bare file name, from its own directory).

use std::path::Path;

use crate::util::{ok, root, sdkre, tmp};

/// The TPS of a training log's rows.
fn tps_of(log: &Path) -> Vec<f64> {
    std::fs::read_to_string(log)
        .unwrap()
        .lines()
        .map(|l| {
            let v: serde_json::Value = serde_json::from_str(l).unwrap();
            v["tps"].as_f64().unwrap()
        })
        .collect()
}

#[test]
fn ppo_learns_to_push_the_point_mass_to_its_goal() {
    let d = tmp();
    let out = d.path().join("run");
    let task = root().join("examples/point-mass/reach.toml");
    let reward = root().join("examples/point-mass/reach-reward.rs");
    ok(&[
        "train",
        "--task",
        task.to_str().unwrap(),
        "--reward",
        reward.to_str().unwrap(),
        "--steps",
        "40000",
        "--seed",
        "3",
        "--out",
        out.to_str().unwrap(),
    ]);
    let tps = tps_of(&out.join("log.jsonl"));
    assert!(tps.len() >= 5, "{tps:?}");
    // TPS is minus the mean distance to the goal: a random policy stays about 0.8 m away.
    let first = tps[0];
    let last = tps[tps.len() - 2..].iter().sum::<f64>() / 2.0;
    assert!(
        first < -0.5,
        "the untrained policy is far from its goals: {tps:?}"
    );
    assert!(
        last > 0.55 * first,
        "after 40k env-steps the mass ends much nearer its goals: {tps:?}"
    );
    // The same task plays and shows its Obs view like any other.
    let shown = ok(&["task", "show", task.to_str().unwrap()]);
    assert!(
        shown.stdout.contains("pub to_goal: [f32; 2]"),
        "{}",
        shown.stdout
    );
}

const REACH_REWARD: &str = r#"pub fn compute_reward(o: &Obs) -> (f32, RewDict) {
    let reach_penalty = -o.to_goal.norm();
    (reach_penalty, rew_dict! { "reach_penalty" => reach_penalty })
}
"#;

/// A trainer of the user's own, as a shell script: two log rows with the reward's unit.
const TRAINER: &str = r#"#!/bin/sh
out="$1"; steps="$2"
echo "trained $steps steps on $(basename "$4") with $(basename "$3")"
printf '{"iteration":1,"env_steps":%s,"tps":-0.5,"total_reward":-0.4,"units":{"reach_penalty":-0.4}}\n' "$((steps / 2))" > "$out/log.jsonl"
printf '{"iteration":2,"env_steps":%s,"tps":-0.2,"total_reward":-0.2,"units":{"reach_penalty":-0.2}}\n' "$steps" >> "$out/log.jsonl"
"#;

#[test]
fn a_robot_task_file_with_a_trainer_runs_its_command_from_its_own_directory() {
    let d = tmp();
    let models = root().join("tasks/models/arm");
    std::fs::copy(models.join("arm.xml"), d.path().join("arm.xml")).unwrap();
    let task = std::fs::read_to_string(models.join("reach.toml")).unwrap()
        + "\n[trainer]\ncommand = [\"sh\", \"trainer.sh\", \"{out}\", \"{steps}\", \"{reward}\", \"{task}\"]\ntimeout_secs = 60\n";
    std::fs::write(d.path().join("reach.toml"), task).unwrap();
    std::fs::write(d.path().join("trainer.sh"), TRAINER).unwrap();
    std::fs::write(d.path().join("r.rs"), REACH_REWARD).unwrap();
    // The task file by its bare name, from its own directory: the command runs there.
    let o = sdkre()
        .current_dir(d.path())
        .args([
            "train",
            "--task",
            "reach.toml",
            "--reward",
            "r.rs",
            "--steps",
            "640",
            "--out",
            "run",
        ])
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    let run = d.path().join("run");
    assert_eq!(tps_of(&run.join("log.jsonl")), [-0.5, -0.2]);
    let said = std::fs::read_to_string(run.join("trainer.out")).unwrap();
    assert!(said.contains("trained 640 steps on reach.toml"), "{said}");
}
