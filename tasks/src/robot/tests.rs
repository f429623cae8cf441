//! Robot tasks: the built-in ant and humanoid read what their fields name, episodes end and
//! score as their files say, runs repeat per seed, and bad task files are refused whole.

use std::f32::consts::{PI, TAU};
use std::path::Path;
use std::sync::Arc;

use rand::{Rng, SeedableRng};
use rapier3d::prelude::*;

use super::tests_one::One;
use super::{RobotDef, TaskFileError};
use crate::backend::EnvRng;
use crate::{Done, StepResult, Task};

fn def_of(name: &str) -> Arc<RobotDef> {
    match crate::resolve(name).unwrap().maker {
        crate::registry::Maker::Robot(d) => d,
        _ => panic!("{name} is not a robot task"),
    }
}

fn random_actions(rng: &mut EnvRng, n: usize) -> Vec<f32> {
    (0..n).map(|_| rng.random_range(-1.0..1.0)).collect()
}

/// The values of field `name` in a row of `spec`.
fn field<'a>(spec: &crate::TaskSpec, row: &'a [f32], name: &str) -> &'a [f32] {
    let l = spec.layout();
    let p = l
        .fields
        .iter()
        .find(|p| p.field.name == name)
        .unwrap_or_else(|| panic!("no field {name}"));
    &row[p.offset..p.offset + p.field.width]
}

fn close(got: &[f32], want: &[f32], tol: f32, what: &str) {
    assert_eq!(got.len(), want.len(), "{what}: width");
    for (k, (g, w)) in got.iter().zip(want).enumerate() {
        assert!(
            (g - w).abs() <= tol * (1.0 + w.abs()),
            "{what}[{k}]: read {g}, the simulator says {w}"
        );
    }
}

fn vec3(v: Vector) -> [f32; 3] {
    [v.x, v.y, v.z]
}

#[test]
fn ant_and_humanoid_have_the_papers_sizes() {
    for (name, obs, act) in [("ant", 60, 8), ("humanoid", 108, 21)] {
        let d = crate::resolve(name).unwrap();
        assert_eq!((d.spec.obs_width(), d.spec.act_dim), (obs, act), "{name}");
        assert_eq!(d.spec.max_episode_steps, 1000);
        assert!(d.offline.len() >= 5, "{name} has an offline unit library");
        let train = d.train.as_ref().expect("a [train] table");
        assert!(
            train.contains_key("envs") && train.contains_key("ppo"),
            "{name}"
        );
        for f in d.spec.obs.iter().chain(&d.spec.extra) {
            assert!(!f.doc.is_empty(), "{name}.{} has a doc", f.name);
        }
    }
}

