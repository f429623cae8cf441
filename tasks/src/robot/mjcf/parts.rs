//! The elements outside the body tree that change the physics: `<asset><mesh>`, `<contact>`'s
//! `<pair>` and `<exclude>`, fixed `<tendon>`s, and a body's `<inertial>`.

use std::path::Path;

use crate::math::Vector;

use super::*;

impl Reader<'_> {
    /// `<asset>`: meshes by name (with their scale); textures, materials and skins are looks.
    pub(super) fn assets(
        &mut self,
        doc: &roxmltree::Document,
        el: roxmltree::Node,
    ) -> Result<(), MjcfError> {
        for m in el.children().filter(|n| n.is_element()) {
            match m.tag_name().name() {
                "mesh" => {
                    let a = self.attrs(m, None);
                    let Some(file) = a.get("file") else {
                        return Err(self.error(
                            doc,
                            m,
                            "a <mesh> needs a file (vertex and face lists are not supported)"
                                .into(),
                        ));
                    };
                    let name = a.get("name").cloned().unwrap_or_else(|| {
                        Path::new(file)
                            .file_stem()
                            .map(|s| s.to_string_lossy().into_owned())
                            .unwrap_or_default()
                    });
                    let scale = self.vec3(doc, m, &a, "scale", Vector::ONE)?;
                    let dir = self
                        .meshdir
                        .clone()
                        .unwrap_or_else(|| self.file.parent().unwrap_or(Path::new(".")).into());
                    let line = doc.text_pos_at(m.range().start).row;
                    self.meshes.insert(name, (dir.join(file), scale, line));
                }
                "include" => self.include(doc, m, |r, d, n| r.assets(d, n))?,
                "texture" | "material" | "skin" => {}
                other => {
                    return Err(self.error(
                        doc,
                        m,
                        format!(
                            "asset <{other}> is not supported (meshes, textures and materials are)"
                        ),
                    ));
                }
            }
        }
        Ok(())
    }

    /// `<contact>`: `<pair geom1 geom2>` and `<exclude body1 body2>`.
    pub(super) fn contact(
        &mut self,
        doc: &roxmltree::Document,
        el: roxmltree::Node,
    ) -> Result<(), MjcfError> {
        for c in el.children().filter(|n| n.is_element()) {
            let (k1, k2) = match c.tag_name().name() {
                "pair" => ("geom1", "geom2"),
                "exclude" => ("body1", "body2"),
                other => {
                    return Err(self.error(
                        doc,
                        c,
                        format!("<contact><{other}> is not supported (pair and exclude are)"),
                    ));
                }
            };
            let (Some(a), Some(b)) = (c.attribute(k1), c.attribute(k2)) else {
                return Err(self.error(
                    doc,
                    c,
                    format!("<{}> needs {k1} and {k2}", c.tag_name().name()),
                ));
            };
            let line = doc.text_pos_at(c.range().start).row;
            let pair = (a.to_string(), b.to_string(), line);
            if k1 == "geom1" {
                self.pairs.push(pair);
            } else {
                self.excludes.push(pair);
            }
        }
        Ok(())
    }

    /// `<tendon>`: fixed tendons (a linear combination of joint angles). Spatial tendons, which
    /// route through sites and wrap around geoms, are refused by name.
    pub(super) fn tendons(
        &mut self,
        doc: &roxmltree::Document,
        el: roxmltree::Node,
    ) -> Result<(), MjcfError> {
        for t in el.children().filter(|n| n.is_element()) {
            if t.tag_name().name() != "fixed" {
                return Err(self.error(
                    doc,
                    t,
                    format!(
                        "<tendon><{}> is not supported: only fixed tendons (a sum of joint angles) are",
                        t.tag_name().name()
                    ),
                ));
            }
            let a = self.attrs(t, None);
            let line = doc.text_pos_at(t.range().start).row;
            let name = a
                .get("name")
                .cloned()
                .unwrap_or_else(|| format!("tendon_{}", self.tendons.len()));
            let limited = match a.get("limited").map(String::as_str) {
                Some("true") => true,
                Some("false") => false,
                _ => a.contains_key("range"),
            };
            let range = if limited {
                let r = a.get("range").ok_or_else(|| {
                    self.error(
                        doc,
                        t,
                        format!("tendon `{name}` is limited but has no range"),
                    )
                })?;
                let v = self.numbers(doc, t, "range", r, 2)?;
                if v[0] > v[1] {
                    return Err(self.error(
                        doc,
                        t,
                        format!(
                            "tendon `{name}` has range {} {} (low above high)",
                            v[0], v[1]
                        ),
                    ));
                }
                Some([v[0], v[1]])
            } else {
                None
            };
            let mut joints = Vec::new();
            for j in t.children().filter(|n| n.is_element()) {
                if j.tag_name().name() != "joint" {
                    return Err(self.error(
                        doc,
                        j,
                        format!(
                            "a fixed tendon holds <joint>s, not <{}>",
                            j.tag_name().name()
                        ),
                    ));
                }
                let (Some(joint), Some(coef)) = (j.attribute("joint"), j.attribute("coef")) else {
                    return Err(self.error(
                        doc,
                        j,
                        format!("tendon `{name}`: each <joint> needs joint and coef"),
                    ));
                };
                let c = self.number(doc, j, "coef", coef)?;
                if c == 0.0 {
                    return Err(self.error(
                        doc,
                        j,
                        format!("tendon `{name}`: coef 0 does nothing"),
                    ));
                }
                joints.push((joint.to_string(), c));
            }
            if joints.is_empty() || joints.len() > 2 {
                return Err(self.error(
                    doc,
                    t,
                    format!(
                        "tendon `{name}` couples {} joints: fixed tendons of one or two joints are supported",
                        joints.len()
                    ),
                ));
            }
            self.tendons.push(Tendon {
                name,
                joints,
                range,
                line,
            });
        }
        Ok(())
    }

    /// `<inertial mass pos quat diaginertia>`.
    pub(super) fn inertial(
        &self,
        doc: &roxmltree::Document,
        el: roxmltree::Node,
    ) -> Result<Inertial, MjcfError> {
        let a = self.attrs(el, None);
        if a.contains_key("fullinertia") {
            return Err(self.error(
                doc,
                el,
                "<inertial fullinertia> is not supported: give diaginertia and the principal axes' quat".into(),
            ));
        }
        let mass = match a.get("mass") {
            Some(t) => self.number(doc, el, "mass", t)?,
            None => return Err(self.error(doc, el, "<inertial> needs a mass".into())),
        };
        let diag = match a.get("diaginertia") {
            Some(t) => {
                let v = self.numbers(doc, el, "diaginertia", t, 3)?;
                Vector::new(v[0], v[1], v[2])
            }
            None => return Err(self.error(doc, el, "<inertial> needs diaginertia".into())),
        };
        if mass <= 0.0 || diag.min_element() < 0.0 {
            return Err(self.error(
                doc,
                el,
                format!("<inertial> mass {mass} must be positive and its inertia non-negative"),
            ));
        }
        Ok(Inertial {
            mass,
            pos: self.vec3(doc, el, &a, "pos", Vector::ZERO)?,
            rot: self.orientation(doc, el, &a)?,
            diag,
        })
    }
}
