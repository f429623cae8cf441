//! Observation and action specs of a task, and what is generated from them: the typed `Obs` view
//! reward code compiles against, the environment context given to a language model, and the
//! flat layout (field offsets) other component toolchains need.
//!
//! The reward sees one row per environment: every observation field, then the action applied in
//! the step, as the field `actions`. The policy sees the observation fields only.

use std::borrow::Cow;
use std::fmt::Write as _;

use serde::Serialize;
use sha2::{Digest, Sha256};

/// How a field is typed in the `Obs` view.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum FieldKind {
    /// One value: `f32`.
    Scalar,
    /// Three values: `Vec3` (x, y, z).
    Vec3,
    /// Four values: `Quat` in (x, y, z, w) order.
    Quat,
    /// Any number of values: `[f32; N]`.
    Array,
}

impl FieldKind {
    fn rust_type(self, width: usize) -> String {
        match self {
            FieldKind::Scalar => "f32".into(),
            FieldKind::Vec3 => "Vec3".into(),
            FieldKind::Quat => "Quat".into(),
            FieldKind::Array => format!("[f32; {width}]"),
        }
    }
}

/// Text of a spec: static for the built-in tasks, owned for tasks loaded from files.
pub type Text = Cow<'static, str>;

/// One named observation field.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Field {
    /// Field name, a Rust identifier.
    pub name: Text,
    /// Number of `f32` values.
    pub width: usize,
    /// Type in the `Obs` view.
    pub kind: FieldKind,
    /// Physical unit, such as `m`, `m/s`, `rad`.
    pub unit: Text,
    /// One-line description.
    pub doc: Text,
}

impl Field {
    /// A scalar field.
    pub const fn scalar(name: &'static str, unit: &'static str, doc: &'static str) -> Field {
        Field {
            name: Cow::Borrowed(name),
            width: 1,
            kind: FieldKind::Scalar,
            unit: Cow::Borrowed(unit),
            doc: Cow::Borrowed(doc),
        }
    }
    /// A 3-vector field.
    pub const fn vec3(name: &'static str, unit: &'static str, doc: &'static str) -> Field {
        Field {
            name: Cow::Borrowed(name),
            width: 3,
            kind: FieldKind::Vec3,
            unit: Cow::Borrowed(unit),
            doc: Cow::Borrowed(doc),
        }
    }
    /// A quaternion field, (x, y, z, w).
    pub const fn quat(name: &'static str, doc: &'static str) -> Field {
        Field {
            name: Cow::Borrowed(name),
            width: 4,
            kind: FieldKind::Quat,
            unit: Cow::Borrowed(""),
            doc: Cow::Borrowed(doc),
        }
    }
    /// An array field of `width` values.
    pub const fn array(
        name: &'static str,
        width: usize,
        unit: &'static str,
        doc: &'static str,
    ) -> Field {
        Field {
            name: Cow::Borrowed(name),
            width,
            kind: FieldKind::Array,
            unit: Cow::Borrowed(unit),
            doc: Cow::Borrowed(doc),
        }
    }
}

/// Everything about a task that is not its physics.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TaskSpec {
    /// Task identifier, e.g. `cart-pole`.
    pub name: Text,
    /// One sentence for the language model (as Eureka gives it).
    pub description: Text,
    /// Observation fields, in row order: what the policy sees.
    pub obs: Vec<Field>,
    /// Fields only the reward sees, after the observation fields in the row (the state a reward
    /// needs that the policy does not observe, such as the progress towards a target).
    pub extra: Vec<Field>,
    /// Number of action values.
    pub act_dim: usize,
    /// One line per action value: what it drives and its range.
    pub act_doc: Text,
    /// Steps after which an episode is truncated.
    pub max_episode_steps: u32,
    /// Control period in seconds.
    pub control_dt: f32,
    /// How the task's TPS is defined, in words.
    pub tps_doc: Text,
}

/// A field placed in the flat row.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct PlacedField {
    /// The field.
    #[serde(flatten)]
    pub field: Field,
    /// Offset of its first value in the row.
    pub offset: usize,
}

