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

impl Reader {
    fn error(
        &self,
        doc: &roxmltree::Document,
        node: roxmltree::Node,
        message: String,
    ) -> MjcfError {
        MjcfError {
            file: self.file.display().to_string(),
            line: doc.text_pos_at(node.range().start).row,
            message,
        }
    }

    fn document(&mut self, text: &str, path: &Path) -> Result<(), MjcfError> {
        let doc = roxmltree::Document::parse(text).map_err(|e| MjcfError {
            file: path.display().to_string(),
            line: e.pos().row,
            message: format!("not well-formed XML: {e}"),
        })?;
        let root = doc.root_element();
        if root.tag_name().name() != "mujoco" {
            return Err(self.error(&doc, root, "the root element must be <mujoco>".into()));
        }
        let saved = std::mem::replace(&mut self.file, path.to_path_buf());
        let out = self.top(&doc, root);
        self.file = saved;
        out
    }

    fn top(&mut self, doc: &roxmltree::Document, root: roxmltree::Node) -> Result<(), MjcfError> {
        for el in root.children().filter(|n| n.is_element()) {
            match el.tag_name().name() {
                "compiler" => {
                    if let Some(a) = el.attribute("angle") {
                        self.degrees = match a {
                            "degree" => true,
                            "radian" => false,
                            other => {
                                return Err(self.error(
                                    doc,
                                    el,
                                    format!(
                                        "<compiler angle=\"{other}\">: expected degree or radian"
                                    ),
                                ));
                            }
                        };
                    }
                }
                "option" => {
                    if let Some(t) = el.attribute("timestep") {
                        self.timestep = Some(self.number(doc, el, "timestep", t)?);
                    }
                }
                "default" => self.default(el, "main")?,
                "worldbody" => self.body_children(doc, el, 0, None)?,
                "actuator" => self.actuators(doc, el)?,
                "include" => self.include(doc, el, |r, d, n| r.top(d, n))?,
                name if IGNORED.contains(&name) => {}
                other => {
                    return Err(self.error(
                        doc,
                        el,
                        format!("<{other}> is not supported by sdkre's MJCF loader"),
                    ));
                }
            }
        }
        Ok(())
    }

    /// Reads `<include file>`: the included document's children go where the include is.
    fn include(
        &mut self,
        doc: &roxmltree::Document,
        el: roxmltree::Node,
        mut then: impl FnMut(
            &mut Reader,
            &roxmltree::Document,
            roxmltree::Node,
        ) -> Result<(), MjcfError>,
    ) -> Result<(), MjcfError> {
        let Some(f) = el.attribute("file") else {
            return Err(self.error(doc, el, "<include> needs a file attribute".into()));
        };
        if self.depth > 16 {
            return Err(self.error(
                doc,
                el,
                "<include>s nest more than 16 deep (a cycle?)".into(),
            ));
        }
        let path = self.file.parent().unwrap_or(Path::new(".")).join(f);
        let text = std::fs::read_to_string(&path).map_err(|e| {
            self.error(
                doc,
                el,
                format!("cannot read the included {}: {e}", path.display()),
            )
        })?;
        let inner = roxmltree::Document::parse(&text).map_err(|e| MjcfError {
            file: path.display().to_string(),
            line: e.pos().row,
            message: format!("not well-formed XML: {e}"),
        })?;
        let saved = std::mem::replace(&mut self.file, path);
        self.depth += 1;
        let out = then(self, &inner, inner.root_element());
        self.depth -= 1;
        self.file = saved;
        out
    }

    fn default(
        &mut self,
        el: roxmltree::Node,
        parent: &str,
    ) -> Result<(), MjcfError> {
        let class = el.attribute("class").unwrap_or(parent).to_string();
        let mut own = self
            .classes
            .by_class
            .get(parent)
            .cloned()
            .unwrap_or_default();
        for child in el.children().filter(|n| n.is_element()) {
            let kind = child.tag_name().name();
            if kind == "default" {
                continue;
            }
            let attrs = own.entry(kind.to_string()).or_default();
            for a in child.attributes() {
                attrs.insert(a.name().to_string(), a.value().to_string());
            }
        }
        self.classes.by_class.insert(class.clone(), own);
        for child in el
            .children()
            .filter(|n| n.is_element() && n.tag_name().name() == "default")
        {
            self.default(child, &class)?;
        }
        Ok(())
    }

    /// An element's attributes over its class's defaults for its kind.
    fn attrs(&self, el: roxmltree::Node, childclass: Option<&str>) -> Attrs {
        let class = el.attribute("class").or(childclass).unwrap_or("main");
        let mut a = self
            .classes
            .by_class
            .get(class)
            .and_then(|c| c.get(el.tag_name().name()))
            .cloned()
            .unwrap_or_default();
        for x in el.attributes() {
            a.insert(x.name().to_string(), x.value().to_string());
        }
        a
    }