/// The state each field names, computed here from the rapier bodies (not by the task's reader):
/// rotations from their matrices, hinge angles from the relative pose of the two links.
fn check_fields(name: &str, steps: usize) {
    let def = def_of(name);
    let spec = &def.spec;
    let mut env = def.env();
    let mut rng = EnvRng::seed_from_u64(3);
    env.reset(&mut rng);
    let mut act = vec![0.0; spec.act_dim];
    for _ in 0..steps {
        act = random_actions(&mut rng, spec.act_dim);
        env.step(&act);
    }
    let before = {
        let p = env.world().sets.bodies[def.rapier().built().body_handle[def.layout.root]]
            .translation();
        let t = Vector::from(def.file.target.position);
        ((t.x - p.x).powi(2) + (t.y - p.y).powi(2)).sqrt()
    };
    act = random_actions(&mut rng, spec.act_dim);
    env.step(&act);
    let mut row = vec![0.0; spec.fields_width()];
    env.observe(&mut row);
    let bodies = &env.world().sets.bodies;
    let torso = &bodies[def.rapier().built().body_handle[def.layout.root]];
    let (p, q) = (torso.translation(), *torso.rotation());
    let (fwd, left, up) = (q * Vector::X, q * Vector::Y, q * Vector::Z);
    let target = Vector::from(def.file.target.position);
    let to_target = Vector::new(target.x - p.x, target.y - p.y, 0.0);
    let dist = to_target.length();
    let yaw = fwd.y.atan2(fwd.x);
    let roll = left.z.atan2(up.z);
    let wrap = |a: f32, two_pi: bool| {
        let x = a.rem_euclid(TAU);
        if two_pi || x <= PI { x } else { x - TAU }
    };
    let two_pi = name == "ant";
    let tol = 2e-3;
    close(
        field(spec, &row, "torso_height"),
        &[p.z],
        tol,
        "torso_height",
    );
    close(field(spec, &row, "torso_pos"), &vec3(p), tol, "torso_pos");
    close(
        field(spec, &row, "lin_vel"),
        &vec3(q.inverse() * torso.linvel()),
        tol,
        "lin_vel",
    );
    let ang_scale = if name == "humanoid" { 0.25 } else { 1.0 };
    close(
        field(spec, &row, "ang_vel"),
        &vec3(q.inverse() * torso.angvel() * ang_scale),
        tol,
        "ang_vel",
    );
    close(field(spec, &row, "yaw"), &[wrap(yaw, two_pi)], tol, "yaw");
    close(
        field(spec, &row, "roll"),
        &[wrap(roll, two_pi)],
        tol,
        "roll",
    );
    let toward = to_target.y.atan2(to_target.x);
    close(
        field(spec, &row, "angle_to_target"),
        &[wrap(toward - yaw, false)],
        tol,
        "angle_to_target",
    );
    close(field(spec, &row, "up_proj"), &[up.z], tol, "up_proj");
    close(
        field(spec, &row, "heading_proj"),
        &[fwd.dot(to_target / dist)],
        tol,
        "heading_proj",
    );
    close(
        field(spec, &row, "progress"),
        &[(before - dist) / def.file.control_dt],
        1e-2,
        "progress",
    );
    close(field(spec, &row, "prev_actions"), &act, 0.0, "prev_actions");
    // Hinges: the angle from the two links' rotation relative to the model pose, the velocity
    // from their angular velocities; dof_pos maps the angle onto [-1, 1] over the limits.
    let vel_scale = if name == "ant" { 0.2 } else { 0.1 };
    let (mut pos, mut vel, mut force) = (Vec::new(), Vec::new(), Vec::new());
    for (k, a) in def.actions.iter().enumerate() {
        let super::drive::ActionKind::Torque {
            gear,
            ctrl: [lo, hi],
        } = a.kind
        else {
            panic!("{name}'s actions are torques");
        };
        let j = &def.rapier().built().joints[&a.joint];
        let rest = {
            let s = &def.rapier().built().sets.bodies;
            s[j.parent].rotation().inverse() * *s[j.child].rotation()
        };
        let now = bodies[j.parent].rotation().inverse() * *bodies[j.child].rotation();
        let d = rest.inverse() * now;
        let angle = 2.0 * (Vector::new(d.x, d.y, d.z).dot(j.axis)).atan2(d.w);
        let [rlo, rhi] = j.range.expect("every actuated joint is limited");
        pos.push((2.0 * angle - rhi - rlo) / (rhi - rlo));
        // The hinge's generalised velocity in its multibody (the links' rigid-body velocities
        // are synchronised from it at a different point of the step, so they are not the state).
        let (mb, link) = env.world().sets.multibody_joints.get(j.handle).unwrap();
        let dof = mb.link(link).unwrap().assembly_id();
        vel.push(mb.generalized_velocity()[dof] * vel_scale);
        force.push((lo + (act[k] + 1.0) * 0.5 * (hi - lo)) * gear * 0.01);
    }
    close(field(spec, &row, "dof_pos"), &pos, 1e-2, "dof_pos");
    close(field(spec, &row, "dof_vel"), &vel, 2e-2, "dof_vel");
    if name == "humanoid" {
        close(field(spec, &row, "dof_force"), &force, 1e-4, "dof_force");
    }
}

