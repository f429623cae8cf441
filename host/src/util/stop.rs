//! A stop request: SIGINT or SIGTERM (Ctrl-C) asks long work to stop at its next safe point,
//! where it keeps what it finished and says how to go on. A second signal ends the process at
//! once. Library users that install nothing never see a request, unless they call [`request`].

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, LazyLock};

static STOP: LazyLock<Arc<AtomicBool>> = LazyLock::new(|| Arc::new(AtomicBool::new(false)));

/// Whether a stop was requested.
pub fn requested() -> bool {
    STOP.load(Ordering::SeqCst)
}

/// Requests a stop (what the signal handlers do).
pub fn request() {
    STOP.store(true, Ordering::SeqCst);
}

/// Withdraws a request (for tests, and hosts that go on after a stopped run).
pub fn clear() {
    STOP.store(false, Ordering::SeqCst);
}

/// Makes SIGINT and SIGTERM request a stop; a second one exits with status 130.
pub fn install() -> std::io::Result<()> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    for sig in [SIGINT, SIGTERM] {
        // Order matters: the conditional exit sees the flag as the earlier signal left it.
        signal_hook::flag::register_conditional_shutdown(sig, 130, STOP.clone())?;
        signal_hook::flag::register(sig, STOP.clone())?;
    }
    Ok(())
}
