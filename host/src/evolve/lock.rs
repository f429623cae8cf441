//! One writer per run directory: `DIR/lock` names its holder (host, pid) and carries a
//! heartbeat the holder refreshes. A second writer is refused with `error[busy]`; a lock whose
//! holder is gone (a process that no longer exists on this host, or a heartbeat older than
//! [`STALE_SECS`] from another host, whose node may have died) is taken over, with a note.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use serde::{Deserialize, Serialize};

use super::EvolveError;
use super::dir::io;

/// Seconds between heartbeats.
pub const HEARTBEAT_SECS: u64 = 10;
/// A lock from another host whose heartbeat is older than this is stale.
pub const STALE_SECS: u64 = 120;

/// Who holds a lock (`DIR/lock`).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Holder {
    /// Host name.
    pub host: String,
    /// Process id on that host.
    pub pid: u32,
    /// Unix time it was taken.
    pub since: u64,
    /// Unix time of the last heartbeat.
    pub heartbeat: u64,
}

impl Holder {
    fn me() -> Holder {
        let now = now();
        Holder {
            host: hostname(),
            pid: std::process::id(),
            since: now,
            heartbeat: now,
        }
    }

    /// Why this holder is gone, or `None` when it may still be running.
    fn gone(&self) -> Option<String> {
        if self.host == hostname() {
            return (!alive(self.pid)).then(|| "that process no longer exists".into());
        }
        let age = now().saturating_sub(self.heartbeat);
        (age > STALE_SECS).then(|| format!("its last heartbeat was {age} s ago"))
    }
}

impl std::fmt::Display for Holder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "pid {} on host {}", self.pid, self.host)
    }
}

/// A held lock; dropping it releases the lock.
pub struct RunLock {
    path: PathBuf,
    me: Holder,
    stop: Arc<AtomicBool>,
    beat: Option<std::thread::JoinHandle<()>>,
}

/// Takes the lock of `dir`. `note` hears of a stale lock taken over.
pub fn acquire(dir: &Path, note: &mut dyn FnMut(String)) -> Result<RunLock, EvolveError> {
    let path = dir.join("lock");
    let me = Holder::me();
    for _ in 0..3 {
        match std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&path)
        {
            Ok(mut f) => {
                use std::io::Write;
                f.write_all(json(&me).as_bytes())
                    .and_then(|_| f.sync_all())
                    .map_err(|e| io(e, &path))?;
                return Ok(start(path, me));
            }
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
            Err(e) => return Err(io(e, &path)),
        }
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            // Released between our attempt and this read: try again.
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => continue,
            Err(e) => return Err(io(e, &path)),
        };
        let holder: Option<Holder> = serde_json::from_str(&text).ok();
        let why = match &holder {
            Some(h) => match h.gone() {
                Some(why) => why,
                None => {
                    return Err(EvolveError::Busy(format!(
                        "{} is in use by {h} (for {} s); one writer per run directory: wait for \
                         it to finish, or stop it and resume",
                        dir.display(),
                        now().saturating_sub(h.since)
                    )));
                }
            },
            None => "the lock file is unreadable".into(),
        };
        // Rename first: of two processes taking over at once, only one rename succeeds.
        let stale = dir.join(format!("lock.stale.{}", me.pid));
        match std::fs::rename(&path, &stale) {
            Ok(()) => {
                let _ = std::fs::remove_file(&stale);
                note(format!(
                    "took over the lock of {} ({why})",
                    holder.map_or("an unknown holder".into(), |h| h.to_string())
                ));
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(io(e, &path)),
        }
    }
    Err(EvolveError::Busy(format!(
        "{} is being locked by another process at the same time",
        dir.display()
    )))
}

fn start(path: PathBuf, me: Holder) -> RunLock {
    let stop = Arc::new(AtomicBool::new(false));
    let beat = {
        let (path, me, stop) = (path.clone(), me.clone(), stop.clone());
        std::thread::spawn(move || {
            let mut slept = 0;
            while !stop.load(Ordering::SeqCst) {
                std::thread::sleep(Duration::from_millis(200));
                slept += 200;
                if slept < HEARTBEAT_SECS * 1000 {
                    continue;
                }
                slept = 0;
                // Only while the lock is still ours.
                if read_holder(&path).is_some_and(|h| h.pid == me.pid && h.host == me.host) {
                    let h = Holder {
                        heartbeat: now(),
                        ..me.clone()
                    };
                    let _ = crate::util::atomic::write(&path, json(&h).as_bytes());
                }
            }
        })
    };
    RunLock {
        path,
        me,
        stop,
        beat: Some(beat),
    }
}

