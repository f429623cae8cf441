//! A robot of the user's own: a task file and an MJCF model written here (not a built-in) work
//! wherever a task name does, through training, resuming, playing and the SD-KRE loop.

use std::path::Path;

use crate::util::{ok, run, tmp};

const MODEL: &str = r#"<mujoco model="crawler">
  <compiler angle="degree"/>
  <default>
    <joint limited="true" damping="0.1" armature="0.01"/>
    <geom type="capsule" density="5.0"/>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="10 10 0.1"/>
    <body name="torso" pos="0 0 0.3">
      <freejoint name="root"/>
      <geom name="torso_geom" type="box" size="0.2 0.1 0.05"/>
      <body name="front_leg" pos="0.2 0 0">
        <joint name="front_hip" axis="0 1 0" range="-45 45"/>
        <geom name="front_leg_geom" fromto="0 0 0 0.1 0 -0.2" size="0.04"/>
      </body>
      <body name="back_leg" pos="-0.2 0 0">
        <joint name="back_hip" axis="0 1 0" range="-45 45"/>
        <geom name="back_leg_geom" fromto="0 0 0 -0.1 0 -0.2" size="0.04"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="front" joint="front_hip" gear="5" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="back" joint="back_hip" gear="5" ctrllimited="true" ctrlrange="-1 1"/>
  </actuator>
</mujoco>
"#;

const TASK: &str = r#"name = "crawler"
description = "Crawl forward along +x on two legs."
model = "crawler.xml"
control_dt = 0.02
substeps = 2
max_episode_steps = 100

[termination]
min_height = 0.05

[tps]
kind = "progress"
doc = "metres crawled towards the target in an episode"

[[obs]]
name = "height"
source = "height"
unit = "m"
doc = "torso height"

[[obs]]
name = "vel"
source = "lin_vel_local"
unit = "m/s"
doc = "torso velocity in its own frame"

[[obs]]
name = "hips"
source = "joint_pos_unit"
doc = "the two hip angles over their limits"

[[obs]]
name = "hip_vel"
source = "joint_vel"
unit = "rad/s"
doc = "the two hip velocities"

[[extra]]
name = "progress"
source = "progress"
unit = "m/s"
doc = "speed towards the target"

[train]
envs = 8
steps = 2048

[train.ppo]
batch_steps = 256
minibatches = 2
hidden = [16, 16]

[[offline]]
name = "forward_reward"
body = "o.progress"

[[offline]]
name = "height_reward"
body = "if o.height > 0.1 { 0.1 } else { 0.0 }"

[[offline]]
name = "hip_speed_penalty"
body = "-0.01 * (o.hip_vel[0] * o.hip_vel[0] + o.hip_vel[1] * o.hip_vel[1])"

[[offline]]
name = "action_penalty"
body = "-0.01 * (o.actions[0] * o.actions[0] + o.actions[1] * o.actions[1])"
"#;

