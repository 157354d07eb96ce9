//! Stopping a batch early and cleanly: on SIGINT or SIGTERM, or when standard output is closed
//! (a pipe whose reader is gone), no new input is started, the inputs in flight are finished,
//! temporary files are removed, the summary is printed, and the exit status says why (130, 143;
//! 141 for a closed pipe, as a process killed by SIGPIPE would give, without a message).

use std::sync::atomic::{AtomicI32, Ordering};

/// The reason to stop: 0 to go on, else the signal number.
static STOP: AtomicI32 = AtomicI32::new(0);

/// Standard output was closed.
pub const CLOSED_PIPE: i32 = libc::SIGPIPE;

extern "C" fn on_signal(signal: libc::c_int) {
    // Only an atomic store: async-signal-safe.
    STOP.store(signal, Ordering::SeqCst);
}

/// Catch SIGINT and SIGTERM once: the first asks for a clean stop, a second one (the handler is
/// reset after the first) ends the process at once. SIGXFSZ is ignored: a write past the file
/// size limit (`ulimit -f`) then fails with EFBIG, reported like any write error with its
/// file, its temporary file removed, instead of killing the process silently (exit 153).
pub fn install() {
    // SAFETY: setting a signal's disposition to SIG_IGN has no handler to be unsafe in.
    unsafe {
        libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
    }
    for signal in [libc::SIGINT, libc::SIGTERM] {
        // SAFETY: a zeroed sigaction with a handler that only stores an atomic; SA_RESETHAND
        // restores the default action after the first delivery, SA_RESTART resumes the
        // system calls it interrupts.
        unsafe {
            let mut action: libc::sigaction = std::mem::zeroed();
            action.sa_sigaction = on_signal as extern "C" fn(libc::c_int) as libc::sighandler_t;
            action.sa_flags = libc::SA_RESETHAND | libc::SA_RESTART;
            libc::sigemptyset(&mut action.sa_mask);
            libc::sigaction(signal, &action, std::ptr::null_mut());
        }
    }
}

/// Ask for a stop (the first reason is kept).
pub fn request(signal: i32) {
    let _ = STOP.compare_exchange(0, signal, Ordering::SeqCst, Ordering::SeqCst);
}

/// Why the batch must stop, if it must.
pub fn requested() -> Option<i32> {
    match STOP.load(Ordering::SeqCst) {
        0 => None,
        s => Some(s),
    }
}

/// The name of a stop reason.
pub fn name(signal: i32) -> &'static str {
    match signal {
        libc::SIGINT => "SIGINT",
        libc::SIGTERM => "SIGTERM",
        libc::SIGPIPE => "closed output",
        _ => "signal",
    }
}
