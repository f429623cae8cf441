//! Manipulation: the objects a robot acts on (reset with position noise and a random
//! orientation), the goal (a position, fixed or drawn in a box, and an orientation), success
//! (within a distance and a rotation distance of the goal) and what the TPS counts.
//!
//! The rotation distance of an object to the goal is IsaacGymEnvs':
//! `2 · asin(min(|vec(q_object · conj(q_goal))|, 1))`, the angle of the rotation between them.

use std::f32::consts::PI;

use rand::Rng;

use super::file::Orientation;
use super::physics::Physics;
use crate::backend::EnvRng;
use crate::math::{Pose, Rotation, Vector};

/// A random orientation of kind `o` (`None`: the identity).
pub fn random_rotation(o: Orientation, rng: &mut EnvRng) -> Rotation {
    match o {
        Orientation::None => Rotation::IDENTITY,
        Orientation::Xy => {
            let (a, b) = (rng.random_range(-PI..PI), rng.random_range(-PI..PI));
            Rotation::from_rotation_x(a) * Rotation::from_rotation_y(b)
        }
        Orientation::Uniform => {
            // Shoemake's method: uniform over the unit quaternions.
            let (u1, u2, u3): (f32, f32, f32) = (rng.random(), rng.random(), rng.random());
            let (s1, s2) = ((1.0 - u1).sqrt(), u1.sqrt());
            let (t2, t3) = (2.0 * PI * u2, 2.0 * PI * u3);
            Rotation::from_xyzw(s1 * t2.sin(), s1 * t2.cos(), s2 * t3.sin(), s2 * t3.cos())
                .normalize()
        }
    }
}

/// `q_object · conj(q_goal)`.
pub fn rotation_difference(object: Rotation, goal: Rotation) -> Rotation {
    object * goal.conjugate()
}

/// The angle of the rotation from the goal's orientation to the object's, rad.
pub fn rotation_distance(object: Rotation, goal: Rotation) -> f32 {
    let d = rotation_difference(object, goal);
    2.0 * Vector::new(d.x, d.y, d.z).length().min(1.0).asin()
}

/// An object as the task file resets it.
#[derive(Clone, Debug)]
pub struct ObjectDef {
    /// Each start coordinate gets U(−x, x), m.
    pub position_noise: f32,
    /// The start orientation at each reset.
    pub orientation: Orientation,
}

/// An object's start pose with its reset noise: `start` moved by U(−x, x) per coordinate, turned
/// as the task file says.
pub fn start_pose(start: &Pose, def: &ObjectDef, rng: &mut EnvRng) -> Pose {
    let n = def.position_noise;
    let mut p = start.translation;
    if n > 0.0 {
        for k in 0..3 {
            p[k] += rng.random_range(-n..n);
        }
    }
    let rot = match def.orientation {
        Orientation::None => start.rotation,
        o => random_rotation(o, rng),
    };
    Pose::from_parts(p, rot)
}

/// Where goal positions come from.
#[derive(Clone, Debug)]
pub enum GoalPosition {
    /// Always here.
    Fixed(Vector),
    /// Drawn uniformly in this box at each reset.
    Box(Vector, Vector),
}

/// The goal as the task file defines it.
#[derive(Clone, Debug)]
pub struct GoalDef {
    /// Its position.
    pub position: GoalPosition,
    /// Its orientation.
    pub orientation: Orientation,
    /// A success draws a new goal and the episode goes on (else it ends).
    pub resample_on_success: bool,
}

impl GoalDef {
    /// A new goal: (position, orientation).
    pub fn sample(&self, rng: &mut EnvRng) -> (Vector, Rotation) {
        let p = match self.position {
            GoalPosition::Fixed(p) => p,
            GoalPosition::Box(lo, hi) => {
                let mut p = lo;
                for k in 0..3 {
                    if hi[k] > lo[k] {
                        p[k] = rng.random_range(lo[k]..hi[k]);
                    }
                }
                p
            }
        };
        (p, random_rotation(self.orientation, rng))
    }
}

/// The point that must reach the goal.
#[derive(Clone, Debug)]
pub enum Point {
    /// An object's origin, by index.
    Object(usize),
    /// A point fixed on a model body's rigid body (a site, or a body's origin): the body and
    /// the point's position in its carrier's frame.
    OnBody(usize, Vector),
}

impl Point {
    /// Where it is now in environment `env`.
    pub fn position<P: Physics>(&self, phys: &P, env: usize) -> Vector {
        match self {
            Point::Object(k) => phys.object_pose(env, *k).translation,
            Point::OnBody(b, local) => phys.body_pose(env, *b).transform_point(*local),
        }
    }
}

/// What a success is.
#[derive(Clone, Debug)]
pub struct SuccessDef {
    /// The point that must reach the goal.
    pub point: Point,
    /// Within this distance of the goal position, m.
    pub position_tolerance: Option<f32>,
    /// Within this rotation distance of the goal (objects only), rad.
    pub rotation_tolerance: Option<f32>,
}

impl SuccessDef {
    /// Whether the point is at the goal: (distance, rotation distance) within the tolerances.
    pub fn reached(&self, distance: f32, rotation: Option<f32>) -> bool {
        self.position_tolerance.is_none_or(|t| distance <= t)
            && self
                .rotation_tolerance
                .is_none_or(|t| rotation.is_some_and(|r| r <= t))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn random_rotations_are_unit_and_spread() {
        let mut rng = EnvRng::seed_from_u64(4);
        for o in [Orientation::Uniform, Orientation::Xy] {
            let mut mean_angle = 0.0;
            for _ in 0..2000 {
                let q = random_rotation(o, &mut rng);
                assert!((q.length() - 1.0).abs() < 1e-5);
                mean_angle += rotation_distance(q, Rotation::IDENTITY) / 2000.0;
            }
            // A uniform rotation's angle averages π/2 + 2/π ≈ 2.21 rad.
            if o == Orientation::Uniform {
                assert!(
                    (mean_angle - (PI / 2.0 + 2.0 / PI)).abs() < 0.06,
                    "{mean_angle}"
                );
            } else {
                assert!(mean_angle > 1.5, "{mean_angle}");
            }
        }
        assert_eq!(
            random_rotation(Orientation::None, &mut rng),
            Rotation::IDENTITY
        );
    }

    #[test]
    fn the_rotation_distance_is_the_angle_between() {
        let a = Rotation::from_rotation_z(0.3);
        let b = Rotation::from_rotation_z(-0.2);
        assert!((rotation_distance(a, b) - 0.5).abs() < 1e-5);
        assert!(rotation_distance(a, a).abs() < 1e-3);
        // A quaternion and its negation are the same rotation.
        assert!(rotation_distance(a, -a).abs() < 1e-3);
        let s = SuccessDef {
            point: Point::Object(0),
            position_tolerance: Some(0.05),
            rotation_tolerance: Some(0.1),
        };
        assert!(s.reached(0.04, Some(0.09)));
        assert!(!s.reached(0.06, Some(0.09)));
        assert!(!s.reached(0.04, Some(0.2)));
        assert!(!s.reached(0.04, None));
    }
}
