//! Ball-balance: keep a ball on a round tray by tilting it with three actuated legs.
//!
//! Physics: a tray of radius 0.4 m rests on three vertical linear actuators ("legs") placed
//! 120° apart, 0.25 m from the tray's centre. Each leg is a position servo: the action, in
//! [−1, 1], sets its target extension within ±0.08 m of the nominal 0.5 m height; the leg moves
//! towards the target with gain 20 1/s, at most 0.5 m/s. The tray's pose follows from the three
//! leg tips (the plane through them), as a kinematic body whose velocity rapier infers from the
//! pose change, so the ball feels every tilt and heave. The ball is a 5 cm radius, 0.1 kg solid
//! sphere with friction 1.0 on the tray; gravity 9.81 m/s² along −z. Control at 50 Hz (dt 0.02 s)
//! with 4 solver substeps; the servos are integrated in 4 sub-intervals per step.
//!
//! Episodes start with a level tray and the ball resting within 0.15 m of the centre, rolling at
//! up to 0.2 m/s. They fail when the ball's centre leaves the tray's rim or drops 0.1 m below the
//! tray surface, and are truncated after 500 steps. TPS = mean number of steps the ball stays on
//! the tray (at most 500).

use rand::Rng;
use rapier3d::prelude::*;

use super::scenes::{BuiltIn, SceneEnv};
use super::world::{Sets, World};
use crate::backend::EnvRng;
use crate::scene::{Scene, Solid, Tint};
use crate::spec::{Field, TaskSpec};
use crate::tps::TpsAgg;

/// Tray radius, m.
pub const TRAY_RADIUS: f32 = 0.4;
/// Ball radius, m.
pub const BALL_RADIUS: f32 = 0.05;
const LEG_RADIUS: f32 = 0.25;
const NOMINAL_HEIGHT: f32 = 0.5;
const LEG_TRAVEL: f32 = 0.08;
const SERVO_GAIN: f32 = 20.0;
const SERVO_SPEED: f32 = 0.5;
const TRAY_THICKNESS: f32 = 0.02;
const DT: f32 = 0.02;

/// One ball-balance environment.
pub struct BallBalance {
    world: World,
    tray: RigidBodyHandle,
    ball: RigidBodyHandle,
    tray_collider: ColliderHandle,
    ball_collider: ColliderHandle,
    /// Leg extensions relative to nominal, and their velocities.
    legs: [f32; 3],
    leg_vel: [f32; 3],
    tray_pose: Pose,
    tray_angvel: Vector,
    touching: bool,
}

fn leg_angle(i: usize) -> f32 {
    std::f32::consts::FRAC_PI_2 + i as f32 * 2.0 * std::f32::consts::PI / 3.0
}

/// The tray's pose (origin at the centre of its top surface, z along its normal) for leg
/// extensions `legs`.
fn tray_pose(legs: &[f32; 3]) -> Pose {
    let tips: [Vector; 3] = std::array::from_fn(|i| {
        let a = leg_angle(i);
        Vector::new(
            LEG_RADIUS * a.cos(),
            LEG_RADIUS * a.sin(),
            NOMINAL_HEIGHT + legs[i],
        )
    });
    let normal = (tips[1] - tips[0]).cross(tips[2] - tips[0]).normalize();
    let normal = if normal.z < 0.0 { -normal } else { normal };
    let centre = (tips[0] + tips[1] + tips[2]) / 3.0;
    Pose::from_parts(centre, Rotation::from_rotation_arc(Vector::Z, normal))
}

impl BallBalance {
    fn ball_offset(&self) -> Vector {
        self.world.sets.bodies[self.ball].translation() - self.tray_pose.translation
    }
}

impl BuiltIn for BallBalance {
    fn spec() -> TaskSpec {
        TaskSpec {
            name: "ball-balance".into(),
            description: "Keep a ball balanced at the centre of a round tray (radius 0.4 m) by tilting the tray \
                          with three vertical legs, without letting the ball roll off.".into(),
            obs: vec![
                Field::array(
                    "leg_pos",
                    3,
                    "m",
                    "extension of the three legs from their nominal height, each within +-0.08",
                ),
                Field::array("leg_vel", 3, "m/s", "leg extension velocities"),
                Field::quat(
                    "tray_rot",
                    "tray orientation; tray_rot.up() is the tray's surface normal",
                ),
                Field::vec3("tray_angvel", "rad/s", "tray angular velocity, world frame"),
                Field::vec3(
                    "ball_pos",
                    "m",
                    "ball centre relative to the centre of the tray surface, world frame (z is about +0.05 when resting)",
                ),
                Field::vec3("ball_vel", "m/s", "ball linear velocity, world frame"),
                Field::vec3("ball_angvel", "rad/s", "ball angular velocity, world frame"),
                Field::scalar(
                    "ball_contact",
                    "",
                    "1 when the ball touches the tray, else 0",
                ),
            ],
            extra: Vec::new(),
            act_dim: 3,
            act_doc: "actions[i]: target extension of leg i, -1..1 maps to -0.08..0.08 m (legs at 90, 210 and 330 degrees around z)".into(),
            max_episode_steps: 500,
            control_dt: DT,
            tps_doc: "mean number of steps the ball stays on the tray per episode (max 500)".into(),
        }
    }

