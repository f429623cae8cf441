//! The constraint solve of one physics step, at the velocity level: rows (contact normals and
//! their two friction directions, active joint limits, joint friction loss), each a Jacobian
//! row over the degrees of freedom with `M⁻¹·Jᵀ` through the tree-sparse factor; and projected
//! Gauss–Seidel on the impulses, warm-started from the last step's, with
//! the friction impulses kept in the cone `|λₜ| ≤ μ·λₙ` (projected on the disc after each
//! sweep). The impulses then correct the unconstrained velocities: `q̇⁺ = q̇ + M⁻¹·Jᵀ·λ`.
//!
//! A contact or limit that is apart by `dist` lets the velocity close at most `dist / dt`
//! (speculative, so nothing passes in one step); one that penetrates is pushed out at a
//! fraction [`BAUMGARTE`] of the depth per step, at most [`MAX_PUSH`].

use super::smooth::{Chains, solve_ld};

/// Fraction of a penetration (or a limit overshoot) removed per physics step.
pub const BAUMGARTE: f64 = 0.2;

/// The fastest a penetration is pushed out, m/s (rad/s for a limit): a deep overlap (limbs
/// that passed into each other within one step) is undone over several steps rather than by
/// one violent kick.
pub const MAX_PUSH: f64 = 0.5;

/// What a row is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RowKind {
    /// A contact's normal: the impulse pushes apart, never pulls.
    Normal,
    /// A contact's friction direction, of the normal row `normal`.
    Friction {
        /// The normal row.
        normal: usize,
        /// The friction coefficient.
        mu: f64,
    },
    /// A limit (joint or tendon): pushes back, never pulls.
    Limit,
    /// Joint friction loss, within ±its bound.
    Bounded {
        /// The largest impulse.
        bound: f64,
    },
}

/// The rows of one step and what the solve needs of them.
#[derive(Default, Clone, Debug)]
pub struct Rows {
    /// Degrees of freedom.
    pub nv: usize,
    /// Jacobians, `nv` values per row.
    pub j: Vec<f64>,
    /// `M⁻¹·Jᵀ`, `nv` values per row.
    pub x: Vec<f64>,
    /// The velocity each row's `J·q̇⁺` must reach (at least, for one-sided rows; exactly for
    /// friction).
    pub target: Vec<f64>,
    /// Kinds.
    pub kind: Vec<RowKind>,
    /// Impulses (warm starts in, solution out).
    pub lambda: Vec<f64>,
    /// Each row's diagonal term of the Delassus matrix (scratch).
    a: Vec<f64>,
    /// The degrees of freedom each row's Jacobian is not zero on, one row after another.
    nz: Vec<u32>,
    /// Where each row's list starts in `nz` (and one past the last row's end).
    nz_adr: Vec<usize>,
}

impl Rows {
    /// No rows, for `nv` degrees of freedom.
    pub fn clear(&mut self, nv: usize) {
        self.nv = nv;
        self.nz.clear();
        self.nz_adr.clear();
        self.j.clear();
        self.target.clear();
        self.kind.clear();
        self.lambda.clear();
    }

    /// Rows so far.
    pub fn len(&self) -> usize {
        self.kind.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.kind.is_empty()
    }

    /// Adds a row with a zero Jacobian (filled by the caller through [`Rows::last_j`]).
    pub fn push(&mut self, kind: RowKind, target: f64, warm: f64) -> usize {
        self.j.resize(self.j.len() + self.nv, 0.0);
        self.target.push(target);
        self.kind.push(kind);
        self.lambda.push(warm);
        self.kind.len() - 1
    }

    /// The Jacobian of row `r`.
    pub fn j_mut(&mut self, r: usize) -> &mut [f64] {
        let nv = self.nv;
        &mut self.j[r * nv..(r + 1) * nv]
    }

