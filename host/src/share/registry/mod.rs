//! Units shared through an OCI registry, signed (`sdkre kb push`, `kb pull`, `kb list REPO`).
//!
//! A unit is one OCI image manifest in the way WebAssembly components travel through registries:
//! its one layer is the component (`application/wasm`), its config blob the unit's sdkre manifest
//! ([`UNIT_CONFIG_MEDIA_TYPE`], the same JSON `kb export-unit` writes beside a component), and
//! annotations repeat the name, task, layout hash and score for registry browsers. A signature is
//! a second manifest under the sibling tag `sha256-<manifest digest>.sig` (the convention
//! cosign-style tools use): its one layer is the signed payload ([`sign::Payload`]), its
//! annotations the ed25519 signature and the public key. Pulling checks, in order: the manifest's
//! digest against its bytes (and against a digest given in the reference), the signature against
//! the trust file, every blob against its digest, the sdkre manifest's hashes against the
//! component and the snippet; `kb pull` then loads the component through the sandbox's checks and
//! the task's layout before anything enters a knowledge base.
//!
//! Transport: oci-client on reqwest; HTTPS unless the registry is on loopback (then `--tls` asks
//! for it) or `--plain-http` is given, with a lab's own certificate authorities from
//! `SDKRE_REGISTRY_CA` beside the built-in roots; connect and read timeouts ([`Remote::timeout`], `SDKRE_REGISTRY_TIMEOUT` seconds) and
//! an overall bound per operation, so a registry that is down or silent is an `error[registry]`,
//! never a hang. Credentials: `SDKRE_REGISTRY_TOKEN` (bearer), `SDKRE_REGISTRY_USER` with
//! `SDKRE_REGISTRY_PASSWORD` (basic), else the registry's entry in a Docker-style config file
//! (`$DOCKER_CONFIG/config.json` or `~/.docker/config.json`), else anonymous.

mod auth;
mod import;
mod oci;
pub mod sign;

use std::time::Duration;

pub use import::{Imported, PullOptions, pull_into_kb};
pub use oci::{Pulled, Pushed, TagInfo, pull, push, tags};

use super::UnitError;

/// The config blob's media type: the unit's sdkre manifest.
pub const UNIT_CONFIG_MEDIA_TYPE: &str = "application/vnd.sdkre.unit.v1+json";
/// The component layer's media type.
pub const WASM_MEDIA_TYPE: &str = "application/wasm";
/// The signature layer's media type.
pub const SIGNATURE_MEDIA_TYPE: &str = "application/vnd.sdkre.signature.v1+json";

/// The WIT world a unit component exports (`wit/reward.wit`), named in its annotations.
pub const UNIT_WORLD: &str = "sdkre:reward/unit@0.1.0";

/// Refuses a unit whose annotations name another WIT world than this sdkre runs.
pub fn check_world(
    annotations: Option<&std::collections::BTreeMap<String, String>>,
    reference: &str,
) -> Result<(), ShareError> {
    match annotations.and_then(|a| a.get("dev.sdkre.unit.world")) {
        Some(w) if w != UNIT_WORLD => Err(ShareError::Layout(format!(
            "{reference} is a component of the WIT world `{w}`; this sdkre runs `{UNIT_WORLD}`"
        ))),
        _ => Ok(()),
    }
}

/// Why sharing through a registry failed.
#[derive(Debug, thiserror::Error)]
pub enum ShareError {
    /// The registry could not be reached, refused the request, or has no such tag.
    #[error("{0}")]
    Registry(String),
    /// Unsigned, signed by an untrusted key, or changed on the way.
    #[error("{0}")]
    Trust(String),
    /// The unit is for another task or another layout of its task.
    #[error("{0}")]
    Layout(String),
    /// The unit itself was refused (hashes, the sandbox's load checks).
    #[error(transparent)]
    Unit(#[from] UnitError),
    /// A local file could not be read or written.
    #[error("{0}")]
    Io(String),
    /// A reference, key name or argument means nothing.
    #[error("{0}")]
    Input(String),
}

impl ShareError {
    /// The `error[CATEGORY]` name.
    pub fn category(&self) -> &'static str {
        match self {
            ShareError::Registry(_) => "registry",
            ShareError::Trust(_) => "trust",
            ShareError::Layout(_) => "layout",
            ShareError::Unit(u) => u.category(),
            ShareError::Io(_) => "io",
            ShareError::Input(_) => "input",
        }
    }
}

/// How to reach a registry.
#[derive(Clone, Debug)]
pub struct Remote {
    /// Plain HTTP to a registry that is not on loopback.
    pub plain_http: bool,
    /// HTTPS to a loopback registry too (which otherwise gets plain HTTP).
    pub tls: bool,
    /// A PEM file of certificate authorities to trust beside the built-in roots (a lab's own
    /// CA; `SDKRE_REGISTRY_CA`).
    pub ca_file: Option<std::path::PathBuf>,
    /// Connect and read timeout; each operation is bounded by eight of them.
    pub timeout: Duration,
}