    fn tps_agg() -> TpsAgg {
        TpsAgg::Sum
    }

    fn new() -> BallBalance {
        let mut sets = Sets::default();
        let pose = tray_pose(&[0.0; 3]);
        let tray = sets
            .bodies
            .insert(RigidBodyBuilder::kinematic_position_based().pose(pose));
        // The cylinder's axis is y; turn it to z and sink it so the tray's origin is its top face.
        let disc = ColliderBuilder::cylinder(TRAY_THICKNESS / 2.0, TRAY_RADIUS)
            .rotation(Vector::new(std::f32::consts::FRAC_PI_2, 0.0, 0.0))
            .translation(Vector::new(0.0, 0.0, -TRAY_THICKNESS / 2.0))
            .friction(1.0);
        let tray_collider = sets
            .colliders
            .insert_with_parent(disc, tray, &mut sets.bodies);
        let ball = sets.bodies.insert(
            RigidBodyBuilder::dynamic()
                .translation(pose.translation + Vector::new(0.0, 0.0, BALL_RADIUS))
                .can_sleep(false)
                .allow_fast_rotation(true),
        );
        let ball_collider = sets.colliders.insert_with_parent(
            ColliderBuilder::ball(BALL_RADIUS).mass(0.1).friction(1.0),
            ball,
            &mut sets.bodies,
        );
        let params = IntegrationParameters {
            dt: DT,
            num_solver_iterations: 4,
            max_ccd_substeps: 0,
            ..IntegrationParameters::default()
        };
        BallBalance {
            world: World::new(sets, params),
            tray,
            ball,
            tray_collider,
            ball_collider,
            legs: [0.0; 3],
            leg_vel: [0.0; 3],
            tray_pose: pose,
            tray_angvel: Vector::ZERO,
            touching: true,
        }
    }
}

impl SceneEnv for BallBalance {
    fn reset(&mut self, rng: &mut EnvRng) {
        self.world.restore();
        self.legs = [0.0; 3];
        self.leg_vel = [0.0; 3];
        self.tray_pose = tray_pose(&self.legs);
        self.tray_angvel = Vector::ZERO;
        let r = 0.15 * rng.random_range(0.0f32..1.0).sqrt();
        let a = rng.random_range(0.0..std::f32::consts::TAU);
        let speed = rng.random_range(0.0..0.2f32);
        let b = rng.random_range(0.0..std::f32::consts::TAU);
        let at = self.tray_pose.translation + Vector::new(r * a.cos(), r * a.sin(), BALL_RADIUS);
        let v = Vector::new(speed * b.cos(), speed * b.sin(), 0.0);
        let ball = &mut self.world.sets.bodies[self.ball];
        ball.set_translation(at, true);
        // Rolling without slipping: ω = n × v / r with n = +z.
        ball.set_linvel(v, true);
        ball.set_angvel(Vector::Z.cross(v) / BALL_RADIUS, true);
        self.touching = true;
    }

    fn step(&mut self, action: &[f32]) {
        const SUB: usize = 4;
        let h = DT / SUB as f32;
        let before = self.legs;
        for _ in 0..SUB {
            for (leg, a) in self.legs.iter_mut().zip(action) {
                let target = LEG_TRAVEL * a;
                let v = (SERVO_GAIN * (target - *leg)).clamp(-SERVO_SPEED, SERVO_SPEED);
                *leg = (*leg + v * h).clamp(-LEG_TRAVEL, LEG_TRAVEL);
            }
        }
        for ((vel, now), was) in self.leg_vel.iter_mut().zip(&self.legs).zip(&before) {
            *vel = (now - was) / DT;
        }
        let next = tray_pose(&self.legs);
        let dq = next.rotation * self.tray_pose.rotation.inverse();
        self.tray_angvel = dq.to_scaled_axis() / DT;
        self.world.sets.bodies[self.tray].set_next_kinematic_position(next);
        self.world.step();
        self.tray_pose = next;
        self.touching = self.world.touching(self.tray_collider, self.ball_collider);
    }

