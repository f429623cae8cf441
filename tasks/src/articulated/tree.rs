//! The model compiled for joint-space dynamics, shared by every environment: the bodies in
//! MuJoCo's order (every model body, a body without joints welded to its parent by a fixed
//! transform, then the task's declared objects as free bodies), their joints and degrees of
//! freedom, each body's mass and inertia (its `<inertial>`, else summed from its geoms as MuJoCo
//! does), the geoms as parry shapes, and the pairs of geoms that may touch (MuJoCo's rule, as the
//! rapier backend applies it).
//!
//! Generalised coordinates follow MuJoCo: a free joint has 7 positions (the origin, then the
//! orientation quaternion w, x, y, z) and 6 velocities (the origin's linear velocity in the
//! world frame, then the angular velocity in the body's own frame); a hinge has one angle and
//! one angular velocity.

use parry3d::shape::SharedShape;

use super::m3::{M3, Q, V3, point_inertia};
use crate::robot::layout::{Layout, ObjectShape};
use crate::robot::mjcf::{Geom, JointKind, Model, Shape};

/// A joint's kind.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// Six degrees of freedom.
    Free,
    /// One rotation.
    Hinge,
}

/// One joint.
#[derive(Clone, Debug)]
pub struct Joint {
    /// Its kind.
    pub kind: Kind,
    /// Its body.
    pub body: usize,
    /// Its first position coordinate.
    pub qadr: usize,
    /// Its first degree of freedom.
    pub dadr: usize,
    /// The anchor in the body frame.
    pub pos: V3,
    /// The axis in the body frame (hinges).
    pub axis: V3,
    /// Limits, rad (hinges).
    pub range: Option<[f64; 2]>,
    /// Viscous damping, N·m·s/rad.
    pub damping: f64,
    /// Spring stiffness towards 0, N·m/rad.
    pub stiffness: f64,
    /// Dry friction, N·m.
    pub frictionloss: f64,
}

/// One body.
#[derive(Clone, Debug)]
pub struct Body {
    /// Its parent (0, the world, for a root).
    pub parent: usize,
    /// Its frame in the parent's at zero joint angles (a root: in the world, at its start).
    pub pos: V3,
    /// See `pos`.
    pub quat: Q,
    /// Its joints, by index.
    pub joints: std::ops::Range<usize>,
    /// Mass, kg.
    pub mass: f64,
    /// Centre of mass in the body frame.
    pub ipos: V3,
    /// Rotational inertia about the centre of mass, body frame.
    pub inertia: M3,
    /// The root of its kinematic tree (a child of the world).
    pub root: usize,
}

/// A collision geometry.
#[derive(Clone)]
pub struct GeomShape {
    /// Its body.
    pub body: usize,
    /// The shape (capsules along z, parry's cylinders turned to stand along z).
    pub shape: SharedShape,
    /// Its pose in the body frame.
    pub pos: V3,
    /// See `pos`.
    pub quat: Q,
    /// Sliding friction.
    pub friction: f64,
    /// Radius of a sphere around it, from the body-frame position `pos`.
    pub radius: f64,
}

/// The model compiled.
#[derive(Clone)]
pub struct Tree {
    /// Bodies; 0 is the world.
    pub bodies: Vec<Body>,
    /// Joints, in body order.
    pub joints: Vec<Joint>,
    /// Position coordinates.
    pub nq: usize,
    /// Degrees of freedom.
    pub nv: usize,
    /// Each degree of freedom's body.
    pub dof_body: Vec<usize>,
    /// Each degree of freedom's parent: the previous one on the way to the world.
    pub dof_parent: Vec<Option<usize>>,
    /// Each degree of freedom's armature (inertia added to the mass matrix's diagonal).
    pub armature: Vec<f64>,
    /// The start state: positions.
    pub qpos0: Vec<f64>,
    /// Collision geometries (the floor is separate).
    pub geoms: Vec<GeomShape>,
    /// Pairs of geoms that may touch.
    pub pairs: Vec<(usize, usize)>,
    /// Geoms that may touch the floor.
    pub floor_geoms: Vec<usize>,
    /// Friction of the floor.
    pub floor_friction: f64,
    /// Each layout hinge's degree of freedom.
    pub hinge_dof: Vec<usize>,
    /// Each layout hinge's joint.
    pub hinge_joint: Vec<usize>,
    /// Each object's body.
    pub object_body: Vec<usize>,
    /// Each model body's carrier (the body whose frame moves it).
    pub carrier: Vec<usize>,
    /// Geoms by body.
    pub body_geoms: Vec<Vec<usize>>,
    /// Each body's last degree of freedom on its way to the world (none for a body welded to
    /// the world).
    pub body_dof: Vec<Option<usize>>,
}

