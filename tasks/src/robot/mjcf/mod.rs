//! The subset of MJCF (MuJoCo's XML model format) that legged robots (the standard ant and
//! humanoid), fixed-base arms and hands (OpenAI's Shadow hand) use, read into a plain tree:
//! bodies with their pose and `<inertial>`, hinge and free joints (with `frictionloss`), sphere,
//! capsule, box, cylinder and mesh geoms (`fromto` included; meshes from STL files as convex
//! hulls), sites, `<default>` classes (nested, and `childclass`), `<include>` anywhere,
//! `<compiler angle meshdir>`, `<motor>`, `<position>` and `<velocity>` actuators, fixed tendons,
//! and `<contact>`'s `<pair>` and `<exclude>`.
//!
//! As MuJoCo defines them: a body without joints is welded to its parent (to the world under
//! `<worldbody>`: a fixed base); two geoms collide when the `contype` of one meets the
//! `conaffinity` of the other, or when a `<pair>` names them, and never when an `<exclude>` names
//! their bodies; geoms with both bits zero are visual only.
//!
//! Elements that do not change the physics (cameras, lights, sensors, textures, materials, visual
//! settings) are skipped; anything else this loader does not model is refused with the file and
//! line, rather than silently dropped.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use crate::math::{Rotation, Vector};

mod check;
mod elements;
mod mesh;
pub use mesh::mesh_points;
mod parts;
mod reader;

/// A model that could not be read: where, and what.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{file}:{line}: {message}")]
pub struct MjcfError {
    /// The file.
    pub file: String,
    /// 1-based line.
    pub line: u32,
    /// What is wrong.
    pub message: String,
}

/// A geom's shape, in its own frame (capsules and cylinders along z).
#[derive(Clone, Debug, PartialEq)]
pub enum Shape {
    /// A sphere.
    Sphere {
        /// Radius, m.
        radius: f32,
    },
    /// A capsule along z.
    Capsule {
        /// Radius, m.
        radius: f32,
        /// Half the length of its segment, m.
        half_length: f32,
    },
    /// A cylinder along z.
    Cylinder {
        /// Radius, m.
        radius: f32,
        /// Half its height, m.
        half_height: f32,
    },
    /// A box.
    Box {
        /// Half-extents, m.
        half: Vector,
    },
    /// The convex hull of a mesh's vertices (in the geom frame, scaled).
    Mesh {
        /// The vertices, m.
        points: std::sync::Arc<Vec<Vector>>,
    },
    /// An infinite plane through the origin with +z up (the floor).
    Plane,
}

/// A collision geometry.
#[derive(Clone, Debug, PartialEq)]
pub struct Geom {
    /// Its name, when it has one.
    pub name: Option<String>,
    /// Shape.
    pub shape: Shape,
    /// Position in the body frame.
    pub pos: Vector,
    /// Orientation in the body frame.
    pub rot: Rotation,
    /// Density (kg/m³), used when `mass` is not given.
    pub density: f32,
    /// Mass, when given.
    pub mass: Option<f32>,
    /// Sliding friction coefficient.
    pub friction: f32,
    /// MuJoCo collision bits: two geoms collide when `contype` of one meets `conaffinity` of the
    /// other.
    pub contype: u32,
    /// See `contype`.
    pub conaffinity: u32,
    /// Line of the element, for messages.
    pub line: u32,
}

impl Geom {
    /// Whether the geom takes part in collisions by its bits (a `<pair>` may still name a
    /// visual geom).
    pub fn collides(&self) -> bool {
        self.contype != 0 || self.conaffinity != 0
    }
}

/// What a joint lets move.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointKind {
    /// One rotation about `axis`.
    Hinge,
    /// The six degrees of freedom of a floating base.
    Free,
}

/// A joint between a body and its parent.
#[derive(Clone, Debug, PartialEq)]
pub struct Joint {
    /// Its name.
    pub name: String,
    /// Kind.
    pub kind: JointKind,
    /// Axis in the body frame (unit length).
    pub axis: Vector,
    /// Anchor in the body frame.
    pub pos: Vector,
    /// Limits in radians, when limited.
    pub range: Option<[f32; 2]>,
    /// Viscous damping (N·m·s/rad).
    pub damping: f32,
    /// Spring stiffness towards 0 (N·m/rad).
    pub stiffness: f32,
    /// Armature: inertia added to the joint (kg·m²).
    pub armature: f32,
    /// Dry friction: the torque a joint resists motion with (N·m).
    pub frictionloss: f32,
    /// Line of the element, for messages.
    pub line: u32,
}

