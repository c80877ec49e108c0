//! SIGINT / SIGTERM → a stop flag the loop checks once per cycle.
//!
//! The handler only stores to an atomic (async-signal-safe). It is installed without
//! SA_RESTART, so a blocked wait returns early; the absolute-deadline sleep simply resumes and
//! the loop sees the flag at the end of the cycle, at most one period later.

use std::sync::atomic::{AtomicBool, Ordering};

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_signal: libc::c_int) {
    STOP.store(true, Ordering::SeqCst);
}

/// Install the handler for SIGINT and SIGTERM and return the flag it sets.
pub fn install_stop_handler() -> std::io::Result<&'static AtomicBool> {
    for signal in [libc::SIGINT, libc::SIGTERM] {
        // SAFETY: a zeroed sigaction is a valid starting point; the handler is an
        // `extern "C" fn(c_int)` that only touches an atomic.
        let rc = unsafe {
            let mut action: libc::sigaction = core::mem::zeroed();
            action.sa_sigaction = on_signal as extern "C" fn(libc::c_int) as libc::sighandler_t;
            libc::sigemptyset(&mut action.sa_mask);
            action.sa_flags = 0;
            libc::sigaction(signal, &action, core::ptr::null_mut())
        };
        if rc != 0 {
            return Err(std::io::Error::last_os_error());
        }
    }
    Ok(&STOP)
}

/// The flag [`install_stop_handler`] sets (also settable by tests).
pub fn stop_flag() -> &'static AtomicBool {
    &STOP
}
