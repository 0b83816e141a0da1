//! The origin time of a message: when the source sent the frame it derives
//! from, on the system-wide monotonic clock.
//!
//! The runtime (not the plugin) stamps it: a source's message gets the time
//! it is sent, and a message a stage sends gets the origin of the oldest
//! input of that firing. So at any stage `now - origin` is the end-to-end
//! age of the data, the figure dora-rs, copper-rs and ROS 2 tracing report
//! beside per-stage latency. It is kept apart from [`MessageHeader`]
//! (which plugins overwrite freely with their inputs' or their own headers)
//! so that no plugin can lose or forge it.
//!
//! The clock is `CLOCK_MONOTONIC`, which on Linux is one clock for the
//! whole machine: ages stay comparable when a message crosses from one
//! process to another over shared memory.
//!
//! [`MessageHeader`]: crate::message::MessageHeader

/// Nanoseconds on the system-wide monotonic clock (`CLOCK_MONOTONIC`), the
/// clock of message origins. Never 0 on a running system (it counts from
/// boot), which lets transports use 0 for "no origin".
#[cfg(unix)]
pub fn monotonic_now_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec for the duration of the
    // call; CLOCK_MONOTONIC is always supported, so the call cannot fail on
    // a conforming system (it would leave `ts` zeroed, read as "no origin").
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    (ts.tv_sec as u64)
        .saturating_mul(1_000_000_000)
        .saturating_add(ts.tv_nsec as u64)
}

/// Nanoseconds on a monotonic clock, the clock of message origins. Off
/// Unix there is no process isolation, so a per-process anchor is enough;
/// it starts at 1 so that 0 still means "no origin".
#[cfg(not(unix))]
pub fn monotonic_now_ns() -> u64 {
    use std::sync::OnceLock;
    use std::time::Instant;
    static ANCHOR: OnceLock<Instant> = OnceLock::new();
    let anchor = *ANCHOR.get_or_init(Instant::now);
    1 + anchor.elapsed().as_nanos() as u64
}

/// The origin of the data a firing works on: the oldest of its inputs'
/// origins (`None` when no input carries one, as for a source).
pub fn oldest_origin<I: IntoIterator<Item = Option<u64>>>(origins: I) -> Option<u64> {
    origins.into_iter().flatten().min()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_clock_is_monotonic_and_nonzero() {
        let a = monotonic_now_ns();
        std::thread::sleep(std::time::Duration::from_millis(2));
        let b = monotonic_now_ns();
        assert!(a > 0);
        assert!(b >= a + 2_000_000, "{a} -> {b}");
    }

    #[test]
    fn the_oldest_present_origin_wins() {
        assert_eq!(
            oldest_origin([Some(30), None, Some(10), Some(20)]),
            Some(10)
        );
        assert_eq!(oldest_origin([None, None]), None);
        assert_eq!(oldest_origin(std::iter::empty()), None);
    }
}
