//! Fixed bases, drives, tendons, meshes, objects, goals and successes, on models and task files
//! the tests write themselves.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use rand::{Rng, SeedableRng};
use rapier3d::prelude::*;

use super::{RobotDef, TaskFileError};
use crate::backend::EnvRng;
use crate::{StepResult, Task};

/// Files the model may include or name, in memory.
struct Files(HashMap<PathBuf, Vec<u8>>);

impl Files {
    fn read(&self, p: &Path) -> std::io::Result<Vec<u8>> {
        self.0
            .get(p)
            .cloned()
            .ok_or_else(|| std::io::Error::new(std::io::ErrorKind::NotFound, "no such test file"))
    }
}

pub(super) fn load(
    toml: &str,
    xml: &str,
    extra: &[(&str, Vec<u8>)],
) -> Result<Arc<RobotDef>, TaskFileError> {
    let files = Files(
        extra
            .iter()
            .map(|(n, b)| (Path::new("t").join(n), b.clone()))
            .collect(),
    );
    super::tests_one::parse_with_model(toml, Path::new("t/task.toml"), xml, &|p| files.read(p))
        .map(Arc::new)
}

/// The example of `tasks/models/arm/arm.xml`.
pub(super) const ARM: &str = include_str!("../../models/arm/arm.xml");

/// The example of `tasks/models/arm/reach.toml`.
pub(super) const REACH: &str = include_str!("../../models/arm/reach.toml");

pub(super) fn random_actions(rng: &mut EnvRng, n: usize) -> Vec<f32> {
    (0..n).map(|_| rng.random_range(-1.0..1.0)).collect()
}

#[test]
fn a_body_without_joints_under_the_world_is_a_fixed_base() {
    let def = load(REACH, ARM, &[]).unwrap();
    assert!(def.layout.fixed_base);
    assert_eq!(def.model.bodies[def.layout.root].name, "base");
    let mut env = def.env();
    let mut rng = EnvRng::seed_from_u64(1);
    env.reset(&mut rng);
    let base = env.body_handle("base").unwrap();
    let start = env.world().sets.bodies[base].translation();
    let tip_start = env.joint_state("elbow");
    let mut moved = 0.0f32;
    for _ in 0..1000 {
        env.step(&random_actions(&mut rng, 2));
        moved = moved.max((env.world().sets.bodies[base].translation() - start).length());
    }
    assert!(moved < 1e-4, "the base moved {moved} m");
    // The arm itself did move.
    let elbow = env.joint_state("elbow");
    assert_ne!(elbow, tip_start);
}

#[test]
fn a_position_drive_settles_at_its_target_and_the_action_maps_onto_the_range() {
    let def = load(REACH, ARM, &[]).unwrap();
    let mut env = def.env();
    env.reset(&mut EnvRng::seed_from_u64(2));
    // a = 0.5 on [-2.5, 2.5]: 1.25 rad.
    for _ in 0..150 {
        env.step(&[0.5, -0.2]);
    }
    let (q, v) = env.joint_state("shoulder").unwrap();
    let (qe, _) = env.joint_state("elbow").unwrap();
    assert!(
        (q - 1.25).abs() < 0.01 && v.abs() < 0.01,
        "shoulder at {q}, {v}"
    );
    assert!((qe + 0.5).abs() < 0.01, "elbow at {qe}");
    assert!((env.targets()[0] - 1.25).abs() < 1e-6 && (env.targets()[1] + 0.5).abs() < 1e-6);
    // The step response: no faster than the drive allows, no overshoot past 10 %.
    env.reset(&mut EnvRng::seed_from_u64(2));
    let mut peak = 0.0f32;
    let mut at_5 = 0.0;
    for k in 0..100 {
        env.step(&[0.4, 0.0]);
        let (q, _) = env.joint_state("shoulder").unwrap();
        peak = peak.max(q);
        if k == 4 {
            at_5 = q;
        }
    }
    assert!(
        at_5 > 0.1 && at_5 < 1.0,
        "after 0.1 s the shoulder is at {at_5}"
    );
    assert!(peak < 1.1 * 1.0, "overshoot to {peak}");
}

