//! The articulated backend against what physics says: a box at rest, a box sliding to a stop
//! at μ·g, a double pendulum keeping its energy, a joint at its limit, and a limit and the
//! floor that cannot both be met.

use std::path::Path;

use super::Compiled;
use super::step::{Env, GRAVITY};
use super::tree::Kind;
use crate::robot::layout::Layout;
use crate::robot::mjcf;

/// A model compiled with its first body as the root, on a floor of friction 0.5.
fn compiled(xml: &str) -> Compiled {
    let model = mjcf::parse(xml, Path::new("t.xml")).unwrap();
    let layout = Layout::new(&model, 1, None, Vec::new());
    Compiled::from_parts(&model, &layout, false, 0.5).unwrap()
}

const BOX: &str = r#"<mujoco><worldbody><geom type="plane" size="5 5 0.1"/>
  <body name="box" pos="0 0 0.3"><freejoint name="f"/><geom type="box" size="0.1 0.1 0.1" mass="1" friction="0.5"/></body>
</worldbody></mujoco>"#;

#[test]
fn a_dropped_box_comes_to_rest_on_its_face() {
    let c = compiled(BOX);
    let mut e = Env::new(&c);
    for _ in 0..240 {
        e.step(&c, 1.0 / 120.0, 30);
    }
    let z = e.d.qpos[2];
    assert!((z - 0.1).abs() < 1e-3, "rest height {z}");
    let speed: f64 = e.d.qvel.iter().map(|v| v * v).sum::<f64>().sqrt();
    assert!(speed < 1e-3, "still moving: {:?}", e.d.qvel);
    assert_eq!(
        e.contacts.iter().filter(|c| c.dist < 0.01).count(),
        4,
        "four corners"
    );
}

#[test]
fn a_sliding_box_decelerates_at_mu_g() {
    let c = compiled(&BOX.replace("pos=\"0 0 0.3\"", "pos=\"0 0 0.1\""));
    let mut e = Env::new(&c);
    let dt = 1.0 / 240.0;
    // Settle, then slide along x at 2 m/s.
    for _ in 0..60 {
        e.step(&c, dt, 30);
    }
    e.d.qvel[0] = 2.0;
    e.refresh(&c.tree);
    let mut speeds = Vec::new();
    for _ in 0..60 {
        e.step(&c, dt, 30);
        speeds.push(e.d.qvel[0]);
    }
    // Between 0.05 s and 0.2 s, while it still slides.
    let a = (speeds[11] - speeds[47]) / (36.0 * dt);
    let want = 0.5 * GRAVITY;
    assert!(
        (a - want).abs() / want < 0.02,
        "deceleration {a} m/s², μg = {want}"
    );
    assert!(
        e.d.qvel[1].abs() < 1e-6 && e.d.qvel[5].abs() < 1e-3,
        "{:?}",
        e.d.qvel
    );
}

const PENDULUM: &str = r#"<mujoco><worldbody>
  <body name="upper" pos="0 0 2"><joint name="a" type="hinge" axis="0 1 0"/>
    <geom type="capsule" fromto="0 0 0 0.5 0 0" size="0.05" contype="0" conaffinity="0"/>
    <body name="lower" pos="0.5 0 0"><joint name="b" type="hinge" axis="0 1 0"/>
      <geom type="capsule" fromto="0 0 0 0.5 0 0" size="0.05" contype="0" conaffinity="0"/>
    </body>
  </body>
</worldbody></mujoco>"#;

/// Kinetic plus potential energy.
fn energy(c: &Compiled, e: &mut Env) -> f64 {
    let t = &c.tree;
    e.d.crba(t, &c.chains);
    let m = super::smooth::dense(&c.chains, &e.d.m);
    let v = &e.d.qvel;
    let kinetic: f64 = (0..t.nv)
        .map(|i| (0..t.nv).map(|j| 0.5 * v[i] * m[i][j] * v[j]).sum::<f64>())
        .sum();
    let potential: f64 = t
        .bodies
        .iter()
        .enumerate()
        .skip(1)
        .map(|(i, b)| {
            let com = e.d.xpos[i] + e.d.xmat[i].apply(b.ipos);
            b.mass * GRAVITY * com.0[2]
        })
        .sum();
    kinetic + potential
}

