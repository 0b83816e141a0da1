//! Deciding when a node with several inputs fires.

use crate::executor::edge::EdgeStats;
use crate::graph::{SyncKey, SyncPolicy};
use crate::message::Message;
use std::collections::VecDeque;
use std::sync::Arc;
use std::sync::atomic::Ordering;

/// Pending messages of a node's inputs, and the firing rule.
pub struct InputSync {
    policy: SyncPolicy,
    pending: Vec<VecDeque<Message>>,
    latest: Vec<Option<Message>>,
    closed: Vec<bool>,
    depth: Vec<usize>,
    stats: Vec<Arc<EdgeStats>>,
}

fn key(msg: &Message, key: SyncKey) -> u64 {
    match key {
        SyncKey::Sequence => msg.header().sequence,
        SyncKey::Timestamp => msg.header().stamp_ns,
    }
}

impl InputSync {
    /// Sync state for inputs with these queue depths and edge counters.
    pub fn new(policy: SyncPolicy, depth: Vec<usize>, stats: Vec<Arc<EdgeStats>>) -> InputSync {
        let n = depth.len();
        InputSync {
            policy,
            pending: vec![VecDeque::new(); n],
            latest: vec![None; n],
            closed: vec![false; n],
            depth,
            stats,
        }
    }

    /// Takes a message on input `i`; returns the input sets ready to fire,
    /// in order.
    pub fn push(&mut self, i: usize, msg: Message) -> Vec<Vec<Option<Message>>> {
        let n = self.pending.len();
        if n == 1 {
            return vec![vec![Some(msg)]];
        }
        match self.policy {
            SyncPolicy::Latest => {
                self.latest[i] = Some(msg);
                if self.latest.iter().all(Option::is_some) {
                    vec![self.latest.clone()]
                } else {
                    Vec::new()
                }
            }
            SyncPolicy::Exact(k) => {
                self.pending[i].push_back(msg);
                if self.pending[i].len() > self.depth[i] {
                    self.pending[i].pop_front();
                    self.stats[i]
                        .dropped_unmatched
                        .fetch_add(1, Ordering::Relaxed);
                }
                let mut ready = Vec::new();
                while self.pending.iter().all(|q| !q.is_empty()) {
                    let target = self
                        .pending
                        .iter()
                        .filter_map(|q| q.front().map(|m| key(m, k)))
                        .max()
                        .unwrap_or(0);
                    let mut aligned = true;
                    for (j, q) in self.pending.iter_mut().enumerate() {
                        while q.front().is_some_and(|m| key(m, k) < target) {
                            q.pop_front();
                            self.stats[j]
                                .dropped_unmatched
                                .fetch_add(1, Ordering::Relaxed);
                        }
                        aligned &= !q.is_empty();
                    }
                    if !aligned {
                        break;
                    }
                    ready.push(self.pending.iter_mut().map(|q| q.pop_front()).collect());
                }
                ready
            }
        }
    }

    /// Records that input `i` has ended; returns whether the node can never
    /// fire again (and should end).
    pub fn close(&mut self, i: usize) -> bool {
        self.closed[i] = true;
        match self.policy {
            SyncPolicy::Latest => self.closed.iter().all(|&c| c),
            SyncPolicy::Exact(_) => {
                let done =
                    (0..self.pending.len()).any(|j| self.closed[j] && self.pending[j].is_empty());
                if done {
                    for (j, q) in self.pending.iter_mut().enumerate() {
                        self.stats[j]
                            .dropped_unmatched
                            .fetch_add(q.len() as u64, Ordering::Relaxed);
                        q.clear();
                    }
                }
                done
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::message::{MessageHeader, MessageLayout, OutputMessage, PooledBuffer, Storage};

    fn msg(seq: u64) -> Message {
        let header = MessageHeader {
            sequence: seq,
            stamp_ns: seq * 10,
            ..Default::default()
        };
        let layout = Arc::new(MessageLayout::new(&[]));
        OutputMessage::new(header, layout, Storage::Pooled(PooledBuffer::unpooled(0))).freeze()
    }

    fn seqs(sets: &[Vec<Option<Message>>]) -> Vec<Vec<u64>> {
        sets.iter()
            .map(|s| {
                s.iter()
                    .map(|m| m.as_ref().unwrap().header().sequence)
                    .collect()
            })
            .collect()
    }

    fn two(policy: SyncPolicy) -> (InputSync, Vec<Arc<EdgeStats>>) {
        let stats = vec![
            Arc::new(EdgeStats::default()),
            Arc::new(EdgeStats::default()),
        ];
        (InputSync::new(policy, vec![4, 4], stats.clone()), stats)
    }

    #[test]
    fn exact_matches_equal_sequences_and_drops_orphans() {
        let (mut s, stats) = two(SyncPolicy::Exact(SyncKey::Sequence));
        assert!(s.push(0, msg(0)).is_empty());
        assert!(s.push(0, msg(1)).is_empty());
        assert_eq!(seqs(&s.push(1, msg(1))), vec![vec![1, 1]]);
        assert_eq!(stats[0].dropped_unmatched.load(Ordering::Relaxed), 1);
        assert!(s.push(1, msg(2)).is_empty());
        assert_eq!(seqs(&s.push(0, msg(2))), vec![vec![2, 2]]);
        assert!(s.push(0, msg(3)).is_empty());
        assert!(
            s.close(1),
            "input 1 ended with nothing pending: no match is possible"
        );
    }

    #[test]
    fn exact_on_timestamps() {
        let (mut s, _) = two(SyncPolicy::Exact(SyncKey::Timestamp));
        s.push(0, msg(5));
        assert_eq!(seqs(&s.push(1, msg(5))), vec![vec![5, 5]]);
    }

    #[test]
    fn latest_fires_on_every_message_once_all_have_one() {
        let (mut s, _) = two(SyncPolicy::Latest);
        assert!(s.push(0, msg(0)).is_empty());
        assert_eq!(seqs(&s.push(1, msg(7))), vec![vec![0, 7]]);
        assert_eq!(seqs(&s.push(0, msg(1))), vec![vec![1, 7]]);
        assert!(!s.close(0));
        assert!(s.close(1));
    }
}