#[test]
fn the_goal_is_drawn_in_its_box_and_the_tps_is_the_late_mean_distance() {
    let def = load(REACH, ARM, &[]).unwrap();
    let mut t = def.frame(4, 1);
    t.reset(5);
    let mut out = StepResult::default();
    let mut ended = Vec::new();
    for _ in 0..100 {
        t.step(&[0.0; 8], &mut out).unwrap();
        ended.extend(out.episodes.iter().map(|e| e.1));
    }
    assert_eq!(ended.len(), 4, "every episode truncates at 100 steps");
    for tps in &ended {
        // Arm straight out (tip at 0.4, 0): the distance to a goal in the box is 0.1..0.32 m.
        assert!(*tps < -0.09 && *tps > -0.33, "{tps}");
    }
    let mut env = def.env();
    let mut rng = EnvRng::seed_from_u64(9);
    let mut seen = Vec::new();
    for _ in 0..50 {
        env.reset(&mut rng);
        let (g, q) = env.goal();
        assert!(
            (0.15..=0.3).contains(&g.x) && (-0.2..=0.2).contains(&g.y),
            "{g}"
        );
        assert_eq!((g.z, q), (0.16, Rotation::IDENTITY));
        seen.push(g.x);
    }
    let spread = seen.iter().cloned().fold(f32::MIN, f32::max)
        - seen.iter().cloned().fold(f32::MAX, f32::min);
    assert!(spread > 0.1, "goals spread over {spread} m");
}

#[test]
fn fields_read_sites_goals_and_targets() {
    let def = load(REACH, ARM, &[]).unwrap();
    let mut env = def.env();
    env.reset(&mut EnvRng::seed_from_u64(3));
    for _ in 0..60 {
        env.step(&[0.3, 0.6]);
    }
    let mut row = vec![0.0; def.spec.fields_width()];
    env.observe(&mut row);
    let (q1, q2) = (
        env.joint_state("shoulder").unwrap().0,
        env.joint_state("elbow").unwrap().0,
    );
    // Forward kinematics by hand: the tip 0.2 m along each link.
    let tip = Vector::new(
        0.2 * q1.cos() + 0.2 * (q1 + q2).cos(),
        0.2 * q1.sin() + 0.2 * (q1 + q2).sin(),
        0.16,
    );
    let l = def.spec.layout();
    let get = |name: &str| {
        let p = l.fields.iter().find(|p| p.field.name == name).unwrap();
        row[p.offset..p.offset + p.field.width].to_vec()
    };
    let read = get("tip");
    for k in 0..3 {
        assert!((read[k] - tip[k]).abs() < 2e-3, "tip {read:?} vs {tip}");
    }
    let g = env.goal().0;
    let to = get("to_goal");
    for k in 0..3 {
        assert!((to[k] - (g[k] - read[k])).abs() < 1e-5);
    }
    assert_eq!(get("goal"), vec![g.x, g.y, g.z]);
    assert!((env.goal_distance() - (g - tip).length()).abs() < 2e-3);
}

/// A hinge whose distal twin follows it through a fixed tendon, as the Shadow hand's fingers do.
pub(super) const COUPLED: &str = r#"<mujoco>
  <compiler angle="radian"/>
  <worldbody>
    <body name="palm" pos="0 0 0.5">
      <geom type="box" size="0.03 0.03 0.01"/>
      <body name="middle" pos="0 0 0.02">
        <joint name="j1" axis="1 0 0" range="0 1.571" damping="0.1" armature="0.001"/>
        <geom type="capsule" fromto="0 0 0 0 0 0.025" size="0.008" mass="0.012"/>
        <body name="distal" pos="0 0 0.025">
          <joint name="j0" axis="1 0 0" range="0 1.571" damping="0.1" armature="0.001"/>
          <geom type="capsule" fromto="0 0 0 0 0 0.024" size="0.007" mass="0.01"/>
        </body>
      </body>
    </body>
  </worldbody>
  <tendon>
    <fixed name="couple" limited="true" range="-0.001 0.001">
      <joint joint="j0" coef="0.00705"/>
      <joint joint="j1" coef="-0.00805"/>
    </fixed>
    <fixed name="slack" limited="true" range="-0.007 0.03">
      <joint joint="j0" coef="0.00705"/>
      <joint joint="j1" coef="0.00805"/>
    </fixed>
  </tendon>
  <actuator>
    <position name="j1" joint="j1" kp="1" forcerange="-0.7245 0.7245"/>
  </actuator>
</mujoco>"#;

pub(super) const FINGER: &str = r#"
name = "finger"
description = "A finger."
model = "finger.xml"
control_dt = 0.016666668
substeps = 2
solver_iterations = 4
max_episode_steps = 600
[tps]
kind = "steps"
doc = "steps"
[[obs]]
name = "joints"
source = "joint_pos"
joints = ["j1", "j0"]
doc = "the two angles"
"#;