impl Drop for RunLock {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(b) = self.beat.take() {
            let _ = b.join();
        }
        if read_holder(&self.path).is_some_and(|h| h.pid == self.me.pid && h.host == self.me.host) {
            let _ = std::fs::remove_file(&self.path);
        }
    }
}

/// The holder named in a lock file, if it can be read.
pub fn read_holder(path: &Path) -> Option<Holder> {
    serde_json::from_str(&std::fs::read_to_string(path).ok()?).ok()
}

fn json(h: &Holder) -> String {
    serde_json::to_string_pretty(h).expect("serialises") + "\n"
}

fn now() -> u64 {
    crate::core::kb::now()
}

/// This machine's host name (Linux: the kernel's).
pub fn hostname() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|h| h.trim().to_string())
        .ok()
        .filter(|h| !h.is_empty())
        .or_else(|| std::env::var("HOSTNAME").ok())
        .unwrap_or_else(|| "unknown".into())
}

/// Whether a process with this pid runs on this host (a zombie, dead but not yet reaped, does
/// not count).
fn alive(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        // `pid (comm) state ...`; comm may hold spaces and parentheses, so look after the last.
        Ok(stat) => stat
            .rsplit_once(')')
            .and_then(|(_, rest)| rest.split_whitespace().next())
            .is_some_and(|state| state != "Z" && state != "X"),
        Err(_) => false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_held_lock_refuses_a_second_writer_and_is_released_on_drop() {
        let d = tempfile::tempdir().unwrap();
        let lock = acquire(d.path(), &mut |_| {}).unwrap();
        // Another live process on this host holds it: pid 1 always exists.
        let other = Holder {
            pid: 1,
            ..Holder::me()
        };
        std::fs::write(d.path().join("lock"), json(&other)).unwrap();
        let e = acquire(d.path(), &mut |_| {}).err().expect("refused");
        assert_eq!(e.category(), "busy");
        assert!(e.to_string().contains("pid 1 on host"), "{e}");
        // Ours again, then dropped: the file goes.
        std::fs::write(d.path().join("lock"), json(&lock.me)).unwrap();
        drop(lock);
        assert!(!d.path().join("lock").exists());
    }

    #[test]
    fn a_lock_of_a_dead_process_or_a_silent_host_is_taken_over_with_a_note() {
        let d = tempfile::tempdir().unwrap();
        let mut child = std::process::Command::new("true").spawn().unwrap();
        let dead = child.id();
        child.wait().unwrap();
        for (holder, why) in [
            (
                Holder {
                    pid: dead,
                    ..Holder::me()
                },
                "that process no longer exists",
            ),
            (
                Holder {
                    host: "node-that-died".into(),
                    pid: 1,
                    since: 1,
                    heartbeat: now() - STALE_SECS - 5,
                },
                "its last heartbeat was",
            ),
        ] {
            std::fs::write(d.path().join("lock"), json(&holder)).unwrap();
            let mut notes = Vec::new();
            let lock = acquire(d.path(), &mut |n| notes.push(n)).unwrap();
            assert_eq!(notes.len(), 1, "{notes:?}");
            assert!(notes[0].contains(why), "{notes:?}");
            assert_eq!(
                read_holder(&d.path().join("lock")).unwrap().pid,
                std::process::id()
            );
            drop(lock);
        }
        // A live holder on another host with a fresh heartbeat is respected.
        let fresh = Holder {
            host: "elsewhere".into(),
            pid: 1,
            since: now(),
            heartbeat: now(),
        };
        std::fs::write(d.path().join("lock"), json(&fresh)).unwrap();
        assert_eq!(
            acquire(d.path(), &mut |_| {}).err().unwrap().category(),
            "busy"
        );
    }
}