/// Why a model cannot be compiled: the element's line and the reason.
#[derive(Clone, Debug)]
pub struct TreeError {
    /// The element's line in the model.
    pub line: u32,
    /// What is wrong.
    pub message: String,
}

/// What the compilation needs besides the model and its layout.
pub struct Options {
    /// Whether the robot's parts collide with each other.
    pub self_collisions: bool,
    /// Ground friction.
    pub floor_friction: f64,
}

/// A geom's parry shape and its pose in its own frame's terms (cylinders turned along z).
fn shape_of(g: &Geom) -> Result<(SharedShape, Q), TreeError> {
    let turn = Q::IDENTITY;
    Ok(match &g.shape {
        Shape::Sphere { radius } => (SharedShape::ball(*radius), turn),
        Shape::Capsule {
            radius,
            half_length,
        } => (SharedShape::capsule_z(*half_length, *radius), turn),
        Shape::Cylinder {
            radius,
            half_height,
        } => (
            SharedShape::cylinder(*half_height, *radius),
            Q::axis_angle(V3::new(1.0, 0.0, 0.0), std::f64::consts::FRAC_PI_2),
        ),
        Shape::Box { half } => (SharedShape::cuboid(half.x, half.y, half.z), turn),
        Shape::Mesh { points } => (
            SharedShape::convex_hull(points).ok_or_else(|| TreeError {
                line: g.line,
                message: format!(
                    "the mesh of geom `{}` has no convex hull (its {} vertices do not span a volume)",
                    g.name.as_deref().unwrap_or("?"),
                    points.len()
                ),
            })?,
            turn,
        ),
        Shape::Plane => unreachable!("planes are the floor"),
    })
}

/// A geom's mass, centre and inertia about its centre, in the body frame (MuJoCo: density
/// times volume, or the given mass).
fn geom_mass(g: &Geom, shape: &SharedShape, turn: Q) -> (f64, V3, M3) {
    let unit = shape.mass_properties(1.0);
    let volume = f64::from(unit.mass());
    let density = match g.mass {
        Some(m) if volume > 0.0 => f64::from(m) / volume,
        _ => f64::from(g.density),
    };
    let rot = Q::of(g.rot).compose(turn);
    let principal = Q::of(unit.principal_inertia_local_frame);
    let frame = rot.compose(principal).matrix();
    let i_local = M3::diag(V3::of(unit.principal_inertia())) * density;
    let com = V3::of(g.pos) + rot.rotate(V3::of(unit.local_com));
    (volume * density, com, i_local.rotated(&frame))
}

/// Sums masses `(m, centre, inertia about centre)` into one: total mass, centre, inertia about
/// it.
fn combine(parts: &[(f64, V3, M3)]) -> (f64, V3, M3) {
    let m: f64 = parts.iter().map(|p| p.0).sum();
    if m <= 0.0 {
        return (0.0, V3::ZERO, M3::default());
    }
    let com = parts.iter().fold(V3::ZERO, |a, p| a + p.1 * p.0) * (1.0 / m);
    let mut i = M3::default();
    for (pm, pc, pi) in parts {
        i += *pi + point_inertia(*pm, *pc - com);
    }
    (m, com, i)
}

/// Whether a geom is built: not the floor plane, and colliding by its bits or named in a pair.
fn collides(g: &Geom, model: &Model) -> bool {
    let named = g
        .name
        .as_deref()
        .is_some_and(|n| model.pairs.iter().any(|(a, b, _)| a == n || b == n));
    g.shape != Shape::Plane && (g.collides() || named)
}

