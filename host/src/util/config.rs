//! Settings files: one loader for every config struct (`TrainConfig`, `EvolveConfig`, ...), TOML
//! by default and JSON for a `.json` path, with the file named in every error.

use std::path::Path;

use serde::de::DeserializeOwned;

/// Why a settings file could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read {path}: {message}")]
    Read {
        /// The file.
        path: String,
        /// The I/O error.
        message: String,
    },
    /// The file is not a valid config of this kind (syntax, an unknown key, a wrong type).
    #[error("{path}: {message}")]
    Invalid {
        /// The file.
        path: String,
        /// The parser's message (TOML's names the line and key).
        message: String,
    },
}

impl ConfigError {
    /// `input` for a file that cannot be read, `config` for one that does not parse.
    pub fn category(&self) -> &'static str {
        match self {
            ConfigError::Read { .. } => "input",
            ConfigError::Invalid { .. } => "config",
        }
    }
}

/// Parses `text` as the config at `path`: JSON when the path ends in `.json`, else TOML.
pub fn parse<T: DeserializeOwned>(text: &str, path: &Path) -> Result<T, ConfigError> {
    let parsed = if path.extension().is_some_and(|e| e == "json") {
        serde_json::from_str(text).map_err(|e| e.to_string())
    } else {
        toml::from_str(text).map_err(|e| e.to_string())
    };
    parsed.map_err(|message| ConfigError::Invalid {
        path: path.display().to_string(),
        message: message.trim_end().to_string(),
    })
}

/// Reads and parses the config file at `path` (see [`parse`]).
pub fn load<T: DeserializeOwned>(path: &Path) -> Result<T, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|e| ConfigError::Read {
        path: path.display().to_string(),
        message: e.to_string(),
    })?;
    parse(&text, path)
}

/// Reads the config file at `path` as a table of whatever keys it sets (TOML, or JSON for a
/// `.json` path), for [`layered`]. A JSON `null` (what a saved config writes for an unset
/// option) leaves the key unset, as TOML, which has no null, would.
pub fn load_table(path: &Path) -> Result<toml::Table, ConfigError> {
    if path.extension().is_none_or(|e| e != "json") {
        return load::<toml::Table>(path);
    }
    fn strip(v: &mut serde_json::Value) {
        match v {
            serde_json::Value::Object(m) => {
                m.retain(|_, x| !x.is_null());
                m.values_mut().for_each(strip);
            }
            serde_json::Value::Array(a) => a.iter_mut().for_each(strip),
            _ => {}
        }
    }
    /// The dotted key of the first integer TOML cannot hold (above 2^63 - 1).
    fn too_large(v: &serde_json::Value, at: &str) -> Option<String> {
        match v {
            serde_json::Value::Object(m) => m.iter().find_map(|(k, x)| {
                too_large(
                    x,
                    &if at.is_empty() {
                        k.clone()
                    } else {
                        format!("{at}.{k}")
                    },
                )
            }),
            serde_json::Value::Array(a) => a.iter().find_map(|x| too_large(x, at)),
            serde_json::Value::Number(n) if n.is_u64() && n.as_i64().is_none() => {
                Some(format!("{at} = {n}"))
            }
            _ => None,
        }
    }
    let mut v: serde_json::Value = load(path)?;
    strip(&mut v);
    if let Some(key) = too_large(&v, "") {
        return Err(ConfigError::Invalid {
            path: path.display().to_string(),
            message: format!("{key} is above the largest integer a setting can hold (2^63 - 1)"),
        });
    }
    serde_json::from_value(v).map_err(|e| ConfigError::Invalid {
        path: path.display().to_string(),
        message: e.to_string(),
    })
}

/// Merges `layer` into `base` key by key: tables merge recursively, any other value replaces.
pub fn merge(base: &mut toml::Table, layer: &toml::Table) {
    for (k, v) in layer {
        match (base.get_mut(k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(l)) => merge(b, l),
            _ => {
                base.insert(k.clone(), v.clone());
            }
        }
    }
}

