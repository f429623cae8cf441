//! The reward compiler on hostile and broken sources: every rule refused with its name, rustc
//! contained, diagnostics in the candidate's lines, and caching.

use std::time::Duration;

use sdkre::compiler::{CompileError, CompileOptions, Compiler};

use crate::util::{cache, compiler, expectation, fixture, root, target};

#[test]
fn every_hostile_source_is_refused_or_contained() {
    // A tight timeout so a const-evaluation bomb costs seconds, not a minute; build directories
    // of its own, so other tests compiling at the same time do not show up below.
    let builds = tempfile::tempdir().unwrap();
    let quick = Compiler::with_cache(
        &cache(),
        CompileOptions {
            timeout_secs: 8,
            build_dir: Some(builds.path().to_path_buf()),
            ..CompileOptions::default()
        },
    )
    .unwrap();
    let passwd = std::fs::read_to_string("/etc/passwd").unwrap_or_default();
    let secret_line = passwd.lines().next().unwrap_or("root:x:0:0").to_string();
    let dir = root().join("guests/examples/sources");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        let text = std::fs::read_to_string(&path).unwrap();
        let want = expectation(&text);
        let err = quick.compile(&text, &target("cart-pole")).expect_err(&name);
        let shown = format!("{err} {err:?}");
        assert!(
            !shown.contains(&secret_line),
            "{name}: host file content in the error"
        );
        if let Some(rule) = want.strip_prefix("reject ") {
            match &err {
                CompileError::Rejected(r) => {
                    let rules: Vec<&str> = r.violations.iter().map(|v| v.rule).collect();
                    assert!(
                        rules.contains(&rule),
                        "{name}: expected rule {rule}, got {rules:?}"
                    );
                    assert!(
                        r.violations
                            .iter()
                            .all(|v| v.line >= 1 && !v.hint.is_empty())
                    );
                }
                other => panic!("{name}: expected a rejection, got {other}"),
            }
        } else {
            assert_eq!(want, "compile", "{name}");
            assert_eq!(err.category(), "compile", "{name}: {err}");
        }
        n += 1;
    }
    assert!(n >= 15, "only {n} hostile sources");
    // No rustc (or linker) outlives its compile, and no build directory is left behind.
    let tmp = builds.path().to_path_buf();
    let leftovers: Vec<_> = std::fs::read_dir(&tmp)
        .map(|d| d.filter_map(|e| e.ok()).collect())
        .unwrap_or_default();
    assert!(
        leftovers.is_empty(),
        "build directories left: {leftovers:?}"
    );
    for p in std::fs::read_dir("/proc").unwrap().filter_map(|e| e.ok()) {
        if let Ok(cmd) = std::fs::read(p.path().join("cmdline")) {
            let cmd = String::from_utf8_lossy(&cmd);
            assert!(
                !(cmd.contains("rustc") && cmd.contains(&*tmp.to_string_lossy())),
                "still running: {cmd}"
            );
        }
    }
}

#[test]
fn no_artefact_holds_host_file_content() {
    // The hostile sources try to read /etc/passwd at compile time; compile each (all fail) and a
    // reward of this test's own (it succeeds, so at least one artefact is new), then no
    // artefact in the cache, the new ones included, holds the file's first line.
    let passwd = std::fs::read_to_string("/etc/passwd").expect("/etc/passwd, the secret probed");
    let line = passwd
        .lines()
        .next()
        .expect("a line in /etc/passwd")
        .to_string();
    let listed = || -> std::collections::BTreeSet<std::path::PathBuf> {
        ["components", "cwasm"]
            .iter()
            .flat_map(|d| std::fs::read_dir(cache().join(d)).into_iter().flatten())
            .filter_map(|e| e.ok().map(|e| e.path()))
            .collect()
    };
    let dir = root().join("guests/examples/sources");
    for entry in std::fs::read_dir(&dir).unwrap() {
        let text = std::fs::read_to_string(entry.unwrap().path()).unwrap();
        let _ = compiler().compile(&text, &target("cart-pole"));
    }
    let before = listed();
    let nonce = format!("{:x}", std::process::id() as u64 ^ 0x5eed);
    let own = format!(
        "pub fn compute_reward(o: &Obs) -> (f32, RewDict) {{\n    let probe_{nonce} = -o.pole_angle.abs();\n    (probe_{nonce}, rew_dict! {{ \"probe_{nonce}\" => probe_{nonce} }})\n}}\n"
    );
    let c = compiler()
        .compile(&own, &target("cart-pole"))
        .expect("compiles");
    let after = listed();
    assert!(
        c.cached || after.len() > before.len(),
        "this test's own compile left no artefact to check"
    );
    assert!(!after.is_empty(), "no artefact to check");
    for path in after {
        let bytes = std::fs::read(&path).unwrap();
        assert!(
            !bytes.windows(line.len()).any(|w| w == line.as_bytes()),
            "{path:?} holds a line of /etc/passwd"
        );
    }
}