/// A body of the tree.
#[derive(Clone, Debug, PartialEq)]
pub struct Body {
    /// Its name (generated as `body_N` when the model gives none).
    pub name: String,
    /// Index of the parent body (None for the world).
    pub parent: Option<usize>,
    /// Position in the parent frame.
    pub pos: Vector,
    /// Orientation in the parent frame.
    pub rot: Rotation,
    /// Joints, in order (several hinges make a chain).
    pub joints: Vec<Joint>,
    /// Geoms.
    pub geoms: Vec<Geom>,
    /// Named points on the body.
    pub sites: Vec<Site>,
    /// Mass and inertia when the model gives them (else they come from the geoms).
    pub inertial: Option<Inertial>,
    /// Line of the element.
    pub line: u32,
}

/// A named point of a body.
#[derive(Clone, Debug, PartialEq)]
pub struct Site {
    /// Its name.
    pub name: String,
    /// Position in the body frame.
    pub pos: Vector,
}

/// A body's mass properties, as `<inertial>` gives them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Inertial {
    /// Mass, kg.
    pub mass: f32,
    /// Centre of mass in the body frame.
    pub pos: Vector,
    /// Orientation of the principal axes in the body frame.
    pub rot: Rotation,
    /// Principal moments, kg·m².
    pub diag: Vector,
}

/// What an actuator does with its control.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Drive {
    /// A torque of `gear` times the control (`<motor>`).
    Motor {
        /// Torque per unit of control.
        gear: f32,
    },
    /// A joint-space PD drive towards the control (`<position>`): `kp·(ctrl − q) − kv·q̇`.
    Position {
        /// Stiffness, N·m/rad.
        kp: f32,
        /// Damping, N·m·s/rad.
        kv: f32,
    },
    /// A velocity drive towards the control (`<velocity>`): `kv·(ctrl − q̇)`.
    Velocity {
        /// Gain, N·m·s/rad.
        kv: f32,
    },
}

/// An actuator on a joint.
#[derive(Clone, Debug, PartialEq)]
pub struct Motor {
    /// Its name (the joint's when it has none).
    pub name: String,
    /// The joint it drives.
    pub joint: String,
    /// What it does with its control.
    pub drive: Drive,
    /// The range controls are clamped to, when limited.
    pub ctrlrange: Option<[f32; 2]>,
    /// The range its force is clamped to, when limited.
    pub forcerange: Option<[f32; 2]>,
    /// Line of the element.
    pub line: u32,
}

impl Motor {
    /// The motor's gear (1 for position and velocity drives).
    pub fn gear(&self) -> f32 {
        match self.drive {
            Drive::Motor { gear } => gear,
            _ => 1.0,
        }
    }
}

/// A fixed tendon: a length `Σ coef_i · q_i` over its joints, kept within `range` when limited.
#[derive(Clone, Debug, PartialEq)]
pub struct Tendon {
    /// Its name.
    pub name: String,
    /// (joint, coefficient), in file order.
    pub joints: Vec<(String, f32)>,
    /// The range its length is kept in, when limited.
    pub range: Option<[f32; 2]>,
    /// Line of the element.
    pub line: u32,
}

/// A model: the bodies (index 0 is the world), the actuators, tendons and contact rules.
#[derive(Clone, Debug, PartialEq)]
pub struct Model {
    /// The file it was read from.
    pub file: PathBuf,
    /// Bodies, parents before children; 0 is the world.
    pub bodies: Vec<Body>,
    /// Actuators (`<motor>`, `<position>`, `<velocity>`), in file order.
    pub motors: Vec<Motor>,
    /// Fixed tendons, in file order.
    pub tendons: Vec<Tendon>,
    /// `<contact><pair>`: geom names that collide whatever their bits, and the line.
    pub pairs: Vec<(String, String, u32)>,
    /// `<contact><exclude>`: body names whose geoms never collide, and the line.
    pub excludes: Vec<(String, String, u32)>,
    /// `<option timestep>`, when given.
    pub timestep: Option<f32>,
}

impl Model {
    /// The index of the body of this name.
    pub fn body(&self, name: &str) -> Option<usize> {
        self.bodies.iter().position(|b| b.name == name)
    }

    /// The (body, site index) of the site of this name.
    pub fn site(&self, name: &str) -> Option<(usize, usize)> {
        self.bodies.iter().enumerate().find_map(|(b, body)| {
            body.sites
                .iter()
                .position(|s| s.name == name)
                .map(|k| (b, k))
        })
    }

