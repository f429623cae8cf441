//! Geoms, joints and actuators: the elements that make the physics.

use crate::math::{Rotation, Vector};

use super::*;

impl Reader<'_> {
    /// A geom, and the name of its mesh when it is a mesh geom (its points are filled in once
    /// the assets are read).
    pub(super) fn geom(
        &self,
        doc: &roxmltree::Document,
        el: roxmltree::Node,
        childclass: Option<&str>,
    ) -> Result<(Geom, Option<String>), MjcfError> {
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
            "mesh" => {
                if !a.contains_key("mesh") {
                    return Err(self.error(doc, el, "a mesh geom needs a mesh".into()));
                }
                Shape::Mesh {
                    points: std::sync::Arc::new(Vec::new()),
                }
            }
            other => {
                return Err(self.error(
                    doc,
                    el,
                    format!("geom type `{other}` is not supported (sphere, capsule, cylinder, box, mesh, plane)"),
                ));
            }
        };
        let mesh = (kind == "mesh").then(|| a["mesh"].clone());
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
        Ok((
            Geom {
                name: a.get("name").cloned(),
                shape,
                pos,
                rot,
                density: num("density", 1000.0)?,
                mass: a.get("mass").map(|_| num("mass", 0.0)).transpose()?,
                friction: num("friction", 1.0)?,
                contype: bits("contype")?,
                conaffinity: bits("conaffinity")?,
                line: doc.text_pos_at(el.range().start).row,
            },
            mesh,
        ))
    }

    pub(super) fn joint(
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
            frictionloss: num("frictionloss")?,
            line,
        })
    }

    /// A range attribute (`ctrlrange`, `forcerange`) that applies when its `*limited` flag says
    /// so (MuJoCo's `auto`: when the range is given).
    fn limited_range(
        &self,
        doc: &roxmltree::Document,
        el: roxmltree::Node,
        a: &Attrs,
        range: &str,
        limited: &str,
    ) -> Result<Option<[f32; 2]>, MjcfError> {
        let on = match a.get(limited).map(String::as_str) {
            Some("true") => true,
            Some("false") => false,
            _ => a.contains_key(range),
        };
        if !on {
            return Ok(None);
        }
        let t = a
            .get(range)
            .ok_or_else(|| self.error(doc, el, format!("{limited} without a {range}")))?;
        let v = self.numbers(doc, el, range, t, 2)?;
        if v[0] >= v[1] {
            return Err(self.error(doc, el, format!("{range}=\"{t}\": low must be below high")));
        }
        Ok(Some([v[0], v[1]]))
    }

    /// An actuator's attributes: its class's `<general>` defaults under its own kind's (MuJoCo's
    /// actuator shortcuts take both).
    fn actuator_attrs(&self, el: roxmltree::Node) -> Attrs {
        let class = el.attribute("class").unwrap_or("main");
        let defaults = self.classes.by_class.get(class);
        let mut a = defaults
            .and_then(|c| c.get("general"))
            .cloned()
            .unwrap_or_default();
        a.extend(self.attrs(el, None));
        a
    }

    pub(super) fn actuators(
        &mut self,
        doc: &roxmltree::Document,
        el: roxmltree::Node,
    ) -> Result<(), MjcfError> {
        for m in el.children().filter(|n| n.is_element()) {
            let kind = m.tag_name().name();
            if !matches!(kind, "motor" | "position" | "velocity") {
                return Err(self.error(
                    doc,
                    m,
                    format!("actuator <{kind}> is not supported (<motor>, <position> and <velocity> on a joint are)"),
                ));
            }
            let a = self.actuator_attrs(m);
            let joint = a.get("joint").cloned().ok_or_else(|| {
                self.error(
                    doc,
                    m,
                    format!(
                        "a <{kind}> needs a joint (tendon and site transmissions are not supported)"
                    ),
                )
            })?;
            let num = |k: &str, d: f32| -> Result<f32, MjcfError> {
                match a.get(k) {
                    Some(t) => Ok(self.numbers(doc, m, k, t, 1)?[0]),
                    None => Ok(d),
                }
            };
            let gear = num("gear", 1.0)?;
            let drive = match kind {
                "motor" => Drive::Motor { gear },
                "position" => Drive::Position {
                    kp: num("kp", 1.0)?,
                    kv: num("kv", 0.0)?,
                },
                _ => Drive::Velocity {
                    kv: num("kv", 1.0)?,
                },
            };
            if kind != "motor" && gear != 1.0 {
                return Err(self.error(
                    doc,
                    m,
                    format!("<{kind}> with gear {gear}: position and velocity drives take gear 1"),
                ));
            }
            let (kp, kv) = match drive {
                Drive::Position { kp, kv } => (kp, kv),
                Drive::Velocity { kv } => (0.0, kv),
                Drive::Motor { .. } => (0.0, 0.0),
            };
            if kp < 0.0 || kv < 0.0 {
                return Err(self.error(
                    doc,
                    m,
                    format!("<{kind}> gains kp {kp}, kv {kv} must be non-negative"),
                ));
            }
            let ctrlrange = self.limited_range(doc, m, &a, "ctrlrange", "ctrllimited")?;
            let forcerange = self.limited_range(doc, m, &a, "forcerange", "forcelimited")?;
            let line = doc.text_pos_at(m.range().start).row;
            self.motors.push(Motor {
                name: a.get("name").cloned().unwrap_or_else(|| joint.clone()),
                joint,
                drive,
                ctrlrange,
                forcerange,
                line,
            });
        }
        Ok(())
    }
}