    /// Solves for the impulses with `iterations` sweeps, `ld` the factor of the mass matrix
    /// and `v` the unconstrained velocities; leaves the constrained velocities
    /// `v + M⁻¹·Jᵀ·λ` in `v`.
    ///
    /// Gauss–Seidel on `A = J·M⁻¹·Jᵀ` without forming `A`: each row's residual is `J_r·v` of the
    /// velocities so far, and its impulse change moves them by `M⁻¹·J_rᵀ·Δλ` (`O(nv)` a row
    /// instead of `O(rows)`).
    pub fn solve(&mut self, ld: &[f64], ch: &Chains, v: &mut [f64], iterations: usize) {
        let (n, nv) = (self.len(), self.nv);
        if n == 0 {
            return;
        }
        self.x.clear();
        self.x.extend_from_slice(&self.j);
        self.nz.clear();
        self.nz_adr.clear();
        for r in 0..n {
            solve_ld(ld, ch, &mut self.x[r * nv..(r + 1) * nv]);
            self.nz_adr.push(self.nz.len());
            let jr = &self.j[r * nv..(r + 1) * nv];
            self.nz
                .extend((0..nv).filter(|k| jr[*k] != 0.0).map(|k| k as u32));
        }
        self.nz_adr.push(self.nz.len());
        // Each row's own term of A, a little regularised so redundant rows (a box's four
        // corners) stay solvable.
        self.a.clear();
        for r in 0..n {
            let (jr, xr) = (&self.j[r * nv..(r + 1) * nv], &self.x[r * nv..(r + 1) * nv]);
            let d: f64 = jr.iter().zip(xr).map(|(a, b)| a * b).sum();
            self.a.push(d * (1.0 + 1e-6) + 1e-12);
        }
        // A row no motion can change (its bodies held, or moving together) takes no impulse.
        let scale = self.a.iter().copied().fold(0.0f64, f64::max);
        for r in 0..n {
            if self.a[r] < 1e-9 * scale.max(1e-12) {
                self.lambda[r] = 0.0;
                self.kind[r] = RowKind::Bounded { bound: 0.0 };
            }
        }
        // The warm start's velocities.
        for r in 0..n {
            let l = self.lambda[r];
            if l != 0.0 {
                axpy(v, &self.x[r * nv..(r + 1) * nv], l);
            }
        }
        for _ in 0..iterations {
            let mut change = 0.0f64;
            for r in 0..n {
                let jr = &self.j[r * nv..(r + 1) * nv];
                let w: f64 = self.nz[self.nz_adr[r]..self.nz_adr[r + 1]]
                    .iter()
                    .map(|k| jr[*k as usize] * v[*k as usize])
                    .sum();
                let old = self.lambda[r];
                let mut l = old - (w - self.target[r]) / self.a[r];
                l = match self.kind[r] {
                    RowKind::Normal | RowKind::Limit => l.max(0.0),
                    RowKind::Friction { normal, mu } => {
                        let cap = mu * self.lambda[normal];
                        l.clamp(-cap, cap)
                    }
                    RowKind::Bounded { bound } => l.clamp(-bound, bound),
                };
                if l != old {
                    self.lambda[r] = l;
                    axpy(v, &self.x[r * nv..(r + 1) * nv], l - old);
                    change = change.max((l - old).abs() * self.a[r].sqrt());
                }
            }
            self.project_cones(v);
            if change < 1e-10 {
                break;
            }
        }
    }

    /// Keeps each contact's two friction impulses within the disc of radius `μ·λₙ` (and the
    /// velocities `v` in step with them).
    fn project_cones(&mut self, v: &mut [f64]) {
        let nv = self.nv;
        let n = self.len();
        let mut r = 0;
        while r + 1 < n {
            if let (RowKind::Friction { normal, mu }, RowKind::Friction { .. }) =
                (self.kind[r], self.kind[r + 1])
            {
                let cap = mu * self.lambda[normal];
                let (a, b) = (self.lambda[r], self.lambda[r + 1]);
                let m = (a * a + b * b).sqrt();
                if m > cap && m > 0.0 {
                    let s = cap / m;
                    self.lambda[r] = a * s;
                    self.lambda[r + 1] = b * s;
                    axpy(v, &self.x[r * nv..(r + 1) * nv], a * s - a);
                    axpy(v, &self.x[(r + 1) * nv..(r + 2) * nv], b * s - b);
                }
                r += 2;
            } else {
                r += 1;
            }
        }
    }
}

/// `v += x·s`.
fn axpy(v: &mut [f64], x: &[f64], s: f64) {
    for (vi, xi) in v.iter_mut().zip(x) {
        *vi += xi * s;
    }
}
