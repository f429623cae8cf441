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
}
