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

/// A source file without its comment lines and its inline `#[cfg(test)]` modules.
fn code_of(text: &str) -> String {
    let mut out = String::new();
    let mut lines = text.lines().peekable();
    while let Some(line) = lines.next() {
        let t = line.trim_start();
        if t == "#[cfg(test)]" && lines.peek().is_some_and(|n| n.contains("mod ")) {
            // A test module: its declaration (`mod tests;`, a test file) or its body.
            if lines.peek().is_some_and(|n| n.trim_end().ends_with(';')) {
                lines.next();
                continue;
            }
            let mut depth = 0i32;
            for l in lines.by_ref() {
                depth += l.matches('{').count() as i32 - l.matches('}').count() as i32;
                if depth <= 0 && l.contains('}') {
                    break;
                }
            }
            continue;
        }
        if t.starts_with("//") {
            continue;
        }
        out.push_str(line);
        out.push('\n');
    }
    out
}

/// The first segment of every path `code` names through `crate::`, grouped imports included
/// (`use crate::{a::X, b::{Y, Z}}` names `a` and `b`).
fn crate_paths(code: &str) -> std::collections::BTreeSet<String> {
    let ident = |s: &str| -> String {
        s.trim_start()
            .chars()
            .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
            .collect()
    };
    let mut names = std::collections::BTreeSet::new();
    let mut rest = code;
    while let Some(i) = rest.find("crate::") {
        rest = &rest[i + "crate::".len()..];
        if let Some(group) = rest.strip_prefix('{') {
            // The top-level items of the group, up to its closing brace.
            let (mut depth, mut item) = (0i32, String::new());
            for c in group.chars() {
                match c {
                    '{' => depth += 1,
                    '}' if depth == 0 => break,
                    '}' => depth -= 1,
                    ',' if depth == 0 => {
                        names.insert(ident(&item));
                        item.clear();
                        continue;
                    }
                    _ => {}
                }
                item.push(c);
            }
            names.insert(ident(&item));
        } else {
            names.insert(ident(rest));
        }
    }
    names.remove("");
    names
}

#[test]
fn grouped_imports_are_seen() {
    let code = code_of(
        "use crate::{evolve::Run, trainer::{a, b},\n    core::kb};\n// crate::report\nlet x = crate::util::f();",
    );
    let names: Vec<String> = crate_paths(&code).into_iter().collect();
    assert_eq!(names, ["core", "evolve", "trainer", "util"]);
}

/// The parts of `host/src` (its top-level folders) and which other parts each one's code names
/// through `crate::PART`, leaving out comments, test files and inline `#[cfg(test)]` modules.
fn part_edges() -> std::collections::BTreeMap<String, std::collections::BTreeSet<String>> {
    let src = root().join("host/src");
    let mut edges = std::collections::BTreeMap::new();
    for e in std::fs::read_dir(&src).unwrap() {
        let dir = e.unwrap().path();
        let part = dir.file_name().unwrap().to_string_lossy().to_string();
        if !dir.is_dir() || part == "bin" {
            continue;
        }
        let mut files = Vec::new();
        rust_files(&dir, &mut files);
        let mut uses = std::collections::BTreeSet::new();
        for f in files {
            let rel = f.strip_prefix(&src).unwrap().to_string_lossy().to_string();
            if rel.ends_with("/tests.rs") || rel.contains("/tests/") {
                continue;
            }
            let code = code_of(&std::fs::read_to_string(&f).unwrap());
            for name in crate_paths(&code) {
                if src.join(&name).is_dir() && name != part {
                    uses.insert(name);
                }
            }
        }
        edges.insert(part, uses);
    }
    edges
}

