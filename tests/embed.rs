//! The embedding example of `host/examples/embed.rs` runs as a program of its own.

use crate::util::{cache, root};

#[test]
fn the_embedding_example_runs() {
    // `cargo test` builds the package's examples next to the test binaries.
    let exe = std::env::current_exe().unwrap();
    let bin = exe
        .parent()
        .unwrap()
        .parent()
        .unwrap()
        .join("examples")
        .join("embed");
    assert!(
        bin.exists(),
        "{} is missing: run the tests with `cargo test --release --workspace`, which builds the examples",
        bin.display()
    );
    let wasm = crate::util::compiler()
        .compile(
            &crate::util::fixture("guests/human/cart_pole.rs"),
            &crate::util::target("cart-pole"),
        )
        .unwrap()
        .wasm;
    let d = crate::util::tmp();
    let path = d.path().join("cp.wasm");
    std::fs::write(&path, wasm).unwrap();
    let o = std::process::Command::new(&bin)
        .arg(&path)
        .env("SDKRE_CACHE", cache())
        .current_dir(root())
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(stdout.contains("loaded a reward for cart-pole"), "{stdout}");
    assert!(
        stdout.contains("thread 0: used") && stdout.contains("thread 1: used"),
        "{stdout}"
    );
    let upright = stdout
        .lines()
        .find(|l| l.starts_with("upright_reward"))
        .expect("upright_reward row");
    // 1 − angle² with angle = 0.03·e: env 0 is 1.0000, env 7 is 1 − 0.21² = 0.9559.
    assert!(
        upright.contains("1.0000") && upright.contains("0.9559"),
        "{upright}"
    );
}
