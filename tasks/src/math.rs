//! The math types of the neutral state view and of the model reader: glam's vector and
//! quaternion and glamx's pose, the types rapier and parry compute in, so reading a rapier world
//! through the view copies values and never converts them.

pub use glamx::{Pose3 as Pose, Quat as Rotation, Vec3 as Vector};

/// Yaw, pitch and roll of a rotation (z, then y, then x, about the moving axes).
pub fn euler_zyx(q: Rotation) -> (f32, f32, f32) {
    q.to_euler(glamx::glam::EulerRot::ZYX)
}
