//! What a run measured: per-node latency and throughput, per-edge traffic and
//! drops. Printed at the end of `radarflow run` and written as JSON with
//! `--metrics FILE`.

use serde::{Deserialize, Serialize};
use std::fmt;
use std::time::Duration;

/// Percentiles of a set of durations: a node's `process` calls, or the
/// end-to-end ages of the data it worked on.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct LatencySummary {
    /// Calls measured.
    pub count: u64,
    /// Median, microseconds.
    pub p50_us: f64,
    /// 99th percentile, microseconds.
    pub p99_us: f64,
    /// Maximum, microseconds.
    pub max_us: f64,
    /// Mean, microseconds.
    pub mean_us: f64,
}

/// Nearest-rank percentile (`p` in whole percent) of sorted samples.
fn percentile(sorted: &[u64], p: usize) -> u64 {
    if sorted.is_empty() {
        return 0;
    }
    let rank = (p * sorted.len()).div_ceil(100);
    sorted[rank.clamp(1, sorted.len()) - 1]
}

impl LatencySummary {
    /// Summarises durations in nanoseconds.
    pub fn from_ns(samples: Vec<u64>) -> LatencySummary {
        let (n, max) = (
            samples.len() as u64,
            samples.iter().copied().max().unwrap_or(0),
        );
        LatencySummary::from_samples(samples, n, max)
    }

    /// Summarises a (possibly sub-sampled) set of durations in nanoseconds,
    /// with the true call count and maximum seen.
    pub fn from_samples(mut samples: Vec<u64>, count: u64, max_ns: u64) -> LatencySummary {
        if samples.is_empty() {
            return LatencySummary::default();
        }
        samples.sort_unstable();
        let us = |ns: u64| ns as f64 / 1000.0;
        LatencySummary {
            count,
            p50_us: us(percentile(&samples, 50)),
            p99_us: us(percentile(&samples, 99)),
            max_us: us(max_ns.max(*samples.last().unwrap_or(&0))),
            mean_us: samples.iter().sum::<u64>() as f64 / samples.len() as f64 / 1000.0,
        }
    }
}

/// How a node ended.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum NodeOutcome {
    /// Ran to end of stream.
    Finished,
    /// Stopped on request (Ctrl-C) or because the run was shutting down.
    Stopped,
    /// Failed (error or panic), after any restarts.
    Failed,
}

/// One node's figures.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct NodeMetrics {
    /// Node id.
    pub id: String,
    /// Plugin name.
    pub plugin: String,
    /// How it ended.
    pub outcome: NodeOutcome,
    /// Times `process` ran.
    pub fired: u64,
    /// Messages sent, all ports.
    pub sent: u64,
    /// `process` latency.
    pub latency: LatencySummary,
    /// End-to-end age of the data when `process` starts: from the source
    /// sending the frame (the oldest input's origin) to this node taking it
    /// up, so upstream stages and queueing included. Empty for sources.
    #[serde(default)]
    pub arrival_age: LatencySummary,
    /// End-to-end age when `process` returns: source send to this node's
    /// outputs (or, for a sink, its result) existing. Empty for sources.
    #[serde(default)]
    pub completion_age: LatencySummary,
    /// Firings per second of active time (first to last firing).
    pub throughput_hz: f64,
    /// Restarts after failures.
    pub restarts: u32,
    /// Errors seen (each failure, restarted or not).
    pub errors: Vec<String>,
    /// `process` calls that took longer than the node's `deadline_ms`
    /// (own time, waits on full downstream queues left out).
    #[serde(default)]
    pub deadline_misses: u64,
    /// Silences longer than an input's `timeout_ms`, all inputs (per edge
    /// in [`EdgeMetrics::timeouts`]).
    #[serde(default)]
    pub input_timeouts: u64,
}

/// One edge's figures.
#[derive(Clone, Debug, Serialize)]
pub struct EdgeMetrics {
    /// `node/port` of the producer.
    pub from: String,
    /// `node/port` of the consumer.
    pub to: String,
    /// Messages queued.
    pub sent: u64,
    /// Dropped because the queue was full (`drop_oldest`).
    pub dropped_full: u64,
    /// Dropped by `exact` synchronisation (no partner on another input).
    pub dropped_unmatched: u64,
    /// Largest queue length.
    pub max_queued: u64,
    /// Producer time spent waiting on a full queue (`block`), milliseconds.
    pub blocked_ms: f64,
    /// Times the consumer went longer than this input's `timeout_ms`
    /// without a message while the stream was open.
    #[serde(default)]
    pub timeouts: u64,
    /// Frames missing from the header sequence numbers that arrived on this
    /// edge (lost upstream or here, such as while a crashed stage restarted).
    /// Counted across processes; 0 in threads mode.
    pub sequence_gaps: u64,
    /// Frames that arrived on this edge with a sequence number not above
    /// the last one seen: repeats, such as a restarted source replaying
    /// from its first frame. Counted across processes; 0 in threads mode.
    #[serde(default)]
    pub sequence_repeats: u64,
}

