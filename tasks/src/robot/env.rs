//! A batch of a robot task's environments over a physics engine: reset (joints, objects, goal),
//! a control step (drives, tendons, physics), termination (a fall, a drop, a success that ends
//! the episode) and the TPS, all read from and given to the engine through [`Physics`].
//!
//! A success with `resample_on_success` draws the new goal at the start of the next step, as
//! IsaacGymEnvs does: the step's reward row and the next observation still show the goal that
//! was reached, so a reward can see the success it is paid for.

use std::collections::VecDeque;
use std::sync::Arc;

use rand::{Rng, SeedableRng};

use super::RobotDef;
use super::drive::{self, ActionKind};
use super::file::{ActionMode, DriveSolve, TpsKind};
use super::manip::{self, Point, rotation_distance};
use super::observe;
use super::physics::{Drive, Physics};
use crate::TaskError;
use crate::backend::{Backend, EnvRng};
use crate::math::{Pose, Rotation, Vector};
use crate::scene::{Scene, Solid, Tint};

/// What the rules keep of one environment.
#[derive(Clone, Debug)]
pub(super) struct EnvState {
    pub last_action: Vec<f32>,
    /// The torque each action's joint got in the last step (estimated for drives).
    pub torques: Vec<f32>,
    /// The drives' targets (position: rad; velocity: rad/s; torque actions: 0).
    pub targets: Vec<f32>,
    prev_dist: f32,
    dist: f32,
    /// Draws within an episode (new goals after successes), seeded at reset.
    rng: EnvRng,
    pub goal: (Vector, Rotation),
    /// A success drew a new goal, to be placed at the start of the next step.
    goal_due: bool,
    /// The last step reached the goal.
    succeeded: bool,
    /// A success ended the episode.
    finished: bool,
    /// The object was dropped.
    dropped: bool,
    /// Goals reached this episode.
    pub successes: u32,
    /// Distance of the success point to the goal after the last step.
    pub goal_distance: f32,
    /// The last distances, for the `distance` TPS.
    recent: VecDeque<f32>,
}

impl EnvState {
    fn new(na: usize) -> EnvState {
        EnvState {
            last_action: vec![0.0; na],
            torques: vec![0.0; na],
            targets: vec![0.0; na],
            prev_dist: 0.0,
            dist: 0.0,
            rng: EnvRng::seed_from_u64(0),
            goal: (Vector::ZERO, Rotation::IDENTITY),
            goal_due: false,
            succeeded: false,
            finished: false,
            dropped: false,
            successes: 0,
            goal_distance: 0.0,
            recent: VecDeque::new(),
        }
    }
}

/// A batch of a robot task's environments, stepped by the physics engine `P`.
pub struct Robot<P> {
    pub(super) def: Arc<RobotDef>,
    pub(super) phys: P,
    pub(super) envs: Vec<EnvState>,
    /// Per hinge, for resets: angles and velocities.
    q: Vec<f32>,
    qd: Vec<f32>,
}

impl<P: Physics> Robot<P> {
    /// The rules of `def` over `phys` (one state per environment of it).
    pub fn new(def: &Arc<RobotDef>, phys: P) -> Robot<P> {
        let na = def.actions.len();
        let nj = def.layout.hinges.len();
        Robot {
            envs: (0..phys.len()).map(|_| EnvState::new(na)).collect(),
            def: def.clone(),
            phys,
            q: vec![0.0; nj],
            qd: vec![0.0; nj],
        }
    }

    /// The physics engine.
    pub fn physics(&self) -> &P {
        &self.phys
    }

    /// The physics engine, to move things by hand in tests.
    pub fn physics_mut(&mut self) -> &mut P {
        &mut self.phys
    }

    /// A hinge's angle and angular velocity in environment `env`.
    pub fn joint_state(&self, env: usize, name: &str) -> Option<(f32, f32)> {
        Some(self.phys.joint(env, self.def.layout.hinge(name)?))
    }

    /// The goal's position and orientation in environment `env`.
    pub fn goal(&self, env: usize) -> (Vector, Rotation) {
        self.envs[env].goal
    }

    fn planar_distance(&self, env: usize) -> f32 {
        let p = self.phys.body_pose(env, self.def.layout.root).translation;
        let d = self.envs[env].target_of(&self.def) - p;
        (d.x * d.x + d.y * d.y).sqrt()
    }

