//! Embeds every file of `models/` (the built-in tasks' task files, models, meshes and the
//! registry `index.toml`) into the crate as `MODEL_FILES`, so a built-in robot is its files and
//! one registry entry, and an installed binary needs no checkout.

use std::path::{Path, PathBuf};

fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("reading {}: {e}", dir.display()))
        .map(|e| e.expect("a directory entry").path())
        .collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            walk(&p, out);
        } else {
            out.push(p);
        }
    }
}

fn main() {
    let root = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("cargo sets it"));
    let models = root.join("models");
    println!("cargo:rerun-if-changed=models");
    let mut files = Vec::new();
    walk(&models, &mut files);
    let mut src = String::from(
        "/// Every file of `tasks/models/`: (path under it, with `/`, and its bytes).\n\
         pub const MODEL_FILES: &[(&str, &[u8])] = &[\n",
    );
    for f in &files {
        let rel = f
            .strip_prefix(&models)
            .expect("under models/")
            .components()
            .map(|c| c.as_os_str().to_string_lossy().into_owned())
            .collect::<Vec<_>>()
            .join("/");
        src.push_str(&format!(
            "    ({rel:?}, include_bytes!({:?})),\n",
            f.display().to_string()
        ));
    }
    src.push_str("];\n");
    let out = PathBuf::from(std::env::var("OUT_DIR").expect("cargo sets it")).join("models.rs");
    std::fs::write(out, src).expect("writing models.rs");
}
