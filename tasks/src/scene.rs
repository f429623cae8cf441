//! What one frame of a rollout shows: an environment's solids as triangle meshes in world
//! coordinates, for `sdkre play --gif`.
//!
//! A task with colliders is drawn from them by its backend (the task's own shapes, tessellated
//! by parry; a halfspace is the floor). The built-in tasks whose bodies have no colliders (the cart-pole's cart
//! and pole, the quadcopter's frame) add solids of their real dimensions at their bodies' poses.

use parry3d::shape::{Ball, Capsule, Cuboid, Cylinder, TypedShape};

use crate::math::Rotation;
/// The pose and vector types, for callers that build scenes.
pub use crate::math::{Pose, Vector};

/// How a mesh is coloured.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Tint {
    /// A fixed or kinematic part of the scene (rails, trays, markers).
    Fixed,
    /// A moving body; bodies get colours in turn by this index.
    Body(u8),
    /// A marker the task draws (a target), not a body.
    Marker,
}

/// One solid, tessellated.
#[derive(Clone, Debug, PartialEq)]
pub struct Mesh {
    /// Vertices, world frame (z up), m.
    pub vertices: Vec<[f32; 3]>,
    /// Triangles as vertex indices.
    pub triangles: Vec<[u32; 3]>,
    /// Its colour class.
    pub tint: Tint,
}

/// An environment's frame.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Scene {
    /// The solids.
    pub meshes: Vec<Mesh>,
    /// Height of the floor (a halfspace collider), if the task has one.
    pub floor: Option<f32>,
    /// The point a camera should look at, world frame.
    pub focus: [f32; 3],
    /// Whether the camera should follow `focus` (a robot walking away) rather than stay where
    /// the first frame put it.
    pub follow: bool,
}

/// A primitive solid, in its own frame: boxes by half extents, capsules and cylinders along z.
#[derive(Clone, Copy, Debug)]
pub enum Solid {
    /// A box.
    Box(Vector),
    /// A sphere.
    Ball(f32),
    /// A capsule along z: half length of its segment, radius.
    Capsule(f32, f32),
    /// A cylinder along z: half height, radius.
    Cylinder(f32, f32),
    /// A capsule between two points of the frame, with this radius.
    Rod(Vector, Vector, f32),
}

/// Subdivisions of round shapes (around, and from pole to pole).
const AROUND: u32 = 16;
const POLES: u32 = 8;

impl Scene {
    /// Adds a solid at `pose`.
    pub fn add(&mut self, solid: Solid, pose: &Pose, tint: Tint) {
        let (vertices, triangles) = match solid {
            Solid::Box(h) => Cuboid::new(h).to_trimesh(),
            Solid::Ball(r) => Ball::new(r).to_trimesh(AROUND, POLES),
            Solid::Capsule(hl, r) => Capsule::new_z(hl, r).to_trimesh(AROUND, POLES),
            Solid::Rod(a, b, r) => Capsule::new(a, b, r).to_trimesh(AROUND, POLES),
            Solid::Cylinder(hh, r) => {
                // parry's cylinders stand along y.
                let (v, t) = Cylinder::new(hh, r).to_trimesh(AROUND);
                let turn = Rotation::from_rotation_x(std::f32::consts::FRAC_PI_2);
                (v.into_iter().map(|p| turn * p).collect(), t)
            }
        };
        self.push(vertices, triangles, pose, tint);
    }

    /// Adds a collider's shape at `pose` (for a marker drawn in the shape of a body: a goal).
    pub fn add_shape(&mut self, shape: &dyn parry3d::shape::Shape, pose: &Pose, tint: Tint) {
        if let Some((vertices, triangles)) = tessellate(shape) {
            self.push(vertices, triangles, pose, tint);
        }
    }

    /// Adds a mesh given in its own frame, placed at `pose`.
    pub(crate) fn push(
        &mut self,
        vertices: Vec<Vector>,
        triangles: Vec<[u32; 3]>,
        pose: &Pose,
        tint: Tint,
    ) {
        self.meshes.push(Mesh {
            vertices: vertices
                .into_iter()
                .map(|p| pose.transform_point(p).to_array())
                .collect(),
            triangles,
            tint,
        });
    }
}

/// A shape as triangles in its own frame, when parry can tessellate it here.
pub(crate) fn tessellate(
    shape: &dyn parry3d::shape::Shape,
) -> Option<(Vec<Vector>, Vec<[u32; 3]>)> {
    Some(match shape.as_typed_shape() {
        TypedShape::Cuboid(s) => s.to_trimesh(),
        TypedShape::Ball(s) => s.to_trimesh(AROUND, POLES),
        TypedShape::Capsule(s) => s.to_trimesh(AROUND, POLES),
        TypedShape::Cylinder(s) => s.to_trimesh(AROUND),
        TypedShape::ConvexPolyhedron(s) => s.to_trimesh(),
        _ => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cylinders_and_capsules_stand_along_z() {
        let mut s = Scene::default();
        s.add(Solid::Cylinder(1.0, 0.1), &Pose::IDENTITY, Tint::Fixed);
        s.add(Solid::Capsule(1.0, 0.1), &Pose::IDENTITY, Tint::Fixed);
        for m in &s.meshes {
            let top = m.vertices.iter().map(|v| v[2]).fold(f32::MIN, f32::max);
            let side = m.vertices.iter().map(|v| v[1]).fold(f32::MIN, f32::max);
            assert!(top >= 1.0 - 1e-4 && side <= 0.1 + 1e-4, "{top} {side}");
        }
    }
}