    /// The joint angles at reset: 0 clamped into the range plus `joint_noise`, or with
    /// `joint_range_noise` a fraction of a uniform draw over the range (IsaacGymEnvs' hands);
    /// drawn in the order of the joints' names.
    fn reset_joints(&mut self, env: usize, rng: &mut EnvRng) {
        let r = &self.def.file.reset;
        for &j in &self.def.reset_order {
            let (lo, hi) = self.def.layout.hinges[j]
                .range
                .map_or((f32::NEG_INFINITY, f32::INFINITY), |[l, h]| (l, h));
            let base = if r.joint_range_noise > 0.0 && lo.is_finite() && hi.is_finite() {
                r.joint_range_noise * rng.random_range(lo..hi)
            } else {
                0.0
            };
            let noise = if r.joint_noise > 0.0 {
                rng.random_range(-r.joint_noise..r.joint_noise)
            } else {
                0.0
            };
            let vel = if r.joint_velocity_noise > 0.0 {
                rng.random_range(-r.joint_velocity_noise..r.joint_velocity_noise)
            } else {
                0.0
            };
            self.q[j] = (base.clamp(lo, hi) + noise).clamp(lo, hi);
            self.qd[j] = vel;
        }
        self.phys.set_joints(env, &self.q, &self.qd);
    }

    /// A point's distance to the goal, and its object's rotation distance.
    fn measure(&self, env: usize, point: &Point) -> (f32, Option<f32>) {
        let goal = self.envs[env].goal;
        let p = point.position(&self.phys, env);
        let rot = match point {
            Point::Object(k) => Some(rotation_distance(
                self.phys.object_pose(env, *k).rotation,
                goal.1,
            )),
            Point::OnBody(..) => None,
        };
        ((p - goal.0).length(), rot)
    }

    /// Goal, success and drop after a step.
    fn judge(&mut self, env: usize) {
        let def = &self.def;
        if def.goal.is_none() {
            return;
        }
        if let Some(p) = &def.measured {
            let d = self.measure(env, p).0;
            let s = &mut self.envs[env];
            s.goal_distance = d;
            let n = def.file.tps.last_steps as usize;
            if s.recent.len() == n {
                s.recent.pop_front();
            }
            s.recent.push_back(d);
        }
        let succeeded = def.success.as_ref().is_some_and(|s| {
            let (d, rot) = self.measure(env, &s.point);
            s.reached(d, rot)
        });
        let dropped = match def.layout.objects.first() {
            Some(_) => {
                let p = self.phys.object_pose(env, 0).translation;
                let t = &def.file.termination;
                let goal = self.envs[env].goal.0;
                Some(
                    t.object_max_distance
                        .is_some_and(|m| (p - goal).length() >= m)
                        || t.object_min_height.is_some_and(|m| p.z < m),
                )
            }
            None => None,
        };
        let s = &mut self.envs[env];
        s.succeeded = succeeded;
        if succeeded {
            s.successes += 1;
            if def.goal.as_ref().is_some_and(|g| g.resample_on_success) {
                s.goal_due = true;
            } else {
                s.finished = true;
            }
        }
        if let Some(d) = dropped {
            s.dropped = d;
        }
    }

    /// The torque action `k`'s drive applies now (its implicit force at the current state),
    /// for observations.
    fn drive_torque(&self, env: usize, k: usize) -> f32 {
        drive_torque(&self.def, &self.phys, &self.envs[env], env, k)
    }

    /// Starts environment `env`'s episode.
    fn reset_env(&mut self, env: usize, rng: &mut EnvRng) {
        let def = self.def.clone();
        self.phys.restore(env);
        self.reset_joints(env, rng);
        for (k, (o, d)) in def.layout.objects.iter().zip(&def.objects).enumerate() {
            let pose = manip::start_pose(&o.start, d, rng);
            self.phys.place_object(env, k, pose);
        }
        let goal = match &def.goal {
            Some(g) => {
                let s = &mut self.envs[env];
                s.rng = EnvRng::seed_from_u64(rng.random());
                g.sample(&mut s.rng)
            }
            None => (Vector::ZERO, Rotation::IDENTITY),
        };
        self.envs[env].goal = goal;
        for (k, a) in def.actions.iter().enumerate() {
            let q = self.phys.joint(env, a.hinge).0;
            let target = a.start_target(q);
            self.envs[env].targets[k] = target;
            if let ActionKind::Position {
                kp, kv, max_force, ..
            } = a.kind
                && def.file.drives == DriveSolve::Implicit
            {
                self.phys.set_drive(
                    env,
                    a.hinge,
                    Drive::Position {
                        target,
                        kp,
                        kv,
                        max_force,
                    },
                );
            }
        }
        let dist = self.planar_distance(env);
        let s = &mut self.envs[env];
        s.last_action.fill(0.0);
        s.torques.fill(0.0);
        s.dist = dist;
        s.prev_dist = dist;
        s.goal_due = false;
        s.succeeded = false;
        s.finished = false;
        s.dropped = false;
        s.successes = 0;
        s.recent.clear();
        let goal_distance = match &def.measured {
            Some(p) if def.goal.is_some() => self.measure(env, p).0,
            _ => 0.0,
        };
        self.envs[env].goal_distance = goal_distance;
        drive::apply_couplings(&mut self.phys, env, &def.couplings, 0.0);
    }

