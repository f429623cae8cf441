//! Objects, goals and successes: the push example's box, what ends its episodes and what its
//! TPS counts, which geoms touch it, and keys checked against each other.

use rapier3d::prelude::*;

use super::tests_manip::{
    ARM, COUPLED, CUBE_ON_TABLE, FINGER, REACH, TABLE, box_stl, load, random_actions,
};
use crate::backend::EnvRng;
use crate::{StepResult, Task};
use rand::SeedableRng;

/// The example of `tasks/models/arm/push.xml`.
const PUSH_ARM: &str = include_str!("../../models/arm/push.xml");

/// The example of `tasks/models/arm/push.toml`.
const PUSH: &str = include_str!("../../models/arm/push.toml");

#[test]
fn an_object_reaching_the_goal_is_a_success_that_ends_the_episode_or_draws_a_new_goal() {
    let def = load(PUSH, PUSH_ARM, &[]).unwrap();
    assert!(def.counts_successes());
    let mut env = def.env();
    let mut rng = EnvRng::seed_from_u64(6);
    env.reset(&mut rng);
    let cube = env.object_handle(0).unwrap();
    let p = env.world().sets.bodies[cube].translation();
    assert!(
        (p.x - 0.3).abs() <= 0.01 && (p.y + 0.06).abs() <= 0.01,
        "{p}"
    );
    assert!(!env.terminated() && env.perf() == 0.0);
    // Put the box on the goal by hand: the next step is a success and the episode ends.
    let teleport = |env: &mut super::tests_one::One, at: Vector| {
        let b = env.object_handle(0).unwrap();
        env.world_mut().sets.bodies[b].set_translation(at, true);
    };
    teleport(&mut env, Vector::new(0.3, -0.19, 0.03));
    env.step(&[0.0, 0.0]);
    assert!(env.terminated() && env.perf() == 1.0 && env.successes() == 1);
    // With resample_on_success the episode goes on, and the goal moves at the next step.
    let def = load(
        &PUSH
            .replace("position = [0.3, -0.2, 0.03]", "position_min = [0.2, -0.25, 0.03]\nposition_max = [0.35, -0.15, 0.03]\nresample_on_success = true"),
        PUSH_ARM,
        &[],
    )
    .unwrap();
    let mut env = def.env();
    env.reset(&mut rng);
    let g = env.goal().0;
    teleport(&mut env, g);
    env.step(&[0.0, 0.0]);
    assert!(!env.terminated() && env.perf() == 1.0);
    assert_eq!(
        env.goal().0,
        g,
        "the reward row still sees the goal it reached"
    );
    env.step(&[0.0, 0.0]);
    assert_ne!(env.goal().0, g);
    // A box knocked away is a drop that ends the episode.
    teleport(&mut env, Vector::new(1.5, 0.0, 0.03));
    env.step(&[0.0, 0.0]);
    assert!(env.terminated());
}

#[test]
fn consecutive_successes_are_averaged_as_isaacgymenvs_does() {
    let def = load(PUSH, PUSH_ARM, &[]).unwrap();
    let mut t = def.frame(2, 1).with_running_average();
    t.reset(1);
    assert_eq!(t.stats().running_average, Some(0.0));
    let mut out = StepResult::default();
    for _ in 0..100 {
        t.step(&[0.0; 4], &mut out).unwrap();
    }
    // Both episodes truncated with no success: 0.1 · 0 + 0.9 · 0.
    assert_eq!(t.stats().running_average, Some(0.0));
    assert_eq!(t.stats().episodes, 2);
}

