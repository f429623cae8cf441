//! One writer per run directory, and stopping cleanly, through the `sdkre` binary: a second
//! `evolve` on a run in progress is refused with `error[busy]` naming the holder, SIGINT stops
//! the run with a line saying how to resume, and a lock left by a killed process is taken over.

use std::path::Path;
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

use crate::util::{ok, run, sdkre, tmp};

/// Starts `sdkre ARGS` in the background, its output in `log`.
pub fn spawn(args: &[&str], log: &Path) -> Child {
    let f = std::fs::File::create(log).unwrap();
    sdkre()
        .args(args)
        .stdout(Stdio::from(f.try_clone().unwrap()))
        .stderr(Stdio::from(f))
        .spawn()
        .expect("spawn sdkre")
}

/// Waits until `what` holds (60 s at most).
pub fn wait_for(what: &str, mut cond: impl FnMut() -> bool) {
    let t = Instant::now();
    while !cond() {
        assert!(
            t.elapsed() < Duration::from_secs(60),
            "timed out waiting for {what}"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// Candidates of iteration 1 with a result.
pub fn results(dir: &Path, samples: u32) -> usize {
    (0..samples)
        .filter(|j| {
            dir.join(format!("iter_01/cand_{j:02}/result.json"))
                .exists()
        })
        .count()
}

/// Sends `sig` (`-INT`, `-KILL`) to a child.
pub fn signal(child: &Child, sig: &str) {
    let st = std::process::Command::new("kill")
        .args([sig, &child.id().to_string()])
        .status()
        .unwrap();
    assert!(st.success());
}

#[test]
fn a_held_run_is_refused_sigint_stops_it_cleanly_and_a_dead_holders_lock_is_taken_over() {
    let d = tmp();
    let dir = d.path().join("run");
    let dir_s = dir.to_str().unwrap();
    let log = d.path().join("first.log");
    // Long enough to be caught training: 2 candidates one after another.
    let mut first = spawn(
        &[
            "evolve",
            "--task",
            "cart-pole",
            "--iterations",
            "1",
            "--samples",
            "2",
            "--train-steps",
            "400000",
            "--jobs",
            "1",
            "--out",
            dir_s,
        ],
        &log,
    );
    wait_for("the first candidate to train", || {
        dir.join("iter_01/cand_00/log.jsonl").exists()
    });
    let lock: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("lock")).unwrap()).unwrap();
    assert_eq!(lock["pid"], first.id());

    let second = run(&["evolve", "--resume", dir_s]);
    assert_eq!(second.code, 1, "{}", second.stderr);
    assert!(
        second.stderr.contains(&format!(
            "error[busy]: {dir_s} is in use by pid {}",
            first.id()
        )),
        "{}",
        second.stderr
    );
    assert!(
        !second.stderr.contains("--resume"),
        "a refused writer has nothing to resume"
    );

    signal(&first, "-INT");
    let st = first.wait().unwrap();
    let text = std::fs::read_to_string(&log).unwrap();
    assert_eq!(st.code(), Some(1), "{text}");
    let last = text.lines().last().unwrap_or_default();
    assert_eq!(
        last,
        format!("the run so far is kept; continue it with `sdkre evolve --resume {dir_s}`"),
        "{text}"
    );
    assert!(text.contains("error[interrupted]"), "{text}");
    assert!(!dir.join("lock").exists(), "a clean stop releases the lock");
    // The candidate that was stopped has no result: a resume trains it again.
    assert!(results(&dir, 2) < 2);

    // Killed outright, the lock stays behind, naming a process that is gone.
    let mut killed = spawn(&["evolve", "--resume", dir_s], &d.path().join("killed.log"));
    wait_for("the resumed run to take the lock", || {
        crate::run_lock::holder_pid(&dir) == Some(killed.id())
    });
    signal(&killed, "-KILL");
    killed.wait().unwrap();
    assert!(dir.join("lock").exists());

    let done = ok(&["evolve", "--resume", dir_s]);
    assert!(
        done.stderr.contains(&format!(
            "took over the lock of pid {} on host",
            killed.id()
        )) && done.stderr.contains("(that process no longer exists)"),
        "{}",
        done.stderr
    );
    assert_eq!(results(&dir, 2), 2);
    assert!(dir.join("summary.json").exists());
    assert!(!dir.join("lock").exists());
}

/// The pid named in a run's lock file.
pub fn holder_pid(dir: &Path) -> Option<u32> {
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("lock")).ok()?).ok()?;
    v["pid"].as_u64().map(|p| p as u32)
}

