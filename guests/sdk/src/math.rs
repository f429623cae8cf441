//! Thin `f32` vector and quaternion types for reward code.
//!
//! These are our own small types rather than nalgebra's: every candidate reward is compiled
//! against this crate, so its metadata load and monomorphisation cost is paid once per candidate,
//! and a `Vec3` here compiles to three plain floats in wasm. nalgebra's generic matrix machinery
//! would add seconds of rustc time per candidate and kilobytes of code for the handful of
//! operations a reward needs. Method names follow nalgebra (`norm`, `norm_squared`, `dot`,
//! `cross`, `normalize`) with glam's spellings (`length`, `length_squared`) as aliases, because
//! those are the names language models write.

use core::ops::{Add, AddAssign, Div, DivAssign, Index, Mul, MulAssign, Neg, Sub, SubAssign};

/// A 3-vector of `f32`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Vec3 {
    /// First component.
    pub x: f32,
    /// Second component.
    pub y: f32,
    /// Third component (up, in every sdkre task).
    pub z: f32,
}

impl Vec3 {
    /// The zero vector.
    pub const ZERO: Vec3 = Vec3 {
        x: 0.0,
        y: 0.0,
        z: 0.0,
    };
    /// The unit vector along x.
    pub const X: Vec3 = Vec3 {
        x: 1.0,
        y: 0.0,
        z: 0.0,
    };
    /// The unit vector along y.
    pub const Y: Vec3 = Vec3 {
        x: 0.0,
        y: 1.0,
        z: 0.0,
    };
    /// The unit vector along z (up).
    pub const Z: Vec3 = Vec3 {
        x: 0.0,
        y: 0.0,
        z: 1.0,
    };

    /// A vector from its components.
    #[inline]
    pub const fn new(x: f32, y: f32, z: f32) -> Vec3 {
        Vec3 { x, y, z }
    }
    /// The zero vector.
    #[inline]
    pub const fn zeros() -> Vec3 {
        Vec3::ZERO
    }
    /// A vector with all three components equal to `v`.
    #[inline]
    pub const fn splat(v: f32) -> Vec3 {
        Vec3 { x: v, y: v, z: v }
    }
    /// Dot product.
    #[inline]
    pub fn dot(self, o: Vec3) -> f32 {
        self.x * o.x + self.y * o.y + self.z * o.z
    }
    /// Cross product.
    #[inline]
    pub fn cross(self, o: Vec3) -> Vec3 {
        Vec3::new(
            self.y * o.z - self.z * o.y,
            self.z * o.x - self.x * o.z,
            self.x * o.y - self.y * o.x,
        )
    }
    /// Squared Euclidean length.
    #[inline]
    pub fn norm_squared(self) -> f32 {
        self.dot(self)
    }
    /// Euclidean length.
    #[inline]
    pub fn norm(self) -> f32 {
        self.norm_squared().sqrt()
    }
    /// Euclidean length (alias of [`Vec3::norm`]).
    #[inline]
    pub fn length(self) -> f32 {
        self.norm()
    }
    /// Squared Euclidean length (alias of [`Vec3::norm_squared`]).
    #[inline]
    pub fn length_squared(self) -> f32 {
        self.norm_squared()
    }
    /// Euclidean distance to `o`.
    #[inline]
    pub fn distance(self, o: Vec3) -> f32 {
        (self - o).norm()
    }
    /// The unit vector in this direction, or zero when the length is below `1e-12`.
    #[inline]
    pub fn normalize(self) -> Vec3 {
        let n = self.norm();
        if n > 1e-12 { self / n } else { Vec3::ZERO }
    }
    /// Component-wise absolute value.
    #[inline]
    pub fn abs(self) -> Vec3 {
        Vec3::new(self.x.abs(), self.y.abs(), self.z.abs())
    }
    /// Component-wise product.
    #[inline]
    pub fn component_mul(self, o: Vec3) -> Vec3 {
        Vec3::new(self.x * o.x, self.y * o.y, self.z * o.z)
    }
    /// Sum of the components.
    #[inline]
    pub fn sum(self) -> f32 {
        self.x + self.y + self.z
    }
    /// Largest component.
    #[inline]
    pub fn max_element(self) -> f32 {
        self.x.max(self.y).max(self.z)
    }
    /// Smallest component.
    #[inline]
    pub fn min_element(self) -> f32 {
        self.x.min(self.y).min(self.z)
    }
    /// Each component clamped to `[lo, hi]`.
    #[inline]
    pub fn clamp(self, lo: f32, hi: f32) -> Vec3 {
        Vec3::new(
            self.x.clamp(lo, hi),
            self.y.clamp(lo, hi),
            self.z.clamp(lo, hi),
        )
    }
    /// The components as an array `[x, y, z]`.
    #[inline]
    pub fn to_array(self) -> [f32; 3] {
        [self.x, self.y, self.z]
    }
    /// The horizontal part `(x, y)` as a vector with `z = 0`.
    #[inline]
    pub fn xy(self) -> Vec3 {
        Vec3::new(self.x, self.y, 0.0)
    }
}

