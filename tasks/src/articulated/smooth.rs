//! Smooth dynamics, stage by stage, each under the name the literature gives it (Featherstone,
//! *Rigid Body Dynamics Algorithms*, 2008; MuJoCo's documentation, "Computation"):
//!
//! 1. [`Data::kinematics`]: every body's world pose from the joint positions (a hinge turns its
//!    body about the axis through its anchor; a free joint sets the pose), each degree of
//!    freedom's motion axis `cdof` as a spatial vector, each body's spatial inertia;
//! 2. [`Data::velocities`]: every body's spatial velocity (the sum of `cdof · q̇` down the tree);
//! 3. [`Data::crba`]: the composite rigid body algorithm (RBDA §6.2) into the mass matrix,
//!    stored along the tree's ancestor chains (the only places it is not zero);
//! 4. [`Data::factor`]: `M = Lᵀ·D·L` along the same chains (RBDA §6.5, "LTDL"), no fill-in;
//!    [`Data::solve`] solves with it;
//! 5. [`Data::rnea`]: the recursive Newton–Euler algorithm (RBDA §5.3) with zero joint
//!    accelerations: the bias forces (Coriolis, centrifugal, gravity).
//!
//! Spatial quantities of a kinematic tree are expressed at one reference point per tree (its
//! root body's origin, as MuJoCo uses its root's subtree centre of mass), so single trees far
//! from the world's origin lose no precision.

use super::m3::{Inertia, M3, Q, S6, V3};
use super::tree::{Kind, Tree};

/// The ancestor chains of a tree's degrees of freedom: row `k` of the mass matrix holds
/// `M[k][j]` for `j` in `[k, parent(k), parent(parent(k)), …]`.
#[derive(Clone, Debug)]
pub struct Chains {
    /// Where each row starts in `dofs` (and in a matrix stored along the chains).
    pub adr: Vec<usize>,
    /// Each row's length.
    pub len: Vec<usize>,
    /// The chains, one after another.
    pub dofs: Vec<usize>,
}

impl Chains {
    /// The chains of `t`.
    pub fn new(t: &Tree) -> Chains {
        let mut c = Chains {
            adr: Vec::with_capacity(t.nv),
            len: Vec::with_capacity(t.nv),
            dofs: Vec::new(),
        };
        for k in 0..t.nv {
            c.adr.push(c.dofs.len());
            let mut j = Some(k);
            while let Some(d) = j {
                c.dofs.push(d);
                j = t.dof_parent[d];
            }
            c.len.push(c.dofs.len() - c.adr[k]);
        }
        c
    }

    /// Entries of a matrix stored along the chains.
    pub fn nnz(&self) -> usize {
        self.dofs.len()
    }
}

/// One environment's state and everything derived from it.
#[derive(Clone, Debug)]
pub struct Data {
    /// Joint positions.
    pub qpos: Vec<f64>,
    /// Joint velocities.
    pub qvel: Vec<f64>,
    /// Body origins, world frame.
    pub xpos: Vec<V3>,
    /// Body orientations.
    pub xquat: Vec<Q>,
    /// Body rotation matrices.
    pub xmat: Vec<M3>,
    /// Each body's tree's reference point.
    pub cref: Vec<V3>,
    /// Each degree of freedom's motion axis at its tree's reference point.
    pub cdof: Vec<S6>,
    /// Each joint's anchor, world frame.
    pub xanchor: Vec<V3>,
    /// Each hinge's axis, world frame.
    pub xaxis: Vec<V3>,
    /// Each body's spatial inertia about its tree's reference point.
    pub cinert: Vec<Inertia>,
    /// Each body's spatial velocity at its tree's reference point.
    pub cvel: Vec<S6>,
    /// The mass matrix (armature included), along the chains.
    pub m: Vec<f64>,
    /// Its factor `L` and `D` (or of `M` plus implicit terms), along the chains.
    pub ld: Vec<f64>,
    /// Bias forces.
    pub bias: Vec<f64>,
    /// Composite inertias (scratch).
    crb: Vec<Inertia>,
    /// Spatial accelerations and forces (scratch).
    cacc: Vec<S6>,
    cfrc: Vec<S6>,
}