#[test]
fn manipulation_keys_are_checked_against_the_model_and_each_other() {
    let cases: &[(&str, &str, &str)] = &[
        (
            PUSH,
            "site = \"tip\"\nunit = \"m\"\ndoc = \"the arm's tip\"",
            "site = \"nib\"\nunit = \"m\"\ndoc = \"the arm's tip\"",
        ),
        (
            PUSH,
            "object = \"box\"\nposition_tolerance",
            "object = \"crate\"\nposition_tolerance",
        ),
        (
            PUSH,
            "shape = \"box\"\nsize = [0.03, 0.03, 0.03]",
            "shape = \"box\"\nsize = [0.03, 0.03]",
        ),
        (
            PUSH,
            "[success]\nobject = \"box\"\nposition_tolerance = 0.04",
            "[success]\nobject = \"box\"",
        ),
        (
            PUSH,
            "[goal]\nposition = [0.3, -0.2, 0.03]",
            "[goal]\nposition_min = [0.3, -0.2, 0.03]",
        ),
        (
            PUSH,
            "kind = \"successes\"",
            "kind = \"successes\"\nlast_steps = 3\nfrobnicate = 1",
        ),
        (
            REACH,
            "[tps]\nkind = \"distance\"",
            "[success]\nsite = \"tip\"\nrotation_tolerance = 0.1\n\n[tps]\nkind = \"distance\"",
        ),
    ];
    let want = [
        "the model has no site `nib`",
        "success: no object `crate`",
        "a box takes 3 positive size value(s)",
        "give position_tolerance, rotation_tolerance or both",
        "give `position`, or `position_min` and `position_max`",
        "unknown field `frobnicate`",
        "rotation_tolerance needs an object",
    ];
    for ((toml, from, to), want) in cases.iter().zip(want) {
        assert!(
            toml.contains(from),
            "the case's text is in the file: {from}"
        );
        let xml = if *toml == PUSH { PUSH_ARM } else { ARM };
        let e = load(&toml.replace(from, to), xml, &[]).err().unwrap();
        assert!(e.message.contains(want), "want {want:?}, got {e}");
        assert_eq!(e.file, "t/task.toml", "{e}");
        assert!(e.line > 1, "{e}");
    }
    // A <motor> cannot take position actions; a tendon of three joints and a spatial tendon are
    // refused by name.
    let e = load(
        &CUBE_ON_TABLE.replace("[[object]]", "action_mode = \"position\"\n[[object]]"),
        TABLE,
        &[("meshes/slab.stl", box_stl([0.0; 3], [1.0; 3], false))],
    )
    .err()
    .unwrap();
    assert!(e.message.contains("is a <motor> (a torque)"), "{e}");
    let e = load(
        FINGER,
        &COUPLED.replace(
            "</tendon>",
            "<spatial name=\"rope\"><site site=\"a\"/></spatial></tendon>",
        ),
        &[],
    )
    .err()
    .unwrap();
    assert!(
        e.message.contains("<tendon><spatial> is not supported"),
        "{e}"
    );
}

#[test]
fn visual_geoms_are_not_built_and_contype_conaffinity_decide_contacts() {
    // The push arm's base is visual only: nothing of it is in the world.
    let def = load(PUSH, PUSH_ARM, &[]).unwrap();
    let base = def.model.body("base").unwrap();
    assert!(def.rapier().built().colliders[base].is_empty());
    // A box dropped on the arm's upper link (contype 1, conaffinity 1) lands on it (where it
    // may later tip off the round capsule); with both of the link's bits zero it falls through
    // to the floor: 0.17 m of free fall take 0.19 s, so after 0.24 s it is down.
    let drop_on = |xml: &str| {
        let def = load(
            &PUSH
                .replace("pos = [0.3, -0.06, 0.03]", "pos = [0.1, 0.0, 0.2]")
                .replace("position_noise = 0.01", "position_noise = 0.0"),
            xml,
            &[],
        )
        .unwrap();
        let mut env = def.env();
        env.reset(&mut EnvRng::seed_from_u64(2));
        for _ in 0..12 {
            env.step(&[0.0, 0.0]);
        }
        env.world().sets.bodies[env.object_handle(0).unwrap()]
            .translation()
            .z
    };
    let on_links = drop_on(PUSH_ARM);
    assert!(on_links > 0.07, "{on_links}");
    let through = drop_on(&PUSH_ARM.replace(
        "size=\"0.02\" density=\"500\"/>\n        <body",
        "size=\"0.02\" density=\"500\" contype=\"0\" conaffinity=\"0\"/>\n        <body",
    ));
    assert!(through < 0.04, "{through}");
}

#[test]
fn runs_of_manipulation_tasks_repeat_per_seed() {
    let def = load(PUSH, PUSH_ARM, &[]).unwrap();
    let run = || {
        let mut t = def.frame(3, 1);
        t.reset(11);
        let mut out = StepResult::default();
        let mut rng = EnvRng::seed_from_u64(8);
        let mut rows = Vec::new();
        for _ in 0..120 {
            let a = random_actions(&mut rng, 6);
            t.step(&a, &mut out).unwrap();
            rows.extend_from_slice(&out.rows);
        }
        rows
    };
    assert_eq!(run(), run());
}