const REWARD: &str = r#"pub fn compute_reward(o: &Obs) -> (f32, RewDict) {
    let forward_reward = o.progress;
    let height_reward = if o.height > 0.1 { 0.1 } else { 0.0 };
    (
        forward_reward + height_reward,
        rew_dict! { "forward_reward" => forward_reward, "height_reward" => height_reward },
    )
}
"#;

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn a_robot_of_the_users_own_is_a_task_wherever_a_name_is() {
    let d = tmp();
    let dir = d.path();
    std::fs::write(dir.join("crawler.xml"), MODEL).unwrap();
    std::fs::write(dir.join("crawler.toml"), TASK).unwrap();
    std::fs::write(dir.join("reward.rs"), REWARD).unwrap();
    let task = dir.join("crawler.toml");
    let task = s(&task);

    let view = ok(&["task", "show", task, "--view"]).stdout;
    // `--task`, as every other command takes it, says the same.
    assert_eq!(ok(&["task", "show", "--task", task, "--view"]).stdout, view);
    for line in [
        "pub struct Obs",
        "pub height: f32,",
        "pub vel: Vec3,",
        "pub hips: [f32; 2],",
        "pub progress: f32,",
        "pub actions: [f32; 2],",
    ] {
        assert!(view.contains(line), "{line} in\n{view}");
    }
    let shown: serde_json::Value =
        serde_json::from_str(&ok(&["task", "show", task, "--json"]).stdout).unwrap();
    assert_eq!(shown["name"], "crawler");
    assert_eq!(shown["act_dim"], 2);
    assert_eq!(shown["row_width"], 1 + 3 + 2 + 2 + 1 + 2);

    let wasm = dir.join("r.wasm");
    ok(&[
        "build",
        s(&dir.join("reward.rs")),
        "--task",
        task,
        "-o",
        s(&wasm),
    ]);
    let ev = ok(&[
        "eval",
        "--task",
        task,
        s(&wasm),
        "--steps",
        "5",
        "--envs",
        "2",
    ]);
    assert!(ev.stdout.contains("forward_reward"), "{}", ev.stdout);

    // Training takes the task file's [train] table: 8 envs, 2048 steps, a 16x16 network.
    let out = dir.join("train");
    ok(&[
        "train",
        "--task",
        task,
        "--reward",
        s(&dir.join("reward.rs")),
        "--out",
        s(&out),
    ]);
    let cfg = json(&out.join("config.json"));
    assert_eq!(cfg["envs"], 8);
    assert_eq!(cfg["steps"], 2048);
    assert_eq!(cfg["ppo"]["hidden"], serde_json::json!([16, 16]));
    assert_eq!(
        cfg["ppo"]["epochs"], 10,
        "keys the task file leaves out keep their defaults"
    );
    assert_eq!(
        Path::new(cfg["task"].as_str().unwrap()),
        std::fs::canonicalize(task).unwrap(),
        "the task file is recorded by its absolute path"
    );
    let rows = |p: &Path| {
        std::fs::read_to_string(p.join("log.jsonl"))
            .unwrap()
            .lines()
            .count()
    };
    assert_eq!(rows(&out), 8);

    // A finished run goes on with a larger budget; the optimiser state comes from state.json.
    let again = run(&["train", "--resume", s(&out)]);
    assert_eq!(again.code, 2, "{}", again.stderr);
    assert!(
        again.stderr.contains("has done all 8 iterations"),
        "{}",
        again.stderr
    );
    let more = ok(&["train", "--resume", s(&out), "--steps", "3072"]);
    assert!(
        more.stderr.contains("at iteration 8 of 12"),
        "{}",
        more.stderr
    );
    assert_eq!(rows(&out), 12);
    assert_eq!(json(&out.join("policy.json"))["iteration"], 12);

    let played = ok(&["play", s(&out), "--episodes", "2", "--json"]);
    let p: serde_json::Value = serde_json::from_str(&played.stdout).unwrap();
    assert!(p["tps"].as_f64().unwrap().is_finite(), "{}", played.stdout);

    // The SD-KRE loop, on the task file's offline unit library.
    let ev = dir.join("evolve");
    ok(&[
        "evolve",
        "--task",
        task,
        "--iterations",
        "2",
        "--samples",
        "2",
        "--out",
        s(&ev),
    ]);
    let kb = json(&ev.join("kb.json"));
    let records = kb["records"].as_array().unwrap();
    assert!(!records.is_empty());
    assert!(
        records.iter().all(|r| r["task"] == "crawler"),
        "units are filed under the task's name"
    );
    let summary = json(&ev.join("summary.json"));
    assert!(
        summary["best_tps"].as_f64().unwrap().is_finite(),
        "{summary}"
    );
}

#[test]
fn a_bad_task_file_is_a_task_error_naming_its_line() {
    let d = tmp();
    std::fs::write(d.path().join("crawler.xml"), MODEL).unwrap();
    let bad = TASK.replace("substeps = 2", "substeps = 2\nsubstep = 3");
    std::fs::write(d.path().join("crawler.toml"), bad).unwrap();
    let task = d.path().join("crawler.toml");
    for args in [
        vec!["task", "show", s(&task)],
        vec!["train", "--task", s(&task), "--reward", "human"],
        vec!["evolve", "--task", s(&task)],
    ] {
        let o = run(&args);
        assert_eq!(o.code, 1, "{args:?}: {}", o.stderr);
        let want = format!("error[task]: {}:6: unknown field `substep`", task.display());
        assert!(o.stderr.starts_with(&want), "{args:?}: {}", o.stderr);
    }
}

#[test]
fn a_copy_of_a_built_in_task_file_keeps_its_human_reward_and_a_new_robot_has_none() {
    let d = tmp();
    let root = crate::util::root();
    for f in ["ant.toml", "ant.xml"] {
        std::fs::copy(root.join("tasks/models").join(f), d.path().join(f)).unwrap();
    }
    let copy = d.path().join("ant.toml");
    let o = ok(&[
        "eval",
        "human",
        "--task",
        s(&copy),
        "--envs",
        "4",
        "--steps",
        "2",
    ]);
    assert!(o.stdout.contains("progress"), "{}", o.stdout);

    // A robot of its own under a built-in's name: the rows differ, so no human reward.
    std::fs::write(d.path().join("crawler.xml"), MODEL).unwrap();
    let named_ant = d.path().join("crawler.toml");
    std::fs::write(
        &named_ant,
        TASK.replace("name = \"crawler\"", "name = \"ant\""),
    )
    .unwrap();
    let o = run(&[
        "eval",
        "human",
        "--task",
        s(&named_ant),
        "--envs",
        "4",
        "--steps",
        "2",
    ]);
    assert_eq!(o.code, 1, "{}", o.stderr);
    assert!(o.stderr.contains("no human reward"), "{}", o.stderr);
}

#[test]
fn the_locomotion_metric_builds_for_the_ant_and_the_humanoid() {
    // examples/metrics/locomotion.rs is a `play --reward` metric for both robots' policies.
    let d = tmp();
    for task in ["ant", "humanoid"] {
        let out = d.path().join(format!("{task}.wasm"));
        ok(&[
            "build",
            crate::util::root()
                .join("examples/metrics/locomotion.rs")
                .to_str()
                .unwrap(),
            "--task",
            task,
            "-o",
            s(&out),
        ]);
        assert!(out.exists(), "{task}");
    }
}
