//! The built-in scenes written in Rust (cart-pole, ball-balance, the quadcopter) as a
//! [`Backend`]: one small rapier world per environment, each stepped on its own.
//!
//! sdkre keeps one world per environment rather than one shared world: a reset restores only
//! that environment, no collision filtering between environments is needed, and a trajectory
//! does not depend on how the frame splits the batch.

use crate::backend::{Backend, EnvRng};
use crate::frame::Frame;
use crate::scene::Scene;
use crate::spec::TaskSpec;
use crate::tps::TpsAgg;
use crate::{Task, TaskError};

/// One environment of a scene: a small physics world and its rules.
pub trait SceneEnv: Send + Sized {
    /// Starts a new episode from a random initial state.
    fn reset(&mut self, rng: &mut EnvRng);
    /// Applies one action (values already clamped to [-1, 1]) and advances one control step.
    fn step(&mut self, action: &[f32]);
    /// Writes the observation fields, then the reward-only fields
    /// ([`TaskSpec::fields_width`] values).
    fn observe(&self, obs: &mut [f32]);
    /// Whether the episode failed (the env is reset after this step).
    fn terminated(&self) -> bool;
    /// This step's contribution to the episode's TPS.
    fn perf(&self) -> f64;
    /// Whether the physical state is finite and the physics engine saw nothing non-finite.
    fn healthy(&self) -> bool;
    /// What the environment looks like now.
    fn scene(&self) -> Scene;
}

/// A scene written in Rust: its spec, TPS rule and constructor need no data.
pub trait BuiltIn: SceneEnv {
    /// The task's spec.
    fn spec() -> TaskSpec;
    /// How the task's per-step performance values make an episode's TPS.
    fn tps_agg() -> TpsAgg;
    /// A new environment (its world built once; `reset` is called before use).
    fn new() -> Self;
}

/// A batch of one scene's environments.
pub struct Scenes<E> {
    envs: Vec<E>,
    act_dim: usize,
}

impl<E: BuiltIn> Scenes<E> {
    /// `n` environments.
    pub fn new(n: usize) -> Scenes<E> {
        Scenes {
            envs: (0..n).map(|_| E::new()).collect(),
            act_dim: E::spec().act_dim,
        }
    }
}

impl<E: SceneEnv> Backend for Scenes<E> {
    fn len(&self) -> usize {
        self.envs.len()
    }

    fn reset(&mut self, envs: &[usize], rngs: &mut [EnvRng]) -> Result<(), TaskError> {
        for &e in envs {
            self.envs[e].reset(&mut rngs[e]);
        }
        Ok(())
    }

    fn step(&mut self, actions: &[f32]) -> Result<(), TaskError> {
        for (env, a) in self.envs.iter_mut().zip(actions.chunks(self.act_dim)) {
            env.step(a);
        }
        Ok(())
    }

    fn observe(&self, env: usize, out: &mut [f32]) {
        self.envs[env].observe(out);
    }

    fn terminated(&self, env: usize) -> bool {
        self.envs[env].terminated()
    }

    fn perf(&self, env: usize) -> f64 {
        self.envs[env].perf()
    }

    fn healthy(&self, env: usize) -> bool {
        self.envs[env].healthy()
    }

    fn scene(&self, env: usize) -> Scene {
        self.envs[env].scene()
    }
}

/// `n_envs` environments of the scene `E` on `threads` threads.
pub fn frame<E: BuiltIn + 'static>(n_envs: usize, threads: usize) -> Frame<Scenes<E>> {
    Frame::new(E::spec(), E::tps_agg(), n_envs, threads, |_, _, n| {
        Ok(Scenes::<E>::new(n))
    })
    .expect("building scenes cannot fail")
}

fn make<E: BuiltIn + 'static>(n_envs: usize, threads: usize) -> Box<dyn Task> {
    Box::new(frame::<E>(n_envs, threads))
}

/// How batches of a task are made: `(n_envs, threads)`.
pub type MakeFn = fn(usize, usize) -> Box<dyn Task>;

/// A built-in scene by its name: its spec and how to make batches of it.
pub fn by_name(name: &str) -> Option<(TaskSpec, MakeFn)> {
    use super::{ball_balance::BallBalance, cart_pole::CartPole, quadcopter::Quadcopter};
    Some(match name {
        "cart-pole" => (CartPole::spec(), make::<CartPole>),
        "ball-balance" => (BallBalance::spec(), make::<BallBalance>),
        "quadcopter" => (Quadcopter::spec(), make::<Quadcopter>),
        _ => return None,
    })
}