#[test]
fn every_ant_field_reads_the_state_it_names() {
    check_fields("ant", 40);
}

#[test]
fn every_humanoid_field_reads_the_state_it_names() {
    check_fields("humanoid", 10);
}

/// The feet carry the robot: standing still, the vertical contact forces on the feet sum to its
/// weight on average (1.001 times it over 100 steps); in the air before it lands, they are zero.
#[test]
fn foot_contacts_carry_the_ants_weight() {
    let def = def_of("ant");
    let spec = &def.spec;
    let mut env = def.env();
    let mut rng = EnvRng::seed_from_u64(0);
    env.reset(&mut rng);
    let mut row = vec![0.0; spec.fields_width()];
    let feet = [
        "front_left_foot",
        "front_right_foot",
        "left_back_foot",
        "right_back_foot",
    ];
    let vertical = |env: &One, row: &[f32]| -> f32 {
        let w = field(spec, row, "foot_forces");
        feet.iter()
            .enumerate()
            .map(|(n, foot)| {
                let rot = *env.world().sets.bodies[env.body_handle(foot).unwrap()].rotation();
                (rot * Vector::new(w[6 * n], w[6 * n + 1], w[6 * n + 2]) / 0.1).z
            })
            .sum()
    };
    env.step(&[0.0; 8]);
    env.observe(&mut row);
    assert_eq!(
        vertical(&env, &row),
        0.0,
        "no contact in the first step, above the floor"
    );
    for _ in 0..150 {
        env.step(&[0.0; 8]);
    }
    // The per-step reading varies from step to step while the resting ant's contacts settle
    // (between 0.4 and 1.5 times its weight with one collision pass per control step), so the
    // check is on the mean over 100 steps.
    let mut sum = 0.0;
    for _ in 0..100 {
        env.step(&[0.0; 8]);
        env.observe(&mut row);
        sum += vertical(&env, &row);
    }
    let mass: f32 = env.world().sets.bodies.iter().map(|(_, b)| b.mass()).sum();
    let weight = mass * 9.81;
    let up = sum / 100.0;
    assert!(
        (up - weight).abs() < 0.05 * weight,
        "feet carry {up} N of a {weight} N ant on average"
    );
}

#[test]
fn runs_repeat_per_seed_and_across_threads() {
    for name in ["ant", "humanoid"] {
        let d = crate::resolve(name).unwrap();
        let run = |seed: u64, threads: usize| {
            let mut t = d.make(3, threads).unwrap();
            t.reset(seed);
            let mut rng = EnvRng::seed_from_u64(11);
            let mut out = StepResult::default();
            let mut rows = Vec::new();
            for _ in 0..30 {
                let a = random_actions(&mut rng, 3 * d.spec.act_dim);
                t.step(&a, &mut out).unwrap();
                rows.extend_from_slice(&out.rows);
            }
            rows
        };
        let a = run(5, 1);
        assert_eq!(a, run(5, 1), "{name}: same seed, same rows");
        assert_eq!(a, run(5, 2), "{name}: threads do not change the rows");
        assert_ne!(a, run(6, 1), "{name}: another seed starts elsewhere");
    }
}

/// A task file of the test's own, beside the built-in ant model.
fn ant_variant(edit: impl Fn(String) -> String) -> Result<RobotDef, TaskFileError> {
    let text = edit(include_str!("../../models/ant.toml").to_string());
    super::tests_one::parse_with_model(
        &text,
        Path::new("variant.toml"),
        include_str!("../../models/ant.xml"),
        &super::mjcf::disk,
    )
}