#[test]
fn a_coupled_joint_pair_stays_within_its_tendons_range() {
    let def = load(FINGER, COUPLED, &[]).unwrap();
    assert_eq!(def.couplings.len(), 2);
    assert_eq!(def.couplings[0].follower_name, "j0");
    let mut env = def.env();
    let mut rng = EnvRng::seed_from_u64(4);
    env.reset(&mut rng);
    let c = def.couplings.iter().find(|c| c.name == "couple").unwrap();
    let (mut worst, mut spread) = (0.0f32, (f32::MAX, f32::MIN));
    for step in 0..1200 {
        // A new random target every 20 steps, as a policy's actions come.
        let a = if step % 20 == 0 {
            random_actions(&mut rng, 1)
        } else {
            vec![env.targets()[0] / 0.785 - 1.0]
        };
        env.step(&a);
        let (q1, q0) = (
            env.joint_state("j1").unwrap().0,
            env.joint_state("j0").unwrap().0,
        );
        let len = c.length(q1, q0);
        worst = worst.max((len - len.clamp(c.range[0], c.range[1])).abs());
        spread = (spread.0.min(q1), spread.1.max(q1));
    }
    assert!(
        spread.1 - spread.0 > 1.0,
        "the leader moved over {spread:?}"
    );
    // Measured: the tendon's length leaves its ±0.001 range by at most 8.1e-5 over these 1,200
    // steps, 0.012 rad of the distal joint (the range itself allows ±0.14 rad).
    assert!(worst < 1e-4, "the tendon left its range by {worst}");
}

/// A binary STL of an axis-aligned box from `lo` to `hi`.
pub(super) fn box_stl(lo: [f32; 3], hi: [f32; 3], ascii: bool) -> Vec<u8> {
    let c = |i: usize| {
        [
            if i & 1 == 0 { lo[0] } else { hi[0] },
            if i & 2 == 0 { lo[1] } else { hi[1] },
            if i & 4 == 0 { lo[2] } else { hi[2] },
        ]
    };
    // Two triangles per face; the winding does not matter to a convex hull.
    let faces: [[usize; 3]; 12] = [
        [0, 1, 3],
        [0, 3, 2],
        [4, 5, 7],
        [4, 7, 6],
        [0, 1, 5],
        [0, 5, 4],
        [2, 3, 7],
        [2, 7, 6],
        [0, 2, 6],
        [0, 6, 4],
        [1, 3, 7],
        [1, 7, 5],
    ];
    if ascii {
        let mut s = String::from("solid slab\n");
        for f in faces {
            s.push_str("facet normal 0 0 0\nouter loop\n");
            for v in f {
                let p = c(v);
                s.push_str(&format!("vertex {} {} {}\n", p[0], p[1], p[2]));
            }
            s.push_str("endloop\nendfacet\n");
        }
        s.push_str("endsolid slab\n");
        return s.into_bytes();
    }
    let mut b = vec![0u8; 80];
    b.extend_from_slice(&(faces.len() as u32).to_le_bytes());
    for f in faces {
        b.extend_from_slice(&[0u8; 12]);
        for v in f {
            for x in c(v) {
                b.extend_from_slice(&x.to_le_bytes());
            }
        }
        b.extend_from_slice(&[0u8; 2]);
    }
    b
}

pub(super) const TABLE: &str = r#"<mujoco>
  <compiler angle="radian" meshdir="meshes"/>
  <asset><mesh name="slab" file="slab.stl" scale="1 1 1"/></asset>
  <worldbody>
    <body name="table" pos="0.2 0 0">
      <geom name="top" type="mesh" mesh="slab" pos="0 0 0.1"/>
      <geom name="look" type="mesh" mesh="missing" contype="0" conaffinity="0"/>
    </body>
    <body name="stub" pos="0 0 0">
      <geom type="box" size="0.01 0.01 0.01"/>
      <body name="link">
        <joint name="j" axis="0 0 1"/>
        <geom type="box" size="0.01 0.01 0.01" pos="0 0 0.03"/>
      </body>
    </body>
  </worldbody>
  <actuator><motor joint="j"/></actuator>
</mujoco>"#;

pub(super) const CUBE_ON_TABLE: &str = r#"
name = "cube-on-table"
description = "A cube on a table."
model = "table.xml"
root = "stub"
control_dt = 0.01
max_episode_steps = 1000
[[object]]
name = "cube"
shape = "box"
size = [0.025, 0.025, 0.025]
mass = 0.071
pos = [0.2, 0.0, 0.3]
[tps]
kind = "steps"
doc = "steps"
[[obs]]
name = "cube"
source = "object_position"
unit = "m"
doc = "where the cube is"
"#;

