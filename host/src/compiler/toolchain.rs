//! The Rust toolchain candidates are compiled with: the real rustc binary (not a rustup proxy)
//! with the `wasm32-wasip2` target, and cargo, used once to build the SDK (`sdk.rs`).

use std::path::PathBuf;
use std::process::Command;

/// The toolchain or the SDK is not usable: what is wrong and how to fix it.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct SetupError(pub String);

pub(super) fn setup(message: impl Into<String>) -> SetupError {
    SetupError(message.into())
}

/// A Rust toolchain with the `wasm32-wasip2` target.
#[derive(Clone, Debug)]
pub struct Toolchain {
    /// The real rustc binary (not a rustup proxy), run with a clean environment.
    pub rustc: PathBuf,
    /// cargo, used once to build the SDK.
    pub cargo: PathBuf,
    /// rustc's sysroot.
    pub sysroot: PathBuf,
    /// `rustc -vV` output: part of every cache key.
    pub version: String,
}

impl Toolchain {
    /// Finds rustc (`$SDKRE_RUSTC` or `rustc` on PATH) and cargo (`$SDKRE_CARGO` or `cargo`), and
    /// checks that the `wasm32-wasip2` target is installed.
    pub fn discover() -> Result<Toolchain, SetupError> {
        let rustc = std::env::var_os("SDKRE_RUSTC")
            .map(PathBuf::from)
            .unwrap_or_else(|| PathBuf::from("rustc"));
        let cargo = std::env::var_os("SDKRE_CARGO")
            .map(PathBuf::from)
            .unwrap_or_else(|| PathBuf::from("cargo"));
        let run = |args: &[&str]| -> Result<String, SetupError> {
            let out = Command::new(&rustc).args(args).output().map_err(|e| {
                setup(format!(
                    "cannot run `{}`: {e} (is Rust installed? set SDKRE_RUSTC)",
                    rustc.display()
                ))
            })?;
            if !out.status.success() {
                return Err(setup(format!(
                    "`{} {}` failed: {}",
                    rustc.display(),
                    args.join(" "),
                    String::from_utf8_lossy(&out.stderr).trim()
                )));
            }
            Ok(String::from_utf8_lossy(&out.stdout).trim().to_string())
        };
        let sysroot = PathBuf::from(run(&["--print", "sysroot"])?);
        let version = run(&["-vV"])?;
        let target = sysroot.join("lib/rustlib/wasm32-wasip2/lib");
        if !target.is_dir() {
            return Err(setup(
                "the wasm32-wasip2 target is not installed: run `rustup target add wasm32-wasip2`",
            ));
        }
        let real = sysroot.join("bin/rustc");
        let rustc = if real.is_file() { real } else { rustc };
        Ok(Toolchain {
            rustc,
            cargo,
            sysroot,
            version,
        })
    }
}
