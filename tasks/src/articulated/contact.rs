//! Collision detection for the articulated backend: parry (rapier's collision library) finds
//! the contacts between the geoms the tree's rule lets touch, and between geoms and the floor
//! (a halfspace at z = 0: spheres, capsules and boxes analytically, other shapes by parry). A
//! pair is looked at only when the geoms' bounding spheres come within the prediction distance.

use parry3d::query::{ContactManifold, DefaultQueryDispatcher, PersistentQueryDispatcher};
use parry3d::shape::{HalfSpace, TypedShape};

use super::m3::{Q, V3};
use super::smooth::Data;
use super::tree::Tree;

/// The floor, as the second geom of a contact.
pub const FLOOR: usize = usize::MAX;

/// One contact point.
#[derive(Clone, Copy, Debug)]
pub struct Contact {
    /// The first geom.
    pub g1: usize,
    /// The second geom, or [`FLOOR`].
    pub g2: usize,
    /// The point, world frame (midway between the two surfaces).
    pub point: V3,
    /// The normal, from the first geom towards the second.
    pub normal: V3,
    /// The signed distance between the surfaces (negative: penetration).
    pub dist: f64,
    /// The friction coefficient (the larger of the two, as MuJoCo combines them).
    pub friction: f64,
    /// What identifies the point from one step to the next (geoms and features).
    pub key: (usize, usize, u32, u32),
}

/// Contacts within this distance are kept (so an approach is caught before it penetrates),
/// plus the distance the geoms can close within the step ([`sweep`]).
pub const PREDICTION: f64 = 0.005;

/// How far a geom's points can move in a step of `dt`: its body's origin speed plus its angular
/// speed times the geom's reach from the origin (a fast foot is caught before it passes into
/// the floor within one step).
pub fn sweep(t: &Tree, d: &Data, g: usize, dt: f64) -> f64 {
    let geom = &t.geoms[g];
    let b = geom.body;
    let (v, w) = d.point_velocity(b, d.xpos[b]);
    (v.norm() + w.norm() * (geom.pos.norm() + geom.radius)) * dt
}

/// A geom's world pose.
pub fn geom_pose(t: &Tree, d: &Data, g: usize) -> (V3, Q) {
    let geom = &t.geoms[g];
    let b = geom.body;
    (
        d.xpos[b] + d.xmat[b].apply(geom.pos),
        d.xquat[b].compose(geom.quat),
    )
}

/// `(p, q)` as a single-precision pose relative to `(p0, q0)`: `(p0, q0)⁻¹ · (p, q)`.
fn relative(p0: V3, q0: Q, p: V3, q: Q) -> crate::math::Pose {
    let inv = q0.conj();
    crate::math::Pose::from_parts(inv.rotate(p - p0).f32(), inv.compose(q).normalize().f32())
}

/// Contacts of a geom with the floor, within `margin`.
fn floor_contacts(t: &Tree, g: usize, p: V3, q: Q, margin: f64, out: &mut Vec<Contact>) {
    let geom = &t.geoms[g];
    if p.0[2] - geom.radius > margin {
        return;
    }
    let friction = geom.friction.max(t.floor_friction);
    let up = V3::new(0.0, 0.0, 1.0);
    let mut push = |at: V3, radius: f64, k: u32| {
        let dist = at.0[2] - radius;
        if dist <= margin {
            out.push(Contact {
                g1: g,
                g2: FLOOR,
                point: at - up * (radius + 0.5 * dist),
                normal: -up,
                dist,
                friction,
                key: (g, FLOOR, k, 0),
            });
        }
    };
    match geom.shape.as_typed_shape() {
        TypedShape::Ball(b) => push(p, f64::from(b.radius), 0),
        TypedShape::Capsule(c) => {
            let (a, b) = (V3::of(c.segment.a), V3::of(c.segment.b));
            let r = f64::from(c.radius);
            push(p + q.rotate(a), r, 0);
            push(p + q.rotate(b), r, 1);
        }
        TypedShape::Cuboid(c) => {
            let h = V3::of(c.half_extents);
            for k in 0..8u32 {
                let s = |bit: u32| if k & (1 << bit) != 0 { 1.0 } else { -1.0 };
                let corner = V3::new(s(0) * h.0[0], s(1) * h.0[1], s(2) * h.0[2]);
                push(p + q.rotate(corner), 0.0, k);
            }
        }
        _ => {
            // Any other shape: parry, against a halfspace under the geom.
            let floor = HalfSpace::new(crate::math::Vector::Z);
            let pos12 = relative(p, q, V3::ZERO, Q::IDENTITY);
            let mut manifolds: Vec<ContactManifold<(), ()>> = Vec::new();
            let mut ws = None;
            if DefaultQueryDispatcher
                .contact_manifolds(
                    &pos12,
                    geom.shape.as_ref(),
                    &floor,
                    margin as f32,
                    &mut manifolds,
                    &mut ws,
                )
                .is_err()
            {
                return;
            }
            for m in &manifolds {
                for c in &m.points {
                    let p1 = p + q.rotate(V3::of(c.local_p1));
                    let dist = f64::from(c.dist);
                    out.push(Contact {
                        g1: g,
                        g2: FLOOR,
                        point: p1 - up * (0.5 * dist),
                        normal: -up,
                        dist,
                        friction,
                        key: (g, FLOOR, c.fid1.0, c.fid2.0),
                    });
                }
            }
        }
    }
}