#[test]
fn a_fall_below_the_termination_height_ends_the_episode_and_scores_its_progress() {
    // Started below the termination height: the first step fails.
    let low = ant_variant(|t| t.replace("root_height = 0.44", "root_height = 0.2")).unwrap();
    let low = Arc::new(low);
    let mut t = low.frame(2, 1);
    t.reset(0);
    let mut out = StepResult::default();
    t.step(&[0.0; 16], &mut out).unwrap();
    assert_eq!(out.dones, vec![Done::Terminated; 2]);
    assert_eq!(out.episodes.len(), 2);

    // Truncated after 20 steps from the origin with no noise: the episode's TPS is the distance
    // to the target at the start (1000 m) less the distance at the end.
    let short = ant_variant(|t| {
        t.replace("max_episode_steps = 1000", "max_episode_steps = 20")
            .replace("joint_noise = 0.2", "joint_noise = 0.0")
            .replace("joint_velocity_noise = 0.1", "joint_velocity_noise = 0.0")
    })
    .unwrap();
    let short = Arc::new(short);
    let mut t = short.frame(1, 1);
    t.reset(0);
    let mut rng = EnvRng::seed_from_u64(2);
    for s in 1..=20 {
        t.step(&random_actions(&mut rng, 8), &mut out).unwrap();
        if s < 20 {
            assert_eq!(out.dones, vec![Done::No], "step {s}");
        }
    }
    assert_eq!(out.dones, vec![Done::Truncated]);
    let pos = field(&short.spec, &out.rows, "torso_pos");
    let end = ((1000.0 - pos[0]).powi(2) + pos[1].powi(2)).sqrt();
    let (env, tps) = out.episodes[0];
    assert_eq!(env, 0);
    assert!(
        (tps - f64::from(1000.0 - end)).abs() < 1e-3,
        "TPS {tps}, travelled {}",
        1000.0 - end
    );
    assert!(tps.abs() > 1e-4, "the random actions moved it");
    assert_eq!(t.tps(), tps);
}

#[test]
fn bad_task_files_are_refused_with_the_line_and_the_name() {
    // (text, its replacement, the message); the error names the replacement's line.
    let cases = [
        (
            "substeps = 1",
            "substeps = 1\nsubstep = 3",
            "unknown field `substep`",
        ),
        (
            "\"front_left_foot\"",
            "\"front_left_hoof\"",
            "the model has no body `front_left_hoof`",
        ),
        (
            "source = \"joint_vel\"",
            "source = \"joint_vel\"\njoints = [\"hip_9\"]",
            "the model has no joint `hip_9`",
        ),
        (
            "control_dt = 0.0166",
            "control_dt = -1.0",
            "control_dt = -1: must be a positive number",
        ),
        (
            "source = \"yaw\"",
            "source = \"yawn\"",
            "unknown variant `yawn`",
        ),
    ];
    for (from, to, msg) in cases {
        let text = include_str!("../../models/ant.toml").replacen(from, to, 1);
        let last = to.lines().last().unwrap();
        let line = text[..text.find(last).unwrap()].matches('\n').count() as u32 + 1;
        let e = match ant_variant(|_| text.clone()) {
            Ok(_) => panic!("accepted a task file that should fail with {msg}"),
            Err(e) => e,
        };
        assert_eq!(e.file, "variant.toml", "{e}");
        assert!(e.message.contains(msg), "{e}");
        assert_eq!(e.line, line, "{e}");
    }
    // A bad range in the model is the model's error, with its line.
    let bad =
        include_str!("../../models/ant.xml").replacen("range=\"30 100\"", "range=\"100 30\"", 1);
    let e = super::tests_one::parse_with_model(
        include_str!("../../models/ant.toml"),
        Path::new("ant.toml"),
        &bad,
        &super::mjcf::disk,
    )
    .err()
    .unwrap();
    assert_eq!(e.file, "ant.xml");
    assert!(e.message.contains("low must be below high"), "{e}");
    let want = bad[..bad.find("range=\"100 30\"").unwrap()]
        .matches('\n')
        .count() as u32
        + 1;
    assert_eq!(e.line, want, "{e}");
    // Through `resolve`, a missing file is a task error naming it.
    let e = crate::resolve("no/such/robot.toml").err().unwrap();
    assert!(matches!(e, crate::TaskError::File(_)), "{e}");
    assert!(
        e.to_string()
            .starts_with("no/such/robot.toml:0: cannot read"),
        "{e}"
    );
}

