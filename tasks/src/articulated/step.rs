//! One physics step of one environment, as the stages of a reference engine run it:
//! the mass matrix (CRBA) → the bias forces (RNEA, at the half step's velocity) → the smooth
//! acceleration with joint damping,
//! stiffness and the drives' gains treated implicitly (`(M + dt·B + dt²·K)·q̈ = τ − c − B·q̇ −
//! K·(q + dt·q̇ − q*)`, MuJoCo's implicit idea extended to the springs, so stiff drives stay
//! stable at 60 Hz) → collision (parry) → constraint rows → the constraint solve (projected
//! Gauss–Seidel, [`super::solver`]) → semi-implicit Euler integration (free joints' orientation
//! on the quaternion) → the kinematics of the new state.

use std::collections::HashMap;

use super::Compiled;
use super::contact::{Contact, FLOOR, collide};
use super::m3::{Q, V3};
use super::smooth::{Chains, Data};
use super::solver::{BAUMGARTE, MAX_PUSH, RowKind, Rows};
use super::tree::{Kind, Tree};
use crate::robot::Drive;

/// Gravity, m/s², along −z.
pub const GRAVITY: f64 = 9.81;

/// What identifies a constraint row from one step to the next, for warm starts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
enum Key {
    Contact(usize, usize, u32, u32),
    Lower(usize),
    Upper(usize),
    Friction(usize),
}

/// One environment: its state, what acts on it, and what the last step found.
#[derive(Clone)]
pub struct Env {
    /// The state and its derived quantities.
    pub d: Data,
    /// Applied joint torques, per degree of freedom.
    pub tau: Vec<f64>,
    /// Each hinge's drive (by layout hinge).
    pub drives: Vec<Option<Drive>>,
    /// Each hinge's limits now (by layout hinge).
    pub limits: Vec<Option<[f64; 2]>>,
    /// The last step's contacts.
    pub contacts: Vec<Contact>,
    /// Each contact's normal impulse in the last step.
    pub normal_impulse: Vec<f64>,
    /// The state went non-finite.
    pub diverged: bool,
    warm: HashMap<Key, (f64, V3)>,
    /// The last step's rows.
    pub rows: Rows,
    keys: Vec<Key>,
    poses: Vec<(V3, Q)>,
    sweeps: Vec<f64>,
    extra: Vec<f64>,
    f: Vec<f64>,
    saved: Vec<f64>,
    /// The velocities before the last step.
    prev_qvel: Vec<f64>,
    /// Each drive's force this step if it is held at its force range.
    clamped: Vec<Option<f64>>,
}

impl Env {
    /// An environment at the model's start.
    pub fn new(c: &Compiled) -> Env {
        let t = &c.tree;
        let mut e = Env {
            d: c.data(),
            tau: vec![0.0; t.nv],
            drives: vec![None; t.hinge_dof.len()],
            limits: Vec::new(),
            contacts: Vec::new(),
            normal_impulse: Vec::new(),
            diverged: false,
            warm: HashMap::new(),
            rows: Rows::default(),
            keys: Vec::new(),
            poses: Vec::new(),
            sweeps: Vec::new(),
            extra: vec![0.0; t.nv],
            f: vec![0.0; t.nv],
            saved: Vec::new(),
            prev_qvel: vec![0.0; t.nv],
            clamped: Vec::new(),
        };
        e.restore(c);
        e
    }

    /// Back to the model's start: positions, rest, no torques, drives or warm starts, the
    /// model's limits.
    pub fn restore(&mut self, c: &Compiled) {
        let t = &c.tree;
        self.d.qpos.copy_from_slice(&t.qpos0);
        self.d.qvel.fill(0.0);
        self.tau.fill(0.0);
        self.drives.fill(None);
        self.limits = t.hinge_joint.iter().map(|j| t.joints[*j].range).collect();
        self.contacts.clear();
        self.normal_impulse.clear();
        self.warm.clear();
        self.diverged = false;
        self.refresh(t);
    }