impl Tree {
    /// Compiles `model` laid out by `layout`.
    pub fn new(model: &Model, layout: &Layout, opts: &Options) -> Result<Tree, TreeError> {
        let mut t = Tree {
            bodies: vec![Body {
                parent: 0,
                pos: V3::ZERO,
                quat: Q::IDENTITY,
                joints: 0..0,
                mass: 0.0,
                ipos: V3::ZERO,
                inertia: M3::default(),
                root: 0,
            }],
            joints: Vec::new(),
            nq: 0,
            nv: 0,
            dof_body: Vec::new(),
            dof_parent: Vec::new(),
            armature: Vec::new(),
            qpos0: Vec::new(),
            geoms: Vec::new(),
            pairs: Vec::new(),
            floor_geoms: Vec::new(),
            floor_friction: opts.floor_friction,
            hinge_dof: vec![0; layout.hinges.len()],
            hinge_joint: vec![0; layout.hinges.len()],
            object_body: Vec::new(),
            carrier: layout.carrier.clone(),
            body_geoms: Vec::new(),
            body_dof: Vec::new(),
        };
        let mut geom_info = Vec::new();
        for (i, b) in model.bodies.iter().enumerate().skip(1) {
            t.add_model_body(model, layout, i)?;
            let mut parts = Vec::new();
            for g in &b.geoms {
                if g.shape == Shape::Plane {
                    continue;
                }
                if matches!(&g.shape, Shape::Mesh { points } if points.is_empty()) {
                    continue;
                }
                let (shape, turn) = shape_of(g)?;
                if b.inertial.is_none() {
                    parts.push(geom_mass(g, &shape, turn));
                }
                if collides(g, model) {
                    let robot = !layout
                        .objects
                        .iter()
                        .any(|o| matches!(o.shape, ObjectShape::Model(k) if k == i));
                    geom_info.push((g.contype, g.conaffinity, robot, g.name.clone()));
                    t.push_geom(
                        i,
                        shape,
                        V3::of(g.pos),
                        Q::of(g.rot).compose(turn),
                        g.friction,
                    );
                }
            }
            let body = &mut t.bodies[i];
            match &b.inertial {
                Some(inr) => {
                    body.mass = f64::from(inr.mass);
                    body.ipos = V3::of(inr.pos);
                    body.inertia = M3::diag(V3::of(inr.diag)).rotated(&Q::of(inr.rot).matrix());
                }
                None => {
                    let (m, c, i) = combine(&parts);
                    (body.mass, body.ipos, body.inertia) = (m, c, i);
                }
            }
        }
        for (k, h) in layout.hinges.iter().enumerate() {
            let j = t
                .joints
                .iter()
                .position(|j| {
                    j.body == h.body && j.kind == Kind::Hinge && t.joint_index_in_body(j) == h.k
                })
                .expect("every layout hinge is a joint");
            t.hinge_joint[k] = j;
            t.hinge_dof[k] = t.joints[j].dadr;
        }
        for o in &layout.objects {
            match &o.shape {
                ObjectShape::Model(b) => t.object_body.push(*b),
                ObjectShape::Declared { geom } => {
                    let body = t.add_free_body(o.start);
                    let (shape, turn) = shape_of(geom)?;
                    let (m, c, i) = geom_mass(geom, &shape, turn);
                    let b = &mut t.bodies[body];
                    (b.mass, b.ipos, b.inertia) = (m, c, i);
                    geom_info.push((geom.contype, geom.conaffinity, false, geom.name.clone()));
                    t.push_geom(
                        body,
                        shape,
                        V3::of(geom.pos),
                        Q::of(geom.rot).compose(turn),
                        geom.friction,
                    );
                    t.object_body.push(body);
                }
            }
        }
        t.body_dof = (0..t.bodies.len()).map(|b| t.last_dof_of(b)).collect();
        t.pairs_of(model, &geom_info, opts.self_collisions);
        // Two geoms that cannot move never meet anything new (nor a still geom the floor).
        let moves = |g: usize| t.body_dof[t.geoms[g].body].is_some();
        let pairs = std::mem::take(&mut t.pairs);
        t.pairs = pairs
            .into_iter()
            .filter(|(a, b)| moves(*a) || moves(*b))
            .collect();
        let floor = std::mem::take(&mut t.floor_geoms);
        t.floor_geoms = floor.into_iter().filter(|g| moves(*g)).collect();
        Ok(t)
    }

