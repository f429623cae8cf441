//! The articulated backend against MuJoCo: at random states of every robot, the mass matrix,
//! the bias forces and the joint accelerations without contacts match `mj_forward` on the same
//! MJCF (`tests/physics/mujoco_forward.py`, in the Python of `tests/pyvenv.sh`).

use std::path::PathBuf;

use rand::{Rng, SeedableRng};
use serde_json::{Value, json};

use sdkre_tasks::articulated::Compiled;
use sdkre_tasks::articulated::tree::Kind;

use crate::gymnasium::python;
use crate::util::{root, tmp};

/// The relative difference of two vectors in the reference's norm (absolute below 1e-9).
fn rel(a: &[f64], b: &[f64]) -> f64 {
    let d: f64 = a
        .iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt();
    let n: f64 = b.iter().map(|y| y * y).sum::<f64>().sqrt();
    d / n.max(1e-9)
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .flat_map(|x| match x.as_array() {
            Some(row) => row.iter().map(|y| y.as_f64().unwrap()).collect(),
            None => vec![x.as_f64().unwrap()],
        })
        .collect()
}

/// Worst relative differences (mass matrix, bias, accelerations) over `n` random states.
fn check(task: &str, n: usize) -> [f64; 3] {
    let def = sdkre_tasks::resolve(task).unwrap();
    let robot = def.robot().expect("a robot task").clone();
    let c = Compiled::of(&robot).unwrap();
    let t = &c.tree;
    // The model's own degrees of freedom (declared objects come after them).
    let nv = t
        .joints
        .iter()
        .filter(|j| j.body < robot.model.bodies.len())
        .map(|j| if j.kind == Kind::Free { 6 } else { 1 })
        .sum::<usize>();
    let nq = t
        .joints
        .iter()
        .filter(|j| j.body < robot.model.bodies.len())
        .map(|j| if j.kind == Kind::Free { 7 } else { 1 })
        .sum::<usize>();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let mut ours = Vec::new();
    let mut states = Vec::new();
    for _ in 0..n {
        let mut d = c.data();
        for j in &t.joints {
            match j.kind {
                Kind::Hinge => {
                    let [lo, hi] = j.range.unwrap_or([-3.0, 3.0]);
                    d.qpos[j.qadr] = rng.random_range(lo..hi);
                }
                Kind::Free => {
                    for k in 0..3 {
                        d.qpos[j.qadr + k] += rng.random_range(-0.5..0.5);
                    }
                    let q: [f64; 4] = std::array::from_fn(|_| rng.random_range(-1.0..1.0));
                    let norm = q.iter().map(|x| x * x).sum::<f64>().sqrt();
                    for k in 0..4 {
                        d.qpos[j.qadr + 3 + k] = q[k] / norm;
                    }
                }
            }
        }
        for v in &mut d.qvel {
            *v = rng.random_range(-2.0..2.0);
        }
        let qacc = c.forward(&mut d);
        let m = sdkre_tasks::articulated::smooth::dense(&c.chains, &d.m);
        ours.push((
            m[..nv]
                .iter()
                .flat_map(|r| r[..nv].to_vec())
                .collect::<Vec<f64>>(),
            d.bias[..nv].to_vec(),
            qacc[..nv].to_vec(),
        ));
        states.push(json!({"qpos": d.qpos[..nq], "qvel": d.qvel[..nv]}));
    }
    let dir = tmp();
    let (inp, out): (PathBuf, PathBuf) = (dir.path().join("in.json"), dir.path().join("out.json"));
    let model = root().join(&robot.model.file);
    std::fs::write(&inp, json!({"model": model, "states": states}).to_string()).unwrap();
    let o = std::process::Command::new(python())
        .arg(root().join("tests/physics/mujoco_forward.py"))
        .args([&inp, &out])
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{task}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let theirs: Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(
        theirs["nv"].as_u64().unwrap() as usize,
        nv,
        "{task}: degrees of freedom"
    );
    let mut worst = [0.0f64; 3];
    let mut largest = 0.0f64;
    for (k, s) in theirs["states"].as_array().unwrap().iter().enumerate() {
        let (m, b, a) = &ours[k];
        largest = largest.max(floats(&s["bias"]).iter().fold(0.0, |m, x| m.max(x.abs())));
        worst[0] = worst[0].max(rel(m, &floats(&s["M"])));
        worst[1] = worst[1].max(rel(b, &floats(&s["bias"])));
        worst[2] = worst[2].max(rel(a, &floats(&s["qacc"])));
    }
    eprintln!(
        "{task}: worst relative differences M {:.2e}, bias {:.2e}, qacc {:.2e}",
        worst[0], worst[1], worst[2]
    );
    worst
}

