//! Time limits of a node: a deadline on each `process` call, what to do when
//! it is missed, and the watchdog that declares a node hung when a call
//! never returns.
//!
//! ```toml
//! [runtime]
//! watchdog_ms = 30000        # default of every node; 0 turns the watchdog off
//!
//! [[node]]
//! deadline_ms = 50           # a `process` call longer than this is counted and logged
//! on_deadline = "warn"       # "warn" | "restart" (needs restart = "on-failure") | "stop"
//! watchdog_ms = 5000         # this node's watchdog (overrides [runtime])
//! inputs = { in = { from = "src/out", timeout_ms = 500 } }  # silence longer than this is counted
//! ```
//!
//! Both limits count the node's own time in `process`: time spent waiting
//! for a full downstream queue (backpressure) is left out, so a slow
//! consumer does not make its producer late or hung.

use std::time::Duration;

/// Default of `[runtime] watchdog_ms`: generous, so that only a node that
/// has really stopped returning trips it.
pub const DEFAULT_WATCHDOG_MS: u64 = 30_000;

/// What happens when a `process` call takes longer than `deadline_ms`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum DeadlineAction {
    /// Count and log it; go on.
    #[default]
    Warn,
    /// Count and log it, then stop the instance and create a new one,
    /// counted as a restart under the node's `max_restarts`.
    Restart,
    /// Count and log it, then fail the node with an error naming the
    /// deadline and the frame (the run stops as for any failure).
    Stop,
}

impl DeadlineAction {
    /// The value as written in a graph file.
    pub fn as_str(self) -> &'static str {
        match self {
            DeadlineAction::Warn => "warn",
            DeadlineAction::Restart => "restart",
            DeadlineAction::Stop => "stop",
        }
    }

    /// The action named `s` as written in a graph file.
    pub fn from_name(s: &str) -> Option<DeadlineAction> {
        match s {
            "warn" => Some(DeadlineAction::Warn),
            "restart" => Some(DeadlineAction::Restart),
            "stop" => Some(DeadlineAction::Stop),
            _ => None,
        }
    }
}

/// The values `on_deadline` accepts.
pub const DEADLINE_ACTIONS: [&str; 3] = ["warn", "restart", "stop"];

/// A node's time limits as written (see the module documentation).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct NodeDeadline {
    /// Longest a `process` call should take, milliseconds.
    pub deadline_ms: Option<u64>,
    /// What a missed deadline does.
    pub on_deadline: DeadlineAction,
    /// This node's watchdog, milliseconds (0: off); `None`: the run's
    /// default (see [`NodeDeadline::watchdog`]).
    pub watchdog_ms: Option<u64>,
}

impl NodeDeadline {
    /// The deadline, if any.
    pub fn deadline(&self) -> Option<Duration> {
        self.deadline_ms.map(Duration::from_millis)
    }

    /// The watchdog time of this node, `None` when off: the node's own
    /// `watchdog_ms`, else the run's (`[runtime] watchdog_ms`), but never
    /// less than twice the node's deadline (a node allowed 20 s per frame
    /// is not hung at 30 s). 0 turns it off.
    pub fn watchdog(&self, runtime_watchdog_ms: u64) -> Option<Duration> {
        let ms = match self.watchdog_ms {
            Some(ms) => ms,
            None if runtime_watchdog_ms == 0 => 0,
            None => runtime_watchdog_ms.max(self.deadline_ms.unwrap_or(0).saturating_mul(2)),
        };
        (ms > 0).then(|| Duration::from_millis(ms))
    }

    /// What is wrong with this combination, if anything: a watchdog no
    /// longer than the deadline would declare the node hung before it is
    /// even late; `restart` needs a restart policy to count against.
    pub fn problem(&self, restart_on_failure: bool) -> Option<(&'static str, String, String)> {
        if let (Some(d), Some(w)) = (self.deadline_ms, self.watchdog_ms)
            && w > 0
            && w <= d
        {
            return Some((
                "watchdog_ms",
                format!("`watchdog_ms` = {w} must be longer than `deadline_ms` = {d}"),
                "the watchdog is for a call that never returns; make it several times the deadline"
                    .into(),
            ));
        }
        if self.on_deadline == DeadlineAction::Restart && !restart_on_failure {
            return Some((
                "on_deadline",
                "`on_deadline = \"restart\"` needs `restart = \"on-failure\"` (its restarts count against `max_restarts`)".into(),
                "add `restart = \"on-failure\"`, or use on_deadline = \"warn\" or \"stop\"".into(),
            ));
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_watchdog_defaults_to_the_runtime_value_but_not_below_twice_the_deadline() {
        let none = NodeDeadline::default();
        assert_eq!(none.watchdog(30_000), Some(Duration::from_secs(30)));
        assert_eq!(none.watchdog(0), None);
        let slow = NodeDeadline {
            deadline_ms: Some(20_000),
            ..NodeDeadline::default()
        };
        assert_eq!(slow.watchdog(30_000), Some(Duration::from_secs(40)));
        assert_eq!(slow.watchdog(0), None);
        let own = NodeDeadline {
            watchdog_ms: Some(500),
            ..NodeDeadline::default()
        };
        assert_eq!(own.watchdog(30_000), Some(Duration::from_millis(500)));
        let off = NodeDeadline {
            watchdog_ms: Some(0),
            ..NodeDeadline::default()
        };
        assert_eq!(off.watchdog(30_000), None);
    }

    #[test]
    fn a_watchdog_within_the_deadline_and_restart_without_a_policy_are_refused() {
        let d = NodeDeadline {
            deadline_ms: Some(100),
            watchdog_ms: Some(100),
            ..NodeDeadline::default()
        };
        assert_eq!(d.problem(false).map(|p| p.0), Some("watchdog_ms"));
        let r = NodeDeadline {
            deadline_ms: Some(100),
            on_deadline: DeadlineAction::Restart,
            watchdog_ms: None,
        };
        assert_eq!(r.problem(false).map(|p| p.0), Some("on_deadline"));
        assert_eq!(r.problem(true), None);
        for name in DEADLINE_ACTIONS {
            assert_eq!(
                DeadlineAction::from_name(name).map(|a| a.as_str()),
                Some(name)
            );
        }
    }

    #[test]
    fn the_graph_file_refuses_bad_deadline_keys_by_node_and_line() {
        let text = r#"
[graph]
name = "g"
[runtime]
watchdog_ms = -1
[[node]]
id = "a"
plugin = "nowhere"
on_deadline = "restart"
[[node]]
id = "b"
plugin = "nowhere"
deadline_ms = 100
watchdog_ms = 50
on_deadline = "explode"
inputs = { in = { from = "a/out", timeout_ms = 0 } }
[[node]]
id = "c"
plugin = "nowhere"
deadline_ms = 100
on_deadline = "restart"
"#;
        let mut reg = crate::registry::PluginRegistry::default();
        let err = super::super::load_graph_str(text, std::path::Path::new("g.toml"), &mut reg, &[])
            .expect_err("bad graph");
        let all = err.to_string();
        for want in [
            "[runtime]: `watchdog_ms` must be >= 0",
            "node `a`: `on_deadline` only applies with `deadline_ms`",
            "node `b`: `watchdog_ms` = 50 must be longer than `deadline_ms` = 100",
            "node `b`: `on_deadline` = \"explode\" is not one of: \"warn\", \"restart\", \"stop\"",
            "node `b`: input `in`: `timeout_ms` must be >= 1",
            "node `c`: `on_deadline = \"restart\"` needs `restart = \"on-failure\"`",
        ] {
            assert!(all.contains(want), "missing {want:?} in:\n{all}");
        }
    }
}
