//! A shared request to stop a run (Ctrl-C, a failed node, a test), and whether the
//! run failed: what a node's `stop` asks (see [`run_has_failed`]) before it replaces
//! an earlier complete result with this run's.

use std::cell::RefCell;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex, OnceLock};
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
    failed: AtomicBool,
    /// A file shared by the processes of one run (process isolation): written by
    /// [`StopSignal::fail`], its existence is a failure seen by every process.
    marker: OnceLock<PathBuf>,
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

    /// Raises the signal because a node failed for good (no restart left): the rest of
    /// the graph drains as for [`request`](Self::request), and [`has_failed`](Self::has_failed)
    /// says so from then on (in every process of the run, once a marker file is set).
    pub fn fail(&self) {
        self.inner.failed.store(true, Ordering::Release);
        if let Some(m) = self.inner.marker.get()
            && let Err(e) = std::fs::write(m, b"failed\n")
        {
            tracing::warn!("cannot write the run's failure marker {}: {e}", m.display());
        }
        self.request();
    }

    /// Whether a node of this run failed for good (in this process, or, with a marker
    /// file, in any process of the run).
    pub fn has_failed(&self) -> bool {
        self.inner.failed.load(Ordering::Acquire)
            || self.inner.marker.get().is_some_and(|m| m.exists())
    }

    /// Shares failures between the processes of one run through the file `path` (it is
    /// created on failure; the run's folder is removed with it). Set once; later calls
    /// are ignored.
    pub fn set_failure_marker(&self, path: PathBuf) {
        let _ = self.inner.marker.set(path);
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

thread_local! {
    /// The run of the node whose thread this is (set by the executor around the node's
    /// life, `None` elsewhere).
    static CURRENT_RUN: RefCell<Option<StopSignal>> = const { RefCell::new(None) };
}

/// Sets [`run_has_failed`]'s run for the calling thread until the guard is dropped (the
/// executor sets it on every node thread; a test of a stage's `stop` sets it by hand).
pub struct CurrentRunGuard;

impl CurrentRunGuard {
    /// Makes `stop` the calling thread's run.
    pub fn new(stop: &StopSignal) -> CurrentRunGuard {
        CURRENT_RUN.with(|c| *c.borrow_mut() = Some(stop.clone()));
        CurrentRunGuard
    }
}

impl Drop for CurrentRunGuard {
    fn drop(&mut self) {
        CURRENT_RUN.with(|c| *c.borrow_mut() = None);
    }
}

/// Whether a node of the calling node's run has failed for good, asked from a plugin's
/// `stop` (on the node's thread). An evaluator asks before it replaces the result of an
/// earlier, complete run with this one's (see `radarflow_kinds::results_file::add_row`). False
/// outside a node's thread, and in a plugin loaded from a shared library (it has its
/// own copy of this crate; the plugin ABI is unchanged).
pub fn run_has_failed() -> bool {
    CURRENT_RUN.with(|c| c.borrow().as_ref().is_some_and(StopSignal::has_failed))
}

/// Whether the calling node's run has been asked to stop (Ctrl-C, a failed
/// node), asked from a plugin's `process` that waits on its own: a source
/// that paces itself (a replay at recorded speed) sleeps in short slices and
/// asks this between them, so a stop is not held up by its wait. False
/// outside a node's thread, and in a plugin loaded from a shared library
/// (as [`run_has_failed`]).
pub fn run_stop_requested() -> bool {
    CURRENT_RUN.with(|c| c.borrow().as_ref().is_some_and(StopSignal::is_requested))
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

    #[test]
    fn a_failure_is_seen_through_the_marker_by_another_signal_of_the_run() {
        let dir = tempfile::tempdir().unwrap();
        let marker = dir.path().join("failed");
        let (a, b) = (StopSignal::new(), StopSignal::new());
        a.set_failure_marker(marker.clone());
        b.set_failure_marker(marker.clone());
        assert!(!a.has_failed() && !b.has_failed());
        a.request();
        assert!(!b.has_failed(), "a stop request is not a failure");
        a.fail();
        assert!(a.is_requested() && a.has_failed());
        assert!(b.has_failed(), "the other process's signal sees the marker");
        assert!(!b.is_requested());
        assert!(!run_has_failed(), "no run on this thread");
        assert!(!run_stop_requested(), "no run on this thread");
        let _g = CurrentRunGuard::new(&b);
        assert!(run_has_failed());
        assert!(!run_stop_requested(), "b was not asked to stop");
        b.request();
        assert!(run_stop_requested());
    }
}