#[test]
#[ignore = "needs mujoco: tests/pyvenv.sh"]
fn mass_matrix_bias_and_accelerations_match_mujoco_on_every_robot() {
    let arm = root().join("tasks/models/arm/reach.toml");
    for task in [
        "ant",
        "humanoid",
        "shadow-hand",
        "allegro-hand",
        arm.to_str().unwrap(),
    ] {
        let w = check(task, 100);
        assert!(
            w.iter().all(|e| *e < 1e-4),
            "{task}: M {:.2e}, bias {:.2e}, qacc {:.2e}",
            w[0],
            w[1],
            w[2]
        );
    }
}

/// MuJoCo's rest height of a scenario of `tests/physics/mujoco_rest.py`.
fn mujoco_rest(args: &[&str]) -> f64 {
    let o = std::process::Command::new(python())
        .arg(root().join("tests/physics/mujoco_rest.py"))
        .args(args)
        .current_dir(root().join("tests/physics"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).trim().parse().unwrap()
}

const BOX: &str = r#"<mujoco><worldbody><geom type="plane" size="5 5 0.1"/>
  <body name="box" pos="0 0 0.3"><freejoint name="f"/><geom type="box" size="0.1 0.1 0.1" mass="1" friction="0.5"/></body>
</worldbody></mujoco>"#;

#[test]
#[ignore = "needs mujoco: tests/pyvenv.sh"]
fn a_box_and_the_cube_in_the_open_hand_rest_within_a_millimetre_of_mujocos_heights() {
    use sdkre_tasks::articulated::step::Env;
    use sdkre_tasks::robot::Physics;
    // A box dropped on the floor.
    let dir = tmp();
    let xml = dir.path().join("box.xml");
    std::fs::write(&xml, BOX).unwrap();
    let model = sdkre_tasks::robot::mjcf::parse(BOX, &xml).unwrap();
    let layout = sdkre_tasks::robot::layout::Layout::new(&model, 1, None, Vec::new());
    let c = Compiled::from_parts(&model, &layout, false, 0.5).unwrap();
    let mut e = Env::new(&c);
    for _ in 0..240 {
        e.step(&c, 1.0 / 120.0, 30);
    }
    let theirs = mujoco_rest(&["box", xml.to_str().unwrap(), "2"]);
    let ours = e.d.qpos[2];
    eprintln!("box rests at {ours:.5} m, MuJoCo's at {theirs:.5} m");
    assert!((ours - theirs).abs() < 1e-3, "{ours} against {theirs}");
    // The cube dropped into the Shadow hand, every driven joint held at 0 (in its range).
    let def = sdkre_tasks::resolve("shadow-hand").unwrap();
    let robot = def.robot().unwrap().clone();
    let compiled = robot.articulated().unwrap().clone();
    let dt = robot.file.control_dt / robot.file.substeps as f32;
    let mut p = sdkre_tasks::articulated::Articulated::new(&compiled, 1, dt);
    p.restore(0);
    let hinges = &robot.layout.hinges;
    let q: Vec<f32> = hinges
        .iter()
        .map(|h| h.range.map_or(0.0, |[lo, hi]| 0.0f32.clamp(lo, hi)))
        .collect();
    p.set_joints(0, &q, &vec![0.0; hinges.len()]);
    for m in &robot.model.motors {
        if let sdkre_tasks::robot::mjcf::Drive::Position { kp, kv } = m.drive {
            let h = robot.layout.hinge(&m.joint).unwrap();
            let target = m.ctrlrange.map_or(0.0, |[lo, hi]| 0.0f32.clamp(lo, hi));
            let max_force = m.forcerange.map_or(f32::MAX, |r| r[1]);
            p.set_drive(
                0,
                h,
                sdkre_tasks::robot::Drive::Position {
                    target,
                    kp,
                    kv,
                    max_force,
                },
            );
        }
    }
    let start =
        sdkre_tasks::math::Pose::from_translation(sdkre_tasks::math::Vector::new(1.0, 0.87, 0.2));
    p.place_object(0, 0, start);
    for _ in 0..(2.0 / dt) as usize {
        p.substep(0, 1);
    }
    let ours = f64::from(p.object_pose(0, 0).translation.z);
    let model = root().join(&robot.model.file);
    let theirs = mujoco_rest(&[
        "hand",
        model.to_str().unwrap(),
        "2",
        "1.0",
        "0.87",
        "0.2",
        "0.025",
        "0.071",
        "1.0",
    ]);
    eprintln!("the cube rests in the hand at {ours:.5} m, in MuJoCo's at {theirs:.5} m");
    assert!((ours - theirs).abs() < 1e-3, "{ours} against {theirs}");
}
