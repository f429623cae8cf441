//! The reader: MJCF elements, with their classes' defaults, into the model.

use std::path::Path;

use crate::math::{Rotation, Vector};

use super::*;

impl Reader<'_> {
    pub(super) fn error(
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

    pub(super) fn document(&mut self, text: &str, path: &Path) -> Result<(), MjcfError> {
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

    pub(super) fn top(
        &mut self,
        doc: &roxmltree::Document,
        root: roxmltree::Node,
    ) -> Result<(), MjcfError> {
        for el in root.children().filter(|n| n.is_element()) {
            match el.tag_name().name() {
                "compiler" => {
                    if let Some(d) = el.attribute("meshdir") {
                        let base = self.file.parent().unwrap_or(Path::new("."));
                        self.meshdir = Some(base.join(d));
                    }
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
                "asset" => self.assets(doc, el)?,
                "contact" => self.contact(doc, el)?,
                "tendon" => self.tendons(doc, el)?,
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
    pub(super) fn include(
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
        let bytes = (self.files)(&path).map_err(|e| {
            self.error(
                doc,
                el,
                format!("cannot read the included {}: {e}", path.display()),
            )
        })?;
        let text = String::from_utf8(bytes).map_err(|_| {
            self.error(
                doc,
                el,
                format!("the included {} is not UTF-8 text", path.display()),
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

    pub(super) fn default(&mut self, el: roxmltree::Node, parent: &str) -> Result<(), MjcfError> {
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
    pub(super) fn attrs(&self, el: roxmltree::Node, childclass: Option<&str>) -> Attrs {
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

    pub(super) fn number(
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

    pub(super) fn numbers(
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

    pub(super) fn vec3(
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

    pub(super) fn angle(&self, v: f32) -> f32 {
        if self.degrees { v.to_radians() } else { v }
    }

    /// The orientation an element's `quat`, `axisangle` or `euler` gives (identity without one).
    pub(super) fn orientation(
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

    pub(super) fn body_children(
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
                    let (g, mesh) = self.geom(doc, child, childclass)?;
                    if let Some(m) = mesh {
                        let k = self.bodies[body].geoms.len();
                        self.pending_meshes.push((body, k, m, g.line));
                    }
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
                    if body == 0 {
                        return Err(self.error(
                            doc,
                            child,
                            "the world body has no <inertial>".into(),
                        ));
                    }
                    let i = self.inertial(doc, child)?;
                    self.bodies[body].inertial = Some(i);
                }
                "site" => {
                    let a = self.attrs(child, childclass);
                    // Unnamed sites cannot be referred to; they are markers for a viewer.
                    if let Some(name) = a.get("name") {
                        if self
                            .bodies
                            .iter()
                            .any(|b| b.sites.iter().any(|s| &s.name == name))
                        {
                            return Err(self.error(
                                doc,
                                child,
                                format!("two sites are named `{name}`"),
                            ));
                        }
                        let pos = self.vec3(doc, child, &a, "pos", Vector::ZERO)?;
                        self.bodies[body].sites.push(super::Site {
                            name: name.clone(),
                            pos,
                        });
                    }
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

    pub(super) fn body(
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
            sites: Vec::new(),
            inertial: None,
            line,
        });
        let index = self.bodies.len() - 1;
        let cc = el
            .attribute("childclass")
            .or(childclass)
            .map(str::to_string);
        self.body_children(doc, el, index, cc.as_deref())
    }
}
