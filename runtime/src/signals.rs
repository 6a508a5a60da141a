//! Ctrl-C and `kill`: SIGINT and SIGTERM set a flag instead of ending the process, so every
//! role stops at its next look-up from a wait (at most `WAIT_SLICE_MS`, or one tick), the
//! recorder closes its file, and the supervisor reports what stopped it.

use std::sync::atomic::{AtomicBool, Ordering};

static INTERRUPTED: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    // Only an atomic store: all that is safe inside a signal handler.
    INTERRUPTED.store(true, Ordering::Relaxed);
}

/// Routes SIGINT and SIGTERM to the flag, for the rest of the process's life.
pub fn install() {
    for signal in [libc::SIGINT, libc::SIGTERM] {
        // SAFETY: an all-zero sigaction is a valid start; the handler only stores an atomic,
        // which is async-signal-safe.
        unsafe {
            let mut action: libc::sigaction = std::mem::zeroed();
            action.sa_sigaction = on_signal as *const () as libc::sighandler_t;
            libc::sigemptyset(&mut action.sa_mask);
            libc::sigaction(signal, &action, std::ptr::null_mut());
        }
    }
}

/// Whether SIGINT or SIGTERM has arrived.
pub fn interrupted() -> bool {
    INTERRUPTED.load(Ordering::Relaxed)
}

/// Sends SIGTERM to a child process, asking it to stop as the flag above makes it.
pub fn terminate(pid: u32) {
    if let Ok(pid) = libc::pid_t::try_from(pid) {
        // SAFETY: kill takes plain integers; a pid that has gone makes it fail harmlessly.
        unsafe { libc::kill(pid, libc::SIGTERM) };
    }
}