/// `T`'s defaults overlaid with each `(source, table)` layer in order, later layers winning key
/// by key. Each layer is checked against `T` on its own, so an unknown key or a wrong type is
/// reported with the layer's source.
pub fn layered<T>(layers: &[(String, toml::Table)]) -> Result<T, ConfigError>
where
    T: serde::Serialize + DeserializeOwned + Default,
{
    let mut all = toml::Table::try_from(T::default()).expect("defaults serialise to a table");
    let check = |source: &str, t: toml::Table| {
        T::deserialize(toml::Value::Table(t)).map_err(|e| ConfigError::Invalid {
            path: source.to_string(),
            message: e.to_string().trim_end().to_string(),
        })
    };
    for (source, layer) in layers {
        let mut alone = toml::Table::try_from(T::default()).expect("defaults serialise");
        merge(&mut alone, layer);
        check(source, alone)?;
        merge(&mut all, layer);
    }
    check("the merged settings", all)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, PartialEq, serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    struct C {
        a: u32,
    }

    #[test]
    fn toml_and_json_by_extension_with_the_file_in_errors() {
        assert_eq!(
            parse::<C>("a = 3", Path::new("x.toml")).unwrap(),
            C { a: 3 }
        );
        assert_eq!(
            parse::<C>("{\"a\": 4}", Path::new("x.json")).unwrap(),
            C { a: 4 }
        );
        let e = parse::<C>("b = 1", Path::new("run.toml")).unwrap_err();
        assert_eq!(e.category(), "config");
        assert!(e.to_string().starts_with("run.toml: "), "{e}");
        assert!(e.to_string().contains("unknown field `b`"), "{e}");
        let e = load::<C>(Path::new("/nonexistent/run.toml")).unwrap_err();
        assert_eq!(e.category(), "input");
    }

    #[derive(Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
    #[serde(deny_unknown_fields, default)]
    struct Outer {
        a: u32,
        b: u32,
        inner: Inner,
    }

    #[derive(Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
    #[serde(deny_unknown_fields, default)]
    struct Inner {
        x: u32,
        y: u32,
    }

    #[test]
    fn layers_merge_key_by_key_and_a_bad_layer_is_named() {
        let t = |s: &str| toml::from_str::<toml::Table>(s).unwrap();
        let layers = vec![
            ("task".to_string(), t("a = 1\nb = 2\n[inner]\nx = 3\ny = 4")),
            ("user".to_string(), t("b = 5\n[inner]\ny = 6")),
        ];
        let o: Outer = layered(&layers).unwrap();
        assert_eq!(
            o,
            Outer {
                a: 1,
                b: 5,
                inner: Inner { x: 3, y: 6 }
            }
        );
        let bad = vec![
            ("task".to_string(), t("a = 1")),
            ("my.toml".to_string(), t("[inner]\nz = 1")),
        ];
        let e = layered::<Outer>(&bad).unwrap_err().to_string();
        assert!(e.starts_with("my.toml: ") && e.contains("`z`"), "{e}");
    }

    #[test]
    fn a_saved_json_config_with_nulls_loads_as_a_layer() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("saved.json");
        std::fs::write(
            &p,
            r#"{"a": 7, "inner": {"x": null, "y": 2}, "gone": null}"#,
        )
        .unwrap();
        let t = load_table(&p).unwrap();
        assert!(!t.contains_key("gone"));
        let o: Outer = layered(&[("saved".to_string(), t)]).unwrap();
        assert_eq!(
            o,
            Outer {
                a: 7,
                b: 0,
                inner: Inner { x: 0, y: 2 }
            }
        );
        std::fs::write(&p, r#"{"inner": {"y": 14958126180296546044}}"#).unwrap();
        let e = load_table(&p).unwrap_err().to_string();
        assert!(e.contains("inner.y = 14958126180296546044 is above"), "{e}");
    }
}
