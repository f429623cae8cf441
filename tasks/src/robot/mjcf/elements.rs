//! Geoms, joints and actuators: the elements that make the physics.

use rapier3d::math::{Rotation, Vector};

use super::*;

impl Reader {
    pub(super) fn geom(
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
            line,
        })
    }

    pub(super) fn actuators(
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