    fn number(
        &self,
        doc: &roxmltree::Document,
        el: roxmltree::Node,
        what: &str,
        text: &str,
    ) -> Result<f32, MjcfError> {
        text.trim()
            .parse::<f32>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| self.error(doc, el, format!("{what}=\"{text}\" is not a number")))
    }

    fn numbers(
        &self,
        doc: &roxmltree::Document,
        el: roxmltree::Node,
        what: &str,
        text: &str,
        n: usize,
    ) -> Result<Vec<f32>, MjcfError> {
        let v: Vec<f32> = text
            .split_whitespace()
            .map(|t| self.number(doc, el, what, t))
            .collect::<Result<_, _>>()?;
        if v.len() < n {
            return Err(self.error(doc, el, format!("{what}=\"{text}\" needs {n} numbers")));
        }
        Ok(v)
    }

    fn vec3(
        &self,
        doc: &roxmltree::Document,
        el: roxmltree::Node,
        a: &Attrs,
        what: &str,
        default: Vector,
    ) -> Result<Vector, MjcfError> {
        match a.get(what) {
            Some(t) => {
                let v = self.numbers(doc, el, what, t, 3)?;
                Ok(Vector::new(v[0], v[1], v[2]))
            }
            None => Ok(default),
        }
    }

    fn angle(&self, v: f32) -> f32 {
        if self.degrees { v.to_radians() } else { v }
    }

    /// The orientation an element's `quat`, `axisangle` or `euler` gives (identity without one).
    fn orientation(
        &self,
        doc: &roxmltree::Document,
        el: roxmltree::Node,
        a: &Attrs,
    ) -> Result<Rotation, MjcfError> {
        if let Some(t) = a.get("quat") {
            let q = self.numbers(doc, el, "quat", t, 4)?;
            // MJCF writes w first.
            let r = Rotation::from_xyzw(q[1], q[2], q[3], q[0]);
            if r.length() < 1e-6 {
                return Err(self.error(doc, el, format!("quat=\"{t}\" is zero")));
            }
            return Ok(r.normalize());
        }
        if let Some(t) = a.get("axisangle") {
            let v = self.numbers(doc, el, "axisangle", t, 4)?;
            let axis = Vector::new(v[0], v[1], v[2]);
            if axis.length() < 1e-9 {
                return Err(self.error(doc, el, format!("axisangle=\"{t}\" has no axis")));
            }
            return Ok(Rotation::from_axis_angle(
                axis.normalize(),
                self.angle(v[3]),
            ));
        }
        if let Some(t) = a.get("euler") {
            // MuJoCo's default sequence, xyz, applies the rotations about the moving axes.
            let v = self.numbers(doc, el, "euler", t, 3)?;
            return Ok(Rotation::from_rotation_x(self.angle(v[0]))
                * Rotation::from_rotation_y(self.angle(v[1]))
                * Rotation::from_rotation_z(self.angle(v[2])));
        }
        Ok(Rotation::IDENTITY)
    }

    fn body_children(
        &mut self,
        doc: &roxmltree::Document,
        el: roxmltree::Node,
        body: usize,
        childclass: Option<&str>,
    ) -> Result<(), MjcfError> {
        for child in el.children().filter(|n| n.is_element()) {
            match child.tag_name().name() {
                "body" => self.body(doc, child, body, childclass)?,
                "geom" => {
                    let g = self.geom(doc, child, childclass)?;
                    self.bodies[body].geoms.push(g);
                }
                "joint" | "freejoint" => {
                    if body == 0 {
                        return Err(self.error(
                            doc,
                            child,
                            "the world body cannot have a joint".into(),
                        ));
                    }
                    let j = self.joint(doc, child, childclass)?;
                    self.bodies[body].joints.push(j);
                }
                "inertial" => {
                    return Err(self.error(
                        doc,
                        child,
                        "<inertial> is not supported: masses come from the geoms (give a geom `mass` or `density`)".into(),
                    ));
                }
                "include" => {
                    let cc = childclass.map(str::to_string);
                    self.include(doc, child, |r, d, n| {
                        // An included file holds either a whole <mujoco> model or bare bodies.
                        let inner = n
                            .children()
                            .find(|c| c.is_element() && c.tag_name().name() == "worldbody")
                            .unwrap_or(n);
                        r.body_children(d, inner, body, cc.as_deref())
                    })?;
                }
                name if IGNORED.contains(&name) => {}
                other => {
                    return Err(self.error(
                        doc,
                        child,
                        format!("<{other}> inside a body is not supported by sdkre's MJCF loader"),
                    ));
                }
            }
        }
        Ok(())
    }

    fn body(
        &mut self,
        doc: &roxmltree::Document,
        el: roxmltree::Node,
        parent: usize,
        childclass: Option<&str>,
    ) -> Result<(), MjcfError> {
        let a = self.attrs(el, childclass);
        let name = el
            .attribute("name")
            .map(str::to_string)
            .unwrap_or_else(|| format!("body_{}", self.bodies.len()));
        if self.bodies.iter().any(|b| b.name == name) {
            return Err(self.error(doc, el, format!("two bodies are named `{name}`")));
        }
        let pos = self.vec3(doc, el, &a, "pos", Vector::ZERO)?;
        let rot = self.orientation(doc, el, &a)?;
        let line = doc.text_pos_at(el.range().start).row;
        self.bodies.push(Body {
            name,
            parent: Some(parent),
            pos,
            rot,
            joints: Vec::new(),
            geoms: Vec::new(),
            line,
        });
        let index = self.bodies.len() - 1;
        let cc = el
            .attribute("childclass")
            .or(childclass)
            .map(str::to_string);
        self.body_children(doc, el, index, cc.as_deref())
    }

    fn geom(
        &self,
        doc: &roxmltree::Document,
        el: roxmltree::Node,
        childclass: Option<&str>,
    ) -> Result<Geom, MjcfError> {
        let a = self.attrs(el, childclass);
        let kind = a.get("type").map(String::as_str).unwrap_or("sphere");
        let size = match a.get("size") {
            Some(t) => self.numbers(doc, el, "size", t, 1)?,
            None => Vec::new(),
        };
        let need = |n: usize| -> Result<(), MjcfError> {
            if size.len() < n {
                Err(self.error(doc, el, format!("a {kind} geom needs {n} size value(s)")))
            } else {
                Ok(())
            }
        };
        let mut pos = self.vec3(doc, el, &a, "pos", Vector::ZERO)?;
        let mut rot = self.orientation(doc, el, &a)?;
        let fromto = match a.get("fromto") {
            Some(t) => {
                let v = self.numbers(doc, el, "fromto", t, 6)?;
                Some((Vector::new(v[0], v[1], v[2]), Vector::new(v[3], v[4], v[5])))
            }
            None => None,
        };
        // A segment geom's frame: at the middle, its z along the segment.
        let mut segment_half = None;
        if let Some((from, to)) = fromto {
            let d = to - from;
            if d.length() < 1e-9 {
                return Err(self.error(doc, el, "fromto has the same two points".into()));
            }
            pos = (from + to) * 0.5;
            rot = Rotation::from_rotation_arc(Vector::Z, d.normalize());
            segment_half = Some(d.length() * 0.5);
        }
        let shape = match kind {
            "sphere" => {
                need(1)?;
                Shape::Sphere { radius: size[0] }
            }
            "capsule" => {
                need(1)?;
                let half = match segment_half {
                    Some(h) => h,
                    None => {
                        need(2)?;
                        size[1]
                    }
                };
                Shape::Capsule {
                    radius: size[0],
                    half_length: half,
                }
            }
            "cylinder" => {
                need(1)?;
                let half = match segment_half {
                    Some(h) => h,
                    None => {
                        need(2)?;
                        size[1]
                    }
                };
                Shape::Cylinder {
                    radius: size[0],
                    half_height: half,
                }
            }
            "box" => {
                need(3)?;
                Shape::Box {
                    half: Vector::new(size[0], size[1], size[2]),
                }
            }
            "plane" => Shape::Plane,
            other => {
                return Err(self.error(
                    doc,
                    el,
                    format!("geom type `{other}` is not supported (sphere, capsule, cylinder, box, plane)"),
                ));
            }
        };
        if let Shape::Sphere { radius }
        | Shape::Capsule { radius, .. }
        | Shape::Cylinder { radius, .. } = shape
            && radius <= 0.0
        {
            return Err(self.error(doc, el, format!("geom radius {radius} must be positive")));
        }
        let num = |k: &str, d: f32| -> Result<f32, MjcfError> {
            match a.get(k) {
                Some(t) => self.number(doc, el, k, t.split_whitespace().next().unwrap_or("")),
                None => Ok(d),
            }
        };
        let bits = |k: &str| -> Result<u32, MjcfError> {
            match a.get(k) {
                Some(t) => t
                    .trim()
                    .parse::<u32>()
                    .map_err(|_| self.error(doc, el, format!("{k}=\"{t}\" is not a whole number"))),
                None => Ok(1),
            }
        };
        Ok(Geom {
            name: a.get("name").cloned(),
            shape,
            pos,
            rot,
            density: num("density", 1000.0)?,
            mass: a.get("mass").map(|_| num("mass", 0.0)).transpose()?,
            friction: num("friction", 1.0)?,
            contype: bits("contype")?,
            conaffinity: bits("conaffinity")?,
        })
    }

    fn joint(
        &self,
        doc: &roxmltree::Document,
        el: roxmltree::Node,
        childclass: Option<&str>,
    ) -> Result<Joint, MjcfError> {
        let a = self.attrs(el, childclass);
        let line = doc.text_pos_at(el.range().start).row;
        let kind = if el.tag_name().name() == "freejoint" {
            JointKind::Free
        } else {
            match a.get("type").map(String::as_str).unwrap_or("hinge") {
                "hinge" => JointKind::Hinge,
                "free" => JointKind::Free,
                other => {
                    return Err(self.error(
                        doc,
                        el,
                        format!("joint type `{other}` is not supported (hinge, free)"),
                    ));
                }
            }
        };
        let name = a.get("name").cloned().ok_or_else(|| {
            self.error(
                doc,
                el,
                "every joint needs a name (actions and observations refer to it)".into(),
            )
        })?;
        let axis = self.vec3(doc, el, &a, "axis", Vector::Z)?;
        if axis.length() < 1e-9 {
            return Err(self.error(doc, el, format!("joint `{name}` has a zero axis")));
        }
        let limited = match a.get("limited").map(String::as_str) {
            Some("true") => true,
            Some("false") => false,
            // MuJoCo's `auto`: limited when a range is given.
            Some("auto") | None => a.contains_key("range"),
            Some(other) => {
                return Err(self.error(
                    doc,
                    el,
                    format!("limited=\"{other}\": expected true, false or auto"),
                ));
            }
        };
        let range = if limited && kind == JointKind::Hinge {
            let t = a.get("range").ok_or_else(|| {
                self.error(
                    doc,
                    el,
                    format!("joint `{name}` is limited but has no range"),
                )
            })?;
            let v = self.numbers(doc, el, "range", t, 2)?;
            let (lo, hi) = (self.angle(v[0]), self.angle(v[1]));
            if lo >= hi {
                return Err(self.error(
                    doc,
                    el,
                    format!(
                        "joint `{name}` has range {} {} (low must be below high)",
                        v[0], v[1]
                    ),
                ));
            }
            Some([lo, hi])
        } else {
            None
        };
        let num = |k: &str| -> Result<f32, MjcfError> {
            match a.get(k) {
                Some(t) => self.number(doc, el, k, t),
                None => Ok(0.0),
            }
        };
        Ok(Joint {
            name,
            kind,
            axis: axis.normalize(),
            pos: self.vec3(doc, el, &a, "pos", Vector::ZERO)?,
            range,
            damping: num("damping")?,
            stiffness: num("stiffness")?,
            armature: num("armature")?,
            line,
        })
    }

    fn actuators(
        &mut self,
        doc: &roxmltree::Document,
        el: roxmltree::Node,
    ) -> Result<(), MjcfError> {
        for m in el.children().filter(|n| n.is_element()) {
            match m.tag_name().name() {
                "motor" => {
                    let a = self.attrs(m, None);
                    let joint = a.get("joint").cloned().ok_or_else(|| {
                        self.error(doc, m, "a <motor> needs a joint (tendon and site transmissions are not supported)".into())
                    })?;
                    let gear = match a.get("gear") {
                        Some(t) => self.numbers(doc, m, "gear", t, 1)?[0],
                        None => 1.0,
                    };
                    let limited = match a.get("ctrllimited").map(String::as_str) {
                        Some("true") => true,
                        Some("false") => false,
                        _ => a.contains_key("ctrlrange"),
                    };
                    let ctrlrange = if limited {
                        let t = a.get("ctrlrange").ok_or_else(|| {
                            self.error(doc, m, "ctrllimited without a ctrlrange".into())
                        })?;
                        let v = self.numbers(doc, m, "ctrlrange", t, 2)?;
                        if v[0] >= v[1] {
                            return Err(self.error(
                                doc,
                                m,
                                format!("ctrlrange=\"{t}\": low must be below high"),
                            ));
                        }
                        Some([v[0], v[1]])
                    } else {
                        None
                    };
                    let line = doc.text_pos_at(m.range().start).row;
                    self.motors.push(Motor {
                        name: a.get("name").cloned().unwrap_or_else(|| joint.clone()),
                        joint,
                        gear,
                        ctrlrange,
                        line,
                    });
                }
                other => {
                    return Err(self.error(
                        doc,
                        m,
                        format!("actuator <{other}> is not supported (only <motor>: a torque on a joint)"),
                    ));
                }
            }
        }
        Ok(())
    }
}