#[test]
fn a_cube_rests_on_a_mesh_collider_at_its_analytic_height() {
    for ascii in [false, true] {
        let slab = box_stl([-0.15, -0.15, -0.02], [0.15, 0.15, 0.02], ascii);
        let def = load(CUBE_ON_TABLE, TABLE, &[("meshes/slab.stl", slab)]).unwrap();
        let mut env = def.env();
        env.reset(&mut EnvRng::seed_from_u64(1));
        for _ in 0..300 {
            env.step(&[0.0]);
        }
        let cube = env.object_handle(0).unwrap();
        let z = env.world().sets.bodies[cube].translation().z;
        // The slab's top at 0.1 + 0.02 m, the cube's half-height above it.
        let want = 0.12 + 0.025;
        assert!(
            (z - want).abs() < 1e-3,
            "ascii {ascii}: the cube rests at {z}, want {want}"
        );
        let mut row = vec![0.0; def.spec.fields_width()];
        env.observe(&mut row);
        assert!((row[2] - z).abs() < 1e-6);
    }
    // A mesh file that is not there is the model's error, with the geom's line; a visual mesh is
    // never read.
    let e = load(
        CUBE_ON_TABLE,
        &TABLE.replace("mesh=\"slab\" pos", "mesh=\"gone\" pos"),
        &[],
    )
    .err()
    .unwrap();
    assert!(
        e.message
            .contains("the geom's mesh `gone` is not an <asset><mesh>"),
        "{e}"
    );
    assert_eq!(e.line, 6, "{e}");
    let e = load(CUBE_ON_TABLE, TABLE, &[]).err().unwrap();
    assert!(e.message.contains("cannot read the mesh"), "{e}");
}

/// A wheel on a velocity drive, a hinge with dry friction under a motor, and a body whose mass
/// comes from its `<inertial>`.
const DRIVES: &str = r#"<mujoco>
  <compiler angle="radian"/>
  <worldbody>
    <body name="stand" pos="0 0 0.5">
      <geom type="box" size="0.02 0.02 0.02" contype="0" conaffinity="0"/>
      <body name="wheel">
        <joint name="spin" axis="0 0 1"/>
        <inertial mass="0.25" pos="0 0 0" diaginertia="0.001 0.001 0.002"/>
        <geom type="cylinder" size="0.05 0.01" density="9000" contype="0" conaffinity="0"/>
      </body>
      <body name="lever" pos="0.2 0 0">
        <joint name="stuck" axis="0 0 1" frictionloss="0.05" damping="0.01"/>
        <geom type="capsule" fromto="0 0 0 0.1 0 0" size="0.01" mass="0.05" contype="0" conaffinity="0"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <velocity name="spin" joint="spin" kv="0.5" ctrlrange="-10 10" forcerange="-1 1"/>
    <motor name="push" joint="stuck" gear="0.1"/>
  </actuator>
</mujoco>"#;

const DRIVES_TASK: &str = r#"
name = "drives"
description = "Drives."
model = "drives.xml"
control_dt = 0.01
max_episode_steps = 10000
[tps]
kind = "steps"
doc = "steps"
[[obs]]
name = "speeds"
source = "joint_vel"
joints = ["spin", "stuck"]
doc = "speeds"
[[obs]]
name = "targets"
source = "joint_target"
doc = "targets"
"#;

#[test]
fn velocity_drives_friction_loss_and_inertials_do_what_mujoco_says() {
    let def = load(DRIVES_TASK, DRIVES, &[]).unwrap();
    let mut env = def.env();
    env.reset(&mut EnvRng::seed_from_u64(0));
    // The inertial's mass, not the dense cylinder's (0.7 kg), is the wheel's.
    let wheel = env.body_handle("wheel").unwrap();
    assert!((env.world().sets.bodies[wheel].mass() - 0.25).abs() < 1e-6);
    // a = 0.5 on ctrlrange -10..10: 5 rad/s. A motor torque of 0.1 x 0.4 = 0.04 N·m is below the
    // lever's 0.05 N·m of friction loss: it does not move.
    for _ in 0..300 {
        env.step(&[0.5, 0.4]);
    }
    let (_, spin) = env.joint_state("spin").unwrap();
    let (stuck, _) = env.joint_state("stuck").unwrap();
    assert!((spin - 5.0).abs() < 0.05, "the wheel spins at {spin} rad/s");
    assert!(stuck.abs() < 1e-3, "the lever crept to {stuck} rad");
    assert_eq!(env.targets()[0], 5.0);
    // 0.1 N·m beats the friction: it turns.
    for _ in 0..100 {
        env.step(&[0.5, 1.0]);
    }
    let (stuck, _) = env.joint_state("stuck").unwrap();
    assert!(stuck > 0.1, "the lever turned only {stuck} rad");
}
