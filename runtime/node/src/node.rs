//! The `Node` trait, its declaration (`NodeSpec`) and the context it acts through.

use cmar_msgs::{Msg, Stamped};

/// Who a node is on the bus. Ground truth (`sim/**`) is for bridges and metrics only:
/// a graph refuses a `Robot` node that subscribes to it or queries it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// Perception, mapping, reasoning, actuation, ...
    Robot,
    /// A simulator or hardware bridge: owns the clock.
    Bridge,
}

/// What a node declares: its name and the key-expressions it uses.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeSpec {
    pub name: String,
    pub role: Role,
    /// Key-expressions this node subscribes to (wildcards allowed).
    pub subscribes: Vec<String>,
    /// Keys this node publishes on (no wildcards).
    pub publishes: Vec<String>,
    /// Keys this node answers queries on.
    pub queryables: Vec<String>,
    /// Keys this node sends queries to.
    pub queries: Vec<String>,
    /// Of `subscribes`, the keys that never start a tick by the wall clock: their
    /// messages wait for the next tick another input starts (a heartbeat that must not
    /// speed up the node's ticks). Under the simulated clock they are edges like any.
    pub passive: Vec<String>,
}

impl NodeSpec {
    pub fn new(name: impl Into<String>, role: Role) -> Self {
        Self {
            name: name.into(),
            role,
            subscribes: Vec::new(),
            publishes: Vec::new(),
            queryables: Vec::new(),
            queries: Vec::new(),
            passive: Vec::new(),
        }
    }
    pub fn subscribe(mut self, key: impl Into<String>) -> Self {
        self.subscribes.push(key.into());
        self
    }
    /// Subscribes to `key` without letting its messages start a wall-clock tick.
    pub fn subscribe_passive(mut self, key: impl Into<String>) -> Self {
        let key = key.into();
        self.subscribes.push(key.clone());
        self.passive.push(key);
        self
    }
    pub fn publish(mut self, key: impl Into<String>) -> Self {
        self.publishes.push(key.into());
        self
    }
    pub fn serve(mut self, key: impl Into<String>) -> Self {
        self.queryables.push(key.into());
        self
    }
    pub fn query(mut self, key: impl Into<String>) -> Self {
        self.queries.push(key.into());
        self
    }
}

/// One delivered input: the key it arrived on and the stamped message.
#[derive(Debug, Clone, PartialEq)]
pub struct Input {
    pub key: String,
    pub stamped: Stamped,
}

impl Input {
    pub fn msg(&self) -> &Msg {
        &self.stamped.msg
    }

    /// The order every executor hands a node its inputs of one tick in: by the tick they
    /// were published at, then key, then sequence number.
    pub fn delivery_order(&self, other: &Input) -> std::cmp::Ordering {
        (self.stamped.tick, &self.key, self.stamped.seq).cmp(&(
            other.stamped.tick,
            &other.key,
            other.stamped.seq,
        ))
    }
}

/// An error a node reports; the executor logs it with the node's name and goes on.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NodeError {
    #[error("unexpected {schema} on `{key}`")]
    Unexpected { key: String, schema: String },
    #[error("{0}")]
    Failed(String),
}

impl NodeError {
    /// A message whose schema this node does not take on `key`.
    pub fn unexpected(key: &str, msg: &Msg) -> Self {
        NodeError::Unexpected {
            key: key.to_string(),
            schema: msg.schema().to_string(),
        }
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum QueryError {
    #[error("no node serves `{0}`")]
    NoServer(String),
    #[error("query on `{key}` failed: {reason}")]
    Failed { key: String, reason: String },
    #[error("query on `{0}` timed out")]
    Timeout(String),
}

/// How a context reaches queryables; each executor provides one.
pub trait QueryPort {
    /// Sends `request` to the node serving `key` and waits for its reply. `tick` is the
    /// tick the server must have processed before it answers.
    fn query(&mut self, key: &str, request: Option<Msg>, tick: u64) -> Result<Msg, QueryError>;
    /// The tick a query from this node at `tick` may ask of the server of `key`: the
    /// current tick from a server that runs before it, the previous one otherwise.
    fn required_tick(&self, key: &str, tick: u64) -> u64;
}

/// What a node acts through while it handles one tick.
pub struct Ctx<'a> {
    tick: u64,
    outputs: Vec<(String, Msg)>,
    port: &'a mut dyn QueryPort,
    stop: bool,
}

impl<'a> Ctx<'a> {
    pub fn new(tick: u64, port: &'a mut dyn QueryPort) -> Self {
        Self {
            tick,
            outputs: Vec::new(),
            port,
            stop: false,
        }
    }