/// The flat layout of one environment's reward row.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Layout {
    /// Task identifier.
    pub task: String,
    /// Lower-case hex SHA-256 of the layout (the `layout-hash` a component reports).
    pub hash: String,
    /// Values per row.
    pub row_width: usize,
    /// Fields with offsets, in order; the last is `actions`.
    pub fields: Vec<PlacedField>,
}

impl TaskSpec {
    /// Values the policy observes per environment.
    pub fn obs_width(&self) -> usize {
        self.obs.iter().map(|f| f.width).sum()
    }

    /// Values an environment writes per step: the observation and the reward-only fields.
    pub fn fields_width(&self) -> usize {
        self.obs_width() + self.extra.iter().map(|f| f.width).sum::<usize>()
    }

    /// Values of the reward row per environment: observations, reward-only fields, actions.
    pub fn row_width(&self) -> usize {
        self.fields_width() + self.act_dim
    }

    /// The reward row's fields: the observation fields, the reward-only fields, then `actions`.
    pub fn row_fields(&self) -> Vec<Field> {
        let mut fields = self.obs.clone();
        fields.extend(self.extra.iter().cloned());
        let actions = if self.act_dim == 1 {
            Field::scalar("actions", "", "the action applied in this step, in [-1, 1]")
        } else {
            Field::array(
                "actions",
                self.act_dim,
                "",
                "the actions applied in this step, each in [-1, 1]",
            )
        };
        fields.push(actions);
        fields
    }

    /// The flat layout of the reward row, with its hash.
    pub fn layout(&self) -> Layout {
        let mut offset = 0;
        let mut fields = Vec::new();
        let mut h = Sha256::new();
        h.update(b"sdkre-layout-v1\0");
        h.update(self.name.as_bytes());
        for f in self.row_fields() {
            // The hash covers what a component depends on: names, widths, kinds and order.
            h.update([0]);
            h.update(f.name.as_bytes());
            h.update((f.width as u64).to_le_bytes());
            h.update(format!("{:?}", f.kind).as_bytes());
            let width = f.width;
            fields.push(PlacedField { field: f, offset });
            offset += width;
        }
        Layout {
            task: self.name.to_string(),
            hash: hex::encode(h.finalize()),
            row_width: offset,
            fields,
        }
    }

    /// The `Obs` struct reward code sees: one documented field per observation field.
    pub fn obs_struct(&self) -> String {
        let layout = self.layout();
        let mut s = String::new();
        let _ = writeln!(
            s,
            "/// One `{}` environment's observation, as reward code sees it.",
            self.name
        );
        let _ = writeln!(s, "///");
        let _ = writeln!(
            s,
            "/// Generated from the task's observation spec; layout {}.",
            layout.hash
        );
        let _ = writeln!(s, "#[derive(Clone, Copy, Debug)]");
        let _ = writeln!(s, "pub struct Obs {{");
        for p in &layout.fields {
            let f = &p.field;
            let unit = if f.unit.is_empty() {
                String::new()
            } else {
                format!(" [{}]", f.unit)
            };
            let _ = writeln!(s, "    /// {}{unit}", f.doc);
            let _ = writeln!(s, "    pub {}: {},", f.name, f.kind.rust_type(f.width));
        }
        let _ = writeln!(s, "}}");
        s
    }

    /// Rust source of the typed `Obs` view reward code compiles against: [`TaskSpec::obs_struct`]
    /// and the `RewardObs` impl that reads it from a row. It refers to the SDK as `sdkre_sdk`.
    pub fn obs_view(&self) -> String {
        let layout = self.layout();
        let mut s = self.obs_struct();
        s.push('\n');
        let _ = writeln!(s, "impl sdkre_sdk::RewardObs for Obs {{");
        let _ = writeln!(s, "    const WIDTH: usize = {};\n", layout.row_width);
        let _ = writeln!(s, "    #[inline(always)]");
        let _ = writeln!(s, "    fn from_row(row: &[f32]) -> Obs {{");
        let _ = writeln!(
            s,
            "        let r: &[f32; {}] = row.try_into().expect(\"row width\");",
            layout.row_width
        );
        let _ = writeln!(s, "        Obs {{");
        for p in &layout.fields {
            let (o, f) = (p.offset, &p.field);
            let value = match f.kind {
                FieldKind::Scalar => format!("r[{o}]"),
                FieldKind::Vec3 => {
                    format!("sdkre_sdk::Vec3::new(r[{o}], r[{}], r[{}])", o + 1, o + 2)
                }
                FieldKind::Quat => format!(
                    "sdkre_sdk::Quat::new(r[{o}], r[{}], r[{}], r[{}])",
                    o + 1,
                    o + 2,
                    o + 3
                ),
                FieldKind::Array => {
                    let items: Vec<String> = (o..o + f.width).map(|i| format!("r[{i}]")).collect();
                    format!("[{}]", items.join(", "))
                }
            };
            let _ = writeln!(s, "            {}: {value},", f.name);
        }
        let _ = writeln!(s, "        }}\n    }}\n}}");
        s
    }

