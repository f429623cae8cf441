//! Generates the lists that follow the source tree, so adding a built-in task touches no Rust
//! list: `sdk_files.rs` (every file of the reward SDK and the WIT contract, embedded for the
//! SDK build of installed binaries) and `human.rs` (the native build of every human reward of
//! `guests/human/`, task name from the file name: `shadow_hand.rs` is `shadow-hand`'s).

use std::fmt::Write;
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

fn rel(p: &Path, root: &Path) -> String {
    p.strip_prefix(root)
        .expect("under the workspace")
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect::<Vec<_>>()
        .join("/")
}

fn main() {
    let host = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("cargo sets it"));
    let root = host.parent().expect("the workspace").to_path_buf();
    let out = PathBuf::from(std::env::var("OUT_DIR").expect("cargo sets it"));
    for d in ["guests/sdk/src", "wit", "guests/human"] {
        println!("cargo:rerun-if-changed={}", root.join(d).display());
    }
    let mut files = Vec::new();
    walk(&root.join("guests/sdk/src"), &mut files);
    walk(&root.join("wit"), &mut files);
    let mut s = String::from(
        "/// Files of the SDK as embedded in this binary: (path in the workspace, contents).\n\
         pub const SDK_FILES: &[(&str, &str)] = &[\n",
    );
    for f in &files {
        let _ = writeln!(
            s,
            "    ({:?}, include_str!({:?})),",
            rel(f, &root),
            f.display().to_string()
        );
    }
    s.push_str("];\n");
    std::fs::write(out.join("sdk_files.rs"), s).expect("writing sdk_files.rs");

    let mut humans = Vec::new();
    walk(&root.join("guests/human"), &mut humans);
    humans.retain(|p| p.extension().is_some_and(|e| e == "rs"));
    let mut s = String::new();
    let mut list = String::new();
    let mut arms = String::new();
    for f in &humans {
        let module = f
            .file_stem()
            .expect("a file name")
            .to_string_lossy()
            .into_owned();
        let task = module.replace('_', "-");
        let path = f.display().to_string();
        let _ = writeln!(s, "human!({module}, {task:?}, {path:?});");
        let _ = writeln!(list, "    ({module}::TASK, {module}::SOURCE),");
        let _ = writeln!(
            arms,
            "        {task:?} => Box::new(NativeReward::new({module}::compute_reward, units)),"
        );
    }
    let _ = write!(
        s,
        "\n/// (task, source) of every human reward.\npub const SOURCES: &[(&str, &str)] = &[\n{list}];\n\n\
         /// The native build of `task`'s human reward, with its unit names.\n\
         fn native_of(task: &str, units: &[String]) -> Option<Box<dyn RewardFn + Send>> {{\n\
         \x20   Some(match task {{\n{arms}        _ => return None,\n    }})\n}}\n"
    );
    std::fs::write(out.join("human.rs"), s).expect("writing human.rs");
}
