//! The built-in hands: their sizes, their physics under random actions, and the cube staying on
//! the palm when the hand holds still.

use rand::{Rng, SeedableRng};

use crate::backend::EnvRng;
use crate::{Done, StepResult};

#[test]
fn shadow_hand_has_the_papers_sizes_and_isaacgymenvs_rules() {
    let d = crate::resolve("shadow-hand").unwrap();
    assert_eq!((d.spec.obs_width(), d.spec.act_dim), (42, 20));
    assert_eq!(d.spec.max_episode_steps, 600);
    assert!((d.spec.control_dt - 1.0 / 60.0).abs() < 1e-6);
    assert!(d.offline.len() >= 4);
    let crate::registry::Maker::Robot(def) = &d.maker else {
        panic!("a robot task");
    };
    assert!(def.layout.fixed_base);
    // 24 hinges, 20 of them driven; the four distal joints follow through tendons.
    assert_eq!(def.rapier().built().joints.len(), 24);
    let followers: std::collections::BTreeSet<&str> = def
        .couplings
        .iter()
        .map(|c| c.follower_name.as_str())
        .collect();
    assert_eq!(
        followers.into_iter().collect::<Vec<_>>(),
        ["robot0:FFJ0", "robot0:LFJ0", "robot0:MFJ0", "robot0:RFJ0"]
    );
    assert!(def.counts_successes());
}

#[test]
fn allegro_hand_has_the_papers_sizes() {
    let d = crate::resolve("allegro-hand").unwrap();
    assert_eq!((d.spec.obs_width(), d.spec.act_dim), (88, 16));
    assert_eq!(d.spec.max_episode_steps, 600);
    assert!((d.spec.control_dt - 1.0 / 30.0).abs() < 1e-6);
    let crate::registry::Maker::Robot(def) = &d.maker else {
        panic!("a robot task");
    };
    assert!(def.layout.fixed_base && def.rapier().built().joints.len() == 16);
    // IsaacGymEnvs' ranges.
    let range = |j: &str| def.rapier().built().joints[j].range.unwrap();
    assert_eq!(range("ffj0"), [-0.558, 0.558]);
    assert_eq!(range("thj0"), [0.279, 1.571]);
    assert_eq!(range("thj3"), [-0.279, 1.763]);
}

fn random_episode_stats(task: &str, envs: usize, steps: usize) -> (u64, u64) {
    let d = crate::resolve(task).unwrap();
    let mut t = d.make(envs, 2).unwrap();
    t.reset(7);
    let mut out = StepResult::default();
    let mut rng = EnvRng::seed_from_u64(7);
    let ad = d.spec.act_dim;
    for _ in 0..steps {
        let a: Vec<f32> = (0..envs * ad)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        t.step(&a, &mut out).unwrap();
    }
    (t.stats().blowups, t.stats().episodes)
}

#[test]
fn the_shadow_hand_does_not_blow_up_under_random_actions() {
    let (blowups, _) = random_episode_stats("shadow-hand", 30, 600);
    assert_eq!(blowups, 0);
}

/// With every target held at mid-range, how many of `envs` episodes drop the cube.
fn drops_holding_still(task: &str, envs: usize) -> usize {
    let d = crate::resolve(task).unwrap();
    let mut t = d.make(envs, 2).unwrap();
    t.reset(11);
    let mut out = StepResult::default();
    let a = vec![0.0; envs * d.spec.act_dim];
    let mut dropped = vec![false; envs];
    let mut ended = vec![false; envs];
    for _ in 0..d.spec.max_episode_steps {
        t.step(&a, &mut out).unwrap();
        for (e, done) in out.dones.iter().enumerate() {
            if ended[e] {
                continue;
            }
            match done {
                Done::Terminated => {
                    dropped[e] = true;
                    ended[e] = true;
                }
                Done::Truncated => ended[e] = true,
                Done::No => {}
            }
        }
    }
    assert_eq!(t.stats().blowups, 0);
    dropped.iter().filter(|d| **d).count()
}

#[test]
fn held_still_the_shadow_hand_keeps_the_cube_on_its_palm() {
    let drops = drops_holding_still("shadow-hand", 100);
    assert!(drops <= 10, "{drops} of 100 episodes dropped the cube");
}

#[test]
fn the_allegro_hand_does_not_blow_up_under_random_actions() {
    let (blowups, _) = random_episode_stats("allegro-hand", 30, 600);
    assert_eq!(blowups, 0);
}

#[test]
fn held_still_the_allegro_hand_keeps_the_cube_on_its_palm() {
    let drops = drops_holding_still("allegro-hand", 100);
    assert!(drops <= 10, "{drops} of 100 episodes dropped the cube");
}
