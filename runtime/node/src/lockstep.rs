//! The lockstep executor: every node of one robot in one thread over an in-memory bus,
//! ticked in rank order. It is what the benchmark runs (one per episode, many in
//! parallel) and what unit tests use; the zenoh executor reproduces its schedule.

use std::collections::BTreeMap;

use cmar_msgs::{Msg, Stamped};
use tracing::warn;

use crate::graph::{intersects, Graph, GraphError};
use crate::node::{Ctx, Input, Node, QueryError, QueryPort};

/// What one call to [`Lockstep::step`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepOutcome {
    /// Tick k ran through every node.
    Ticked(u64),
    /// Every source is idle: nothing ran.
    Idle,
    /// A node asked to stop during the tick.
    Stopped(u64),
}

type Slot = Option<Box<dyn Node>>;

pub struct Lockstep {
    graph: Graph,
    nodes: Vec<Slot>,
    inboxes: Vec<Vec<Input>>,
    processed: Vec<Option<u64>>,
    seqs: BTreeMap<String, u64>,
    taps: Vec<(String, Vec<Input>)>,
    tick: u64,
    errors: u64,
}

struct LockPort<'a> {
    graph: &'a Graph,
    nodes: &'a mut [Slot],
    processed: &'a [Option<u64>],
    client: usize,
}

impl QueryPort for LockPort<'_> {
    fn query(&mut self, key: &str, request: Option<Msg>, tick: u64) -> Result<Msg, QueryError> {
        let server = self
            .graph
            .server_of(key)
            .ok_or_else(|| QueryError::NoServer(key.to_string()))?;
        let node = self.nodes[server]
            .as_mut()
            .ok_or_else(|| QueryError::Failed {
                key: key.to_string(),
                reason: "a node cannot query itself".into(),
            })?;
        let done = self.processed[server];
        // The rank order guarantees this; a violation is a scheduling bug, not bad input.
        debug_assert!(
            tick == 0 || done.is_some_and(|d| d >= tick),
            "server of {key} at {done:?} asked for tick {tick}"
        );
        node.on_query(key, request.as_ref(), done)
            .map_err(|e| QueryError::Failed {
                key: key.to_string(),
                reason: e.to_string(),
            })
    }

    fn required_tick(&self, key: &str, tick: u64) -> u64 {
        self.graph.required_tick(self.client, key, tick)
    }
}

impl Lockstep {
    /// Builds the bus from nodes given in rank order.
    pub fn new(nodes: Vec<Box<dyn Node>>, sim_all: &str) -> Result<Self, GraphError> {
        let graph = Graph::new(nodes.iter().map(|n| n.spec()).collect(), sim_all)?;
        let n = nodes.len();
        Ok(Self {
            graph,
            nodes: nodes.into_iter().map(Some).collect(),
            inboxes: vec![Vec::new(); n],
            processed: vec![None; n],
            seqs: BTreeMap::new(),
            taps: Vec::new(),
            tick: 0,
            errors: 0,
        })
    }

    pub fn graph(&self) -> &Graph {
        &self.graph
    }

    /// The next tick to run.
    pub fn tick(&self) -> u64 {
        self.tick
    }

    /// Node errors logged so far.
    pub fn errors(&self) -> u64 {
        self.errors
    }

    /// Records every message published on keys matching `keyexpr`; returns the tap's id.
    pub fn tap(&mut self, keyexpr: &str) -> usize {
        self.taps.push((keyexpr.to_string(), Vec::new()));
        self.taps.len() - 1
    }

    pub fn drain_tap(&mut self, tap: usize) -> Vec<Input> {
        std::mem::take(&mut self.taps[tap].1)
    }

    /// Publishes from outside the graph; subscribers see it at their next turn.
    pub fn inject(&mut self, key: &str, msg: Msg) {
        let tick = self.tick;
        self.route(usize::MAX, "external", key, msg, tick);
    }

    /// Queries a node from outside the graph, against its latest processed state.
    pub fn query(&mut self, key: &str, request: Option<Msg>) -> Result<Msg, QueryError> {
        let server = self
            .graph
            .server_of(key)
            .ok_or_else(|| QueryError::NoServer(key.to_string()))?;
        let done = self.processed[server];
        let node = self.nodes[server].as_mut().expect("no node is running");
        node.on_query(key, request.as_ref(), done)
            .map_err(|e| QueryError::Failed {
                key: key.to_string(),
                reason: e.to_string(),
            })
    }

    /// Gives mutable access to a node between ticks (to reset a bridge, for instance).
    pub fn node_mut(&mut self, name: &str) -> Option<&mut Box<dyn Node>> {
        let i = self.graph.index_of(name)?;
        self.nodes[i].as_mut()
    }

    fn route(&mut self, from: usize, source: &str, key: &str, msg: Msg, tick: u64) {
        let seq = self.seqs.entry(key.to_string()).or_insert(0);
        let stamped = Stamped {
            tick,
            seq: *seq,
            source: source.to_string(),
            msg,
        };
        *seq += 1;
        let input = Input {
            key: key.to_string(),
            stamped,
        };
        for j in 0..self.nodes.len() {
            if j != from && self.graph.subscribes(j, key) {
                self.inboxes[j].push(input.clone());
            }
        }
        for (expr, log) in &mut self.taps {
            if intersects(expr, key) {
                log.push(input.clone());
            }
        }
    }

    /// Runs one tick through every node in rank order.
    pub fn step(&mut self) -> StepOutcome {
        let sources: Vec<usize> = (0..self.nodes.len())
            .filter(|&i| self.graph.is_source(i))
            .collect();
        let all_idle = sources
            .iter()
            .all(|&i| self.nodes[i].as_ref().is_some_and(|n| n.is_idle()));
        if all_idle {
            return StepOutcome::Idle;
        }
        let tick = self.tick;
        let mut stop = false;
        for i in 0..self.nodes.len() {
            let mut node = self.nodes[i].take().expect("node present between turns");
            let mut inbox = std::mem::take(&mut self.inboxes[i]);
            inbox.sort_by(Input::delivery_order);
            let name = self.graph.spec(i).name.clone();
            let outputs = {
                let mut port = LockPort {
                    graph: &self.graph,
                    nodes: &mut self.nodes,
                    processed: &self.processed,
                    client: i,
                };
                let mut ctx = Ctx::new(tick, &mut port);
                for input in &inbox {
                    if let Err(e) = node.on_input(input, &mut ctx) {
                        warn!(node = %name, key = %input.key, "input rejected: {e}");
                        self.errors += 1;
                    }
                }
                if let Err(e) = node.on_tick(&mut ctx) {
                    warn!(node = %name, tick, "tick failed: {e}");
                    self.errors += 1;
                }
                stop |= ctx.stop_requested();
                ctx.take_outputs()
            };
            self.nodes[i] = Some(node);
            self.processed[i] = Some(tick);
            for (key, msg) in outputs {
                self.route(i, &name, &key, msg, tick);
            }
        }
        self.tick += 1;
        if stop {
            StepOutcome::Stopped(tick)
        } else {
            StepOutcome::Ticked(tick)
        }
    }
}