/// Contacts of two geoms within `margin`, by parry.
fn pair_contacts(
    t: &Tree,
    (g1, g2): (usize, usize),
    a: (V3, Q),
    b: (V3, Q),
    margin: f64,
    out: &mut Vec<Contact>,
) {
    let (s1, s2) = (&t.geoms[g1], &t.geoms[g2]);
    if (a.0 - b.0).norm() > s1.radius + s2.radius + margin {
        return;
    }
    let pos12 = relative(a.0, a.1, b.0, b.1);
    let mut manifolds: Vec<ContactManifold<(), ()>> = Vec::new();
    let mut ws = None;
    if DefaultQueryDispatcher
        .contact_manifolds(
            &pos12,
            s1.shape.as_ref(),
            s2.shape.as_ref(),
            margin as f32,
            &mut manifolds,
            &mut ws,
        )
        .is_err()
    {
        return;
    }
    let friction = s1.friction.max(s2.friction);
    let first = out.len();
    for m in &manifolds {
        let n = a.1.rotate(V3::of(m.local_n1)).normalize();
        for c in &m.points {
            let p1 = a.0 + a.1.rotate(V3::of(c.local_p1));
            let dist = f64::from(c.dist);
            out.push(Contact {
                g1,
                g2,
                point: p1 + n * (0.5 * dist),
                normal: n,
                dist,
                friction,
                key: (g1, g2, c.fid1.0, c.fid2.0),
            });
        }
    }
    reduce(out, first);
}

/// Points closer than this on one pair are one point.
const SAME: f64 = 2e-3;

/// Keeps a pair's contacts (`out[first..]`) to at most four distinct points: the deepest, then
/// each time the one farthest from those kept (a box face's corners, not its duplicates).
fn reduce(out: &mut Vec<Contact>, first: usize) {
    let n = out.len() - first;
    if n <= 1 {
        return;
    }
    let mut all: Vec<Contact> = out.drain(first..).collect();
    all.sort_by(|a, b| a.dist.total_cmp(&b.dist));
    let mut kept: Vec<Contact> = vec![all[0]];
    while kept.len() < 4 {
        let far = all
            .iter()
            .map(|c| {
                let d = kept
                    .iter()
                    .map(|k| (k.point - c.point).norm())
                    .fold(f64::MAX, f64::min);
                (d, c)
            })
            .filter(|(d, _)| *d > SAME)
            .max_by(|a, b| a.0.total_cmp(&b.0));
        match far {
            Some((_, c)) => kept.push(*c),
            None => break,
        }
    }
    out.extend(kept);
}

/// Every contact of the environment's state `d` (its kinematics and velocities computed) that
/// a step of `dt` could reach.
pub fn collide(
    t: &Tree,
    d: &Data,
    dt: f64,
    poses: &mut Vec<(V3, Q)>,
    sweeps: &mut Vec<f64>,
    out: &mut Vec<Contact>,
) {
    out.clear();
    poses.clear();
    poses.extend((0..t.geoms.len()).map(|g| geom_pose(t, d, g)));
    sweeps.clear();
    sweeps.extend((0..t.geoms.len()).map(|g| sweep(t, d, g, dt)));
    for &g in &t.floor_geoms {
        let (p, q) = poses[g];
        floor_contacts(t, g, p, q, PREDICTION + sweeps[g], out);
    }
    for &(g1, g2) in &t.pairs {
        let margin = PREDICTION + sweeps[g1] + sweeps[g2];
        pair_contacts(t, (g1, g2), poses[g1], poses[g2], margin, out);
    }
}
