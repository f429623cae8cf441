//! What every simulator's `[[obs]]` and `[[extra]]` fields share: names that make a valid,
//! unique Rust field of `Obs`, and a kind that fits the field's width.

use std::collections::HashSet;

use super::TaskFileError;
use super::lines::Lines;
use super::names::valid_field_name;
use crate::spec::FieldKind;

/// The names a file's fields have taken so far.
#[derive(Default)]
pub struct FieldNames {
    seen: HashSet<String>,
}

impl FieldNames {
    /// Takes `name` for a field: refused when it is no field name or already taken.
    pub fn take(&mut self, l: &Lines<'_>, name: &str) -> Result<(), TaskFileError> {
        if !valid_field_name(name) {
            return Err(l.at(
                l.of(name),
                format!(
                    "field `{name}`: a field name is a lower-case Rust identifier that Rust does \
                     not reserve (not a keyword, not `_`, not `actions`)"
                ),
            ));
        }
        if !self.seen.insert(name.to_string()) {
            return Err(l.at(l.of(name), format!("field `{name}` is defined twice")));
        }
        Ok(())
    }
}

/// A field's kind as written (`scalar`, `vec3`, `quat`, `array`; by default `scalar` for one
/// value, else `array`), checked against its width.
pub fn kind_of(
    l: &Lines<'_>,
    name: &str,
    kind: Option<&str>,
    width: usize,
) -> Result<FieldKind, TaskFileError> {
    let k = match kind {
        None if width == 1 => FieldKind::Scalar,
        None | Some("array") => FieldKind::Array,
        Some("scalar") => FieldKind::Scalar,
        Some("vec3") => FieldKind::Vec3,
        Some("quat") => FieldKind::Quat,
        Some(k) => {
            return Err(l.at(
                l.of(k),
                format!("field `{name}`: kind = \"{k}\" is not one of scalar, vec3, quat, array"),
            ));
        }
    };
    let fits = match k {
        FieldKind::Scalar => width == 1,
        FieldKind::Vec3 => width == 3,
        FieldKind::Quat => width == 4,
        FieldKind::Array => width >= 1,
    };
    if !fits {
        return Err(l.at(
            l.of(name),
            format!("field `{name}`: a {k:?} has the wrong number of values ({width})"),
        ));
    }
    Ok(k)
}