#[test]
fn rustc_errors_point_at_the_candidates_own_lines() {
    let src = "pub fn compute_reward(o: &Obs) -> (f32, RewDict) {\n    let x: f32 = 1.0f64;\n    let y = o.no_such_field;\n    (x, rew_dict! { \"x\" => x })\n}\n";
    let e = compiler().compile(src, &target("cart-pole")).unwrap_err();
    assert_eq!(e.category(), "compile");
    let text = e.to_string();
    assert!(text.contains("at line 2:"), "{text}");
    assert!(
        text.contains("at line 3:") && text.contains("no_such_field"),
        "{text}"
    );
    assert!(!text.contains("glue.rs"), "{text}");
}

#[test]
fn a_unit_value_of_the_wrong_type_is_reported() {
    let src = "pub fn compute_reward(o: &Obs) -> (f32, RewDict) {\n    let n = 3usize;\n    (o.cart_pos, rew_dict! { \"count\" => n })\n}\n";
    let text = compiler()
        .compile(src, &target("cart-pole"))
        .unwrap_err()
        .to_string();
    assert!(text.contains("line 3"), "{text}");
}

#[test]
fn replies_are_unwrapped_and_empty_ones_explained() {
    let reply = format!(
        "Here is my reward:\n```rust\n{}```\nIt rewards uprightness.",
        sdkre::compiler::native::human::cart_pole::SOURCE
    );
    let c = compiler()
        .compile_text(&reply, &target("cart-pole"))
        .unwrap();
    assert_eq!(c.units.len(), 4);
    let e = compiler()
        .compile_text("I would reward staying upright.", &target("cart-pole"))
        .unwrap_err();
    assert_eq!(e.category(), "validate");
    assert!(e.to_string().contains("no ```rust code block"), "{e}");
}

#[test]
fn components_are_cached_by_content() {
    let src = "pub fn compute_reward(o: &Obs) -> (f32, RewDict) {\n    let cache_probe_reward = -o.pole_angle.abs();\n    (cache_probe_reward, rew_dict! { \"cache_probe_reward\" => cache_probe_reward })\n}\n";
    let first = compiler().compile(src, &target("cart-pole")).unwrap();
    let again = compiler().compile(src, &target("cart-pole")).unwrap();
    assert!(again.cached && again.key == first.key && again.wasm == first.wasm);
    assert_eq!(again.rustc_time, Duration::ZERO);
    let other_task = compiler()
        .compile(
            &src.replace("pole_angle", "ball_vel.x"),
            &target("ball-balance"),
        )
        .unwrap();
    assert_ne!(other_task.key, first.key);
    let edited = compiler()
        .compile(&src.replace("abs()", "abs() * 2.0"), &target("cart-pole"))
        .unwrap();
    assert!(!edited.cached || edited.key != first.key);
    assert_ne!(edited.key, first.key);
}

#[test]
fn the_human_rewards_compile() {
    for (task, source) in sdkre::compiler::native::human::SOURCES {
        let c = compiler()
            .compile(source, &target(task))
            .unwrap_or_else(|e| panic!("{task}: {e}"));
        assert!(!c.units.is_empty());
        let file = fixture(&format!("guests/human/{}.rs", task.replace('-', "_")));
        assert_eq!(&file, source);
    }
}

/// The f32x4 arithmetic instructions in a component's code (its core modules included).
fn f32x4_arithmetic(component: &[u8]) -> usize {
    use wasmparser::{Operator, Parser, Payload};
    let mut n = 0;
    for payload in Parser::new(0).parse_all(component) {
        if let Payload::CodeSectionEntry(body) = payload.unwrap() {
            for op in body.get_operators_reader().unwrap() {
                n += matches!(
                    op.unwrap(),
                    Operator::F32x4Add
                        | Operator::F32x4Sub
                        | Operator::F32x4Mul
                        | Operator::F32x4Div
                        | Operator::F32x4Sqrt
                ) as usize;
            }
        }
    }
    n
}

#[test]
fn the_batch_loop_of_a_compiled_reward_runs_on_wasm_simd() {
    // compute_batch's fast path vectorises each reward across environments; without it the
    // sandboxed call costs 2-3x more (BENCHMARKS.md). An exit added to that loop, or a compile
    // flag lost, shows up here as scalar code. The robot tasks' rows (72 and 133 values) are
    // gathered lane by lane, and LLVM's cost model keeps their rewards scalar; there the reward
    // is under 1% of training time (the ant's human reward: 0% of 1126 s), so only the Rust
    // tasks are held to it.
    for task in ["cart-pole", "ball-balance", "quadcopter"] {
        let source = sdkre::compiler::native::human::source(task).unwrap();
        let wasm = compiler().compile(source, &target(task)).unwrap().wasm;
        let n = f32x4_arithmetic(&wasm);
        assert!(
            n >= 4,
            "{task}: {n} f32x4 arithmetic instructions in the component"
        );
    }
    // A control: a reward with no arithmetic has none, so the count measures the reward.
    let constant =
        "pub fn compute_reward(o: &Obs) -> (f32, RewDict) { (1.0, rew_dict! { \"one\" => 1.0 }) }";
    let wasm = compiler()
        .compile(constant, &target("cart-pole"))
        .unwrap()
        .wasm;
    assert_eq!(f32x4_arithmetic(&wasm), 0);
}
