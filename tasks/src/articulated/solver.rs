//! The constraint solve of one physics step, at the velocity level: rows (contact normals and
//! their two friction directions, active joint limits, joint friction loss), each a Jacobian
//! row over the degrees of freedom with `M⁻¹·Jᵀ` through the tree-sparse factor; and projected
//! Gauss–Seidel on the impulses, warm-started from the last step's, with a contact's two
//! friction impulses solved together and kept in the cone `|λₜ| ≤ μ·λₙ` (projected on the
//! disc), and contact normals and limits regularised as MuJoCo's are ([`SOFTNESS`]). The
//! impulses then correct the unconstrained velocities: `q̇⁺ = q̇ + M⁻¹·Jᵀ·λ`.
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

/// The regularisation of a contact normal or a limit row, as a fraction of its diagonal term:
/// `(1 − d)/d` for MuJoCo's default impedance at the surface, `d = 0.9`. Rows that cannot all
/// be met (limbs squeezed between a limit and each other, nearly parallel normals pushing
/// against each other) then share a bounded impulse instead of growing theirs with every
/// sweep until the small difference between them flings the robot.
pub const SOFTNESS: f64 = 1.0 / 9.0;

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
    /// Each row's regularisation (scratch).
    reg: Vec<f64>,
    /// A friction pair's off-diagonal term of `A`, at its first row (scratch).
    off: Vec<f64>,
    /// Below this diagonal term a row is one no motion can change.
    tiny: f64,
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
        // Each row's own term of A and its regularisation (a little even where not soft, so
        // redundant rows such as a box's four corners stay solvable).
        self.a.clear();
        self.reg.clear();
        for r in 0..n {
            let d = dot(&self.j[r * nv..(r + 1) * nv], &self.x[r * nv..(r + 1) * nv]);
            let reg = match self.kind[r] {
                RowKind::Normal | RowKind::Limit => SOFTNESS * d,
                _ => 1e-6 * d,
            };
            self.reg.push(reg);
            self.a.push(d + reg + 1e-12);
        }
        self.off.clear();
        self.off.resize(n, 0.0);
        let mut r = 0;
        while r < n {
            if matches!(self.kind[r], RowKind::Friction { .. }) {
                self.off[r] = dot(
                    &self.j[r * nv..(r + 1) * nv],
                    &self.x[(r + 1) * nv..(r + 2) * nv],
                );
                r += 2;
            } else {
                r += 1;
            }
        }
        // A row no motion can change (its bodies held, or moving together) takes no impulse.
        let scale = self.a.iter().copied().fold(0.0f64, f64::max);
        self.tiny = 1e-9 * scale.max(1e-12);
        for r in 0..n {
            if self.a[r] < self.tiny {
                self.lambda[r] = 0.0;
                if !matches!(self.kind[r], RowKind::Friction { .. }) {
                    self.kind[r] = RowKind::Bounded { bound: 0.0 };
                }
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
            let mut r = 0;
            while r < n {
                if let RowKind::Friction { normal, mu } = self.kind[r] {
                    change = change.max(self.friction_pair(r, mu * self.lambda[normal], v));
                    r += 2;
                    continue;
                }
                let w = self.residual(r, v);
                let old = self.lambda[r];
                let mut l = old - (w - self.target[r] + self.reg[r] * old) / self.a[r];
                l = match self.kind[r] {
                    RowKind::Normal | RowKind::Limit => l.max(0.0),
                    RowKind::Bounded { bound } => l.clamp(-bound, bound),
                    RowKind::Friction { .. } => unreachable!("friction rows are taken in pairs"),
                };
                if l != old {
                    self.lambda[r] = l;
                    axpy(v, &self.x[r * nv..(r + 1) * nv], l - old);
                    change = change.max((l - old).abs() * self.a[r].sqrt());
                }
                r += 1;
            }
            if change < 1e-10 {
                break;
            }
        }
    }

    /// `J_r·v` over the row's non-zero entries.
    fn residual(&self, r: usize, v: &[f64]) -> f64 {
        let jr = &self.j[r * self.nv..(r + 1) * self.nv];
        self.nz[self.nz_adr[r]..self.nz_adr[r + 1]]
            .iter()
            .map(|k| jr[*k as usize] * v[*k as usize])
            .sum()
    }

    /// One contact's two friction rows `r` and `r + 1` solved together (their 2×2 block of
    /// `A`) and the pair projected onto the disc of radius `cap`; returns the change. Solved
    /// one row after the other and then projected, a sliding box's corners keep sideways
    /// impulses that push against each other and take 3 % of the friction its slide should get.
    fn friction_pair(&mut self, r: usize, cap: f64, v: &mut [f64]) -> f64 {
        let nv = self.nv;
        let (l1, l2) = (self.lambda[r], self.lambda[r + 1]);
        let w1 = self.residual(r, v) + self.reg[r] * l1;
        let w2 = self.residual(r + 1, v) + self.reg[r + 1] * l2;
        let (a1, a2, a12) = (self.a[r], self.a[r + 1], self.off[r]);
        let det = a1 * a2 - a12 * a12;
        let (d1, d2) = if a1 < self.tiny || a2 < self.tiny {
            // A direction no motion can change takes no impulse.
            let one = |w: f64, a: f64, l: f64| if a < self.tiny { l } else { w / a };
            (one(w1, a1, l1), one(w2, a2, l2))
        } else if det > 1e-12 * a1 * a2 {
            ((a2 * w1 - a12 * w2) / det, (a1 * w2 - a12 * w1) / det)
        } else {
            (w1 / a1, w2 / a2)
        };
        let (mut n1, mut n2) = (l1 - d1, l2 - d2);
        if n1 * n1 + n2 * n2 > cap * cap {
            // Sliding: the block's own step would turn the impulse towards `A⁻¹·w` rather than
            // against the slip `w`, so the step is taken along `w` alone (at the block's
            // largest eigenvalue, so it never overshoots), then projected on the disc.
            let mid = 0.5 * (a1 + a2);
            let top = mid + (0.25 * (a1 - a2) * (a1 - a2) + a12 * a12).sqrt();
            n1 = l1 - w1 / top;
            n2 = l2 - w2 / top;
            let m = (n1 * n1 + n2 * n2).sqrt();
            let s = if m > cap && m > 0.0 { cap / m } else { 1.0 };
            n1 *= s;
            n2 *= s;
        }
        self.lambda[r] = n1;
        self.lambda[r + 1] = n2;
        axpy(v, &self.x[r * nv..(r + 1) * nv], n1 - l1);
        axpy(v, &self.x[(r + 1) * nv..(r + 2) * nv], n2 - l2);
        ((n1 - l1).abs() * a1.sqrt()).max((n2 - l2).abs() * a2.sqrt())
    }
}

/// `a·b`.
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// `v += x·s`.
fn axpy(v: &mut [f64], x: &[f64], s: f64) {
    for (vi, xi) in v.iter_mut().zip(x) {
        *vi += xi * s;
    }
}