/// A node failure, named.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct NodeFailure {
    /// Node id.
    pub node: String,
    /// Plugin name.
    pub plugin: String,
    /// What went wrong (panic message included).
    pub message: String,
    /// Whether it was a panic.
    pub panicked: bool,
}

impl fmt::Display for NodeFailure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "node `{}` ({}) {}: {}",
            self.node,
            self.plugin,
            if self.panicked { "panicked" } else { "failed" },
            self.message
        )
    }
}

/// Everything a run measured.
#[derive(Clone, Debug, Serialize)]
pub struct RunReport {
    /// Graph name.
    pub graph: String,
    /// Wall time of the run, seconds.
    pub wall_s: f64,
    /// Whether the run was stopped on request before its sources ended.
    pub interrupted: bool,
    /// Per node, in file order.
    pub nodes: Vec<NodeMetrics>,
    /// Per edge.
    pub edges: Vec<EdgeMetrics>,
    /// Failures that ended nodes (restarted failures are in `nodes[].errors`).
    pub failures: Vec<NodeFailure>,
    /// Per channel of the run's [`SendTap`](crate::executor::SendTap) (a
    /// recorder), what it took and dropped; empty (and left out of the
    /// JSON) without one.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub recording: Vec<TapChannelMetrics>,
}

/// What a [`SendTap`](crate::executor::SendTap) did with one channel.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq, Eq)]
pub struct TapChannelMetrics {
    /// The channel's name (a recorder's topic, `node/port`).
    pub topic: String,
    /// Messages the tap took.
    pub taken: u64,
    /// Messages it had to drop (its queue was full, or its writer had
    /// stopped).
    pub dropped: u64,
}

impl RunReport {
    /// Whether every node finished or stopped cleanly.
    pub fn succeeded(&self) -> bool {
        self.failures.is_empty()
    }

    /// The metrics of node `id`.
    pub fn node(&self, id: &str) -> Option<&NodeMetrics> {
        self.nodes.iter().find(|n| n.id == id)
    }

    /// Total messages lost to full queues and unmatched synchronisation.
    pub fn total_dropped(&self) -> u64 {
        self.edges
            .iter()
            .map(|e| e.dropped_full + e.dropped_unmatched)
            .sum()
    }

    pub(crate) fn wall(d: Duration) -> f64 {
        d.as_secs_f64()
    }
}