impl Add for Vec3 {
    type Output = Vec3;
    #[inline]
    fn add(self, o: Vec3) -> Vec3 {
        Vec3::new(self.x + o.x, self.y + o.y, self.z + o.z)
    }
}
impl Sub for Vec3 {
    type Output = Vec3;
    #[inline]
    fn sub(self, o: Vec3) -> Vec3 {
        Vec3::new(self.x - o.x, self.y - o.y, self.z - o.z)
    }
}
impl Neg for Vec3 {
    type Output = Vec3;
    #[inline]
    fn neg(self) -> Vec3 {
        Vec3::new(-self.x, -self.y, -self.z)
    }
}
impl Mul<f32> for Vec3 {
    type Output = Vec3;
    #[inline]
    fn mul(self, s: f32) -> Vec3 {
        Vec3::new(self.x * s, self.y * s, self.z * s)
    }
}
impl Mul<Vec3> for f32 {
    type Output = Vec3;
    #[inline]
    fn mul(self, v: Vec3) -> Vec3 {
        v * self
    }
}
impl Div<f32> for Vec3 {
    type Output = Vec3;
    #[inline]
    fn div(self, s: f32) -> Vec3 {
        Vec3::new(self.x / s, self.y / s, self.z / s)
    }
}
impl AddAssign for Vec3 {
    #[inline]
    fn add_assign(&mut self, o: Vec3) {
        *self = *self + o;
    }
}
impl SubAssign for Vec3 {
    #[inline]
    fn sub_assign(&mut self, o: Vec3) {
        *self = *self - o;
    }
}
impl MulAssign<f32> for Vec3 {
    #[inline]
    fn mul_assign(&mut self, s: f32) {
        *self = *self * s;
    }
}
impl DivAssign<f32> for Vec3 {
    #[inline]
    fn div_assign(&mut self, s: f32) {
        *self = *self / s;
    }
}
impl Index<usize> for Vec3 {
    type Output = f32;
    /// `v[0]`, `v[1]`, `v[2]`; panics (a `panic` error in the sandbox) for other indices.
    #[inline]
    fn index(&self, i: usize) -> &f32 {
        match i {
            0 => &self.x,
            1 => &self.y,
            2 => &self.z,
            _ => panic!("Vec3 index {i} out of range 0..3"),
        }
    }
}

/// A rotation quaternion of `f32`, stored and laid out in observations as `(x, y, z, w)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Quat {
    /// First imaginary component.
    pub x: f32,
    /// Second imaginary component.
    pub y: f32,
    /// Third imaginary component.
    pub z: f32,
    /// Real component.
    pub w: f32,
}

impl Default for Quat {
    fn default() -> Quat {
        Quat::IDENTITY
    }
}

impl Quat {
    /// The identity rotation.
    pub const IDENTITY: Quat = Quat {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        w: 1.0,
    };