/// A `rustc` for the compiler that answers like the real one but, for a reward, writes its pid
/// to `marker` and sleeps: the compile is caught in flight. `--print sysroot` names a sysroot of
/// its own whose `bin/rustc` is this script, so the compiler keeps using it.
fn sleeping_rustc(dir: &Path, marker: &Path) -> std::path::PathBuf {
    let real = std::process::Command::new("rustc")
        .args(["--print", "sysroot"])
        .output()
        .unwrap();
    let real = String::from_utf8(real.stdout).unwrap().trim().to_string();
    let sysroot = dir.join("sysroot");
    std::fs::create_dir_all(sysroot.join("bin")).unwrap();
    std::os::unix::fs::symlink(Path::new(&real).join("lib"), sysroot.join("lib")).unwrap();
    let script = sysroot.join("bin/rustc");
    std::fs::write(
        &script,
        format!(
            "#!/bin/sh\n\
             if [ \"$1 $2\" = '--print sysroot' ]; then echo '{}'; exit 0; fi\n\
             case \" $* \" in *' glue.rs '*) echo $$ > '{}'; exec /bin/sleep 120;; esac\n\
             exec '{real}/bin/rustc' \"$@\"\n",
            sysroot.display(),
            marker.display()
        ),
    )
    .unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&script, std::fs::Permissions::from_mode(0o755)).unwrap();
    script
}

#[test]
fn a_compiler_killed_by_the_stops_signal_leaves_no_result() {
    // Under Slurm, `scancel` signals every process of the job: rustc dies with the candidate's
    // stop request. That failure is the stop's, not the reward's: no result, so a resume
    // compiles and trains the candidate again.
    crate::util::compiler(); // the shared SDK, linked into this test's own cache
    let d = tmp();
    let cache = d.path().join("cache");
    std::fs::create_dir_all(&cache).unwrap();
    std::os::unix::fs::symlink(crate::util::cache().join("sdk"), cache.join("sdk")).unwrap();
    let marker = d.path().join("rustc.pid");
    let rustc = sleeping_rustc(d.path(), &marker);
    let dir = d.path().join("run");
    let log = d.path().join("log");
    let f = std::fs::File::create(&log).unwrap();
    let mut child = sdkre()
        .env("SDKRE_CACHE", &cache)
        .env("SDKRE_RUSTC", &rustc)
        .args(["evolve", "--task", "cart-pole", "--iterations", "1"])
        .args(["--samples", "1", "--train-steps", "20000", "--out"])
        .arg(&dir)
        .stdout(Stdio::from(f.try_clone().unwrap()))
        .stderr(Stdio::from(f))
        .spawn()
        .unwrap();
    wait_for("the reward's compile", || {
        std::fs::read_to_string(&marker).is_ok_and(|t| t.ends_with('\n'))
    });
    signal(&child, "-INT");
    let pid = std::fs::read_to_string(&marker).unwrap();
    let st = std::process::Command::new("kill")
        .args(["-TERM", pid.trim()])
        .status()
        .unwrap();
    assert!(st.success());
    let st = child.wait().unwrap();
    let text = std::fs::read_to_string(&log).unwrap();
    assert_eq!(st.code(), Some(1), "{text}");
    assert!(text.contains("error[interrupted]"), "{text}");
    assert_eq!(results(&dir, 1), 0, "{text}");

    // Resumed with the real compiler, the candidate is compiled and trained.
    let done = sdkre()
        .env("SDKRE_CACHE", &cache)
        .args(["evolve", "--resume"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(
        done.status.success(),
        "{}",
        String::from_utf8_lossy(&done.stderr)
    );
    assert_eq!(results(&dir, 1), 1);
}
