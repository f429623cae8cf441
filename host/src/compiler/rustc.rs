//! One rustc run: the candidate and its glue written into a fresh private directory, the real
//! rustc binary started in the jail with a clean environment against the prebuilt SDK, and its
//! outcome turned into a component or a [`CompileError`].

use std::process::Command;
use std::time::Duration;

use super::diagnostics::condense;
use super::jail::{JailLimits, JailOutcome};
use super::{CompileError, Compiler};

/// Flags every candidate is compiled with (part of the cache key).
pub const RUSTC_FLAGS: &[&str] = &[
    "--edition=2024",
    "--crate-type=cdylib",
    "--crate-name=reward",
    "--target=wasm32-wasip2",
    "-Copt-level=2",
    "-Ccodegen-units=1",
    "-Cdebuginfo=0",
    "-Cstrip=debuginfo",
    "-Ctarget-feature=+simd128",
    "-Awarnings",
    "--error-format=json",
];

impl Compiler {
    pub(super) fn run_rustc(&self, source: &str, glue: &str) -> Result<Vec<u8>, CompileError> {
        // The candidate keeps its own line numbers: the imports it sees are appended, not prepended.
        let candidate = format!(
            "{source}\n#[allow(unused_imports)]\nuse super::Obs;\n#[allow(unused_imports)]\nuse sdkre_sdk::prelude::*;\n"
        );
        self.rustc_in_tmp(&[("candidate.rs", &candidate), ("glue.rs", glue)], source)
    }

    /// Writes `files` into a fresh private directory and runs rustc on its `glue.rs`; `source` is
    /// what diagnostics quote lines from.
    pub(super) fn rustc_in_tmp(
        &self,
        files: &[(&str, &str)],
        source: &str,
    ) -> Result<Vec<u8>, CompileError> {
        let tmp_root = self
            .options
            .build_dir
            .clone()
            .unwrap_or_else(|| self.cache.join("tmp"));
        std::fs::create_dir_all(&tmp_root)
            .map_err(|e| CompileError::Io(format!("creating {}: {e}", tmp_root.display())))?;
        let tmp = tempfile::Builder::new()
            .prefix("build-")
            .tempdir_in(&tmp_root)
            .map_err(|e| CompileError::Io(format!("creating a build directory: {e}")))?;
        let write = |name: &str, text: &str| {
            std::fs::write(tmp.path().join(name), text)
                .map_err(|e| CompileError::Io(format!("writing {name}: {e}")))
        };
        for (name, text) in files {
            write(name, text)?;
        }
        let out = tmp.path().join("reward.wasm");
        let mut cmd = Command::new(&self.toolchain.rustc);
        cmd.env_clear()
            .env("TMPDIR", tmp.path())
            .current_dir(tmp.path())
            .args(RUSTC_FLAGS)
            .arg(format!(
                "--remap-path-prefix={}=/candidate",
                tmp.path().display()
            ))
            .arg(format!(
                "--remap-path-prefix={}=/sdkre-sdk",
                self.sdk.root.display()
            ))
            .arg("--extern")
            .arg(format!("sdkre_sdk={}", self.sdk.rlib.display()));
        for d in &self.sdk.dep_dirs {
            cmd.arg("-L").arg(format!("dependency={}", d.display()));
        }
        cmd.arg("glue.rs").arg("-o").arg(&out);
        let limits = JailLimits {
            timeout: Duration::from_secs(self.options.timeout_secs),
            memory_bytes: self.options.memory_bytes,
            file_bytes: self.options.max_output_bytes,
            output_bytes: 1 << 20,
        };
        let outcome = crate::compiler::jail::run(cmd, limits).map_err(|e| CompileError::Setup {
            message: format!(
                "cannot run rustc at {}: {e}",
                self.toolchain.rustc.display()
            ),
        })?;
        match outcome {
            JailOutcome::TimedOut => Err(CompileError::Timeout {
                secs: self.options.timeout_secs,
            }),
            JailOutcome::Exited { code: Some(0), .. } => std::fs::read(&out)
                .map_err(|e| CompileError::Io(format!("reading the compiled component: {e}"))),
            JailOutcome::Exited {
                code,
                signal,
                stderr,
                ..
            } => {
                let text = String::from_utf8_lossy(&stderr);
                let diagnostics = condense(&text, source);
                if let Some(sig) = signal {
                    return Err(CompileError::Resource {
                        message: format!("rustc was killed by signal {sig} ({})", signal_name(sig)),
                    });
                }
                if diagnostics.is_empty() {
                    let oom =
                        text.contains("memory allocation of") || text.contains("out of memory");
                    let message = if oom {
                        "rustc ran out of memory".to_string()
                    } else {
                        format!(
                            "rustc exited with status {} and no error message",
                            code.unwrap_or(-1)
                        )
                    };
                    return Err(CompileError::Resource { message });
                }
                Err(CompileError::Rustc {
                    diagnostics,
                    fixes: super::diagnostics::fixes(&text, source),
                })
            }
        }
    }
}

fn signal_name(sig: i32) -> &'static str {
    match sig {
        libc::SIGKILL => "killed, probably the memory or time cap",
        libc::SIGXCPU => "CPU time limit",
        libc::SIGXFSZ => "output file size limit",
        libc::SIGSEGV => "segmentation fault, probably the memory cap",
        libc::SIGABRT => "aborted, probably out of memory",
        _ => "signal",
    }
}
