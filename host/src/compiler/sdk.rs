//! The reward SDK prebuilt for the toolchain: built once per (rustc version, SDK source) into
//! the cache directory with cargo. Its sources are embedded in this binary, so an installed
//! `sdkre` needs no checkout. Candidates are then compiled by calling rustc directly against the
//! prebuilt rlib: no cargo, no build scripts and no proc macros of the candidate's choosing.

use std::path::{Path, PathBuf};
use std::process::Command;

use super::toolchain::{SetupError, Toolchain, setup};
use crate::util::hash::sha256_hex;

/// The wit-bindgen the SDK is built with; must match the root `Cargo.toml` (a test checks).
pub const WIT_BINDGEN_REQ: &str = "=0.57.1";

// SDK_FILES: every file of `guests/sdk/src` and `wit/`, listed by the build script.
include!(concat!(env!("OUT_DIR"), "/sdk_files.rs"));

const WORKSPACE_LOCK: &str = include_str!("../../../Cargo.lock");

/// The prebuilt SDK a candidate links against.
#[derive(Clone, Debug)]
pub struct Sdk {
    /// `libsdkre_sdk-*.rlib` for wasm32-wasip2.
    pub rlib: PathBuf,
    /// Directories holding its dependencies (`-L dependency=`).
    pub dep_dirs: Vec<PathBuf>,
    /// Hash of (toolchain, SDK sources): part of every component cache key.
    pub key: String,
    /// Where the SDK sources were written (remapped away in artefacts).
    pub root: PathBuf,
}

/// The cache key of the SDK for a toolchain.
pub fn sdk_key(tc: &Toolchain) -> String {
    let mut parts: Vec<&[u8]> = vec![
        b"sdkre-sdk-v1",
        tc.version.as_bytes(),
        WIT_BINDGEN_REQ.as_bytes(),
        WORKSPACE_LOCK.as_bytes(),
    ];
    for (path, text) in SDK_FILES {
        parts.push(path.as_bytes());
        parts.push(text.as_bytes());
    }
    sha256_hex(&parts)
}

fn sdk_manifest() -> String {
    format!(
        r#"[package]
name = "sdkre-sdk"
version = "{version}"
edition = "2024"
rust-version = "1.95"
publish = false

[lib]
name = "sdkre_sdk"
path = "src/lib.rs"

[target.'cfg(target_arch = "wasm32")'.dependencies]
wit-bindgen = {{ version = "{WIT_BINDGEN_REQ}", default-features = false, features = ["macros", "realloc", "std"] }}

[workspace]
"#,
        version = env!("CARGO_PKG_VERSION")
    )
}

