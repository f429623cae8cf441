//! Running a tool (rustc) on untrusted input under limits: its own process group, a wall-clock
//! timeout after which the whole group is killed, address-space, CPU-time and file-size caps,
//! no core dumps, and output capped in size. Nothing is left running when [`run`] returns.

use std::io::Read;
use std::os::unix::process::CommandExt;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Limits of one tool run.
#[derive(Clone, Copy, Debug)]
pub struct JailLimits {
    /// Wall-clock limit.
    pub timeout: Duration,
    /// Address-space cap (RLIMIT_AS), bytes.
    pub memory_bytes: u64,
    /// Largest file the tool may write (RLIMIT_FSIZE), bytes.
    pub file_bytes: u64,
    /// Bytes of stdout and of stderr kept.
    pub output_bytes: usize,
}

/// How a jailed run ended.
#[derive(Debug)]
pub enum JailOutcome {
    /// The tool exited (with any status).
    Exited {
        /// Exit code, `None` when killed by a signal.
        code: Option<i32>,
        /// The signal that ended it, if any.
        signal: Option<i32>,
        /// Captured stdout (capped). rustc's is not read (its diagnostics go to stderr), but
        /// a jailed tool's output is kept whole and tested.
        #[allow(dead_code)]
        stdout: Vec<u8>,
        /// Captured stderr (capped).
        stderr: Vec<u8>,
    },
    /// The wall-clock limit passed; the process group was killed.
    TimedOut,
}

/// Runs `cmd` under `limits` and waits for it (and its process group) to end.
pub fn run(mut cmd: Command, limits: JailLimits) -> std::io::Result<JailOutcome> {
    cmd.stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .process_group(0);
    let (mem, fsize) = (limits.memory_bytes, limits.file_bytes);
    let cpu = limits.timeout.as_secs().saturating_add(2);
    // SAFETY: the closure runs in the forked child before exec and only calls setrlimit, which is
    // async-signal-safe; it touches no memory shared with the parent and does not allocate.
    #[allow(unsafe_code)]
    unsafe {
        cmd.pre_exec(move || {
            let set = |res, value: u64| {
                let lim = libc::rlimit {
                    rlim_cur: value as libc::rlim_t,
                    rlim_max: value as libc::rlim_t,
                };
                if libc::setrlimit(res, &lim) == 0 {
                    Ok(())
                } else {
                    Err(std::io::Error::last_os_error())
                }
            };
            set(libc::RLIMIT_AS, mem)?;
            set(libc::RLIMIT_FSIZE, fsize)?;
            set(libc::RLIMIT_CPU, cpu)?;
            set(libc::RLIMIT_CORE, 0)?;
            Ok(())
        });
    }
    let mut child = cmd.spawn()?;
    let pgid = child.id() as i32;
    let cap = limits.output_bytes;
    let out = child
        .stdout
        .take()
        .map(|s| std::thread::spawn(move || read_capped(s, cap)));
    let err = child
        .stderr
        .take()
        .map(|s| std::thread::spawn(move || read_capped(s, cap)));
    let start = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait()? {
            break Some(status);
        }
        if start.elapsed() >= limits.timeout {
            break None;
        }
        std::thread::sleep(Duration::from_millis(2));
    };
    // Whatever happened, nothing of the group may outlive this call (the linker is a child).
    kill_group(pgid);
    let Some(status) = status else {
        let _ = child.kill();
        let _ = child.wait();
        if let Some(h) = out {
            let _ = h.join();
        }
        if let Some(h) = err {
            let _ = h.join();
        }
        return Ok(JailOutcome::TimedOut);
    };
    let stdout = out.and_then(|h| h.join().ok()).unwrap_or_default();
    let stderr = err.and_then(|h| h.join().ok()).unwrap_or_default();
    use std::os::unix::process::ExitStatusExt;
    Ok(JailOutcome::Exited {
        code: status.code(),
        signal: status.signal(),
        stdout,
        stderr,
    })
}

fn kill_group(pgid: i32) {
    // SAFETY: kill(2) with a negative pid signals the process group we created for the child;
    // it has no memory-safety preconditions.
    #[allow(unsafe_code)]
    unsafe {
        libc::kill(-pgid, libc::SIGKILL);
    }
}

/// Reads everything (so the writer never blocks on a full pipe) and keeps the first `cap` bytes.
fn read_capped(mut r: impl Read, cap: usize) -> Vec<u8> {
    let mut kept = Vec::new();
    let mut buf = [0u8; 8192];
    loop {
        match r.read(&mut buf) {
            Ok(0) | Err(_) => break,
            Ok(n) => {
                let room = cap.saturating_sub(kept.len());
                kept.extend_from_slice(&buf[..n.min(room)]);
            }
        }
    }
    kept
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits(ms: u64) -> JailLimits {
        JailLimits {
            timeout: Duration::from_millis(ms),
            memory_bytes: 1 << 30,
            file_bytes: 1 << 20,
            output_bytes: 1000,
        }
    }

    #[test]
    fn captures_output_and_status() {
        let mut c = Command::new("sh");
        c.args(["-c", "echo out; echo err >&2; exit 3"]);
        match run(c, limits(5000)).unwrap() {
            JailOutcome::Exited {
                code,
                stdout,
                stderr,
                ..
            } => {
                assert_eq!(code, Some(3));
                assert_eq!(stdout, b"out\n");
                assert_eq!(stderr, b"err\n");
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn timeout_kills_the_whole_group() {
        let dir = tempfile::tempdir().unwrap();
        let marker = dir.path().join("late");
        let mut c = Command::new("sh");
        // A grandchild that would write a file after the timeout.
        c.args([
            "-c",
            &format!("(sleep 1; touch {}) & sleep 30", marker.display()),
        ]);
        let start = Instant::now();
        assert!(matches!(
            run(c, limits(200)).unwrap(),
            JailOutcome::TimedOut
        ));
        assert!(start.elapsed() < Duration::from_secs(5));
        std::thread::sleep(Duration::from_millis(1500));
        assert!(!marker.exists(), "the grandchild was killed with the group");
    }

    #[test]
    fn output_is_capped() {
        let mut c = Command::new("sh");
        c.args(["-c", "yes | head -c 100000"]);
        match run(c, limits(5000)).unwrap() {
            JailOutcome::Exited { stdout, .. } => assert_eq!(stdout.len(), 1000),
            other => panic!("{other:?}"),
        }
    }
}