impl fmt::Display for RunReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "graph `{}`: {:.3} s{}",
            self.graph,
            self.wall_s,
            if self.interrupted {
                " (interrupted)"
            } else {
                ""
            }
        )?;
        writeln!(
            f,
            "  {:<18} {:<16} {:>8} {:>10} {:>10} {:>10} {:>10}  outcome",
            "node", "plugin", "fired", "p50 us", "p99 us", "max us", "rate Hz"
        )?;
        for n in &self.nodes {
            writeln!(
                f,
                "  {:<18} {:<16} {:>8} {:>10.1} {:>10.1} {:>10.1} {:>10.1}  {:?}{}",
                n.id,
                n.plugin,
                n.fired,
                n.latency.p50_us,
                n.latency.p99_us,
                n.latency.max_us,
                n.throughput_hz,
                n.outcome,
                if n.restarts > 0 {
                    format!(" ({} restarts)", n.restarts)
                } else {
                    String::new()
                }
            )?;
        }
        if self.nodes.iter().any(|n| n.completion_age.count > 0) {
            // Ages: from the source sending the frame (oldest input) to the
            // node starting ("in") and finishing ("done") its work on it.
            writeln!(
                f,
                "  {:<18} {:>12} {:>12} {:>12} {:>12} {:>12}",
                "end-to-end age",
                "in p50 ms",
                "in p99 ms",
                "done p50 ms",
                "done p99 ms",
                "done max ms"
            )?;
            let ms = |us: f64| us / 1000.0;
            for n in self.nodes.iter().filter(|n| n.completion_age.count > 0) {
                writeln!(
                    f,
                    "  {:<18} {:>12.2} {:>12.2} {:>12.2} {:>12.2} {:>12.2}",
                    n.id,
                    ms(n.arrival_age.p50_us),
                    ms(n.arrival_age.p99_us),
                    ms(n.completion_age.p50_us),
                    ms(n.completion_age.p99_us),
                    ms(n.completion_age.max_us),
                )?;
            }
        }
        writeln!(
            f,
            "  {:<28} {:<28} {:>8} {:>8} {:>9} {:>6} {:>10}",
            "edge from", "to", "sent", "dropped", "unmatched", "maxq", "blocked ms"
        )?;
        for e in &self.edges {
            writeln!(
                f,
                "  {:<28} {:<28} {:>8} {:>8} {:>9} {:>6} {:>10.1}",
                e.from,
                e.to,
                e.sent,
                e.dropped_full,
                e.dropped_unmatched,
                e.max_queued,
                e.blocked_ms
            )?;
        }
        for n in self.nodes.iter().filter(|n| n.deadline_misses > 0) {
            writeln!(
                f,
                "  deadline: {} missed its deadline {} time{} (process took longer than deadline_ms)",
                n.id,
                n.deadline_misses,
                if n.deadline_misses == 1 { "" } else { "s" }
            )?;
        }
        for e in self.edges.iter().filter(|e| e.timeouts > 0) {
            writeln!(
                f,
                "  timeout: {} -> {} went silent past timeout_ms {} time{}",
                e.from,
                e.to,
                e.timeouts,
                if e.timeouts == 1 { "" } else { "s" }
            )?;
        }
        for e in self.edges.iter().filter(|e| e.sequence_gaps > 0) {
            writeln!(
                f,
                "  gap: {} -> {} missed {} frame{} (sequence numbers skipped)",
                e.from,
                e.to,
                e.sequence_gaps,
                if e.sequence_gaps == 1 { "" } else { "s" }
            )?;
        }
        for e in self.edges.iter().filter(|e| e.sequence_repeats > 0) {
            writeln!(
                f,
                "  repeat: {} -> {} saw {} frame{} again (sequence numbers went back: a producer restarted from an earlier frame)",
                e.from,
                e.to,
                e.sequence_repeats,
                if e.sequence_repeats == 1 { "" } else { "s" }
            )?;
        }
        for r in self.recording.iter().filter(|r| r.dropped > 0) {
            writeln!(
                f,
                "  record: {} dropped {} of {} message{} (the recorder fell behind; the graph did not wait)",
                r.topic,
                r.dropped,
                r.taken + r.dropped,
                if r.taken + r.dropped == 1 { "" } else { "s" }
            )?;
        }
        for fail in &self.failures {
            writeln!(f, "  FAILED: {fail}")?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_use_nearest_rank() {
        let s = LatencySummary::from_ns((1..=100).map(|i| i * 1000).collect());
        assert_eq!(s.count, 100);
        assert_eq!(s.p50_us, 50.0);
        assert_eq!(s.p99_us, 99.0);
        assert_eq!(s.max_us, 100.0);
        assert_eq!(s.mean_us, 50.5);
        assert_eq!(LatencySummary::from_ns(vec![]), LatencySummary::default());
    }

    fn node(id: &str, ages_ms: Option<(f64, f64)>) -> NodeMetrics {
        let age = |ms: f64| LatencySummary {
            count: 1,
            p50_us: ms * 1000.0,
            p99_us: ms * 1000.0,
            max_us: ms * 1000.0,
            mean_us: ms * 1000.0,
        };
        NodeMetrics {
            id: id.into(),
            plugin: "p".into(),
            outcome: NodeOutcome::Finished,
            fired: 1,
            sent: 1,
            latency: LatencySummary::default(),
            arrival_age: ages_ms.map(|a| age(a.0)).unwrap_or_default(),
            completion_age: ages_ms.map(|a| age(a.1)).unwrap_or_default(),
            throughput_hz: 0.0,
            restarts: 0,
            errors: Vec::new(),
            deadline_misses: 0,
            input_timeouts: 0,
        }
    }

    #[test]
    fn the_report_lists_end_to_end_ages_of_consumers_only() {
        let report = RunReport {
            graph: "g".into(),
            wall_s: 1.0,
            interrupted: false,
            nodes: vec![node("src", None), node("stage", Some((12.5, 20.25)))],
            edges: Vec::new(),
            failures: Vec::new(),
            recording: Vec::new(),
        };
        let text = report.to_string();
        let ages: Vec<&str> = text
            .lines()
            .skip_while(|l| !l.contains("end-to-end age"))
            .skip(1)
            .take_while(|l| !l.contains("edge from"))
            .collect();
        assert_eq!(ages.len(), 1, "{text}");
        let cols: Vec<&str> = ages[0].split_whitespace().collect();
        assert_eq!(cols, ["stage", "12.50", "12.50", "20.25", "20.25", "20.25"]);
        // Metrics files written before ages existed still load.
        let old = r#"{"id":"a","plugin":"p","outcome":"finished","fired":0,"sent":0,
            "latency":{"count":0,"p50_us":0,"p99_us":0,"max_us":0,"mean_us":0},
            "throughput_hz":0,"restarts":0,"errors":[]}"#;
        let m: NodeMetrics = serde_json::from_str(old).unwrap();
        assert_eq!(m.completion_age, LatencySummary::default());
    }
}
