//! When may a node run tick k over an unordered network? This pure bookkeeping answers
//! it, so the zenoh executor delivers exactly the inputs the lockstep executor would.
//!
//! Tick k is ready when every same-tick upstream has announced `TickDone(k)` and every
//! delayed upstream `TickDone(k - 1)`, and as many messages as each announcement counts
//! (on keys this node subscribes to) have arrived. Inputs from outside the graph (an
//! operator, a supervisor) are delivered at the next tick that runs.

use std::collections::BTreeMap;

use cmar_msgs::{Msg, Stamped};
use cmar_node::{graph::intersects, Graph, Input};

/// Where ticks come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Clock {
    /// The bridge's simulated clock: every edge is waited for, runs are reproducible.
    Simulated,
    /// Wall-clock ticks, as on hardware: a node runs a tick as soon as inputs arrive (a
    /// source, whenever it is not idle), waiting for no marker, so a lost message or a
    /// missing peer never stalls the loop and latency is the transport's.
    WallClock,
}

pub struct TickScheduler {
    me: usize,
    clock: Clock,
    /// The next tick to run.
    next: u64,
    /// `(upstream, tick)` -> messages announced on keys this node subscribes to.
    announced: BTreeMap<(usize, u64), u32>,
    /// `(upstream, tick)` -> messages received.
    received: BTreeMap<(usize, u64), u32>,
    pending: Vec<(Option<usize>, Input)>,
    /// The latest tick each upstream has announced.
    latest: BTreeMap<usize, u64>,
}

impl TickScheduler {
    pub fn new(me: usize, clock: Clock) -> Self {
        Self {
            me,
            clock,
            next: 0,
            announced: BTreeMap::new(),
            received: BTreeMap::new(),
            pending: Vec::new(),
            latest: BTreeMap::new(),
        }
    }

    pub fn next_tick(&self) -> u64 {
        self.next
    }

    /// Takes one decoded message that arrived on `key`.
    pub fn push(&mut self, graph: &Graph, key: &str, stamped: Stamped) {
        let source = graph.index_of(&stamped.source);
        if let Msg::TickDone(done) = &stamped.msg {
            if let Some(u) = source {
                let n = done
                    .counts
                    .iter()
                    .filter(|(k, _)| graph.subscribes(self.me, k))
                    .map(|(_, c)| *c)
                    .sum();
                self.announced.insert((u, stamped.tick), n);
                let latest = self.latest.entry(u).or_insert(stamped.tick);
                *latest = (*latest).max(stamped.tick);
            }
            return;
        }
        if let Some(u) = source {
            if u == self.me {
                return;
            }
            *self.received.entry((u, stamped.tick)).or_insert(0) += 1;
        }
        self.pending.push((
            source,
            Input {
                key: key.to_string(),
                stamped,
            },
        ));
    }

    /// True when tick `next` may run. `source_idle` says whether a source node is idle.
    pub fn ready(&self, graph: &Graph, source_idle: bool) -> bool {
        if graph.is_source(self.me) && source_idle {
            return false;
        }
        if self.clock == Clock::WallClock {
            return graph.is_source(self.me)
                || self
                    .pending
                    .iter()
                    .any(|(_, i)| !graph.is_passive(self.me, &i.key));
        }
        graph.upstreams(self.me).iter().all(|u| {
            let Some(t) = self.required(u.delayed) else {
                return true;
            };
            let complete = self
                .announced
                .get(&(u.node, t))
                .is_some_and(|&n| self.received.get(&(u.node, t)).copied().unwrap_or(0) >= n);
            // A later marker means tick t is as complete as it will ever be: some of its
            // messages were lost (a router restart, say). Go on rather than hang.
            complete || self.latest.get(&u.node).is_some_and(|&l| l > t)
        })
    }

    fn required(&self, delayed: bool) -> Option<u64> {
        if delayed {
            self.next.checked_sub(1)
        } else {
            Some(self.next)
        }
    }

