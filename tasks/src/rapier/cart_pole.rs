//! Cart-pole: keep a pole upright on a cart that moves along a rail.
//!
//! Physics (after Gym's CartPole-v1): a 1.0 kg cart on a frictionless prismatic rail along x and
//! a 0.1 kg uniform pole, 1.0 m long, on a frictionless hinge about y, simulated as a rapier
//! multibody (reduced coordinates, so no joint drift). Gravity 9.81 m/s² along −z. The action,
//! in [−1, 1], is a horizontal force on the cart of up to 10 N. Control at 50 Hz (dt 0.02 s) with
//! 2 solver substeps.
//!
//! Episodes start with all four state values uniform in [−0.05, 0.05], fail when the pole leans
//! more than 12° or the cart leaves |x| ≤ 2.4 m, and are truncated after 500 steps.
//! TPS = mean episode length (at most 500).

use rand::Rng;
use rapier3d::prelude::*;

use super::scenes::{BuiltIn, SceneEnv};
use super::world::{Sets, World};
use crate::backend::EnvRng;
use crate::scene::{Scene, Solid, Tint};
use crate::spec::{Field, TaskSpec};
use crate::tps::TpsAgg;

/// Largest force on the cart, N.
pub const MAX_FORCE: f32 = 10.0;
/// Pole angle beyond which an episode fails, rad (12°).
pub const ANGLE_LIMIT: f32 = 12.0 * std::f32::consts::PI / 180.0;
/// Cart position beyond which an episode fails, m.
pub const POSITION_LIMIT: f32 = 2.4;
const POLE_LENGTH: f32 = 1.0;
const POLE_MASS: f32 = 0.1;
const CART_MASS: f32 = 1.0;

/// One cart-pole environment.
pub struct CartPole {
    world: World,
    cart: RigidBodyHandle,
    pole: RigidBodyHandle,
    pole_joint: MultibodyJointHandle,
    state: [f32; 4],
}

impl CartPole {
    fn read_state(&mut self) {
        let (mut q, mut v) = ([0.0; 2], [0.0; 2]);
        self.world.multibody_state(self.pole_joint, &mut q, &mut v);
        self.state = [q[0], v[0], q[1], v[1]];
    }
}

impl BuiltIn for CartPole {
    fn spec() -> TaskSpec {
        TaskSpec {
            name: "cart-pole".into(),
            description: "Balance a pole upright on a cart by pushing the cart left or right along a rail, \
                          without the pole leaning past 12 degrees or the cart leaving the 2.4 m track.".into(),
            obs: vec![
                Field::scalar(
                    "cart_pos",
                    "m",
                    "cart position along the rail; 0 is the centre, |x| > 2.4 fails",
                ),
                Field::scalar("cart_vel", "m/s", "cart velocity along the rail"),
                Field::scalar(
                    "pole_angle",
                    "rad",
                    "pole angle from upright, positive leaning towards +x; |angle| > 0.2094 fails",
                ),
                Field::scalar("pole_vel", "rad/s", "pole angular velocity"),
            ],
            extra: Vec::new(),
            act_dim: 1,
            act_doc: "actions: horizontal force on the cart, -1..1 maps to -10..10 N (positive pushes towards +x)".into(),
            max_episode_steps: 500,
            control_dt: 0.02,
            tps_doc: "mean episode length in steps (max 500)".into(),
        }
    }

    fn tps_agg() -> TpsAgg {
        TpsAgg::Sum
    }

    fn new() -> CartPole {
        let mut sets = Sets::default();
        let rail = sets.bodies.insert(RigidBodyBuilder::fixed());
        let cart = sets.bodies.insert(
            RigidBodyBuilder::dynamic()
                .additional_mass_properties(MassProperties::new(
                    Vector::ZERO,
                    CART_MASS,
                    Vector::splat(0.1),
                ))
                .can_sleep(false),
        );
        let rod_inertia = POLE_MASS * POLE_LENGTH * POLE_LENGTH / 12.0;
        let pole = sets.bodies.insert(
            RigidBodyBuilder::dynamic()
                .additional_mass_properties(MassProperties::new(
                    Vector::new(0.0, 0.0, POLE_LENGTH / 2.0),
                    POLE_MASS,
                    Vector::new(rod_inertia, rod_inertia, 1e-5),
                ))
                .can_sleep(false),
        );
        let slide = PrismaticJointBuilder::new(Vector::X).contacts_enabled(false);
        sets.multibody_joints
            .insert(rail, cart, slide, true)
            .expect("rail-cart joint");
        let hinge = RevoluteJointBuilder::new(Vector::Y).contacts_enabled(false);
        let pole_joint = sets
            .multibody_joints
            .insert(cart, pole, hinge, true)
            .expect("cart-pole joint");
        if let Some((mb, _)) = sets.multibody_joints.get_mut(pole_joint) {
            mb.damping_mut().fill(0.0);
        }
        let params = IntegrationParameters {
            dt: 0.02,
            num_solver_iterations: 2,
            max_ccd_substeps: 0,
            ..IntegrationParameters::default()
        };
        let mut world = World::new(sets, params);
        if let Some((mb, _)) = world.sets.multibody_joints.get_mut(pole_joint) {
            mb.damping_mut().fill(0.0);
        }
        CartPole {
            world,
            cart,
            pole,
            pole_joint,
            state: [0.0; 4],
        }
    }
}