    /// What environment `env`'s action sets before the physics steps: a goal due, the drives'
    /// targets and the torques.
    fn apply_action(&mut self, env: usize, action: &[f32]) {
        let def = &self.def;
        let s = &mut self.envs[env];
        if s.goal_due {
            if let Some(g) = &def.goal {
                s.goal = g.sample(&mut s.rng);
            }
            s.goal_due = false;
        }
        let dt = def.file.control_dt;
        let ma = def.file.moving_average;
        for (k, a) in action.iter().enumerate() {
            let hinge = def.actions[k].hinge;
            match def.actions[k].kind {
                ActionKind::Torque { gear, ctrl } => {
                    // [-1, 1] onto the motor's control range, times its gear.
                    s.torques[k] = drive::map(*a, ctrl) * gear;
                }
                ActionKind::Position {
                    kp,
                    kv,
                    range,
                    max_force,
                    mode,
                } => {
                    let prev = s.targets[k];
                    let new = match mode {
                        ActionMode::Relative => prev + def.file.relative_speed * dt * a,
                        _ => drive::map(*a, range),
                    };
                    let t = (ma * new + (1.0 - ma) * prev).clamp(range[0], range[1]);
                    s.targets[k] = t;
                    let drive = Drive::Position {
                        target: t,
                        kp,
                        kv,
                        max_force,
                    };
                    self.phys.set_drive(env, hinge, drive);
                }
                ActionKind::Velocity {
                    kv,
                    ctrl,
                    max_force,
                } => {
                    let speed = drive::map(*a, ctrl);
                    s.targets[k] = speed;
                    let drive = Drive::Velocity {
                        speed,
                        kv,
                        max_force,
                    };
                    self.phys.set_drive(env, hinge, drive);
                }
            }
        }
        s.last_action.copy_from_slice(action);
        s.prev_dist = s.dist;
    }

    /// Joint torques (the torque actions', and the drives' when they are explicit) and the
    /// tendons' limits before one physics step of environment `env`.
    fn before_substep(&mut self, env: usize) {
        let def = &self.def;
        let implicit = def.file.drives == DriveSolve::Implicit;
        let torqued = |k: usize| match def.actions[k].kind {
            ActionKind::Torque { .. } => true,
            _ => !implicit,
        };
        if (0..def.actions.len()).any(torqued) {
            self.phys.clear_torques(env);
            for k in 0..def.actions.len() {
                if !torqued(k) {
                    continue;
                }
                let tau = match def.actions[k].kind {
                    ActionKind::Torque { .. } => self.envs[env].torques[k],
                    _ => drive_torque(def, &self.phys, &self.envs[env], env, k),
                };
                self.phys.add_joint_torque(env, def.actions[k].hinge, tau);
            }
        }
        let dt = self.phys.substep_dt();
        drive::apply_couplings(&mut self.phys, env, &def.couplings, dt);
    }

    /// After environment `env`'s physics steps: the drives' torques, the distance walked and
    /// the goal's judgement.
    fn after_step(&mut self, env: usize) {
        for k in 0..self.def.actions.len() {
            if !matches!(self.def.actions[k].kind, ActionKind::Torque { .. }) {
                self.envs[env].torques[k] = self.drive_torque(env, k);
            }
        }
        self.envs[env].dist = self.planar_distance(env);
        self.judge(env);
    }
}

/// The torque action `k`'s drive applies now in environment `env` (its state `s`).
fn drive_torque<P: Physics>(def: &RobotDef, phys: &P, s: &EnvState, env: usize, k: usize) -> f32 {
    let a = &def.actions[k];
    let (q, v) = phys.joint(env, a.hinge);
    match a.kind {
        ActionKind::Torque { .. } => s.torques[k],
        ActionKind::Position {
            kp, kv, max_force, ..
        } => (kp * (s.targets[k] - q) - kv * v).clamp(-max_force, max_force),
        ActionKind::Velocity { kv, max_force, .. } => {
            (kv * (s.targets[k] - v)).clamp(-max_force, max_force)
        }
    }
}

impl EnvState {
    fn target_of(&self, def: &RobotDef) -> Vector {
        Vector::from(def.file.target.position)
    }
}