    /// Recomputes what follows from the state (after it was set by hand).
    pub fn refresh(&mut self, t: &Tree) {
        self.d.kinematics(t);
        self.d.velocities(t);
        self.prev_qvel.copy_from_slice(&self.d.qvel);
    }

    /// What follows from the state after a step (the last step's velocities kept).
    fn advance(&mut self, t: &Tree) {
        self.d.kinematics(t);
        self.d.velocities(t);
    }

    /// The smooth forces and the implicit diagonal: `f = τ − c + passive + drives` and the
    /// terms `dt·B + dt²·K` (with `−dt·K·q̇` moved into `f`). A drive in `clamped` pushes with
    /// that constant force; the others are implicit in their gains.
    fn smooth_forces(&mut self, t: &Tree, dt: f64) {
        let d = &self.d;
        for k in 0..t.nv {
            self.f[k] = self.tau[k] - d.bias[k];
            self.extra[k] = 0.0;
        }
        for j in &t.joints {
            if j.kind != Kind::Hinge {
                continue;
            }
            let (k, q, qd) = (j.dadr, d.qpos[j.qadr], d.qvel[j.dadr]);
            self.f[k] -= j.damping * qd + j.stiffness * q + dt * j.stiffness * qd;
            self.extra[k] += dt * j.damping + dt * dt * j.stiffness;
        }
        for (h, drive) in self.drives.iter().enumerate() {
            let Some(drive) = drive else { continue };
            let j = &t.joints[t.hinge_joint[h]];
            let k = j.dadr;
            if let Some(force) = self.clamped[h] {
                self.f[k] += force;
                continue;
            }
            let (q, qd) = (d.qpos[j.qadr], d.qvel[k]);
            let (force, slope, spring) = drive_terms(drive, q, qd);
            self.f[k] += force - dt * spring * qd;
            self.extra[k] += dt * slope + dt * dt * spring;
        }
    }

    /// The unconstrained acceleration, in `f`. Drives are first all implicit; one whose
    /// implicit force at the step's end (`kp·(q* − q − dt·q̇') − kv·q̇'`) passes its force range
    /// is held at that bound and the system solved again (at most three times: a drive once
    /// held stays held). Deciding on the start of the step's force instead (explicit in `kv`)
    /// lets a light link chatter from bound to bound, gaining speed each step.
    fn accelerations(&mut self, t: &Tree, ch: &Chains, dt: f64) {
        self.clamped.clear();
        self.clamped.resize(self.drives.len(), None);
        for _ in 0..3 {
            self.smooth_forces(t, dt);
            self.d.factor(ch, &self.extra);
            self.d.solve(ch, &mut self.f);
            let mut changed = false;
            for (h, drive) in self.drives.iter().enumerate() {
                let Some(drive) = drive else { continue };
                if self.clamped[h].is_some() {
                    continue;
                }
                let j = &t.joints[t.hinge_joint[h]];
                let (q, qd) = (self.d.qpos[j.qadr], self.d.qvel[j.dadr]);
                let end = qd + dt * self.f[j.dadr];
                let (force, _, _) = drive_terms(drive, q + dt * end, end);
                let max = drive_max(drive);
                if force.abs() > max {
                    self.clamped[h] = Some(force.clamp(-max, max));
                    changed = true;
                }
            }
            if !changed {
                return;
            }
        }
        self.smooth_forces(t, dt);
        self.d.factor(ch, &self.extra);
        self.d.solve(ch, &mut self.f);
    }