    /// Removes and returns tick `next`'s inputs in (tick, key, seq) order and advances.
    pub fn take(&mut self, graph: &Graph) -> (u64, Vec<Input>) {
        let tick = self.next;
        let limit: BTreeMap<usize, Option<u64>> = graph
            .upstreams(self.me)
            .iter()
            .map(|u| (u.node, self.required(u.delayed)))
            .collect();
        let (mut now, later): (Vec<_>, Vec<_>) = std::mem::take(&mut self.pending)
            .into_iter()
            .partition(|(src, input)| match src {
                // Outside the graph: delivered at the first tick that runs.
                None => true,
                Some(_) if self.clock == Clock::WallClock => true,
                Some(u) => match limit.get(u) {
                    Some(Some(t)) => input.stamped.tick <= *t,
                    Some(None) => false,
                    // A graph node that is not an upstream by spec (it publishes on a
                    // key it did not declare): deliver rather than hold forever.
                    None => true,
                },
            });
        self.pending = later;
        now.sort_by(|(_, a), (_, b)| a.delivery_order(b));
        self.next += 1;
        // Forget bookkeeping no later tick can need.
        let keep_from = self.next.saturating_sub(1);
        self.announced.retain(|(_, t), _| *t >= keep_from);
        self.received.retain(|(_, t), _| *t >= keep_from);
        (tick, now.into_iter().map(|(_, i)| i).collect())
    }

    /// Whether `key` is one this node listens to (used to filter wildcard deliveries).
    pub fn wants(&self, graph: &Graph, key: &str) -> bool {
        graph
            .spec(self.me)
            .subscribes
            .iter()
            .any(|s| intersects(s, key))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cmar_msgs::{Blob, TickDone};
    use cmar_node::{NodeSpec, Role};

    fn graph() -> Graph {
        Graph::new(
            vec![
                NodeSpec::new("src", Role::Bridge)
                    .publish("cmar/r/diag/a")
                    .subscribe("cmar/r/diag/c"),
                NodeSpec::new("mid", Role::Robot)
                    .subscribe("cmar/r/diag/a")
                    .publish("cmar/r/diag/c"),
            ],
            "cmar/r/sim/**",
        )
        .unwrap()
    }

    fn blob(source: &str, tick: u64, seq: u64) -> Stamped {
        Stamped {
            tick,
            seq,
            source: source.into(),
            msg: Msg::Blob(Blob {
                bytes: vec![seq as u8].into(),
            }),
        }
    }

    fn done(source: &str, tick: u64, n: u32, key: &str) -> Stamped {
        Stamped {
            tick,
            seq: 0,
            source: source.into(),
            msg: Msg::TickDone(TickDone {
                node: source.into(),
                counts: vec![(key.into(), n)],
            }),
        }
    }

    #[test]
    fn waits_for_marker_and_counted_messages_in_any_arrival_order() {
        let g = graph();
        let mut s = TickScheduler::new(1, Clock::Simulated);
        assert!(!s.ready(&g, false));
        // The marker overtakes the data: not ready until both messages are in.
        s.push(&g, "cmar/r/tick/src", done("src", 0, 2, "cmar/r/diag/a"));
        assert!(!s.ready(&g, false));
        s.push(&g, "cmar/r/diag/a", blob("src", 0, 1));
        assert!(!s.ready(&g, false));
        s.push(&g, "cmar/r/diag/a", blob("src", 0, 0));
        assert!(s.ready(&g, false));
        let (tick, inputs) = s.take(&g);
        assert_eq!(tick, 0);
        let seqs: Vec<u64> = inputs.iter().map(|i| i.stamped.seq).collect();
        assert_eq!(seqs, vec![0, 1]);
        assert!(!s.ready(&g, false));
    }

    #[test]
    fn a_source_waits_for_the_previous_tick_of_its_feedback() {
        let g = graph();
        let mut s = TickScheduler::new(0, Clock::Simulated);
        assert!(s.ready(&g, false), "tick 0 needs no feedback");
        assert!(!s.ready(&g, true), "an idle source does not tick");
        s.take(&g);
        assert!(!s.ready(&g, false));
        s.push(&g, "cmar/r/tick/mid", done("mid", 0, 0, "cmar/r/diag/c"));
        assert!(s.ready(&g, false));
    }

    #[test]
    fn a_lost_tick_is_skipped_once_a_later_one_is_announced() {
        let g = graph();
        let mut s = TickScheduler::new(1, Clock::Simulated);
        s.push(&g, "cmar/r/tick/src", done("src", 0, 1, "cmar/r/diag/a"));
        assert!(!s.ready(&g, false), "tick 0's message is missing");
        s.push(&g, "cmar/r/tick/src", done("src", 1, 0, "cmar/r/diag/a"));
        assert!(s.ready(&g, false));
        let (tick, inputs) = s.take(&g);
        assert_eq!((tick, inputs.len()), (0, 0));
        assert!(s.ready(&g, false));
    }
}
