//! Registry credentials from the environment or a Docker-style config file.

use std::path::PathBuf;

use base64::Engine as _;
use base64::engine::general_purpose::STANDARD as B64;
use oci_client::secrets::RegistryAuth;

use super::ShareError;

/// The credentials for `registry` (`host[:port]`), and where they came from.
pub fn for_registry(registry: &str) -> Result<(RegistryAuth, String), ShareError> {
    if let Ok(t) = std::env::var("SDKRE_REGISTRY_TOKEN")
        && !t.is_empty()
    {
        return Ok((RegistryAuth::Bearer(t), "SDKRE_REGISTRY_TOKEN".into()));
    }
    match (
        std::env::var("SDKRE_REGISTRY_USER"),
        std::env::var("SDKRE_REGISTRY_PASSWORD"),
    ) {
        (Ok(u), Ok(p)) if !u.is_empty() => {
            return Ok((RegistryAuth::Basic(u, p), "SDKRE_REGISTRY_USER".into()));
        }
        (Ok(u), Err(_)) if !u.is_empty() => {
            return Err(ShareError::Input(
                "SDKRE_REGISTRY_USER is set but SDKRE_REGISTRY_PASSWORD is not".into(),
            ));
        }
        _ => {}
    }
    let Some(path) = docker_config() else {
        return Ok((RegistryAuth::Anonymous, "anonymous".into()));
    };
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(_) => return Ok((RegistryAuth::Anonymous, "anonymous".into())),
    };
    let bad = |why: String| ShareError::Input(format!("{}: {why}", path.display()));
    let doc: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| bad(format!("not JSON: {e}")))?;
    let Some(entry) = doc.get("auths").and_then(|a| {
        a.get(registry)
            .or_else(|| a.get(format!("https://{registry}")))
            .or_else(|| a.get(format!("http://{registry}")))
    }) else {
        return Ok((RegistryAuth::Anonymous, "anonymous".into()));
    };
    let from = format!("{} (auths.{registry})", path.display());
    if let Some(a) = entry.get("auth").and_then(|a| a.as_str()) {
        let plain = B64
            .decode(a.trim())
            .ok()
            .and_then(|b| String::from_utf8(b).ok())
            .ok_or_else(|| {
                bad(format!(
                    "auths.{registry}.auth is not base64 of user:password"
                ))
            })?;
        let (u, p) = plain
            .split_once(':')
            .ok_or_else(|| bad(format!("auths.{registry}.auth is not user:password")))?;
        return Ok((RegistryAuth::Basic(u.into(), p.into()), from));
    }
    if let (Some(u), Some(p)) = (
        entry.get("username").and_then(|v| v.as_str()),
        entry.get("password").and_then(|v| v.as_str()),
    ) {
        return Ok((RegistryAuth::Basic(u.into(), p.into()), from));
    }
    if let Some(t) = entry.get("registrytoken").and_then(|v| v.as_str()) {
        return Ok((RegistryAuth::Bearer(t.into()), from));
    }
    Ok((RegistryAuth::Anonymous, "anonymous".into()))
}

fn docker_config() -> Option<PathBuf> {
    if let Some(d) = std::env::var_os("DOCKER_CONFIG") {
        return Some(PathBuf::from(d).join("config.json"));
    }
    std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".docker/config.json"))
}