    /// The module of `guests/sdk/src/obs/` holding this task's `Obs` view for native builds.
    pub fn sdk_obs_module(&self) -> String {
        format!(
            "//! The `{}` observation view for native builds. Generated from the task spec by\n\
             //! `SDKRE_BLESS=1 cargo test -p sdkre-tasks`; do not edit.\n\n\
             #[allow(unused_imports)]\n\
             use crate::{{Quat, Vec3}};\n\n{}",
            self.name,
            self.obs_view()
        )
    }

    /// The "environment as context" text given to a language model: the task, its actions and
    /// episode rules, and the `Obs` view.
    pub fn context(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "// Task `{}`: {}", self.name, self.description);
        let _ = writeln!(
            s,
            "// Control period {} s; episodes end on failure or after {} steps.",
            self.control_dt, self.max_episode_steps
        );
        let _ = writeln!(s, "// Actions ({}):", self.act_dim);
        for line in self.act_doc.lines() {
            let _ = writeln!(s, "//   {}", line.trim());
        }
        let _ = writeln!(
            s,
            "// The reward is computed after every step from the observation below."
        );
        let _ = writeln!(
            s,
            "// Vec3 (fields x, y, z) has: norm(), norm_squared(), dot(v), cross(v), normalize(), distance(v), abs(), component_mul(v), sum(), max_element(), min_element(), clamp(lo, hi); +, -, * f32, / f32."
        );
        let _ = writeln!(
            s,
            "// Quat has: rotate(v), inverse_rotate(v), up(), forward(), angle(), angle_to(q), to_euler(), conjugate(), inverse(); q * v rotates v."
        );
        s.push('\n');
        s.push_str(&self.obs_struct());
        s
    }

    /// A plain-text table of the layout.
    pub fn layout_text(&self) -> String {
        let l = self.layout();
        let mut s = String::new();
        let _ = writeln!(s, "task        {}", l.task);
        let _ = writeln!(s, "layout-hash {}", l.hash);
        let _ = writeln!(
            s,
            "row-width   {} f32 values per env (row-major: env e's row starts at e * {})",
            l.row_width, l.row_width
        );
        let _ = writeln!(
            s,
            "\n{:>6} {:>5}  {:<6} {:<16} {:<7} doc",
            "offset", "width", "kind", "name", "unit"
        );
        for p in &l.fields {
            let f = &p.field;
            let _ = writeln!(
                s,
                "{:>6} {:>5}  {:<6} {:<16} {:<7} {}",
                p.offset,
                f.width,
                format!("{:?}", f.kind).to_lowercase(),
                f.name,
                f.unit,
                f.doc
            );
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The SDK's `obs/mod.rs`: one module per built-in task.
    fn sdk_obs_mod(modules: &[String]) -> String {
        let mut s = String::from(
            "//! Typed observation views of the built-in tasks, for native builds of reward sources.\n\
             //!\n\
             //! Each file, and this list, is generated from the built-in tasks' specs by\n\
             //! `SDKRE_BLESS=1 cargo test -p sdkre-tasks`; a test of the tasks crate fails when a file\n\
             //! here no longer matches its task.\n\n\
             // Generated files: formatted by their generator, not by rustfmt.\n",
        );
        for m in modules {
            let _ = writeln!(s, "#[rustfmt::skip]\npub mod {m};");
        }
        s
    }

    #[test]
    fn sdk_obs_views_match_the_task_specs() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../guests/sdk/src/obs");
        let bless = std::env::var_os("SDKRE_BLESS").is_some();
        let stale = "is stale: run SDKRE_BLESS=1 cargo test -p sdkre-tasks";
        let mut modules = Vec::new();
        for t in crate::built_ins() {
            let spec = t.spec;
            let module = spec.name.replace('-', "_");
            let path = dir.join(format!("{module}.rs"));
            let want = spec.sdk_obs_module();
            if bless {
                std::fs::write(&path, &want).unwrap();
            }
            let have = std::fs::read_to_string(&path).unwrap_or_default();
            assert_eq!(have, want, "{} {stale}", path.display());
            modules.push(module);
        }
        modules.sort();
        let path = dir.join("mod.rs");
        let want = sdk_obs_mod(&modules);
        if bless {
            std::fs::write(&path, &want).unwrap();
        }
        assert_eq!(
            std::fs::read_to_string(&path).unwrap_or_default(),
            want,
            "{} {stale}",
            path.display()
        );
        // No view of a task that is no longer built in.
        for e in std::fs::read_dir(&dir).unwrap() {
            let name = e.unwrap().file_name().to_string_lossy().into_owned();
            let stem = name.trim_end_matches(".rs");
            assert!(
                stem == "mod" || modules.iter().any(|m| m == stem),
                "{}/{name} is no built-in task's view: remove it",
                dir.display()
            );
        }
    }

    fn spec() -> TaskSpec {
        TaskSpec {
            name: "toy".into(),
            description: "A toy.".into(),
            obs: vec![
                Field::scalar("x", "m", "position"),
                Field::vec3("v", "m/s", "velocity"),
                Field::quat("q", "orientation"),
                Field::array("j", 2, "rad", "joints"),
            ],
            extra: Vec::new(),
            act_dim: 2,
            act_doc: "a\nb".into(),
            max_episode_steps: 10,
            control_dt: 0.02,
            tps_doc: "none".into(),
        }
    }

    #[test]
    fn layout_offsets_and_widths() {
        let l = spec().layout();
        let offsets: Vec<(&str, usize, usize)> = l
            .fields
            .iter()
            .map(|p| (p.field.name.as_ref(), p.offset, p.field.width))
            .collect();
        assert_eq!(
            offsets,
            vec![
                ("x", 0, 1),
                ("v", 1, 3),
                ("q", 4, 4),
                ("j", 8, 2),
                ("actions", 10, 2)
            ]
        );
        assert_eq!(l.row_width, 12);
        assert_eq!(spec().row_width(), 12);
        assert_eq!(spec().obs_width(), 10);
    }

    #[test]
    fn layout_hash_changes_with_the_layout_only() {
        let a = spec().layout().hash;
        let mut s = spec();
        s.description = "Another description.".into();
        assert_eq!(s.layout().hash, a, "docs do not change the hash");
        s.obs.swap(0, 1);
        assert_ne!(s.layout().hash, a, "order does");
        let mut s = spec();
        s.act_dim = 3;
        assert_ne!(s.layout().hash, a, "action width does");
    }

    #[test]
    fn view_reads_every_field_at_its_offset() {
        let v = spec().obs_view();
        assert!(v.contains("pub q: Quat,"), "{v}");
        assert!(
            v.contains("q: sdkre_sdk::Quat::new(r[4], r[5], r[6], r[7]),"),
            "{v}"
        );
        assert!(v.contains("j: [r[8], r[9]],"), "{v}");
        assert!(v.contains("actions: [r[10], r[11]],"), "{v}");
        assert!(v.contains("const WIDTH: usize = 12;"), "{v}");
        let c = spec().context();
        assert!(c.starts_with("// Task `toy`: A toy."), "{c}");
        // The model sees the struct, not the plumbing that fills it.
        assert!(
            c.contains("pub q: Quat,") && !c.contains("RewardObs"),
            "{c}"
        );
        assert!(
            spec().layout_text().contains("     8     2  array  j"),
            "{}",
            spec().layout_text()
        );
    }
}
