//! A rapier world's colliders as a [`Scene`]: each shape tessellated by parry at its pose; a
//! halfspace is the floor; a shape parry cannot tessellate here (heightfields) is left out.

use rapier3d::parry::shape::TypedShape;
use rapier3d::prelude::*;

use super::world::World;
use crate::scene::{Scene, Tint, tessellate};

/// Adds every collider of `world` to `scene`. Dynamic bodies are tinted in the order of their
/// handles.
pub fn colliders(scene: &mut Scene, world: &World) {
    let mut bodies: Vec<RigidBodyHandle> = world
        .sets
        .colliders
        .iter()
        .filter_map(|(_, c)| c.parent())
        .filter(|h| world.sets.bodies[*h].is_dynamic())
        .collect();
    bodies.sort_by_key(|h| h.into_raw_parts());
    bodies.dedup();
    for (_, c) in world.sets.colliders.iter() {
        let tint = match c.parent() {
            Some(h) if world.sets.bodies[h].is_dynamic() => {
                let k = bodies.iter().position(|b| *b == h).unwrap_or(0);
                Tint::Body((k % 256) as u8)
            }
            _ => Tint::Fixed,
        };
        let pose = c.position();
        if let TypedShape::HalfSpace(_) = c.shape().as_typed_shape() {
            scene.floor = Some(pose.translation.z);
            continue;
        }
        let Some((vertices, triangles)) = tessellate(c.shape()) else {
            continue;
        };
        scene.push(vertices, triangles, pose, tint);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rapier::world::Sets;

    #[test]
    fn colliders_become_meshes_at_their_poses_and_a_halfspace_the_floor() {
        let mut sets = Sets::default();
        let ground = sets.bodies.insert(RigidBodyBuilder::fixed());
        sets.colliders.insert_with_parent(
            ColliderBuilder::halfspace(rapier3d::na::Unit::new_unchecked(Vector::Z)),
            ground,
            &mut sets.bodies,
        );
        let b = sets.bodies.insert(
            RigidBodyBuilder::dynamic()
                .translation(Vector::new(3.0, 0.0, 1.0))
                .can_sleep(false),
        );
        sets.colliders.insert_with_parent(
            ColliderBuilder::cuboid(0.5, 0.5, 0.5),
            b,
            &mut sets.bodies,
        );
        let world = World::new(sets, IntegrationParameters::default());
        let mut s = Scene::default();
        colliders(&mut s, &world);
        assert_eq!(s.floor, Some(0.0));
        assert_eq!(s.meshes.len(), 1);
        let m = &s.meshes[0];
        assert_eq!(m.tint, Tint::Body(0));
        assert_eq!(m.triangles.len(), 12);
        let xs: Vec<f32> = m.vertices.iter().map(|v| v[0]).collect();
        let (lo, hi) = xs
            .iter()
            .fold((f32::MAX, f32::MIN), |(l, h), &x| (l.min(x), h.max(x)));
        assert!(
            (lo - 2.5).abs() < 1e-4 && (hi - 3.5).abs() < 1e-4,
            "{lo} {hi}"
        );
    }
}
