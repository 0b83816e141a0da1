//! The parent's stop signals: SIGINT (Ctrl-C) and SIGTERM, in every mode.
//!
//! The handlers only count the signal and remember the first one (atomics:
//! async-signal-safe); a watcher thread acts on each, so the rest of the
//! program (stop requests, messages) runs outside signal context. The first
//! signal's number gives an interrupted run its exit status (see
//! [`interrupted_exit_code`]).
//!
//! Every other thread has these signals blocked ([`route_to_own_thread`]):
//! a signal that lands on a thread waiting in iceoryx2 (a publisher waiting
//! for a full reader, a reader waiting for samples) interrupts the wait,
//! which iceoryx2 reports as a failure of the send; the node would fail
//! because the run was asked to stop.

use std::sync::atomic::{AtomicI32, AtomicU32, Ordering};
use std::time::Duration;

static FIRST: AtomicI32 = AtomicI32::new(0);
static COUNT: AtomicU32 = AtomicU32::new(0);

extern "C" fn on_signal(sig: libc::c_int) {
    let _ = FIRST.compare_exchange(0, sig, Ordering::SeqCst, Ordering::SeqCst);
    COUNT.fetch_add(1, Ordering::SeqCst);
}

/// Why the stop signals could not be handled.
#[derive(Debug)]
pub enum SignalError {
    /// `sigaction` refused the handler for this signal.
    Install {
        /// The signal.
        signal: i32,
        /// The OS's reason.
        source: std::io::Error,
    },
    /// The watcher thread could not start.
    Thread(std::io::Error),
}

impl std::fmt::Display for SignalError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SignalError::Install { signal, .. } => {
                write!(f, "cannot handle signal {signal}")
            }
            SignalError::Thread(_) => write!(f, "cannot start the signal watcher thread"),
        }
    }
}

impl std::error::Error for SignalError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            SignalError::Install { source, .. } | SignalError::Thread(source) => Some(source),
        }
    }
}

fn set_mask(how: libc::c_int, signals: &[i32]) -> Result<(), SignalError> {
    // SAFETY: a sigset built with sigemptyset / sigaddset, applied to the
    // calling thread only.
    let r = unsafe {
        let mut set: libc::sigset_t = std::mem::zeroed();
        libc::sigemptyset(&mut set);
        for &s in signals {
            libc::sigaddset(&mut set, s);
        }
        libc::pthread_sigmask(how, &set, std::ptr::null_mut())
    };
    if r == 0 {
        Ok(())
    } else {
        Err(SignalError::Install {
            signal: signals.first().copied().unwrap_or(0),
            source: std::io::Error::from_raw_os_error(r),
        })
    }
}

/// Makes `signals` land on a thread of their own: blocks them on the
/// calling thread (and so on every thread it starts from now on) and starts
/// one thread, which does nothing else, with them unblocked. Call it first
/// thing, on the main thread, before other threads start; handlers run as
/// before, on that thread.
pub fn route_to_own_thread(signals: &'static [i32]) -> Result<(), SignalError> {
    set_mask(libc::SIG_BLOCK, signals)?;
    std::thread::Builder::new()
        .name("rf-sig-sink".into())
        .spawn(move || {
            if set_mask(libc::SIG_UNBLOCK, signals).is_err() {
                return;
            }
            loop {
                std::thread::park();
            }
        })
        .map(|_| ())
        .map_err(SignalError::Thread)
}

/// Handles SIGINT and SIGTERM: `on_signal(n, sig)` runs on a watcher
/// thread for the `n`-th signal received (from 0), `sig` being the first
/// one's number. Call once per process, on the main thread, before other
/// threads start: the signals are blocked on it and on every thread it
/// starts later, and delivered to the watcher alone.
pub fn watch_stop_signals(
    on_signal_n: impl Fn(u32, i32) + Send + 'static,
) -> Result<(), SignalError> {
    for sig in [libc::SIGINT, libc::SIGTERM] {
        // SAFETY: a zeroed sigaction is a valid "no flags, empty mask"
        // value; the handler only touches atomics (async-signal-safe).
        let r = unsafe {
            let mut action: libc::sigaction = std::mem::zeroed();
            action.sa_sigaction = on_signal as extern "C" fn(libc::c_int) as libc::sighandler_t;
            action.sa_flags = libc::SA_RESTART;
            libc::sigemptyset(&mut action.sa_mask);
            libc::sigaction(sig, &action, std::ptr::null_mut())
        };
        if r != 0 {
            return Err(SignalError::Install {
                signal: sig,
                source: std::io::Error::last_os_error(),
            });
        }
    }
    set_mask(libc::SIG_BLOCK, &[libc::SIGINT, libc::SIGTERM])?;
    std::thread::Builder::new()
        .name("rf-signals".into())
        .spawn(move || {
            if set_mask(libc::SIG_UNBLOCK, &[libc::SIGINT, libc::SIGTERM]).is_err() {
                tracing::warn!("stop signals stay blocked: Ctrl-C will not stop the run");
            }
            let mut seen = 0;
            loop {
                let now = COUNT.load(Ordering::SeqCst);
                while seen < now {
                    on_signal_n(seen, FIRST.load(Ordering::SeqCst));
                    seen += 1;
                }
                std::thread::sleep(Duration::from_millis(10));
            }
        })
        .map(|_| ())
        .map_err(SignalError::Thread)
}

/// The first stop signal this process received, if any.
pub fn received() -> Option<i32> {
    match FIRST.load(Ordering::SeqCst) {
        0 => None,
        s => Some(s),
    }
}

/// The exit status of a run interrupted by `sig`, as shells report a
/// process killed by it: 128 + the signal number (130 for SIGINT, 143 for
/// SIGTERM), so a script tells an interrupted run from a complete one (0).
pub fn interrupted_exit_code(sig: i32) -> u8 {
    u8::try_from(128 + sig).unwrap_or(u8::MAX)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_interrupted_run_exits_as_shells_report_the_signal() {
        assert_eq!(interrupted_exit_code(libc::SIGINT), 130);
        assert_eq!(interrupted_exit_code(libc::SIGTERM), 143);
    }
}
