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
    window: Vec<usize>,
    lossless: Vec<bool>,
    stats: Vec<Arc<EdgeStats>>,
}

fn key(msg: &Message, key: SyncKey) -> u64 {
    match key {
        SyncKey::Sequence => msg.header().sequence,
        SyncKey::Timestamp => msg.header().stamp_ns,
    }
}

impl InputSync {
    /// Sync state for inputs with these windows (most messages held back per
    /// input while waiting for partners), whether each input is lossless
    /// (`block`: it is not read while its window is full) or drops its
    /// oldest pending message, and the edge counters.
    pub fn new(
        policy: SyncPolicy,
        window: Vec<usize>,
        lossless: Vec<bool>,
        stats: Vec<Arc<EdgeStats>>,
    ) -> InputSync {
        let n = window.len();
        InputSync {
            policy,
            pending: vec![VecDeque::new(); n],
            latest: vec![None; n],
            closed: vec![false; n],
            window,
            lossless,
            stats,
        }
    }

    /// Whether input `i` should be read now: it is open, and unless it may
    /// drop, its window of pending messages is not full.
    pub fn wants(&self, i: usize) -> bool {
        let held_back = matches!(self.policy, SyncPolicy::Exact(_))
            && self.lossless[i]
            && self.pending[i].len() >= self.window[i].max(1);
        !self.closed[i] && !held_back
    }

    /// Takes a message on input `i`; returns the input sets ready to fire,
    /// in order. Under `exact`, every set holds one message per input, all
    /// with the same key.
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
                if self.pending[i].len() > self.window[i].max(1) {
                    self.pending[i].pop_front();
                    self.stats[i]
                        .dropped_unmatched
                        .fetch_add(1, Ordering::Relaxed);
                }
                let mut ready = Vec::new();
                'align: while self.pending.iter().all(|q| !q.is_empty()) {
                    let target = self
                        .pending
                        .iter()
                        .filter_map(|q| q.front().map(|m| key(m, k)))
                        .max()
                        .unwrap_or(0);
                    for (j, q) in self.pending.iter_mut().enumerate() {
                        while q.front().is_some_and(|m| key(m, k) < target) {
                            q.pop_front();
                            self.stats[j]
                                .dropped_unmatched
                                .fetch_add(1, Ordering::Relaxed);
                        }
                        if q.front().map(|m| key(m, k)) != Some(target) {
                            // Empty, or this input skipped `target`: look again.
                            continue 'align;
                        }
                    }
                    ready.push(self.pending.iter_mut().map(|q| q.pop_front()).collect());
                }
                ready
            }
        }
    }

    /// Whether the node can never fire again: under `exact`, an input has
    /// ended with nothing pending; under `latest`, an input ended without ever
    /// delivering, or all have ended.
    pub fn exhausted(&self) -> bool {
        let n = self.pending.len();
        match self.policy {
            _ if n == 1 => self.closed[0],
            SyncPolicy::Latest => {
                self.closed.iter().all(|&c| c)
                    || (0..n).any(|j| self.closed[j] && self.latest[j].is_none())
            }
            SyncPolicy::Exact(_) => (0..n).any(|j| self.closed[j] && self.pending[j].is_empty()),
        }
    }

    /// Records that input `i` has ended; returns [`InputSync::exhausted`].
    /// Messages still pending when the node is exhausted are counted as
    /// unmatched.
    pub fn close(&mut self, i: usize) -> bool {
        self.closed[i] = true;
        let done = self.exhausted();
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
        (
            InputSync::new(policy, vec![4, 4], vec![false, false], stats.clone()),
            stats,
        )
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
    fn exact_never_pairs_different_keys_across_gaps() {
        let (mut s, _) = two(SyncPolicy::Exact(SyncKey::Sequence));
        // Input 0 lost 3, input 1 lost 4.
        for q in [0, 1, 2] {
            s.push(0, msg(q));
            assert_eq!(seqs(&s.push(1, msg(q))), vec![vec![q, q]]);
        }
        assert!(s.push(1, msg(3)).is_empty());
        assert!(s.push(1, msg(5)).is_empty());
        assert!(
            s.push(0, msg(4)).is_empty(),
            "4 has no partner: it must not pair with 5"
        );
        assert_eq!(seqs(&s.push(0, msg(5))), vec![vec![5, 5]]);
    }

    #[test]
    fn exact_is_exhausted_once_a_closed_input_drains() {
        let (mut s, _) = two(SyncPolicy::Exact(SyncKey::Sequence));
        s.push(1, msg(0));
        assert!(!s.close(1), "input 1 still has a message to match");
        assert_eq!(seqs(&s.push(0, msg(0))), vec![vec![0, 0]]);
        assert!(s.exhausted());
    }

    #[test]
    fn latest_is_exhausted_by_an_input_that_never_delivered() {
        let (mut s, _) = two(SyncPolicy::Latest);
        s.push(0, msg(0));
        assert!(s.close(1));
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