    /// Advances one physics step of `dt` with `iterations` solver sweeps.
    pub fn step(&mut self, c: &Compiled, dt: f64, iterations: usize) {
        let (t, ch) = (&c.tree, &c.chains);
        self.d.crba(t, ch);
        // The velocity-dependent forces at the half step's velocity, extrapolated from the
        // last step's constrained change (`q̇ + (q̇ − q̇_prev)/2`): plain semi-implicit Euler
        // gains energy in proportion to the step (7 % of a double pendulum's swing over 10 s at
        // 1 ms; this keeps it near 0.1 %), and an unconstrained half step would be far off
        // wherever a contact or a limit holds a joint against a large torque.
        self.saved.clear();
        self.saved.extend_from_slice(&self.d.qvel);
        for k in 0..t.nv {
            self.d.qvel[k] += 0.5 * (self.saved[k] - self.prev_qvel[k]);
        }
        self.d.velocities(t);
        self.d.rnea(t, GRAVITY);
        self.d.qvel.copy_from_slice(&self.saved);
        self.d.velocities(t);
        self.accelerations(t, ch, dt);
        // The unconstrained velocities, in `f`.
        for k in 0..t.nv {
            self.f[k] = self.d.qvel[k] + dt * self.f[k];
        }
        collide(
            t,
            &self.d,
            dt,
            &mut self.poses,
            &mut self.sweeps,
            &mut self.contacts,
        );
        self.rows_of(t, dt);
        let mut v = std::mem::take(&mut self.f);
        self.rows.solve(&self.d.ld, ch, &mut v, iterations);
        self.keep_warm();
        self.prev_qvel.copy_from_slice(&self.d.qvel);
        self.integrate(t, &v, dt);
        self.f = v;
        self.advance(t);
        // Non-finite, or so fast that no robot could be (10⁴ rad/s or m/s): the step went wrong.
        self.diverged = !(self.d.qpos.iter().all(|x| x.is_finite())
            && self.d.qvel.iter().all(|x| x.abs() < 1e4));
    }

    /// The constraint rows of the step: contacts, active limits, friction loss.
    fn rows_of(&mut self, t: &Tree, dt: f64) {
        self.rows.clear(t.nv);
        self.keys.clear();
        let d = &self.d;
        for c in &self.contacts {
            let key = Key::Contact(c.key.0, c.key.1, c.key.2, c.key.3);
            let (wn, wt) = self.warm.get(&key).copied().unwrap_or((0.0, V3::ZERO));
            let target = if c.dist >= 0.0 {
                -c.dist / dt
            } else {
                (-BAUMGARTE * c.dist / dt).min(MAX_PUSH)
            };
            let b1 = t.geoms[c.g1].body;
            let b2 = (c.g2 != FLOOR).then(|| t.geoms[c.g2].body);
            let (t1, t2) = tangents(c.normal);
            let n = self.rows.push(RowKind::Normal, target, wn);
            self.keys.push(key);
            point_row(t, d, b1, b2, c.point, c.normal, self.rows.j_mut(n));
            for dir in [t1, t2] {
                let r = self.rows.push(
                    RowKind::Friction {
                        normal: n,
                        mu: c.friction,
                    },
                    0.0,
                    wt.dot(dir),
                );
                self.keys.push(key);
                point_row(t, d, b1, b2, c.point, dir, self.rows.j_mut(r));
            }
        }
        for (h, lim) in self.limits.iter().enumerate() {
            let Some([lo, hi]) = *lim else { continue };
            let j = &t.joints[t.hinge_joint[h]];
            let (k, q) = (j.dadr, d.qpos[j.qadr]);
            let next = q + dt * self.f[k];
            if next < lo || q < lo {
                let target = if q >= lo {
                    (lo - q) / dt
                } else {
                    (BAUMGARTE * (lo - q) / dt).min(MAX_PUSH)
                };
                let key = Key::Lower(h);
                let warm = self.warm.get(&key).map_or(0.0, |w| w.0);
                let r = self.rows.push(RowKind::Limit, target, warm);
                self.keys.push(key);
                self.rows.j_mut(r)[k] = 1.0;
            }
            if next > hi || q > hi {
                let target = if q <= hi {
                    (q - hi) / dt
                } else {
                    (BAUMGARTE * (q - hi) / dt).min(MAX_PUSH)
                };
                let key = Key::Upper(h);
                let warm = self.warm.get(&key).map_or(0.0, |w| w.0);
                let r = self.rows.push(RowKind::Limit, target, warm);
                self.keys.push(key);
                self.rows.j_mut(r)[k] = -1.0;
            }
        }
        for j in &t.joints {
            if j.kind == Kind::Hinge && j.frictionloss > 0.0 {
                let key = Key::Friction(j.dadr);
                let warm = self.warm.get(&key).map_or(0.0, |w| w.0);
                let r = self.rows.push(
                    RowKind::Bounded {
                        bound: j.frictionloss * dt,
                    },
                    0.0,
                    warm,
                );
                self.keys.push(key);
                self.rows.j_mut(r)[j.dadr] = 1.0;
            }
        }
    }