    fn joint_index_in_body(&self, j: &Joint) -> usize {
        let b = &self.bodies[j.body];
        self.joints[b.joints.clone()]
            .iter()
            .position(|x| x.qadr == j.qadr)
            .expect("its body's")
    }

    fn push_geom(&mut self, body: usize, shape: SharedShape, pos: V3, quat: Q, friction: f32) {
        let radius = f64::from(shape.compute_local_bounding_sphere().radius)
            + V3::of(shape.compute_local_bounding_sphere().center).norm();
        while self.body_geoms.len() < self.bodies.len() {
            self.body_geoms.push(Vec::new());
        }
        self.body_geoms[body].push(self.geoms.len());
        self.geoms.push(GeomShape {
            body,
            shape,
            pos,
            quat,
            friction: f64::from(friction),
            radius,
        });
    }

    /// Adds model body `i` and its joints.
    fn add_model_body(
        &mut self,
        model: &Model,
        layout: &Layout,
        i: usize,
    ) -> Result<(), TreeError> {
        let b = &model.bodies[i];
        let parent = b.parent.expect("non-world bodies have parents");
        let (pos, quat) = if parent == 0 {
            let p = layout.poses[i];
            (V3::of(p.translation), Q::of(p.rotation))
        } else {
            (V3::of(b.pos), Q::of(b.rot))
        };
        let root = if parent == 0 {
            i
        } else {
            self.bodies[parent].root
        };
        let first = self.joints.len();
        let mut prev_dof = self.last_dof_of(parent);
        for j in &b.joints {
            let kind = match j.kind {
                JointKind::Free if parent == 0 => Kind::Free,
                JointKind::Free => {
                    return Err(TreeError {
                        line: j.line,
                        message: format!(
                            "joint `{}`: a free joint on a body that is not a child of the world \
                             (the articulated backend models free joints at the top of a tree only; \
                             `physics = \"rapier\"` takes such a model)",
                            j.name
                        ),
                    });
                }
                JointKind::Hinge => Kind::Hinge,
            };
            let (nq, nv) = if kind == Kind::Free { (7, 6) } else { (1, 1) };
            self.joints.push(Joint {
                kind,
                body: i,
                qadr: self.nq,
                dadr: self.nv,
                pos: V3::of(j.pos),
                axis: V3::of(j.axis).normalize(),
                range: j.range.map(|[a, b]| [f64::from(a), f64::from(b)]),
                damping: f64::from(j.damping),
                stiffness: f64::from(j.stiffness),
                frictionloss: f64::from(j.frictionloss),
            });
            if kind == Kind::Free {
                let p = layout.poses[i];
                let q = Q::of(p.rotation).normalize();
                self.qpos0.extend([
                    f64::from(p.translation.x),
                    f64::from(p.translation.y),
                    f64::from(p.translation.z),
                ]);
                self.qpos0.extend(q.0);
            } else {
                self.qpos0.push(0.0);
            }
            for _ in 0..nv {
                self.dof_body.push(i);
                self.dof_parent.push(prev_dof);
                self.armature.push(f64::from(j.armature));
                prev_dof = Some(self.nv);
                self.nv += 1;
            }
            self.nq += nq;
        }
        self.bodies.push(Body {
            parent,
            // A free body's frame comes from its coordinates.
            pos: if b.joints.iter().any(|j| j.kind == JointKind::Free) {
                V3::ZERO
            } else {
                pos
            },
            quat: if b.joints.iter().any(|j| j.kind == JointKind::Free) {
                Q::IDENTITY
            } else {
                quat
            },
            joints: first..self.joints.len(),
            mass: 0.0,
            ipos: V3::ZERO,
            inertia: M3::default(),
            root,
        });
        Ok(())
    }

