//! Rewards from other toolchains: a Python component (componentize-py) and a JavaScript one
//! (componentize-qjs), built from the registries by `tests/foreign/build.sh` from
//! `guests/examples/foreign/`, give the Rust human reward's numbers bit for bit, run as foreign
//! components (their larger fuel default), train, and a component built with WASI is refused
//! with the flag that avoids it. `.ci/run` builds them, then runs these with `--ignored`.

use std::path::PathBuf;

use sdkre::reward::{RewardFn, RewardOutput};
use sdkre::sandbox::{Provenance, SandboxLimits};
use sdkre::share::Opened;

use crate::util::{compiler, ok, rollout_rows, sandbox, tmp};

fn built(name: &str) -> PathBuf {
    let dir = std::env::var_os("SDKRE_FOREIGN")
        .map(PathBuf::from)
        .unwrap_or_else(|| crate::util::root().join("target/foreign"));
    let p = dir.join(name);
    assert!(
        p.is_file(),
        "{} is missing: run tests/foreign/build.sh first",
        p.display()
    );
    p
}

fn open(name: &str, limits: SandboxLimits) -> Result<Opened, String> {
    let path = built(name);
    sdkre::share::open_reward(
        path.to_str().unwrap(),
        "cart-pole",
        false,
        sandbox(),
        || Ok(compiler().clone()),
        limits,
    )
    .map_err(|e| format!("{}: {e}", e.category()))
}

const COMPONENTS: [&str; 2] = ["cart_pole_py.wasm", "cart_pole_js.wasm"];

#[test]
#[ignore = "needs tests/foreign/build.sh"]
fn python_and_javascript_rewards_equal_the_rust_reward_bit_for_bit() {
    // 256 envs: more than the fuel of an sdkre-compiled reward would let Python do.
    let n = 256;
    for name in COMPONENTS {
        let Opened::Plugin(p) = open(name, SandboxLimits::default()).unwrap() else {
            panic!("{name} opens as a plugin");
        };
        assert_eq!(p.provenance(), Provenance::Foreign, "{name}");
        assert!(p.nan_canonicalized(), "{name}");
        assert_eq!(p.limits().fuel_per_env, 250_000, "{name}");
        let mut foreign = p.instance();
        let mut native = sdkre::compiler::native::human::native("cart-pole").unwrap();
        assert_eq!(foreign.units(), native.units(), "{name}");
        let (mut a, mut b) = (RewardOutput::default(), RewardOutput::default());
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        for rows in rollout_rows("cart-pole", n, 20, 11) {
            foreign.compute(&rows, n, &mut a).unwrap();
            native.compute(&rows, n, &mut b).unwrap();
            assert_eq!(bits(&a.total), bits(&b.total), "{name} totals");
            assert_eq!(bits(&a.units), bits(&b.units), "{name} units");
        }
        let per_env = foreign.last_fuel_used() / n as u64;
        assert!(per_env > 5_000, "{name}: {per_env} fuel per env");
    }
}

#[test]
#[ignore = "needs tests/foreign/build.sh"]
fn instantiating_has_its_own_wall_clock_limit_apart_from_a_calls() {
    // Python's start-up runs tens of milliseconds of wasm (more on a loaded machine): a call's
    // limit of 1 ms does not apply to it, and an instantiation limit of 0 ms stops it with a
    // message naming the setting.
    let quick_calls = SandboxLimits {
        wall_clock_ms: 1,
        ..SandboxLimits::default()
    };
    // Opening also calls `info`, which a 1 ms call limit may stop: what matters is that the
    // start-up before it was not stopped.
    if let Err(e) = open("cart_pole_py.wasm", quick_calls) {
        assert!(
            !e.contains("instantiation") && e.contains("`info` failed"),
            "instantiation used the call's limit: {e}"
        );
    }
    let no_start_up = SandboxLimits {
        instantiate_ms: 0,
        ..SandboxLimits::default()
    };
    let e = open("cart_pole_py.wasm", no_start_up)
        .err()
        .expect("stopped at instantiation");
    assert!(
        e.contains("instantiation ran past its wall-clock limit of 0 ms (limits.instantiate_ms)"),
        "{e}"
    );
}