    /// A quaternion from its components in `(x, y, z, w)` order.
    #[inline]
    pub const fn new(x: f32, y: f32, z: f32, w: f32) -> Quat {
        Quat { x, y, z, w }
    }
    /// The identity rotation.
    #[inline]
    pub const fn identity() -> Quat {
        Quat::IDENTITY
    }
    /// The rotation of `angle` radians about `axis` (normalised here).
    #[inline]
    pub fn from_axis_angle(axis: Vec3, angle: f32) -> Quat {
        let a = axis.normalize() * (0.5 * angle).sin();
        Quat::new(a.x, a.y, a.z, (0.5 * angle).cos())
    }
    /// The imaginary part as a vector.
    #[inline]
    pub fn imag(self) -> Vec3 {
        Vec3::new(self.x, self.y, self.z)
    }
    /// Four-component dot product.
    #[inline]
    pub fn dot(self, o: Quat) -> f32 {
        self.x * o.x + self.y * o.y + self.z * o.z + self.w * o.w
    }
    /// Quaternion norm.
    #[inline]
    pub fn norm(self) -> f32 {
        self.dot(self).sqrt()
    }
    /// The unit quaternion in this direction, or the identity for a zero quaternion.
    #[inline]
    pub fn normalize(self) -> Quat {
        let n = self.norm();
        if n > 1e-12 {
            Quat::new(self.x / n, self.y / n, self.z / n, self.w / n)
        } else {
            Quat::IDENTITY
        }
    }
    /// The conjugate, which is the inverse of a unit quaternion.
    #[inline]
    pub fn conjugate(self) -> Quat {
        Quat::new(-self.x, -self.y, -self.z, self.w)
    }
    /// The inverse rotation (conjugate of the normalised quaternion).
    #[inline]
    pub fn inverse(self) -> Quat {
        self.normalize().conjugate()
    }
    /// `v` rotated by this (unit) quaternion.
    #[inline]
    pub fn rotate(self, v: Vec3) -> Vec3 {
        let u = self.imag();
        let t = u.cross(v) * 2.0;
        v + t * self.w + u.cross(t)
    }
    /// `v` rotated by the inverse of this (unit) quaternion: world to body frame.
    #[inline]
    pub fn inverse_rotate(self, v: Vec3) -> Vec3 {
        self.conjugate().rotate(v)
    }
    /// The body's up axis (local +z) in world coordinates.
    #[inline]
    pub fn up(self) -> Vec3 {
        self.rotate(Vec3::Z)
    }
    /// The body's forward axis (local +x) in world coordinates.
    #[inline]
    pub fn forward(self) -> Vec3 {
        self.rotate(Vec3::X)
    }
    /// The rotation angle in `[0, pi]` radians.
    #[inline]
    pub fn angle(self) -> f32 {
        let q = self.normalize();
        2.0 * q.imag().norm().atan2(q.w.abs())
    }
    /// The angle in `[0, pi]` radians of the rotation taking `self` to `other`.
    #[inline]
    pub fn angle_to(self, other: Quat) -> f32 {
        (self.conjugate() * other).angle()
    }
    /// Roll, pitch and yaw (x, y, z Tait-Bryan angles) in radians.
    #[inline]
    pub fn to_euler(self) -> Vec3 {
        let q = self.normalize();
        let roll = (2.0 * (q.w * q.x + q.y * q.z)).atan2(1.0 - 2.0 * (q.x * q.x + q.y * q.y));
        let pitch = (2.0 * (q.w * q.y - q.z * q.x)).clamp(-1.0, 1.0).asin();
        let yaw = (2.0 * (q.w * q.z + q.x * q.y)).atan2(1.0 - 2.0 * (q.y * q.y + q.z * q.z));
        Vec3::new(roll, pitch, yaw)
    }
}

impl Mul for Quat {
    type Output = Quat;
    /// The Hamilton product: `(a * b).rotate(v) == a.rotate(b.rotate(v))`.
    #[inline]
    fn mul(self, o: Quat) -> Quat {
        Quat::new(
            self.w * o.x + self.x * o.w + self.y * o.z - self.z * o.y,
            self.w * o.y - self.x * o.z + self.y * o.w + self.z * o.x,
            self.w * o.z + self.x * o.y - self.y * o.x + self.z * o.w,
            self.w * o.w - self.x * o.x - self.y * o.y - self.z * o.z,
        )
    }
}

impl Mul<Vec3> for Quat {
    type Output = Vec3;
    /// `q * v` rotates `v` by `q`.
    #[inline]
    fn mul(self, v: Vec3) -> Vec3 {
        self.rotate(v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: Vec3, b: Vec3) -> bool {
        (a - b).norm() < 1e-5
    }

    #[test]
    fn cross_follows_right_hand_rule() {
        assert_eq!(Vec3::X.cross(Vec3::Y), Vec3::Z);
        assert_eq!(Vec3::Y.cross(Vec3::Z), Vec3::X);
    }

    #[test]
    fn quaternion_rotates_like_axis_angle() {
        let q = Quat::from_axis_angle(Vec3::Z, core::f32::consts::FRAC_PI_2);
        assert!(close(q.rotate(Vec3::X), Vec3::Y));
        assert!(close(q.inverse_rotate(Vec3::Y), Vec3::X));
        assert!((q.angle() - core::f32::consts::FRAC_PI_2).abs() < 1e-5);
    }

    #[test]
    fn hamilton_product_composes_rotations() {
        let a = Quat::from_axis_angle(Vec3::X, 0.3);
        let b = Quat::from_axis_angle(Vec3::new(0.2, 1.0, -0.5), 1.1);
        let v = Vec3::new(0.4, -2.0, 0.7);
        assert!(close((a * b).rotate(v), a.rotate(b.rotate(v))));
        assert!((a.angle_to(a) - 0.0).abs() < 1e-3);
    }

    #[test]
    fn euler_angles_of_single_axis_rotations() {
        let e = Quat::from_axis_angle(Vec3::Y, 0.4).to_euler();
        assert!(close(e, Vec3::new(0.0, 0.4, 0.0)));
        let e = Quat::from_axis_angle(Vec3::X, -0.7).to_euler();
        assert!(close(e, Vec3::new(-0.7, 0.0, 0.0)));
    }

    #[test]
    fn normalize_of_zero_is_safe() {
        assert_eq!(Vec3::ZERO.normalize(), Vec3::ZERO);
        assert_eq!(Quat::new(0.0, 0.0, 0.0, 0.0).normalize(), Quat::IDENTITY);
    }
}