impl Default for Remote {
    fn default() -> Remote {
        let secs = std::env::var("SDKRE_REGISTRY_TIMEOUT")
            .ok()
            .and_then(|s| s.parse::<f64>().ok())
            .filter(|s| *s > 0.0)
            .unwrap_or(20.0);
        Remote {
            plain_http: false,
            tls: false,
            ca_file: std::env::var_os("SDKRE_REGISTRY_CA").map(Into::into),
            timeout: Duration::from_secs_f64(secs),
        }
    }
}

/// Whether a registry host (`host[:port]`) is on loopback.
pub fn is_loopback(registry: &str) -> bool {
    let host = if let Some(rest) = registry.strip_prefix('[') {
        rest.split(']').next().unwrap_or(rest)
    } else {
        registry.rsplit_once(':').map_or(registry, |(h, _)| h)
    };
    host == "localhost"
        || host
            .parse::<std::net::IpAddr>()
            .is_ok_and(|ip| ip.is_loopback())
}

/// Parses `registry/repo:tag` (or `@sha256:…`); a reference must name its registry.
pub fn parse_reference(s: &str) -> Result<oci_client::Reference, ShareError> {
    let bad = |why: &str| {
        ShareError::Input(format!(
            "`{s}` is not a unit reference ({why}); write REGISTRY/REPO:TAG, e.g. 127.0.0.1:5000/units/upright:v1"
        ))
    };
    let first = s.split('/').next().unwrap_or("");
    if !s.contains('/') || !(first.contains('.') || first.contains(':') || first == "localhost") {
        return Err(bad("no registry host before the first `/`"));
    }
    s.parse::<oci_client::Reference>()
        .map_err(|e| bad(&e.to_string()))
}

/// Parses `registry/repo` (a tag, if given, is dropped).
pub fn parse_repository(s: &str) -> Result<oci_client::Reference, ShareError> {
    let r = parse_reference(s)?;
    Ok(oci_client::Reference::with_tag(
        r.registry().into(),
        r.repository().into(),
        "latest".into(),
    ))
}

/// The tag a unit gets in `kb push-all`: `TASK.NAME.HASH12` with what a tag cannot hold replaced.
pub fn unit_tag(task: &str, name: &str, hash: &str) -> String {
    let clean = |s: &str| -> String {
        s.chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || c == '_' || c == '-' {
                    c
                } else {
                    '-'
                }
            })
            .collect()
    };
    let mut t = format!(
        "{}.{}.{}",
        clean(task),
        clean(name),
        &hash[..hash.len().min(12)]
    );
    t.truncate(128);
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn loopback_registries_are_recognised() {
        for r in [
            "127.0.0.1:5000",
            "localhost:5000",
            "[::1]:5000",
            "127.0.0.2",
            "localhost",
        ] {
            assert!(is_loopback(r), "{r}");
        }
        for r in [
            "registry.lab.org:5000",
            "10.0.0.1:5000",
            "ghcr.io",
            "[2001:db8::1]:443",
        ] {
            assert!(!is_loopback(r), "{r}");
        }
    }

    #[test]
    fn a_reference_names_its_registry() {
        let r = parse_reference("127.0.0.1:5000/units/upright:v1").unwrap();
        assert_eq!(
            (r.registry(), r.repository(), r.tag()),
            ("127.0.0.1:5000", "units/upright", Some("v1"))
        );
        for bad in [
            "upright:v1",
            "units/upright:v1",
            "127.0.0.1:5000/Units/UP:v1",
        ] {
            let e = parse_reference(bad).unwrap_err();
            assert_eq!(e.category(), "input", "{bad}");
        }
        assert_eq!(
            unit_tag("shadow-hand", "goal_dist", "0123456789abcdef"),
            "shadow-hand.goal_dist.0123456789ab"
        );
        assert_eq!(
            unit_tag("tasks/my arm.toml", "u", "ab"),
            "tasks-my-arm-toml.u.ab"
        );
    }

    #[test]
    fn a_unit_of_another_world_is_refused() {
        let mut a = std::collections::BTreeMap::new();
        assert!(check_world(Some(&a), "r").is_ok());
        a.insert("dev.sdkre.unit.world".to_string(), UNIT_WORLD.to_string());
        assert!(check_world(Some(&a), "r").is_ok());
        a.insert(
            "dev.sdkre.unit.world".to_string(),
            "sdkre:reward/unit@0.2.0".into(),
        );
        let e = check_world(Some(&a), "r").unwrap_err();
        assert_eq!(e.category(), "layout");
        assert!(e.to_string().contains("sdkre:reward/unit@0.2.0"), "{e}");
        // The name follows the contract's package and version.
        let wit = include_str!("../../../../wit/reward.wit");
        let (pkg, version) = UNIT_WORLD.split_once("/unit@").unwrap();
        assert!(
            wit.contains(&format!("package {pkg}@{version};")),
            "{UNIT_WORLD}"
        );
        assert!(wit.contains("world unit {"));
    }
}