impl Data {
    /// The state of `t` at its start, derived quantities not yet computed.
    pub fn new(t: &Tree, chains: &Chains) -> Data {
        let nb = t.bodies.len();
        Data {
            qpos: t.qpos0.clone(),
            qvel: vec![0.0; t.nv],
            xpos: vec![V3::ZERO; nb],
            xquat: vec![Q::IDENTITY; nb],
            xmat: vec![M3::IDENTITY; nb],
            cref: vec![V3::ZERO; nb],
            cdof: vec![S6::ZERO; t.nv],
            xanchor: vec![V3::ZERO; t.joints.len()],
            xaxis: vec![V3::ZERO; t.joints.len()],
            cinert: vec![Inertia::default(); nb],
            cvel: vec![S6::ZERO; nb],
            m: vec![0.0; chains.nnz()],
            ld: vec![0.0; chains.nnz()],
            bias: vec![0.0; t.nv],
            crb: vec![Inertia::default(); nb],
            cacc: vec![S6::ZERO; nb],
            cfrc: vec![S6::ZERO; nb],
        }
    }

    /// Forward kinematics: poses, motion axes and spatial inertias.
    pub fn kinematics(&mut self, t: &Tree) {
        for (i, b) in t.bodies.iter().enumerate().skip(1) {
            let p = b.parent;
            let mut pos = self.xpos[p] + self.xmat[p].apply(b.pos);
            let mut quat = self.xquat[p].compose(b.quat);
            for (k, j) in t.joints[b.joints.clone()].iter().enumerate() {
                let ji = b.joints.start + k;
                match j.kind {
                    Kind::Free => {
                        let a = j.qadr;
                        pos = V3::new(self.qpos[a], self.qpos[a + 1], self.qpos[a + 2]);
                        quat = Q([
                            self.qpos[a + 3],
                            self.qpos[a + 4],
                            self.qpos[a + 5],
                            self.qpos[a + 6],
                        ])
                        .normalize();
                        self.xanchor[ji] = pos;
                    }
                    Kind::Hinge => {
                        let r = quat.matrix();
                        let anchor = pos + r.apply(j.pos);
                        // The axis is the same line before and after the joint's own turn.
                        self.xaxis[ji] = r.apply(j.axis);
                        quat = quat.compose(Q::axis_angle(j.axis, self.qpos[j.qadr]));
                        pos = anchor - quat.matrix().apply(j.pos);
                        self.xanchor[ji] = anchor;
                    }
                }
            }
            self.xpos[i] = pos;
            self.xquat[i] = quat;
            self.xmat[i] = quat.matrix();
        }
        for i in 1..t.bodies.len() {
            self.cref[i] = self.xpos[t.bodies[i].root];
        }
        // Motion axes: the rotation about a hinge's world axis through its anchor; a free
        // joint's world translations and its body-frame rotations.
        for (ji, j) in t.joints.iter().enumerate() {
            let c = self.cref[j.body];
            match j.kind {
                Kind::Hinge => {
                    let axis = self.xaxis[ji];
                    let at = self.xanchor[ji];
                    self.cdof[j.dadr] = S6::new(axis, axis.cross(c - at));
                }
                Kind::Free => {
                    let r = &self.xmat[j.body];
                    let o = self.xpos[j.body];
                    for k in 0..3 {
                        let mut e = V3::ZERO;
                        e.0[k] = 1.0;
                        self.cdof[j.dadr + k] = S6::new(V3::ZERO, e);
                        let a = r.apply(e);
                        self.cdof[j.dadr + 3 + k] = S6::new(a, a.cross(c - o));
                    }
                }
            }
        }
        for (i, b) in t.bodies.iter().enumerate().skip(1) {
            let r = &self.xmat[i];
            let com = self.xpos[i] + r.apply(b.ipos);
            self.cinert[i] = Inertia::at(b.mass, com - self.cref[i], b.inertia.rotated(r));
        }
    }

    /// Every body's spatial velocity.
    pub fn velocities(&mut self, t: &Tree) {
        for (i, b) in t.bodies.iter().enumerate().skip(1) {
            let mut v = if b.parent == 0 {
                S6::ZERO
            } else {
                self.cvel[b.parent]
            };
            for j in &t.joints[b.joints.clone()] {
                let n = if j.kind == Kind::Free { 6 } else { 1 };
                for d in j.dadr..j.dadr + n {
                    v += self.cdof[d] * self.qvel[d];
                }
            }
            self.cvel[i] = v;
        }
    }

    /// The composite rigid body algorithm: the mass matrix along the chains, armature on its
    /// diagonal.
    pub fn crba(&mut self, t: &Tree, ch: &Chains) {
        for i in 1..t.bodies.len() {
            self.crb[i] = self.cinert[i];
        }
        for i in (1..t.bodies.len()).rev() {
            let p = t.bodies[i].parent;
            if p != 0 {
                let c = self.crb[i];
                self.crb[p] += c;
            }
        }
        for k in 0..t.nv {
            let f = self.crb[t.dof_body[k]].mul(self.cdof[k]);
            let a = ch.adr[k];
            for m in 0..ch.len[k] {
                let j = ch.dofs[a + m];
                self.m[a + m] = self.cdof[j].dot(f);
            }
            self.m[a] += t.armature[k];
        }
    }

