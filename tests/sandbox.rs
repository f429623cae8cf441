//! The sandbox on real components: good rewards equal their native builds, and every hostile
//! guest is stopped with its exact category while the host goes on.

use sdkre::reward::{RewardError, RewardFn, RewardOutput};
use sdkre::sandbox::{Sandbox, SandboxLimits, SandboxOptions};

use crate::util::{compiler, fixture, plugin, rollout_rows, sandbox, target};

fn run_once(p: &sdkre::sandbox::RewardPlugin, task: &str) -> Result<RewardOutput, RewardError> {
    let rows = &rollout_rows(task, 8, 1, 1)[0];
    let mut out = RewardOutput::default();
    p.instance().compute(rows, 8, &mut out).map(|_| out)
}

#[test]
fn sandboxed_human_rewards_equal_their_native_builds_bit_for_bit() {
    for (task, source) in sdkre::compiler::native::human::SOURCES {
        let p = plugin(source, task);
        let mut wasm = p.instance();
        let mut native = sdkre::compiler::native::human::native(task).unwrap();
        assert_eq!(wasm.units(), native.units(), "{task}");
        let (mut a, mut b) = (RewardOutput::default(), RewardOutput::default());
        for rows in rollout_rows(task, 16, 40, 7) {
            wasm.compute(&rows, 16, &mut a).unwrap();
            native.compute(&rows, 16, &mut b).unwrap();
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&a.total), bits(&b.total), "{task} totals");
            assert_eq!(bits(&a.units), bits(&b.units), "{task} units");
        }
        assert!(wasm.last_fuel_used() > 0);
    }
}

#[test]
fn plugin_reports_task_layout_and_units() {
    let p = plugin(
        sdkre::compiler::native::human::cart_pole::SOURCE,
        "cart-pole",
    );
    let t = target("cart-pole");
    assert_eq!(p.info().task, "cart-pole");
    assert_eq!(
        p.info().units,
        vec![
            "upright_reward",
            "cart_vel_penalty",
            "pole_vel_penalty",
            "fail_penalty"
        ]
    );
    p.check_layout("cart-pole", &t.layout_hash, 5).unwrap();
    let wrong_task = p
        .check_layout("ball-balance", &target("ball-balance").layout_hash, 26)
        .unwrap_err();
    assert_eq!(wrong_task.category(), "load");
    assert!(
        wrong_task
            .to_string()
            .contains("built for task `cart-pole`"),
        "{wrong_task}"
    );
    let wrong_layout = p.check_layout("cart-pole", "0000", 5).unwrap_err();
    assert!(
        wrong_layout
            .to_string()
            .contains("another observation layout"),
        "{wrong_layout}"
    );
}

/// Builds a hostile fixture: candidate format through the compiler, raw crates as trusted crates
/// with the real cart-pole layout filled in.
fn hostile(name: &str, limits: SandboxLimits) -> Result<sdkre::sandbox::RewardPlugin, RewardError> {
    let text = fixture(&format!("guests/examples/hostile/{name}.rs"));
    let wasm = if text.lines().nth(1).is_some_and(|l| l.contains("raw crate")) {
        let src = text.replace("LAYOUT", &target("cart-pole").layout_hash);
        compiler()
            .compile_trusted_crate(&src)
            .unwrap_or_else(|e| panic!("{name}: {e}"))
    } else {
        compiler()
            .compile(&text, &target("cart-pole"))
            .unwrap_or_else(|e| panic!("{name}: {e}"))
            .wasm
    };
    // The raw crates are trusted fixtures, loaded the way candidates are.
    sandbox().load_as(&wasm, limits, sdkre::sandbox::Provenance::Sdkre)
}

fn expected(name: &str) -> String {
    crate::util::expectation(&fixture(&format!("guests/examples/hostile/{name}.rs")))
}

#[test]
fn every_hostile_guest_is_stopped_with_its_category_and_the_host_goes_on() {
    let names = [
        "infinite_loop",
        "memory_bomb",
        "recursion",
        "shadow_stack",
        "panic",
        "nan_output",
        "wrong_length",
        "fs_import",
        "exit",
    ];
    let listed: Vec<String> =
        std::fs::read_dir(crate::util::root().join("guests/examples/hostile"))
            .unwrap()
            .map(|e| {
                e.unwrap()
                    .file_name()
                    .to_string_lossy()
                    .trim_end_matches(".rs")
                    .to_string()
            })
            .collect();
    for l in &listed {
        assert!(
            names.contains(&l.as_str()),
            "hostile fixture {l} has no test"
        );
    }
    let good = plugin(
        sdkre::compiler::native::human::cart_pole::SOURCE,
        "cart-pole",
    );
    for name in names {
        let want = expected(name);
        let got = match hostile(name, SandboxLimits::default()) {
            Err(e) => e,
            Ok(p) => {
                let mut inst = p.instance();
                let rows = &rollout_rows("cart-pole", 8, 1, 1)[0];
                let mut out = RewardOutput::default();
                let first = inst.compute(rows, 8, &mut out).expect_err(name);
                // A trapped instance is never reused: the next call gets a fresh store and fails
                // the same way, not with "cannot enter component".
                let second = inst.compute(rows, 8, &mut out).expect_err(name);
                assert_eq!(
                    first.category(),
                    second.category(),
                    "{name}: {first} then {second}"
                );
                first
            }
        };
        assert_eq!(got.category(), want, "{name}: {got}");
        match name {
            "panic" => assert!(
                got.to_string().contains("reward exploded at cart_pos"),
                "{got}"
            ),
            "nan_output" => assert!(
                matches!(&got, RewardError::NonFinite { unit, env: 0, .. } if unit == "broken_unit"),
                "{got:?}"
            ),
            "fs_import" => {
                let m = got.to_string();
                assert!(m.contains("wasi:filesystem"), "{m}");
                assert!(
                    m.contains("--stub-wasi"),
                    "the error names the flag that fixes it: {m}"
                );
            }
            "recursion" | "shadow_stack" => {
                assert!(matches!(got, RewardError::Stack), "{name}: {got:?}")
            }
            // WASI p2 exit carries only success or failure: exit(3) arrives as exit(1).
            "exit" => assert!(got.to_string().contains("called exit(1)"), "{got}"),
            _ => {}
        }
        // The host is unharmed: a good plugin runs normally right after.
        run_once(&good, "cart-pole").unwrap_or_else(|e| panic!("after {name}: {e}"));
    }
}