impl SceneEnv for CartPole {
    fn reset(&mut self, rng: &mut EnvRng) {
        self.world.restore();
        let s: [f32; 4] = std::array::from_fn(|_| rng.random_range(-0.05..0.05));
        self.world
            .set_multibody_state(self.pole_joint, &[s[0], s[2]], &[s[1], s[3]]);
        self.read_state();
    }

    fn step(&mut self, action: &[f32]) {
        let body = &mut self.world.sets.bodies[self.cart];
        body.reset_forces(false);
        body.add_force(Vector::new(MAX_FORCE * action[0], 0.0, 0.0), true);
        self.world.step();
        self.read_state();
    }

    fn observe(&self, obs: &mut [f32]) {
        obs.copy_from_slice(&self.state);
    }

    fn terminated(&self) -> bool {
        self.state[0].abs() > POSITION_LIMIT || self.state[2].abs() > ANGLE_LIMIT
    }

    fn perf(&self) -> f64 {
        1.0
    }

    fn healthy(&self) -> bool {
        self.state.iter().all(|v| v.is_finite()) && !self.world.quarantined()
    }

    fn scene(&self) -> Scene {
        let mut s = Scene {
            focus: [0.0, 0.0, POLE_LENGTH / 2.0],
            ..Scene::default()
        };
        let rail = Pose::from_translation(Vector::new(0.0, 0.0, -0.12));
        s.add(
            Solid::Box(Vector::new(POSITION_LIMIT + 0.25, 0.02, 0.02)),
            &rail,
            Tint::Fixed,
        );
        let bodies = &self.world.sets.bodies;
        s.add(
            Solid::Box(Vector::new(0.25, 0.15, 0.1)),
            bodies[self.cart].position(),
            Tint::Body(0),
        );
        // The pole's frame is at the hinge; the rod runs along its z.
        let rod = *bodies[self.pole].position()
            * Pose::from_translation(Vector::new(0.0, 0.0, POLE_LENGTH / 2.0));
        s.add(
            Solid::Capsule(POLE_LENGTH / 2.0, 0.025),
            &rod,
            Tint::Body(1),
        );
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn env_at(state: [f32; 4]) -> CartPole {
        let mut e = CartPole::new();
        e.world.restore();
        e.world
            .set_multibody_state(e.pole_joint, &[state[0], state[2]], &[state[1], state[3]]);
        e.read_state();
        e
    }

    #[test]
    fn state_can_be_set_and_read_back() {
        let e = env_at([0.3, -0.2, 0.1, 0.4]);
        let mut o = [0.0; 4];
        e.observe(&mut o);
        for (a, b) in o.iter().zip([0.3, -0.2, 0.1, 0.4]) {
            assert!((a - b).abs() < 1e-5, "{o:?}");
        }
    }

    #[test]
    fn a_leaning_pole_falls_the_way_it_leans() {
        let mut e = env_at([0.0, 0.0, 0.05, 0.0]);
        for _ in 0..20 {
            e.step(&[0.0]);
        }
        assert!(
            e.state[2] > 0.1,
            "pole should fall towards +x: {:?}",
            e.state
        );
        assert!(e.state[0] < 0.0, "cart recoils towards -x: {:?}", e.state);
    }

    #[test]
    fn pushing_moves_the_cart_and_tilts_the_pole_back() {
        let mut e = env_at([0.0; 4]);
        for _ in 0..10 {
            e.step(&[1.0]);
        }
        assert!(
            e.state[1] > 0.5,
            "cart accelerates towards +x: {:?}",
            e.state
        );
        assert!(e.state[2] < -0.01, "pole lags behind: {:?}", e.state);
    }

    #[test]
    fn free_fall_matches_the_rod_equations() {
        // Fixed cart (massive limit is not modelled), so compare the first step's angular
        // acceleration with the coupled cart-pole equations of Gym's CartPole:
        // θ'' = (g sinθ - cosθ·(F + m l θ'² sinθ)/M) / (l (4/3 - m cos²θ / M)), M = 1.1, l = 0.5.
        let theta: f32 = 0.1;
        let mut e = env_at([0.0, 0.0, theta, 0.0]);
        e.step(&[0.0]);
        let (g, m, l, mt) = (9.81f32, 0.1f32, 0.5f32, 1.1f32);
        let acc = (g * theta.sin()) / (l * (4.0 / 3.0 - m * theta.cos().powi(2) / mt));
        let measured = e.state[3] / 0.02;
        assert!(
            (measured - acc).abs() / acc < 0.05,
            "measured {measured}, expected {acc}"
        );
    }

    #[test]
    fn resets_stay_within_the_initial_range() {
        let mut e = CartPole::new();
        let mut rng = EnvRng::seed_from_u64(3);
        for _ in 0..20 {
            e.reset(&mut rng);
            assert!(e.state.iter().all(|v| v.abs() <= 0.05), "{:?}", e.state);
        }
    }
}
