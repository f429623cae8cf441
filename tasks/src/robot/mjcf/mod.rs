//! The subset of MJCF (MuJoCo's XML model format) that legged robots like the standard ant and
//! humanoid use, read into a plain tree: bodies with their pose, hinge and free joints, sphere,
//! capsule, box and cylinder geoms (`fromto` included), `<default>` classes (nested, and
//! `childclass`), `<include>` anywhere, `<compiler angle>` and `<motor>` actuators.
//!
//! Elements that do not change the physics (sites, cameras, lights, sensors, assets, visual
//! settings) are skipped; anything else this loader does not model is refused with the file and
//! line, rather than silently dropped.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use rapier3d::math::{Rotation, Vector};

mod elements;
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
#[derive(Clone, Copy, Debug, PartialEq)]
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
    /// Line of the element.
    pub line: u32,
}

/// A motor: a torque of `gear` times the control on a joint.
#[derive(Clone, Debug, PartialEq)]
pub struct Motor {
    /// Its name (the joint's when it has none).
    pub name: String,
    /// The joint it drives.
    pub joint: String,
    /// Torque per unit of control.
    pub gear: f32,
    /// The range controls are clamped to, when limited.
    pub ctrlrange: Option<[f32; 2]>,
    /// Line of the element.
    pub line: u32,
}

/// A model: the bodies (index 0 is the world) and the motors.
#[derive(Clone, Debug, PartialEq)]
pub struct Model {
    /// The file it was read from.
    pub file: PathBuf,
    /// Bodies, parents before children; 0 is the world.
    pub bodies: Vec<Body>,
    /// Motors, in file order.
    pub motors: Vec<Motor>,
    /// `<option timestep>`, when given.
    pub timestep: Option<f32>,
}

impl Model {
    /// The index of the body of this name.
    pub fn body(&self, name: &str) -> Option<usize> {
        self.bodies.iter().position(|b| b.name == name)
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

struct Reader {
    file: PathBuf,
    degrees: bool,
    classes: Classes,
    bodies: Vec<Body>,
    motors: Vec<Motor>,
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
    let mut r = Reader {
        file: path.to_path_buf(),
        degrees: true,
        classes: Classes::default(),
        bodies: vec![Body {
            name: "world".into(),
            parent: None,
            pos: Vector::ZERO,
            rot: Rotation::IDENTITY,
            joints: Vec::new(),
            geoms: Vec::new(),
            line: 1,
        }],
        motors: Vec::new(),
        timestep: None,
        depth: 0,
    };
    r.document(text, path)?;
    Ok(Model {
        file: path.to_path_buf(),
        bodies: r.bodies,
        motors: r.motors,
        timestep: r.timestep,
    })
}

/// Elements that do not change the physics.
const IGNORED: &[&str] = &[
    "site",
    "camera",
    "light",
    "sensor",
    "asset",
    "visual",
    "statistic",
    "size",
    "custom",
    "contact",
    "keyframe",
    "tendon",
    "equality",
    "extension",
    "texture",
    "material",
    "mesh",
    "tuple",
];