    /// Keeps the step's impulses for the next step's warm start, and the contacts' normal
    /// impulses for observations.
    fn keep_warm(&mut self) {
        self.warm.clear();
        self.normal_impulse.clear();
        let mut r = 0;
        for c in &self.contacts {
            let (t1, t2) = tangents(c.normal);
            let ln = self.rows.lambda[r];
            let lt = t1 * self.rows.lambda[r + 1] + t2 * self.rows.lambda[r + 2];
            self.warm.insert(self.keys[r], (ln, lt));
            self.normal_impulse.push(ln);
            r += 3;
        }
        while r < self.rows.len() {
            self.warm
                .insert(self.keys[r], (self.rows.lambda[r], V3::ZERO));
            r += 1;
        }
    }

    /// Semi-implicit Euler: positions advance with the new velocities `v`.
    fn integrate(&mut self, t: &Tree, v: &[f64], dt: f64) {
        let d = &mut self.d;
        for j in &t.joints {
            let (a, k) = (j.qadr, j.dadr);
            match j.kind {
                Kind::Hinge => d.qpos[a] += dt * v[k],
                Kind::Free => {
                    for i in 0..3 {
                        d.qpos[a + i] += dt * v[k + i];
                    }
                    let q = Q([d.qpos[a + 3], d.qpos[a + 4], d.qpos[a + 5], d.qpos[a + 6]]);
                    let w = V3::new(v[k + 3], v[k + 4], v[k + 5]);
                    let q = q.normalize().integrate_local(w, dt);
                    d.qpos[a + 3..a + 7].copy_from_slice(&q.0);
                }
            }
        }
        d.qvel.copy_from_slice(v);
    }
}

/// A drive's force at `(q, q̇)`, its slope in `−q̇` (the velocity gain) and in `−q` (the
/// position gain).
fn drive_terms(drive: &Drive, q: f64, qd: f64) -> (f64, f64, f64) {
    match *drive {
        Drive::Position { target, kp, kv, .. } => {
            let (kp, kv) = (f64::from(kp), f64::from(kv));
            (kp * (f64::from(target) - q) - kv * qd, kv, kp)
        }
        Drive::Velocity { speed, kv, .. } => {
            let kv = f64::from(kv);
            (kv * (f64::from(speed) - qd), kv, 0.0)
        }
    }
}

/// A drive's force range.
fn drive_max(drive: &Drive) -> f64 {
    match *drive {
        Drive::Position { max_force, .. } | Drive::Velocity { max_force, .. } => {
            f64::from(max_force)
        }
    }
}

/// Two unit tangents completing `n` to a right-handed frame (the same for the same normal).
pub fn tangents(n: V3) -> (V3, V3) {
    let e = if n.0[0].abs() < 0.9 {
        V3::new(1.0, 0.0, 0.0)
    } else {
        V3::new(0.0, 1.0, 0.0)
    };
    let t1 = n.cross(e).normalize();
    (t1, n.cross(t1))
}

/// The Jacobian row of the velocity of `b2`'s point `p` relative to `b1`'s along `dir`
/// (`b2 = None`: the world).
fn point_row(t: &Tree, d: &Data, b1: usize, b2: Option<usize>, p: V3, dir: V3, row: &mut [f64]) {
    let mut add = |b: usize, sign: f64| {
        let mut k = t.body_dof[b];
        let r = p - d.cref[b];
        while let Some(dof) = k {
            let c = d.cdof[dof];
            row[dof] += sign * dir.dot(c.l + c.a.cross(r));
            k = t.dof_parent[dof];
        }
    };
    add(b1, -1.0);
    if let Some(b2) = b2 {
        add(b2, 1.0);
    }
}
