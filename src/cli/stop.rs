//! Stopping a batch early and cleanly: on SIGINT or SIGTERM, or when standard output is closed
//! (a pipe whose reader is gone), no new input is started, the inputs in flight are finished,
//! temporary files are removed, the summary is printed, and the exit status says why (130, 143;
//! 141 for a closed pipe, as a process killed by SIGPIPE would give, without a message).

use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};

/// The reason to stop: 0 to go on, else the signal number.
static STOP: AtomicI32 = AtomicI32::new(0);

/// Standard output was closed.
pub const CLOSED_PIPE: i32 = libc::SIGPIPE;

/// Set while the list of inputs is read (`--files-from`, possibly a terminal or a FIFO that
/// blocks): nothing is written yet, so a signal then ends the process at once.
static LISTING: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(signal: libc::c_int) {
    if LISTING.load(Ordering::SeqCst) {
        let message: &[u8] = if signal == libc::SIGINT {
            b"straighten: interrupted (SIGINT) while reading the list of inputs\n"
        } else {
            b"straighten: interrupted (SIGTERM) while reading the list of inputs\n"
        };
        // SAFETY: write(2) and _exit(2) are async-signal-safe; the buffer is static.
        unsafe {
            libc::write(2, message.as_ptr().cast(), message.len());
            libc::_exit(128 + signal);
        }
    }
    // Only an atomic store: async-signal-safe.
    STOP.store(signal, Ordering::SeqCst);
}

/// Run `f` (reading the list of inputs) so that SIGINT or SIGTERM ends the process at once with
/// 130 or 143 (a read from a terminal or a FIFO blocks, and is restarted after the handler).
pub fn while_listing<T>(f: impl FnOnce() -> T) -> T {
    LISTING.store(true, Ordering::SeqCst);
    // A signal that came before is acted on now.
    if let Some(signal) = requested().filter(|&s| s != CLOSED_PIPE) {
        on_signal(signal);
    }
    let r = f();
    LISTING.store(false, Ordering::SeqCst);
    r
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
