//! What a failed call was: fuel, memory, stack, timeout, exit or panic, with the guest's own
//! panic message when it printed one.

use wasmtime::Trap;

use super::SandboxLimits;
use super::store::Live;
use crate::reward::RewardError;

/// Turns a failed call into its category.
pub(super) fn classify<W>(
    e: wasmtime::Error,
    live: &Live<W>,
    limits: &SandboxLimits,
    n_envs: usize,
    budget: u64,
) -> RewardError {
    let stderr = String::from_utf8_lossy(&live.stderr.contents())
        .trim()
        .to_string();
    if live.store.data().limits.hit {
        return RewardError::Memory {
            limit_bytes: limits.max_memory_bytes,
            detail: first_lines(&stderr, 3),
        };
    }
    if let Some(exit) = e.downcast_ref::<wasmtime_wasi::I32Exit>() {
        return RewardError::Panic {
            message: format!("the component called exit({})", exit.0),
        };
    }
    match e.downcast_ref::<Trap>() {
        Some(Trap::OutOfFuel) => RewardError::Fuel { budget, n_envs },
        Some(Trap::Interrupt) => RewardError::Timeout {
            limit_ms: limits.wall_clock_ms,
        },
        Some(Trap::StackOverflow) => RewardError::Stack,
        // A Rust guest keeps its locals on a shadow stack at the bottom of linear memory; deep
        // recursion runs its pointer below zero, and the next store lands far out of bounds.
        // Safe code, which is all the validator lets through, has no other way to get there.
        Some(Trap::MemoryOutOfBounds) if panic_message(&stderr).is_none() => RewardError::Stack,
        Some(trap) => {
            let message = panic_message(&stderr).unwrap_or_else(|| trap_text(*trap));
            RewardError::Panic { message }
        }
        None => RewardError::Panic {
            message: panic_message(&stderr).unwrap_or_else(|| format!("{e:#}")),
        },
    }
}

/// A trap in words, said once: wasmtime's own text already starts with "wasm trap".
fn trap_text(trap: Trap) -> String {
    let text = trap.to_string();
    if text.starts_with("wasm trap") {
        text
    } else {
        format!("wasm trap: {text}")
    }
}

/// The panic message out of a Rust guest's stderr: the lines after `panicked at LOCATION:`.
fn panic_message(stderr: &str) -> Option<String> {
    if stderr.is_empty() {
        return None;
    }
    let msg = match stderr.find("panicked at ") {
        Some(p) => {
            let rest = &stderr[p + "panicked at ".len()..];
            let (location, message) = rest.split_once('\n').unwrap_or((rest, ""));
            let message: Vec<&str> = message
                .lines()
                .take_while(|l| !l.starts_with("note:"))
                .collect();
            format!(
                "{} (at {})",
                message.join(" ").trim(),
                location.trim_end_matches(':')
            )
        }
        None => first_lines(stderr, 3),
    };
    Some(msg)
}

fn first_lines(s: &str, n: usize) -> String {
    s.lines().take(n).collect::<Vec<_>>().join(" / ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn traps_are_named_once() {
        let t = trap_text(Trap::UnreachableCodeReached);
        assert!(t.starts_with("wasm trap"), "{t}");
        assert_eq!(t.matches("wasm trap").count(), 1, "{t}");
    }

    #[test]
    fn panic_messages_are_extracted() {
        let s = "thread '<unnamed>' panicked at candidate.rs:3:5:\nboom 42\nnote: run with `RUST_BACKTRACE=1`";
        assert_eq!(panic_message(s).unwrap(), "boom 42 (at candidate.rs:3:5)");
        assert_eq!(panic_message(""), None);
        assert_eq!(
            panic_message("memory allocation of 5 bytes failed").unwrap(),
            "memory allocation of 5 bytes failed"
        );
    }
}