impl<P: Physics> Backend for Robot<P> {
    fn len(&self) -> usize {
        self.envs.len()
    }

    fn reset(&mut self, envs: &[usize], rngs: &mut [EnvRng]) -> Result<(), TaskError> {
        for &e in envs {
            self.reset_env(e, &mut rngs[e]);
        }
        Ok(())
    }

    fn step(&mut self, actions: &[f32]) -> Result<(), TaskError> {
        let ad = self.def.actions.len();
        let substeps = self.def.file.substeps;
        let n = self.envs.len();
        let block = self.phys.block().max(1);
        let mut first = 0;
        while first < n {
            let count = block.min(n - first);
            let envs = first..first + count;
            for e in envs.clone() {
                self.apply_action(e, &actions[e * ad..(e + 1) * ad]);
            }
            for _ in 0..substeps {
                for e in envs.clone() {
                    self.before_substep(e);
                }
                self.phys.substep(first, count);
            }
            for e in envs {
                self.after_step(e);
            }
            first += count;
        }
        Ok(())
    }

    fn observe(&self, env: usize, obs: &mut [f32]) {
        let def = &self.def;
        let s = &self.envs[env];
        let mut at = 0;
        let ctx = observe::Context {
            phys: &self.phys,
            env,
            layout: &def.layout,
            target: s.target_of(def),
            last_action: &s.last_action,
            torques: &s.torques,
            targets: &s.targets,
            goal: s.goal,
            progress: (s.prev_dist - s.dist) / def.file.control_dt,
        };
        for r in &def.fields {
            let w = r.width();
            r.read(&ctx, &mut obs[at..at + w]);
            at += w;
        }
        if let Some(c) = def.file.obs_clip {
            let ow = def.spec.obs_width();
            obs[..ow].iter_mut().for_each(|v| *v = v.clamp(-c, c));
        }
    }

    fn terminated(&self, env: usize) -> bool {
        let h = self.phys.body_pose(env, self.def.layout.root).translation.z;
        let s = &self.envs[env];
        self.def.file.termination.min_height.is_some_and(|m| h < m) || s.finished || s.dropped
    }

    fn perf(&self, env: usize) -> f64 {
        let s = &self.envs[env];
        match self.def.file.tps.kind {
            TpsKind::Progress => f64::from(s.prev_dist - s.dist),
            TpsKind::Steps => 1.0,
            TpsKind::Successes => f64::from(u8::from(s.succeeded)),
            TpsKind::Distance => 0.0,
        }
    }

    fn episode_score(&self, env: usize) -> Option<f64> {
        (self.def.file.tps.kind == TpsKind::Distance).then(|| {
            let recent = &self.envs[env].recent;
            let n = recent.len().max(1) as f64;
            -recent.iter().map(|d| f64::from(*d)).sum::<f64>() / n
        })
    }

    fn healthy(&self, env: usize) -> bool {
        let cap = self
            .def
            .file
            .termination
            .max_body_speed
            .unwrap_or(f32::INFINITY);
        let ok = |(p, v): (Vector, Vector)| p.is_finite() && v.length() <= cap;
        let nb = self.def.layout.carrier.len();
        !self.phys.diverged(env)
            && (0..nb).all(|b| {
                ok((
                    self.phys.body_pose(env, b).translation,
                    self.phys.body_velocity(env, b).0,
                ))
            })
            && (0..self.def.layout.objects.len()).all(|k| {
                ok((
                    self.phys.object_pose(env, k).translation,
                    self.phys.object_velocity(env, k).0,
                ))
            })
    }

    fn scene(&self, env: usize) -> Scene {
        // A walker is followed; a fixed base is looked at where its object is (or its root).
        let l = &self.def.layout;
        let focus = if l.fixed_base && !l.objects.is_empty() {
            self.phys.object_pose(env, 0).translation
        } else {
            self.phys.body_pose(env, l.root).translation
        };
        let mut s = Scene {
            focus: focus.to_array(),
            follow: !l.fixed_base,
            ..Scene::default()
        };
        self.phys.draw(env, &mut s);
        // The goal: the first object's shape at the goal orientation (or a small marker where
        // there is no object), drawn at the goal position plus the file's marker offset.
        if let Some(g) = &self.def.file.goal {
            let goal = self.envs[env].goal;
            let at = Pose::from_parts(goal.0 + Vector::from(g.marker_offset), goal.1);
            if l.objects.is_empty() || !self.phys.draw_object(0, &at, Tint::Marker, &mut s) {
                s.add(Solid::Ball(0.01), &at, Tint::Marker);
            }
        }
        s
    }
}