    fn observe(&self, obs: &mut [f32]) {
        let ball = &self.world.sets.bodies[self.ball];
        let q = self.tray_pose.rotation;
        let (p, v, w) = (self.ball_offset(), ball.linvel(), ball.angvel());
        let values = [
            self.legs[0],
            self.legs[1],
            self.legs[2],
            self.leg_vel[0],
            self.leg_vel[1],
            self.leg_vel[2],
            q.x,
            q.y,
            q.z,
            q.w,
            self.tray_angvel.x,
            self.tray_angvel.y,
            self.tray_angvel.z,
            p.x,
            p.y,
            p.z,
            v.x,
            v.y,
            v.z,
            w.x,
            w.y,
            w.z,
            if self.touching { 1.0 } else { 0.0 },
        ];
        obs.copy_from_slice(&values);
    }

    fn terminated(&self) -> bool {
        // In the tray's frame: off the rim, or fallen below the surface.
        let local = self.tray_pose.rotation.inverse() * self.ball_offset();
        local.truncate().length() > TRAY_RADIUS || local.z < -0.1
    }

    fn perf(&self) -> f64 {
        1.0
    }

    fn healthy(&self) -> bool {
        let b = &self.world.sets.bodies[self.ball];
        b.translation().is_finite()
            && b.linvel().is_finite()
            && b.angvel().is_finite()
            && !self.world.quarantined()
    }

    fn scene(&self) -> Scene {
        // The legs stand on the ground (not simulated: the tray is kinematic).
        let mut s = Scene {
            focus: [0.0, 0.0, NOMINAL_HEIGHT],
            floor: Some(0.0),
            ..Scene::default()
        };
        super::draw::colliders(&mut s, &self.world);
        for i in 0..3 {
            let a = leg_angle(i);
            let (x, y) = (LEG_RADIUS * a.cos(), LEG_RADIUS * a.sin());
            let tip = Vector::new(x, y, NOMINAL_HEIGHT + self.legs[i] - TRAY_THICKNESS);
            s.add(
                Solid::Rod(Vector::new(x, y, 0.0), tip, 0.012),
                &Pose::IDENTITY,
                Tint::Fixed,
            );
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn obs(e: &BallBalance) -> Vec<f32> {
        let mut o = vec![0.0; BallBalance::spec().obs_width()];
        e.observe(&mut o);
        o
    }

    #[test]
    fn level_tray_holds_a_resting_ball() {
        let mut e = BallBalance::new();
        e.world.restore();
        for _ in 0..100 {
            e.step(&[0.0; 3]);
        }
        let o = obs(&e);
        assert!(!e.terminated());
        assert!(
            (o[15] - BALL_RADIUS).abs() < 0.01,
            "ball rests on the surface: z = {}",
            o[15]
        );
        assert!(
            o[13].abs() < 1e-3 && o[14].abs() < 1e-3,
            "and stays put: {:?}",
            &o[13..16]
        );
        assert_eq!(o[22], 1.0, "touching");
    }

    #[test]
    fn tilting_rolls_the_ball_downhill_and_off() {
        let mut e = BallBalance::new();
        e.world.restore();
        // Raise leg 0 (at +y) and lower the others: the tray tilts down towards -y.
        let mut steps = 0;
        while !e.terminated() && steps < 500 {
            e.step(&[1.0, -1.0, -1.0]);
            steps += 1;
        }
        let o = obs(&e);
        assert!(e.terminated(), "ball rolled off within 500 steps");
        assert!(o[14] < -0.2, "towards -y: {:?}", &o[13..16]);
        assert!(steps < 200, "took {steps} steps");
        let q = Rotation::from_xyzw(o[6], o[7], o[8], o[9]);
        assert!((q * Vector::Z).y < -0.1, "tray normal leans to -y");
    }

    #[test]
    fn legs_follow_their_targets_at_limited_speed() {
        let mut e = BallBalance::new();
        e.world.restore();
        e.step(&[1.0, 0.0, -1.0]);
        assert!(
            (e.legs[0] - 0.01).abs() < 1e-6,
            "0.5 m/s for 0.02 s: {:?}",
            e.legs
        );
        for _ in 0..50 {
            e.step(&[1.0, 0.0, -1.0]);
        }
        assert!(
            (e.legs[0] - LEG_TRAVEL).abs() < 1e-4 && (e.legs[2] + LEG_TRAVEL).abs() < 1e-4,
            "{:?}",
            e.legs
        );
    }

    #[test]
    fn resets_place_the_ball_near_the_centre() {
        let mut e = BallBalance::new();
        let mut rng = EnvRng::seed_from_u64(1);
        for _ in 0..20 {
            e.reset(&mut rng);
            let o = obs(&e);
            assert!((o[13] * o[13] + o[14] * o[14]).sqrt() <= 0.15 + 1e-6);
            assert!(!e.terminated());
        }
    }
}
