//! Per-input silence of a consumer: an input with `timeout_ms` that gets no
//! message for that long while its stream is open is counted (in its
//! edge's [`EdgeStats::timeouts`]) and logged once per silence, with the
//! node, the input, its producer, how long and the last sequence seen (the
//! deadline event of ROS 2's quality of service, for a consumer).

use crate::executor::edge::EdgeStats;
use crossbeam_channel::Receiver;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

/// Longest a consumer waits before it looks at its inputs again: whether a
/// producer was abandoned (declared hung) or an input went silent.
pub const POLL: Duration = Duration::from_millis(50);

struct Watch {
    timeout: Option<Duration>,
    /// Last message seen (or the stream's start, or the end of the last
    /// reported silence's start).
    last: Instant,
    /// The current silence was reported already.
    reported: bool,
    last_seq: Option<u64>,
    closed: bool,
}

/// The silence watch of one consumer's inputs.
pub struct InputWatch {
    node: String,
    names: Vec<String>,
    producers: Vec<String>,
    stats: Vec<Arc<EdgeStats>>,
    inputs: Vec<Watch>,
}

impl InputWatch {
    /// Watches inputs `names` (fed by `producers`, counted in `stats`)
    /// with these timeouts, from now.
    pub fn new(
        node: &str,
        names: &[String],
        producers: &[String],
        stats: &[Arc<EdgeStats>],
        timeouts: &[Option<Duration>],
    ) -> InputWatch {
        let now = Instant::now();
        InputWatch {
            node: node.to_string(),
            names: names.to_vec(),
            producers: producers.to_vec(),
            stats: stats.to_vec(),
            inputs: timeouts
                .iter()
                .map(|&timeout| Watch {
                    timeout,
                    last: now,
                    reported: false,
                    last_seq: None,
                    closed: false,
                })
                .collect(),
        }
    }

    /// How long to wait for the next message: until the earliest silence
    /// not reported yet is due, at most [`POLL`].
    pub fn wait(&self) -> Duration {
        let now = Instant::now();
        self.inputs
            .iter()
            .filter(|w| !w.closed && !w.reported)
            .filter_map(|w| {
                w.timeout
                    .map(|t| (w.last + t).saturating_duration_since(now))
            })
            .fold(POLL, Duration::min)
            // Past due: look at once, but never spin on it.
            .max(Duration::from_millis(1))
    }

    /// A message with sequence `seq` arrived on input `i`.
    pub fn arrived(&mut self, i: usize, seq: u64) {
        let w = &mut self.inputs[i];
        w.last = Instant::now();
        w.reported = false;
        w.last_seq = Some(seq);
    }

    /// Input `i` has ended: its silence is no longer a timeout.
    pub fn closed(&mut self, i: usize) {
        self.inputs[i].closed = true;
    }

    /// Whether input `i` has ended.
    pub fn is_closed(&self, i: usize) -> bool {
        self.inputs[i].closed
    }

    /// Counts and logs every open input silent past its timeout and not
    /// reported yet. An input with messages waiting in its channel (held
    /// back by synchronisation) is not silent.
    pub fn check(&mut self, receivers: &[Receiver<crate::message::Message>]) {
        let now = Instant::now();
        for (i, w) in self.inputs.iter_mut().enumerate() {
            let Some(timeout) = w.timeout else { continue };
            if w.closed || w.reported {
                continue;
            }
            if receivers.get(i).is_some_and(|r| !r.is_empty()) {
                w.last = now;
                continue;
            }
            let silent = now.duration_since(w.last);
            if silent < timeout {
                continue;
            }
            w.reported = true;
            self.stats[i].timeouts.fetch_add(1, Ordering::Relaxed);
            let last = w
                .last_seq
                .map_or_else(|| "none yet".to_string(), |s| s.to_string());
            tracing::warn!(
                node = %self.node,
                input = %self.names[i],
                producer = %self.producers[i],
                "input timeout: no message on `{}/{}` from `{}` for {} ms (timeout_ms = {}); last sequence seen: {last}",
                self.node,
                self.names[i],
                self.producers[i],
                silent.as_millis(),
                timeout.as_millis()
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_silence_is_counted_once_and_again_after_a_message() {
        let stats = vec![Arc::new(EdgeStats::live()), Arc::new(EdgeStats::live())];
        let (_tx, rx) = crossbeam_channel::bounded(4);
        let (_tx2, rx2) = crossbeam_channel::bounded(4);
        let receivers = [rx, rx2];
        let mut w = InputWatch::new(
            "n",
            &["a".into(), "b".into()],
            &["p/a".into(), "p/b".into()],
            &stats,
            &[Some(Duration::from_millis(30)), None],
        );
        assert!(w.wait() <= Duration::from_millis(30));
        w.check(&receivers);
        assert_eq!(stats[0].timeouts.load(Ordering::Relaxed), 0, "not yet");
        std::thread::sleep(Duration::from_millis(40));
        w.check(&receivers);
        w.check(&receivers);
        assert_eq!(
            stats[0].timeouts.load(Ordering::Relaxed),
            1,
            "once per silence"
        );
        assert_eq!(w.wait(), POLL, "nothing left to time");
        w.arrived(0, 5);
        std::thread::sleep(Duration::from_millis(40));
        w.check(&receivers);
        assert_eq!(stats[0].timeouts.load(Ordering::Relaxed), 2);
        w.arrived(0, 6);
        w.closed(0);
        std::thread::sleep(Duration::from_millis(40));
        w.check(&receivers);
        assert_eq!(
            stats[0].timeouts.load(Ordering::Relaxed),
            2,
            "an ended input is not silent"
        );
        assert_eq!(
            stats[1].timeouts.load(Ordering::Relaxed),
            0,
            "no timeout set"
        );
    }
}
