//! A shared request to stop a run (Ctrl-C, a failed node, a test).

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::Duration;

/// Asks sources to stop producing; the rest of the graph then drains and ends
/// by itself, so no message in flight is lost. Cheap to clone and to poll.
#[derive(Clone, Default)]
pub struct StopSignal {
    inner: Arc<StopInner>,
}

#[derive(Default)]
struct StopInner {
    requested: AtomicBool,
    lock: Mutex<()>,
    wake: Condvar,
}

impl StopSignal {
    /// A signal not yet raised.
    pub fn new() -> StopSignal {
        StopSignal::default()
    }

    /// Raises the signal (idempotent) and wakes anyone waiting on it.
    pub fn request(&self) {
        self.inner.requested.store(true, Ordering::Release);
        let _guard = self.inner.lock.lock().unwrap_or_else(|p| p.into_inner());
        self.inner.wake.notify_all();
    }

    /// Whether the signal was raised.
    pub fn is_requested(&self) -> bool {
        self.inner.requested.load(Ordering::Acquire)
    }

    /// Sleeps for `d` or until the signal is raised; returns whether it was.
    pub fn wait_timeout(&self, d: Duration) -> bool {
        let guard = self.inner.lock.lock().unwrap_or_else(|p| p.into_inner());
        if self.is_requested() {
            return true;
        }
        let _ = self
            .inner
            .wake
            .wait_timeout_while(guard, d, |_| !self.is_requested());
        self.is_requested()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Instant;

    #[test]
    fn a_raised_signal_cuts_a_wait_short() {
        let s = StopSignal::new();
        assert!(!s.wait_timeout(Duration::from_millis(1)));
        let s2 = s.clone();
        let t = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(20));
            s2.request();
        });
        let t0 = Instant::now();
        assert!(s.wait_timeout(Duration::from_secs(10)));
        assert!(t0.elapsed() < Duration::from_secs(5));
        t.join().unwrap();
    }
}