#[test]
fn the_wall_clock_deadline_stops_a_runaway_when_fuel_would_not() {
    let generous = SandboxLimits {
        fuel_per_env: u64::MAX / 1024,
        wall_clock_ms: 50,
        ..SandboxLimits::default()
    };
    let p = hostile("infinite_loop", generous).unwrap();
    let start = std::time::Instant::now();
    let e = run_once(&p, "cart-pole").unwrap_err();
    assert_eq!(e.category(), "timeout", "{e}");
    assert!(start.elapsed() < std::time::Duration::from_secs(5));
    // And with fuel metering off entirely.
    let no_fuel = Sandbox::with_options(SandboxOptions {
        fuel: false,
        ..SandboxOptions::default()
    })
    .unwrap();
    let c = compiler()
        .compile(
            &fixture("guests/examples/hostile/infinite_loop.rs"),
            &target("cart-pole"),
        )
        .unwrap();
    let p = no_fuel
        .load(
            &c.wasm,
            SandboxLimits {
                wall_clock_ms: 50,
                ..SandboxLimits::default()
            },
        )
        .unwrap();
    assert_eq!(run_once(&p, "cart-pole").unwrap_err().category(), "timeout");
}

#[test]
fn default_fuel_stops_a_runaway_at_4096_envs() {
    // A generous wall clock, so the fuel budget is what stops it however loaded the machine is
    // (how fast that happens is measured in BENCHMARKS.md, not asserted here).
    let limits = SandboxLimits {
        wall_clock_ms: 30_000,
        ..SandboxLimits::default()
    };
    let p = hostile("infinite_loop", limits).unwrap();
    let rows: Vec<f32> = (0..4096 * 5).map(|i| (i % 7) as f32 * 0.01).collect();
    let mut out = RewardOutput::default();
    let e = p.instance().compute(&rows, 4096, &mut out).unwrap_err();
    assert_eq!(e.category(), "fuel", "{e}");
}

#[test]
fn a_normal_reward_has_ten_times_fuel_headroom() {
    for (task, source) in sdkre::compiler::native::human::SOURCES {
        let p = plugin(source, task);
        let mut inst = p.instance();
        let n = 256;
        let rows = &rollout_rows(task, n, 1, 3)[0];
        let mut out = RewardOutput::default();
        inst.compute(rows, n, &mut out).unwrap();
        let per_env = inst.last_fuel_used() as f64 / n as f64;
        let limits = SandboxLimits::default();
        assert!(
            per_env * 10.0 < limits.fuel_per_env as f64,
            "{task}: {per_env} fuel per env"
        );
    }
}

#[test]
fn batch_shape_is_checked_before_the_call() {
    let p = plugin(
        sdkre::compiler::native::human::cart_pole::SOURCE,
        "cart-pole",
    );
    let mut out = RewardOutput::default();
    let e = p.instance().compute(&[0.0; 9], 2, &mut out).unwrap_err();
    assert_eq!(e.category(), "shape");
}

#[test]
fn not_a_component_and_wrong_world_are_load_errors() {
    let e = sandbox()
        .load(b"\0asm\x01\0\0\0", SandboxLimits::default())
        .unwrap_err();
    assert_eq!(e.category(), "load");
    let e = sandbox()
        .load(b"hello", SandboxLimits::default())
        .unwrap_err();
    assert_eq!(e.category(), "load");
}

#[test]
fn plugins_are_shared_across_threads_with_one_instance_each() {
    let p = plugin(
        sdkre::compiler::native::human::ball_balance::SOURCE,
        "ball-balance",
    );
    let rows = rollout_rows("ball-balance", 32, 1, 5).remove(0);
    let mut reference = RewardOutput::default();
    p.instance().compute(&rows, 32, &mut reference).unwrap();
    std::thread::scope(|s| {
        for _ in 0..4 {
            let (p, rows, reference) = (p.clone(), &rows, &reference);
            s.spawn(move || {
                let mut inst = p.instance();
                let mut out = RewardOutput::default();
                for _ in 0..50 {
                    inst.compute(rows, 32, &mut out).unwrap();
                    assert_eq!(&out, reference);
                }
            });
        }
    });
}