#[test]
fn only_the_rapier_backend_uses_rapier_and_the_robots_rules_see_only_the_state_view() {
    let src = root().join("tasks/src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let mut backend = 0;
    for f in &files {
        let rel = f
            .strip_prefix(&src)
            .unwrap()
            .to_string_lossy()
            .replace('\\', "/");
        let name = f.file_name().unwrap().to_string_lossy();
        if name.starts_with("tests") {
            continue;
        }
        let code = code_of(&std::fs::read_to_string(f).unwrap());
        if rel.starts_with("rapier/") {
            backend += usize::from(code.contains("rapier3d"));
            continue;
        }
        assert!(
            !code.contains("rapier3d"),
            "tasks/src/{rel} uses rapier3d outside the rapier backend (tasks/src/rapier/)"
        );
        // Observation, drive, goal, success and the rules' step read the neutral state view.
        if [
            "robot/observe.rs",
            "robot/drive.rs",
            "robot/manip.rs",
            "robot/env.rs",
        ]
        .contains(&rel.as_str())
        {
            assert!(
                !crate_paths(&code).contains("rapier"),
                "tasks/src/{rel} names the rapier backend; it reads `robot::Physics` only"
            );
        }
    }
    assert!(
        backend >= 5,
        "the rapier backend's files were not found ({backend})"
    );
}

#[test]
fn the_parts_depend_one_way_with_no_circles() {
    let edges = part_edges();
    for part in [
        "reward",
        "sandbox",
        "compiler",
        "trainer",
        "core",
        "proposers",
        "evolve",
        "share",
    ] {
        assert!(
            edges.contains_key(part),
            "no part {part} in host/src: {edges:?}"
        );
    }
    let uses = |a: &str, b: &str| edges[a].contains(b);
    // The arrows the layout promises.
    assert!(uses("evolve", "proposers") && uses("evolve", "compiler") && uses("evolve", "trainer"));
    assert!(uses("evolve", "core") && uses("compiler", "sandbox"));
    // And the ones it forbids.
    for (a, b) in [
        ("core", "sandbox"),
        ("sandbox", "evolve"),
        ("sandbox", "trainer"),
        ("sandbox", "compiler"),
        ("reward", "sandbox"),
        ("trainer", "evolve"),
        ("core", "evolve"),
        ("compiler", "evolve"),
        ("proposers", "evolve"),
    ] {
        assert!(!uses(a, b), "{a} uses {b}: {edges:?}");
    }
    assert!(
        edges["reward"].is_empty(),
        "the reward contract depends on {:?}",
        edges["reward"]
    );
    // No circle: a depth-first walk never meets a part that is still on its path.
    fn walk<'a>(
        p: &'a str,
        edges: &'a std::collections::BTreeMap<String, std::collections::BTreeSet<String>>,
        path: &mut Vec<&'a str>,
        done: &mut std::collections::BTreeSet<&'a str>,
    ) {
        if let Some(i) = path.iter().position(|q| *q == p) {
            panic!("import circle: {} -> {p}", path[i..].join(" -> "));
        }
        if !done.insert(p) {
            return;
        }
        path.push(p);
        for q in &edges[p] {
            walk(q, edges, path, done);
        }
        path.pop();
    }
    let mut done = std::collections::BTreeSet::new();
    for p in edges.keys() {
        walk(p, &edges, &mut Vec::new(), &mut done);
    }
}

#[test]
fn the_tasks_and_the_guest_sdk_stand_alone() {
    for (krate, not) in [
        ("tasks", ["sdkre", "sdkre-sdk"]),
        ("guests/sdk", ["sdkre", "sdkre-tasks"]),
    ] {
        let manifest: toml::Table = std::fs::read_to_string(root().join(krate).join("Cargo.toml"))
            .unwrap()
            .parse()
            .unwrap();
        // No file of the crate is read from outside it.
        let mut files = Vec::new();
        rust_files(&root().join(krate).join("src"), &mut files);
        for f in &files {
            let text = std::fs::read_to_string(f).unwrap();
            for inc in ["include_str!(\"../", "include_bytes!(\"../"] {
                for (at, _) in text.match_indices(inc) {
                    let path: String = text[at + inc.len() - 3..]
                        .chars()
                        .take_while(|c| *c != '"')
                        .collect();
                    let target = f.parent().unwrap().join(&path);
                    let target = std::fs::canonicalize(&target).unwrap_or(target);
                    assert!(
                        target.starts_with(std::fs::canonicalize(root().join(krate)).unwrap()),
                        "{} reads {path}, outside {krate}",
                        f.display()
                    );
                }
            }
        }
        for table in ["dependencies", "build-dependencies"] {
            let deps = manifest.get(table).and_then(|d| d.as_table());
            for name in not {
                assert!(
                    !deps.is_some_and(|d| d.contains_key(name)),
                    "{krate} depends on {name}"
                );
            }
        }
    }
}
