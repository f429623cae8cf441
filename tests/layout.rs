//! The house rules of the source tree: no source file over 600 lines in the crates' `src`
//! folders, and wasmtime used only by the sandbox.

use std::path::Path;

use crate::util::root;

fn rust_files(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

#[test]
fn no_source_file_is_over_600_lines_and_only_the_sandbox_uses_wasmtime() {
    let mut files = Vec::new();
    for d in ["host/src", "tasks/src", "guests/sdk/src"] {
        rust_files(&root().join(d), &mut files);
    }
    assert!(files.len() > 50, "found {} files", files.len());
    for f in &files {
        let text = std::fs::read_to_string(f).unwrap();
        let n = text.lines().count();
        assert!(n <= 600, "{} has {n} lines", f.display());
        let in_sandbox = f.starts_with(root().join("host/src/sandbox"));
        if !in_sandbox {
            assert!(
                !text.contains("wasmtime::") && !text.contains("use wasmtime"),
                "{} uses wasmtime outside the sandbox",
                f.display()
            );
        }
    }
}
