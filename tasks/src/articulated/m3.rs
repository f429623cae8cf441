//! Double-precision 3-vectors, unit quaternions, 3×3 matrices and 6-D spatial vectors: the
//! arithmetic of the articulated backend (the neutral state view is single precision; the
//! dynamics are computed in f64, as MuJoCo computes them).
//!
//! Spatial vectors follow Featherstone's *Rigid Body Dynamics Algorithms* (ch. 2): a motion
//! vector is (angular ω, linear v) at a reference point, a force vector (moment n, force f) at
//! the same point.

use std::ops::{Add, AddAssign, Mul, Neg, Sub, SubAssign};

/// A 3-vector.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct V3(pub [f64; 3]);

impl V3 {
    /// Zero.
    pub const ZERO: V3 = V3([0.0; 3]);

    /// From components.
    pub fn new(x: f64, y: f64, z: f64) -> V3 {
        V3([x, y, z])
    }

    /// From single precision.
    pub fn of(v: crate::math::Vector) -> V3 {
        V3([f64::from(v.x), f64::from(v.y), f64::from(v.z)])
    }

    /// To single precision.
    pub fn f32(self) -> crate::math::Vector {
        crate::math::Vector::new(self.0[0] as f32, self.0[1] as f32, self.0[2] as f32)
    }

    /// The dot product.
    pub fn dot(self, o: V3) -> f64 {
        self.0[0] * o.0[0] + self.0[1] * o.0[1] + self.0[2] * o.0[2]
    }

    /// The cross product.
    pub fn cross(self, o: V3) -> V3 {
        let (a, b) = (self.0, o.0);
        V3([
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ])
    }

    /// The length.
    pub fn norm(self) -> f64 {
        self.dot(self).sqrt()
    }

    /// Unit length (zero stays zero).
    pub fn normalize(self) -> V3 {
        let n = self.norm();
        if n > 0.0 { self * (1.0 / n) } else { self }
    }

    /// Whether every component is finite.
    pub fn is_finite(self) -> bool {
        self.0.iter().all(|x| x.is_finite())
    }
}

impl Add for V3 {
    type Output = V3;
    fn add(self, o: V3) -> V3 {
        V3([self.0[0] + o.0[0], self.0[1] + o.0[1], self.0[2] + o.0[2]])
    }
}

impl Sub for V3 {
    type Output = V3;
    fn sub(self, o: V3) -> V3 {
        V3([self.0[0] - o.0[0], self.0[1] - o.0[1], self.0[2] - o.0[2]])
    }
}

impl Neg for V3 {
    type Output = V3;
    fn neg(self) -> V3 {
        V3([-self.0[0], -self.0[1], -self.0[2]])
    }
}

impl Mul<f64> for V3 {
    type Output = V3;
    fn mul(self, s: f64) -> V3 {
        V3([self.0[0] * s, self.0[1] * s, self.0[2] * s])
    }
}

impl AddAssign for V3 {
    fn add_assign(&mut self, o: V3) {
        *self = *self + o;
    }
}

impl SubAssign for V3 {
    fn sub_assign(&mut self, o: V3) {
        *self = *self - o;
    }
}

/// A unit quaternion (w, x, y, z), the rotation it stands for.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Q(pub [f64; 4]);

impl Default for Q {
    fn default() -> Q {
        Q::IDENTITY
    }
}

impl Q {
    /// No rotation.
    pub const IDENTITY: Q = Q([1.0, 0.0, 0.0, 0.0]);

    /// From single precision.
    pub fn of(q: crate::math::Rotation) -> Q {
        Q([
            f64::from(q.w),
            f64::from(q.x),
            f64::from(q.y),
            f64::from(q.z),
        ])
    }

    /// To single precision.
    pub fn f32(self) -> crate::math::Rotation {
        let [w, x, y, z] = self.0;
        crate::math::Rotation::from_xyzw(x as f32, y as f32, z as f32, w as f32)
    }

    /// A rotation of `angle` about the unit `axis`.
    pub fn axis_angle(axis: V3, angle: f64) -> Q {
        let (s, c) = (0.5 * angle).sin_cos();
        Q([c, axis.0[0] * s, axis.0[1] * s, axis.0[2] * s])
    }

    /// The Hamilton product `self · o` (a turn by `o` in the frame `self` turned to).
    pub fn compose(self, o: Q) -> Q {
        let [a0, a1, a2, a3] = self.0;
        let [b0, b1, b2, b3] = o.0;
        Q([
            a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3,
            a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
            a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1,
            a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0,
        ])
    }

