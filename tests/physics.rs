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