#[test]
#[ignore = "needs tests/foreign/build.sh"]
fn the_fuel_of_an_sdkre_reward_is_not_enough_for_python_at_256_envs() {
    // Why foreign components get their own default: Python needs about 35,000 fuel per env.
    let mut limits = SandboxLimits::default();
    limits.set_fuel(20_000);
    let Opened::Plugin(p) = open("cart_pole_py.wasm", limits).unwrap() else {
        panic!("a plugin");
    };
    let rows = &rollout_rows("cart-pole", 256, 1, 3)[0];
    let e = p
        .instance()
        .compute(rows, 256, &mut RewardOutput::default())
        .unwrap_err();
    assert_eq!(e.category(), "fuel", "{e}");
}

#[test]
#[ignore = "needs tests/foreign/build.sh"]
fn sdkre_eval_gives_the_same_numbers_for_every_language() {
    let args = |r: &str| {
        vec![
            "eval".to_string(),
            r.to_string(),
            "--task".into(),
            "cart-pole".into(),
            "--envs".into(),
            "300".into(),
            "--steps".into(),
            "10".into(),
            "--json".into(),
        ]
    };
    let json = |args: Vec<String>| -> serde_json::Value {
        let a: Vec<&str> = args.iter().map(|s| s.as_str()).collect();
        serde_json::from_str(&ok(&a).stdout).unwrap()
    };
    let mut native_args = args("human");
    native_args.push("--native".into());
    let native = json(native_args);
    for name in COMPONENTS {
        let path = built(name);
        let v = json(args(path.to_str().unwrap()));
        assert_eq!(v["values"], native["values"], "{name}");
        assert_eq!(v["provenance"], "foreign", "{name}");
        assert_eq!(v["fuel_per_env"], 250_000, "{name}");
    }
}

#[test]
#[ignore = "needs tests/foreign/build.sh"]
fn a_component_built_with_wasi_is_refused_with_the_flag_that_avoids_it() {
    let e = open("cart_pole_js_wasi.wasm", SandboxLimits::default())
        .err()
        .expect("refused");
    assert!(e.starts_with("load:"), "{e}");
    assert!(e.contains("wasi:filesystem"), "{e}");
    assert!(e.contains("--stub-wasi"), "{e}");
}

#[test]
#[ignore = "needs tests/foreign/build.sh"]
fn foreign_rewards_train() {
    for name in COMPONENTS {
        let d = tmp();
        let out = d.path().join("run");
        let path = built(name);
        ok(&[
            "train",
            "--task",
            "cart-pole",
            "--reward",
            path.to_str().unwrap(),
            "--steps",
            "8192",
            "--envs",
            "32",
            "--out",
            out.to_str().unwrap(),
        ]);
        let log = std::fs::read_to_string(out.join("log.jsonl")).unwrap();
        assert!(log.lines().count() >= 2, "{name}: {log}");
        assert!(log.contains("\"upright_reward\""), "{name}");
    }
}

#[test]
fn a_component_sdkre_built_runs_as_sdkre_s_and_one_it_did_not_as_foreign() {
    let d = tmp();
    let wasm = d.path().join("r.wasm");
    let src = crate::util::root().join("guests/human/cart_pole.rs");
    ok(&[
        "build",
        src.to_str().unwrap(),
        "--task",
        "cart-pole",
        "-o",
        wasm.to_str().unwrap(),
    ]);
    let eval = |p: &std::path::Path| -> serde_json::Value {
        let o = ok(&[
            "eval",
            p.to_str().unwrap(),
            "--task",
            "cart-pole",
            "--steps",
            "2",
            "--json",
        ]);
        serde_json::from_str(&o.stdout).unwrap()
    };
    let v = eval(&wasm);
    assert_eq!(v["provenance"], "sdkre");
    assert_eq!(v["fuel_per_env"], 20_000);
    assert_eq!(v["nan_canonicalization"], false);
    // The same component with one byte changed in a custom section is not the one sdkre made.
    let mut bytes = std::fs::read(&wasm).unwrap();
    // A custom section (id 0) named "x" with one payload byte, appended at the end.
    bytes.extend_from_slice(&[0, 3, 1, b'x', 0]);
    let other = d.path().join("other.wasm");
    std::fs::write(&other, &bytes).unwrap();
    let v = eval(&other);
    assert_eq!(v["provenance"], "foreign");
    assert_eq!(v["fuel_per_env"], 250_000);
    assert_eq!(v["nan_canonicalization"], true);
    // Same numbers either way: the human reward never makes a NaN.
    assert_eq!(v["values"], eval(&wasm)["values"]);
}