#[test]
fn an_undamped_double_pendulum_keeps_its_energy() {
    let c = compiled(PENDULUM);
    assert!(c.tree.joints.iter().all(|j| j.kind == Kind::Hinge));
    let mut e = Env::new(&c);
    e.d.qpos[0] = 0.3;
    e.d.qpos[1] = -0.8;
    e.refresh(&c.tree);
    let start = energy(&c, &mut e);
    // The swing's energy scale: the potential above the lowest configuration.
    let scale = {
        let mut low = Env::new(&c);
        low.d.qpos[0] = std::f64::consts::FRAC_PI_2;
        low.refresh(&c.tree);
        start - energy(&c, &mut low)
    };
    let mut worst = 0.0f64;
    for _ in 0..10_000 {
        e.step(&c, 1e-3, 30);
        worst = worst.max((energy(&c, &mut e) - start).abs());
    }
    assert!(
        worst / scale < 0.005,
        "energy drifted by {worst} J of {scale} J"
    );
    assert!(
        e.d.qvel.iter().any(|v| v.abs() > 1.0),
        "it swings: {:?}",
        e.d.qvel
    );
}

#[test]
fn a_joint_driven_past_its_limit_stops_at_it() {
    let c = compiled(
        &PENDULUM
            .replace("<mujoco>", "<mujoco><compiler angle=\"radian\"/>")
            .replace(
                "<joint name=\"a\" type=\"hinge\" axis=\"0 1 0\"/>",
                "<joint name=\"a\" type=\"hinge\" axis=\"0 1 0\" range=\"-0.5 0.5\"/>",
            )
            // The lower link damped, so the pair comes to rest (undamped, its swing lifts the
            // upper link off its stop now and then, as it would).
            .replace(
                "<joint name=\"b\" type=\"hinge\" axis=\"0 1 0\"/>",
                "<joint name=\"b\" type=\"hinge\" axis=\"0 1 0\" damping=\"0.5\"/>",
            ),
    );
    let mut e = Env::new(&c);
    // Gravity turns the arm down (about +y): it stops at the upper limit, never far past it.
    let mut furthest = f64::MIN;
    for _ in 0..600 {
        e.step(&c, 1.0 / 120.0, 30);
        furthest = furthest.max(e.d.qpos[0]);
    }
    assert!(furthest < 0.5 + 5e-3, "went to {furthest}");
    assert!((e.d.qpos[0] - 0.5).abs() < 2e-3, "{}", e.d.qpos[0]);
    assert!(e.d.qvel[0].abs() < 1e-2, "{}", e.d.qvel[0]);
}

#[test]
fn a_limit_pressing_a_link_into_the_floor_takes_a_bounded_impulse() {
    // The arm's lower limit (0.1 rad) holds its far end 2 cm inside the floor: the floor's row
    // and the limit's cannot both be met. Unregularised, their impulses would grow with every
    // solver sweep; regularised, more sweeps converge on the same bounded ones.
    let c = compiled(
        r#"<mujoco><compiler angle="radian"/><worldbody><geom type="plane" size="5 5 0.1"/>
  <body name="arm" pos="0 0 0.08"><joint name="a" type="hinge" axis="0 1 0" range="0.1 0.5"/>
    <geom type="capsule" fromto="0 0 0 0.5 0 0" size="0.05" mass="1"/>
  </body>
</worldbody></mujoco>"#,
    );
    let step = |iterations: usize| {
        let mut e = Env::new(&c);
        e.d.qpos[0] = 0.1;
        e.refresh(&c.tree);
        e.step(&c, 1.0 / 120.0, iterations);
        let largest = e.rows.lambda.iter().fold(0.0f64, |m, l| m.max(l.abs()));
        (largest, e.d.qvel[0])
    };
    let (few, v_few) = step(30);
    let (many, v_many) = step(3000);
    assert!(few > 0.0, "the rows act");
    assert!(
        many < 1.5 * few,
        "impulses {few} after 30 sweeps, {many} after 3000"
    );
    assert!(
        v_few.abs() < 1.0 && v_many.abs() < 1.0,
        "{v_few} {v_many} rad/s"
    );
}