    /// Factors `M + diag(extra)` into `Lᵀ·D·L` along the chains (in `ld`).
    pub fn factor(&mut self, ch: &Chains, extra: &[f64]) {
        self.ld.copy_from_slice(&self.m);
        let h = &mut self.ld;
        for (k, e) in extra.iter().enumerate() {
            h[ch.adr[k]] += e;
        }
        for k in (0..ch.adr.len()).rev() {
            let ak = ch.adr[k];
            let d = h[ak];
            for m in 1..ch.len[k] {
                let i = ch.dofs[ak + m];
                let a = h[ak + m] / d;
                let ai = ch.adr[i];
                for s in 0..ch.len[i] {
                    h[ai + s] -= h[ak + m + s] * a;
                }
                h[ak + m] = a;
            }
        }
    }

    /// Solves `(Lᵀ·D·L)·x = b` in place.
    pub fn solve(&self, ch: &Chains, b: &mut [f64]) {
        solve_ld(&self.ld, ch, b);
    }

    /// The recursive Newton–Euler algorithm with zero joint accelerations: the bias forces
    /// (gravity along −z at `g`).
    pub fn rnea(&mut self, t: &Tree, g: f64) {
        let base = S6::new(V3::ZERO, V3::new(0.0, 0.0, g));
        for (i, b) in t.bodies.iter().enumerate().skip(1) {
            let (mut v, mut a) = if b.parent == 0 {
                (S6::ZERO, base)
            } else {
                (self.cvel[b.parent], self.cacc[b.parent])
            };
            for j in &t.joints[b.joints.clone()] {
                match j.kind {
                    Kind::Hinge => {
                        let d = j.dadr;
                        a += v.cross_motion(self.cdof[d]) * self.qvel[d];
                        v += self.cdof[d] * self.qvel[d];
                    }
                    Kind::Free => {
                        // Translations along world axes do not turn; the three rotations' axes
                        // turn with the body, and their rates' terms sum to zero but for the
                        // translation's (MuJoCo's rule: the velocity before the rotations).
                        for d in j.dadr..j.dadr + 3 {
                            v += self.cdof[d] * self.qvel[d];
                        }
                        let before = v;
                        for d in j.dadr + 3..j.dadr + 6 {
                            a += before.cross_motion(self.cdof[d]) * self.qvel[d];
                            v += self.cdof[d] * self.qvel[d];
                        }
                    }
                }
            }
            self.cacc[i] = a;
            let inr = &self.cinert[i];
            self.cfrc[i] = inr.mul(a) + v.cross_force(inr.mul(v));
        }
        for i in (1..t.bodies.len()).rev() {
            let p = t.bodies[i].parent;
            if p != 0 {
                let f = self.cfrc[i];
                self.cfrc[p] += f;
            }
        }
        for d in 0..t.nv {
            self.bias[d] = self.cdof[d].dot(self.cfrc[t.dof_body[d]]);
        }
    }

    /// The world velocity of a point `p` moving with body `b`: (linear, angular).
    pub fn point_velocity(&self, b: usize, p: V3) -> (V3, V3) {
        let v = self.cvel[b];
        (v.l + v.a.cross(p - self.cref[b]), v.a)
    }
}

/// Solves `(Lᵀ·D·L)·x = b` in place, the factor stored along the chains.
pub fn solve_ld(h: &[f64], ch: &Chains, b: &mut [f64]) {
    let n = ch.adr.len();
    for k in (0..n).rev() {
        let ak = ch.adr[k];
        let bk = b[k];
        for m in 1..ch.len[k] {
            b[ch.dofs[ak + m]] -= h[ak + m] * bk;
        }
    }
    for k in 0..n {
        b[k] /= h[ch.adr[k]];
    }
    for k in 0..n {
        let ak = ch.adr[k];
        let mut x = b[k];
        for m in 1..ch.len[k] {
            x -= h[ak + m] * b[ch.dofs[ak + m]];
        }
        b[k] = x;
    }
}

/// The mass matrix stored along the chains, as a dense `nv × nv` matrix (for tests and
/// comparisons).
pub fn dense(ch: &Chains, m: &[f64]) -> Vec<Vec<f64>> {
    let n = ch.adr.len();
    let mut d = vec![vec![0.0; n]; n];
    for k in 0..n {
        for s in 0..ch.len[k] {
            let j = ch.dofs[ch.adr[k] + s];
            d[k][j] = m[ch.adr[k] + s];
            d[j][k] = m[ch.adr[k] + s];
        }
    }
    d
}