/// The SDK prebuilt for `tc` under `cache/sdk/<key>`, building it with cargo on first use. Safe
/// against concurrent callers (a file lock serialises builders; the finished marker is written
/// last, atomically).
pub fn ensure_sdk(tc: &Toolchain, cache: &Path) -> Result<Sdk, SetupError> {
    let key = sdk_key(tc);
    let root = cache.join("sdk").join(&key);
    let marker = root.join("sdk.json");
    if let Some(sdk) = read_marker(&marker, &key, &root) {
        return Ok(sdk);
    }
    std::fs::create_dir_all(&root)
        .map_err(|e| setup(format!("cannot create {}: {e}", root.display())))?;
    let lock = std::fs::File::create(root.join(".lock"))
        .map_err(|e| setup(format!("cannot lock the SDK cache: {e}")))?;
    lock.lock()
        .map_err(|e| setup(format!("cannot lock the SDK cache: {e}")))?;
    if let Some(sdk) = read_marker(&marker, &key, &root) {
        return Ok(sdk);
    }
    for (path, text) in SDK_FILES {
        let p = root.join(path);
        if let Some(d) = p.parent() {
            std::fs::create_dir_all(d).map_err(|e| setup(format!("writing the SDK: {e}")))?;
        }
        std::fs::write(&p, text).map_err(|e| setup(format!("writing {}: {e}", p.display())))?;
    }
    let crate_dir = root.join("guests/sdk");
    std::fs::write(crate_dir.join("Cargo.toml"), sdk_manifest())
        .map_err(|e| setup(format!("writing the SDK manifest: {e}")))?;
    std::fs::write(crate_dir.join("Cargo.lock"), WORKSPACE_LOCK)
        .map_err(|e| setup(format!("writing the SDK lock file: {e}")))?;
    let target_dir = root.join("target");
    let mut cmd = Command::new(&tc.cargo);
    cmd.args([
        "build",
        "--release",
        "--quiet",
        "--target",
        "wasm32-wasip2",
        "--manifest-path",
    ])
    .arg(crate_dir.join("Cargo.toml"))
    .arg("--target-dir")
    .arg(&target_dir)
    .env("RUSTC", &tc.rustc)
    .env(
        "RUSTFLAGS",
        format!("--remap-path-prefix={}=/sdkre-sdk", root.display()),
    )
    .env("CARGO_TERM_COLOR", "never");
    for var in [
        "CARGO_TARGET_DIR",
        "CARGO_ENCODED_RUSTFLAGS",
        "RUSTC_WRAPPER",
        "RUSTC_WORKSPACE_WRAPPER",
        "CARGO_BUILD_TARGET",
        "RUSTDOCFLAGS",
    ] {
        cmd.env_remove(var);
    }
    let out = cmd
        .output()
        .map_err(|e| setup(format!("cannot run `{}`: {e}", tc.cargo.display())))?;
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        let tail: Vec<&str> = err
            .lines()
            .rev()
            .take(15)
            .collect::<Vec<_>>()
            .into_iter()
            .rev()
            .collect();
        return Err(setup(format!(
            "building the reward SDK with cargo failed:\n{}",
            tail.join("\n")
        )));
    }
    let deps = target_dir.join("wasm32-wasip2/release/deps");
    let rlib = std::fs::read_dir(&deps)
        .map_err(|e| setup(format!("reading {}: {e}", deps.display())))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .find(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("libsdkre_sdk-") && n.ends_with(".rlib"))
        })
        .ok_or_else(|| setup("the SDK build produced no rlib"))?;
    let sdk = Sdk {
        rlib,
        dep_dirs: vec![deps, target_dir.join("release/deps")],
        key: key.clone(),
        root: root.clone(),
    };
    let json = serde_json::json!({ "key": key, "rlib": sdk.rlib, "dep_dirs": sdk.dep_dirs });
    crate::util::atomic::write(&marker, json.to_string().as_bytes())
        .map_err(|e| setup(format!("writing the SDK marker: {e}")))?;
    Ok(sdk)
}

fn read_marker(marker: &Path, key: &str, root: &Path) -> Option<Sdk> {
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(marker).ok()?).ok()?;
    if v["key"] != key {
        return None;
    }
    let rlib = PathBuf::from(v["rlib"].as_str()?);
    let dep_dirs: Vec<PathBuf> = v["dep_dirs"]
        .as_array()?
        .iter()
        .filter_map(|d| d.as_str().map(PathBuf::from))
        .collect();
    rlib.is_file().then(|| Sdk {
        rlib,
        dep_dirs,
        key: key.to_string(),
        root: root.to_path_buf(),
    })
}

/// The cache directory: `$SDKRE_CACHE`, else `$XDG_CACHE_HOME/sdkre`, else `~/.cache/sdkre`.
pub fn default_cache_dir() -> PathBuf {
    if let Some(d) = std::env::var_os("SDKRE_CACHE") {
        return PathBuf::from(d);
    }
    if let Some(d) = std::env::var_os("XDG_CACHE_HOME") {
        return PathBuf::from(d).join("sdkre");
    }
    if let Some(h) = std::env::var_os("HOME") {
        return PathBuf::from(h).join(".cache/sdkre");
    }
    std::env::temp_dir().join("sdkre-cache")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_sdk_source_file_is_embedded() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let mut on_disk = Vec::new();
        let mut stack = vec![root.join("guests/sdk/src"), root.join("wit")];
        while let Some(d) = stack.pop() {
            for e in std::fs::read_dir(&d).unwrap() {
                let p = e.unwrap().path();
                if p.is_dir() {
                    stack.push(p);
                } else {
                    on_disk.push(
                        p.strip_prefix(&root)
                            .unwrap()
                            .to_string_lossy()
                            .into_owned(),
                    );
                }
            }
        }
        on_disk.sort();
        let mut embedded: Vec<String> = SDK_FILES.iter().map(|(p, _)| p.to_string()).collect();
        embedded.sort();
        assert_eq!(
            on_disk, embedded,
            "SDK_FILES must list every file of guests/sdk/src and wit/"
        );
    }

    #[test]
    fn wit_bindgen_pin_matches_the_workspace() {
        let root =
            std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../Cargo.toml"))
                .unwrap();
        assert!(
            root.contains(&format!("wit-bindgen = {{ version = \"{WIT_BINDGEN_REQ}\"")),
            "pin differs from Cargo.toml"
        );
    }
}