    /// Unit length.
    pub fn normalize(self) -> Q {
        let n = self.0.iter().map(|x| x * x).sum::<f64>().sqrt();
        if n > 0.0 {
            Q(self.0.map(|x| x / n))
        } else {
            Q::IDENTITY
        }
    }

    /// The inverse rotation.
    pub fn conj(self) -> Q {
        let [w, x, y, z] = self.0;
        Q([w, -x, -y, -z])
    }

    /// `v` rotated.
    pub fn rotate(self, v: V3) -> V3 {
        self.matrix().apply(v)
    }

    /// The rotation matrix.
    pub fn matrix(self) -> M3 {
        let [w, x, y, z] = self.0;
        let (xx, yy, zz) = (x * x, y * y, z * z);
        let (xy, xz, yz) = (x * y, x * z, y * z);
        let (wx, wy, wz) = (w * x, w * y, w * z);
        M3([
            [1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy)],
            [2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx)],
            [2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy)],
        ])
    }

    /// The quaternion after turning for `dt` at the body-frame angular velocity `w`
    /// (`q · exp(w·dt/2)`).
    pub fn integrate_local(self, w: V3, dt: f64) -> Q {
        let angle = w.norm() * dt;
        if angle < 1e-12 {
            return self;
        }
        self.compose(Q::axis_angle(w * (1.0 / w.norm()), angle))
            .normalize()
    }
}

/// A 3×3 matrix, rows first.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct M3(pub [[f64; 3]; 3]);

impl M3 {
    /// The identity.
    pub const IDENTITY: M3 = M3([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]);

    /// A diagonal matrix.
    pub fn diag(d: V3) -> M3 {
        M3([[d.0[0], 0.0, 0.0], [0.0, d.0[1], 0.0], [0.0, 0.0, d.0[2]]])
    }

    /// `self · v`.
    pub fn apply(&self, v: V3) -> V3 {
        let m = &self.0;
        V3([
            m[0][0] * v.0[0] + m[0][1] * v.0[1] + m[0][2] * v.0[2],
            m[1][0] * v.0[0] + m[1][1] * v.0[1] + m[1][2] * v.0[2],
            m[2][0] * v.0[0] + m[2][1] * v.0[1] + m[2][2] * v.0[2],
        ])
    }

    /// `self · o`.
    pub fn mat(&self, o: &M3) -> M3 {
        let mut r = [[0.0; 3]; 3];
        for (i, row) in r.iter_mut().enumerate() {
            for (j, x) in row.iter_mut().enumerate() {
                *x = (0..3).map(|k| self.0[i][k] * o.0[k][j]).sum();
            }
        }
        M3(r)
    }

    /// The transpose.
    pub fn t(&self) -> M3 {
        let m = &self.0;
        M3([
            [m[0][0], m[1][0], m[2][0]],
            [m[0][1], m[1][1], m[2][1]],
            [m[0][2], m[1][2], m[2][2]],
        ])
    }

    /// `R · self · Rᵀ`: a tensor given in a frame, in the frame `R` turns it into.
    pub fn rotated(&self, r: &M3) -> M3 {
        r.mat(self).mat(&r.t())
    }
}

impl Add for M3 {
    type Output = M3;
    fn add(self, o: M3) -> M3 {
        let mut r = self.0;
        for i in 0..3 {
            for j in 0..3 {
                r[i][j] += o.0[i][j];
            }
        }
        M3(r)
    }
}

impl AddAssign for M3 {
    fn add_assign(&mut self, o: M3) {
        *self = *self + o;
    }
}

impl Mul<f64> for M3 {
    type Output = M3;
    fn mul(self, s: f64) -> M3 {
        M3(self.0.map(|row| row.map(|x| x * s)))
    }
}

/// `m·(|p|²·1 − p pᵀ)`: the inertia of a point mass `m` at `p` about the origin.
pub fn point_inertia(m: f64, p: V3) -> M3 {
    let pp = p.dot(p);
    let mut r = [[0.0; 3]; 3];
    for (i, row) in r.iter_mut().enumerate() {
        for (j, x) in row.iter_mut().enumerate() {
            let d = if i == j { pp } else { 0.0 };
            *x = m * (d - p.0[i] * p.0[j]);
        }
    }
    M3(r)
}

/// A spatial vector: a motion (ω, v) or a force (n, f).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct S6 {
    /// Angular part (motion) or moment (force).
    pub a: V3,
    /// Linear part (motion) or force (force).
    pub l: V3,
}