    /// Adds a free body (a declared object) at `start`.
    fn add_free_body(&mut self, start: crate::math::Pose) -> usize {
        let i = self.bodies.len();
        self.joints.push(Joint {
            kind: Kind::Free,
            body: i,
            qadr: self.nq,
            dadr: self.nv,
            pos: V3::ZERO,
            axis: V3::ZERO,
            range: None,
            damping: 0.0,
            stiffness: 0.0,
            frictionloss: 0.0,
        });
        let q = Q::of(start.rotation).normalize();
        self.qpos0.extend([
            f64::from(start.translation.x),
            f64::from(start.translation.y),
            f64::from(start.translation.z),
        ]);
        self.qpos0.extend(q.0);
        let mut prev = None;
        for _ in 0..6 {
            self.dof_body.push(i);
            self.dof_parent.push(prev);
            self.armature.push(0.0);
            prev = Some(self.nv);
            self.nv += 1;
        }
        self.nq += 7;
        self.bodies.push(Body {
            parent: 0,
            pos: V3::ZERO,
            quat: Q::IDENTITY,
            joints: self.joints.len() - 1..self.joints.len(),
            mass: 0.0,
            ipos: V3::ZERO,
            inertia: M3::default(),
            root: i,
        });
        self.carrier.push(i);
        i
    }

    /// The last degree of freedom on the way from body `b` to the world.
    fn last_dof_of(&self, mut b: usize) -> Option<usize> {
        while b != 0 {
            let body = &self.bodies[b];
            if let Some(j) = self.joints[body.joints.clone()].last() {
                let n = if j.kind == Kind::Free { 6 } else { 1 };
                return Some(j.dadr + n - 1);
            }
            b = body.parent;
        }
        None
    }

    /// The rigid body a body's geoms move with: its carrier (declared objects: themselves).
    fn carrier_of(&self, b: usize) -> usize {
        self.carrier.get(b).copied().unwrap_or(b)
    }

    /// Which geom pairs may touch, and which geoms the floor: MuJoCo's rule (a `<pair>` always;
    /// never the same rigid body, a parent and its child, or excluded bodies; robot parts only
    /// with self-collisions; else `contype` meeting `conaffinity`).
    fn pairs_of(
        &mut self,
        model: &Model,
        info: &[(u32, u32, bool, Option<String>)],
        self_collisions: bool,
    ) {
        let floor = model.bodies[0]
            .geoms
            .iter()
            .find(|g| g.shape == Shape::Plane);
        let (ft, fa) = (
            floor.map_or(1, |g| g.contype),
            floor.map_or(1, |g| g.conaffinity),
        );
        let named = |a: &Option<String>, b: &Option<String>| {
            let (Some(a), Some(b)) = (a, b) else {
                return false;
            };
            model
                .pairs
                .iter()
                .any(|(x, y, _)| (x == a && y == b) || (x == b && y == a))
        };
        // Rigid-body pairs that never touch: a parent and its child, and `<exclude>`d bodies.
        let mut never = std::collections::HashSet::new();
        let ordered = |a: usize, b: usize| (a.min(b), a.max(b));
        for (i, b) in model.bodies.iter().enumerate().skip(1) {
            if let Some(p) = b.parent.filter(|p| *p != 0)
                && self.carrier_of(p) != self.carrier_of(i)
            {
                never.insert(ordered(self.carrier_of(p), self.carrier_of(i)));
            }
        }
        for (a, b, _) in &model.excludes {
            if let (Some(x), Some(y)) = (model.body(a), model.body(b)) {
                never.insert(ordered(self.carrier_of(x), self.carrier_of(y)));
            }
        }
        let (mut pairs, mut floor_geoms) = (Vec::new(), Vec::new());
        for i in 0..self.geoms.len() {
            let (ti, ai, ri, ni) = &info[i];
            if ti & fa != 0 || ft & ai != 0 {
                floor_geoms.push(i);
            }
            for j in i + 1..self.geoms.len() {
                let (tj, aj, rj, nj) = &info[j];
                let (ci, cj) = (
                    self.carrier_of(self.geoms[i].body),
                    self.carrier_of(self.geoms[j].body),
                );
                let barred = never.contains(&ordered(ci, cj)) || (*ri && *rj && !self_collisions);
                let ok = ci != cj && (named(ni, nj) || (!barred && (ti & aj != 0 || tj & ai != 0)));
                if ok {
                    pairs.push((i, j));
                }
            }
        }
        self.pairs = pairs;
        self.floor_geoms = floor_geoms;
        self.body_geoms.resize(self.bodies.len(), Vec::new());
    }
}