    /// The (body, geom index) of the geom of this name.
    pub fn geom(&self, name: &str) -> Option<(usize, usize)> {
        self.bodies.iter().enumerate().find_map(|(b, body)| {
            body.geoms
                .iter()
                .position(|g| g.name.as_deref() == Some(name))
                .map(|k| (b, k))
        })
    }

    /// The (body, joint index) of the joint of this name.
    pub fn joint(&self, name: &str) -> Option<(usize, usize)> {
        self.bodies.iter().enumerate().find_map(|(b, body)| {
            body.joints
                .iter()
                .position(|j| j.name == name)
                .map(|k| (b, k))
        })
    }
}

/// Attributes of one element after its class defaults: raw strings by name.
type Attrs = HashMap<String, String>;

/// `<default>` classes: element kind → attributes, per class.
#[derive(Clone, Debug, Default)]
struct Classes {
    by_class: HashMap<String, HashMap<String, Attrs>>,
}

/// Where a model's files come from: the file system, or files built into the binary.
pub type Files<'a> = &'a (dyn Fn(&Path) -> std::io::Result<Vec<u8>> + Sync);

/// Reads files from the file system.
pub fn disk(path: &Path) -> std::io::Result<Vec<u8>> {
    std::fs::read(path)
}

struct Reader<'a> {
    files: Files<'a>,
    file: PathBuf,
    degrees: bool,
    /// `<compiler meshdir>`, relative to the file that set it.
    meshdir: Option<PathBuf>,
    /// `<asset><mesh>`: name → (file, scale, line).
    meshes: HashMap<String, (PathBuf, Vector, u32)>,
    /// Mesh vertices read so far, by file and scale.
    mesh_cache: HashMap<(PathBuf, [u32; 3]), std::sync::Arc<Vec<Vector>>>,
    classes: Classes,
    bodies: Vec<Body>,
    motors: Vec<Motor>,
    tendons: Vec<Tendon>,
    pairs: Vec<(String, String, u32)>,
    excludes: Vec<(String, String, u32)>,
    /// Mesh geoms whose mesh is resolved once the assets are read: (body, geom, mesh, element
    /// line).
    pending_meshes: Vec<(usize, usize, String, u32)>,
    timestep: Option<f32>,
    depth: u32,
}

/// Reads the model at `path` (its `<include>`s relative to it).
pub fn load(path: &Path) -> Result<Model, MjcfError> {
    let text = std::fs::read_to_string(path).map_err(|e| MjcfError {
        file: path.display().to_string(),
        line: 0,
        message: format!("cannot read the model: {e}"),
    })?;
    parse(&text, path)
}

/// Reads a model from its text; `path` names it in errors and anchors its `<include>`s.
pub fn parse(text: &str, path: &Path) -> Result<Model, MjcfError> {
    parse_with(text, path, &disk)
}

/// [`parse`], reading `<include>`d files and meshes through `files`.
pub fn parse_with(text: &str, path: &Path, files: Files<'_>) -> Result<Model, MjcfError> {
    let mut r = Reader {
        files,
        file: path.to_path_buf(),
        degrees: true,
        meshdir: None,
        meshes: HashMap::new(),
        mesh_cache: HashMap::new(),
        classes: Classes::default(),
        bodies: vec![Body {
            name: "world".into(),
            parent: None,
            pos: Vector::ZERO,
            rot: Rotation::IDENTITY,
            joints: Vec::new(),
            geoms: Vec::new(),
            sites: Vec::new(),
            inertial: None,
            line: 1,
        }],
        motors: Vec::new(),
        tendons: Vec::new(),
        pairs: Vec::new(),
        excludes: Vec::new(),
        pending_meshes: Vec::new(),
        timestep: None,
        depth: 0,
    };
    r.document(text, path)?;
    r.resolve_meshes()?;
    let model = Model {
        file: path.to_path_buf(),
        bodies: r.bodies,
        motors: r.motors,
        tendons: r.tendons,
        pairs: r.pairs,
        excludes: r.excludes,
        timestep: r.timestep,
    };
    check::references(&model)?;
    Ok(model)
}

/// Elements that do not change the physics.
const IGNORED: &[&str] = &[
    "camera",
    "light",
    "sensor",
    "visual",
    "statistic",
    "size",
    "custom",
    "keyframe",
    "extension",
    "texture",
    "material",
    "tuple",
];