    /// The tick being processed.
    pub fn tick(&self) -> u64 {
        self.tick
    }

    /// Publishes `msg` on `key` at this tick (delivered after the tick, in order).
    pub fn publish(&mut self, key: impl Into<String>, msg: Msg) {
        self.outputs.push((key.into(), msg));
    }

    /// Queries the node serving `key`; the answer reflects that node's state at this tick
    /// (or the previous one, for a server that runs later in the graph).
    pub fn query(&mut self, key: &str, request: Option<Msg>) -> Result<Msg, QueryError> {
        let tick = self.port.required_tick(key, self.tick);
        self.port.query(key, request, tick)
    }

    /// Asks the executor to stop the whole run after this tick (a bridge ending an
    /// episode, for instance).
    pub fn request_stop(&mut self) {
        self.stop = true;
    }

    pub fn stop_requested(&self) -> bool {
        self.stop
    }

    /// The outputs published so far, in publication order.
    pub fn take_outputs(&mut self) -> Vec<(String, Msg)> {
        std::mem::take(&mut self.outputs)
    }
}

/// What [`Node::memory`] returns for a node's knowledge encoded at `version`; a memory
/// that cannot be encoded is logged (naming `node`) and not saved.
pub fn memory_of(
    node: &str,
    version: u16,
    encoded: Result<Vec<u8>, String>,
) -> Option<(u16, Vec<u8>)> {
    match encoded {
        Ok(bytes) => Some((version, bytes)),
        Err(e) => {
            tracing::warn!(node, "the memory cannot be encoded: {e}");
            None
        }
    }
}

/// A unit of robot logic: synchronous, deterministic, no zenoh types.
///
/// At every tick the executor delivers the node's inputs for the tick in (tick, key,
/// sequence) order through `on_input`, then calls `on_tick` once. Outputs carry the tick.
pub trait Node: Send {
    fn spec(&self) -> NodeSpec;

    /// One input of the current tick.
    fn on_input(&mut self, input: &Input, ctx: &mut Ctx<'_>) -> Result<(), NodeError>;

    /// Called once per tick after all of the tick's inputs.
    fn on_tick(&mut self, ctx: &mut Ctx<'_>) -> Result<(), NodeError>;

    /// Answers a query on one of the node's queryables; `tick` is the last tick the node
    /// processed (None before the first).
    fn on_query(
        &mut self,
        key: &str,
        request: Option<&Msg>,
        tick: Option<u64>,
    ) -> Result<Msg, NodeError> {
        let _ = (request, tick);
        Err(NodeError::Failed(format!("no queryable on `{key}`")))
    }

    /// A node that is idle is not ticked: a bridge waiting for a reset, for instance.
    /// Only nodes without same-tick upstreams (sources) are asked.
    fn is_idle(&self) -> bool {
        false
    }

    /// What the node knows that must outlive its process (its memory of the house, its
    /// task), in its own encoding at `(version, bytes)`; None for a node that keeps
    /// nothing. Executors that persist memory save it when it changes.
    fn memory(&self) -> Option<(u16, Vec<u8>)> {
        None
    }

    /// Takes back what [`Node::memory`] gave, all or nothing: a version or bytes the node
    /// cannot read leave it as it was and are refused naming why. Returns a line saying
    /// what was restored.
    fn restore(&mut self, version: u16, bytes: &[u8]) -> Result<String, NodeError> {
        let _ = bytes;
        Err(NodeError::Failed(format!(
            "this node keeps no memory (got version {version})"
        )))
    }
}