#[test]
fn a_body_faster_than_the_files_cap_is_a_blowup_not_an_episode() {
    // Full torque, random signs: the humanoid's forearms and feet pass 20 m/s within a few
    // steps. With a cap that low those environments are reset and counted; without, they run on.
    // (The built-in file's cap is 200 m/s: only the physics' real divergences pass it.)
    assert_eq!(
        def_of("humanoid").file.termination.max_body_speed,
        Some(200.0)
    );
    let with_cap = |cap: &str| {
        Arc::new(
            super::tests_one::parse_with_model(
                &include_str!("../../models/humanoid.toml").replace("max_body_speed = 200.0", cap),
                Path::new("h.toml"),
                include_str!("../../models/humanoid.xml"),
                &super::mjcf::disk,
            )
            .unwrap(),
        )
    };
    let capped = with_cap("max_body_speed = 20.0");
    let uncapped = with_cap("");
    let run = |def: &Arc<RobotDef>| {
        let mut t = def.frame(8, 1);
        t.reset(3);
        let mut out = StepResult::default();
        let mut fastest = 0.0f32;
        let mut rng = EnvRng::seed_from_u64(3);
        for _ in 0..100 {
            let a: Vec<f32> = (0..8 * 21)
                .map(|_| if rng.random_bool(0.5) { 1.0 } else { -1.0 })
                .collect();
            t.step(&a, &mut out).unwrap();
            let rw = def.spec.row_width();
            for e in 0..8 {
                let v = field(&def.spec, &out.rows[e * rw..(e + 1) * rw], "lin_vel");
                fastest = fastest.max(Vector::new(v[0], v[1], v[2]).length());
            }
        }
        (t.stats().blowups, fastest)
    };
    let (blowups, fastest) = run(&capped);
    assert!(blowups > 0, "the cap caught none");
    assert!(fastest <= 20.0, "a torso at {fastest} m/s got through");
    assert_eq!(run(&uncapped).0, 0, "without the cap nothing is a blow-up");
}

#[test]
fn a_model_the_articulated_engine_cannot_step_is_refused_with_its_line() {
    // The ant's torso, free joint and all, hung under a welded body: rapier takes it, the
    // articulated engine (free joints only at the top of a tree) refuses it, naming the joint.
    let xml = include_str!("../../models/ant.xml")
        .replacen(
            "<body name=\"torso\" pos=\"0 0 0.75\">",
            "<body name=\"mount\" pos=\"0 0 0\">\n<body name=\"torso\" pos=\"0 0 0.75\">",
            1,
        )
        .replacen("</worldbody>", "</body>\n</worldbody>", 1);
    let text = include_str!("../../models/ant.toml").replacen(
        "model = \"ant.xml\"",
        "model = \"ant.xml\"\nphysics = \"articulated\"",
        1,
    );
    let parsed =
        super::tests_one::parse_with_model(&text, Path::new("ant.toml"), &xml, &super::mjcf::disk);
    if std::env::var("SDKRE_PHYSICS").as_deref() == Ok("rapier") {
        // `sdkre --physics rapier` (CI's second pass over the robot tests) outranks the file.
        assert!(parsed.is_ok(), "rapier takes the model");
        return;
    }
    let e = parsed.err().expect("refused");
    assert_eq!(e.file, "ant.xml", "{e}");
    assert!(
        e.message
            .contains("the articulated engine cannot step this model")
            && e.message.contains("joint `root`"),
        "{e}"
    );
    let want = xml[..xml.find("<freejoint").unwrap()].matches('\n').count() as u32 + 1;
    assert_eq!(e.line, want, "{e}");
}