impl S6 {
    /// Zero.
    pub const ZERO: S6 = S6 {
        a: V3::ZERO,
        l: V3::ZERO,
    };

    /// From its parts.
    pub fn new(a: V3, l: V3) -> S6 {
        S6 { a, l }
    }

    /// The motion cross product `self ×ₘ m` (the rate of a motion vector `m` carried by a
    /// frame moving with `self`).
    pub fn cross_motion(self, m: S6) -> S6 {
        S6 {
            a: self.a.cross(m.a),
            l: self.a.cross(m.l) + self.l.cross(m.a),
        }
    }

    /// The force cross product `self ×* f`.
    pub fn cross_force(self, f: S6) -> S6 {
        S6 {
            a: self.a.cross(f.a) + self.l.cross(f.l),
            l: self.a.cross(f.l),
        }
    }

    /// The pairing of a motion with a force (power), or of two motions' coordinates.
    pub fn dot(self, o: S6) -> f64 {
        self.a.dot(o.a) + self.l.dot(o.l)
    }
}

impl Add for S6 {
    type Output = S6;
    fn add(self, o: S6) -> S6 {
        S6 {
            a: self.a + o.a,
            l: self.l + o.l,
        }
    }
}

impl AddAssign for S6 {
    fn add_assign(&mut self, o: S6) {
        self.a += o.a;
        self.l += o.l;
    }
}

impl Mul<f64> for S6 {
    type Output = S6;
    fn mul(self, s: f64) -> S6 {
        S6 {
            a: self.a * s,
            l: self.l * s,
        }
    }
}

/// A rigid body's spatial inertia about a reference point `c`: its mass `m`, first moment
/// `h = m·(com − c)` and rotational inertia `i` about `c` (world axes).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Inertia {
    /// Mass.
    pub m: f64,
    /// First moment of mass about the reference point.
    pub h: V3,
    /// Rotational inertia about the reference point.
    pub i: M3,
}

impl Inertia {
    /// A body of mass `m` with its centre at `p` (relative to the reference point) and
    /// rotational inertia `i_com` about its centre.
    pub fn at(m: f64, p: V3, i_com: M3) -> Inertia {
        Inertia {
            m,
            h: p * m,
            i: i_com + point_inertia(m, p),
        }
    }

    /// The momentum of a body moving with `v`: `I·v`.
    pub fn mul(&self, v: S6) -> S6 {
        S6 {
            a: self.i.apply(v.a) + self.h.cross(v.l),
            l: v.l * self.m - self.h.cross(v.a),
        }
    }
}

impl AddAssign for Inertia {
    fn add_assign(&mut self, o: Inertia) {
        self.m += o.m;
        self.h += o.h;
        self.i += o.i;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quaternions_rotate_as_their_matrices_and_compose_in_order() {
        let a = Q::axis_angle(V3::new(0.0, 0.0, 1.0), std::f64::consts::FRAC_PI_2);
        let v = a.rotate(V3::new(1.0, 0.0, 0.0));
        assert!((v - V3::new(0.0, 1.0, 0.0)).norm() < 1e-12, "{v:?}");
        let b = Q::axis_angle(V3::new(1.0, 0.0, 0.0), std::f64::consts::FRAC_PI_2);
        // (a · b) v = a (b v)
        let w = V3::new(0.3, -0.2, 0.9);
        let ab = a.compose(b).rotate(w);
        assert!((ab - a.rotate(b.rotate(w))).norm() < 1e-12);
        // Turning at a body-frame rate: about z for 1 s at π/2 rad/s.
        let q = Q::IDENTITY.integrate_local(V3::new(0.0, 0.0, std::f64::consts::FRAC_PI_2), 1.0);
        assert!((q.rotate(V3::new(1.0, 0.0, 0.0)) - V3::new(0.0, 1.0, 0.0)).norm() < 1e-12);
    }

    #[test]
    fn a_spatial_inertia_gives_a_point_masss_momentum() {
        // A 2 kg point at p, the body turning at ω about the origin and moving at v.
        let (p, w, v) = (
            V3::new(0.5, 0.0, 0.0),
            V3::new(0.0, 0.0, 1.0),
            V3::new(0.0, 0.0, 0.3),
        );
        let i = Inertia::at(2.0, p, M3::default());
        let mom = i.mul(S6::new(w, v));
        let vp = v + w.cross(p);
        assert!((mom.l - vp * 2.0).norm() < 1e-12);
        assert!((mom.a - p.cross(vp * 2.0)).norm() < 1e-12);
    }
}
