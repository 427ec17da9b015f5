//! The zenoh executor: one node in its own zenoh session. It declares the node's
//! subscribers, publishers and queryables, a liveliness token `cmar/<robot>/alive/<node>`,
//! and runs the node's ticks as the `TickScheduler` releases them. The node's logic runs
//! on this executor's thread only; zenoh callbacks just forward events to it.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{channel, Receiver, RecvTimeoutError, Sender};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use anyhow::{anyhow, Result};
use cmar_msgs::{Keys, Msg, Stamped, TickDone};
use cmar_node::{Ctx, Graph, Node, QueryError, QueryPort};
use tracing::{debug, info, warn};
use zenoh::pubsub::Publisher;
use zenoh::qos::{CongestionControl, Priority};
use zenoh::query::Query;
use zenoh::sample::SampleKind;
use zenoh::{Session, Wait};

use crate::memory::MemoryLink;
use crate::scheduler::{Clock, TickScheduler};
use crate::wire::{to_wire, RejectLog};

/// How far ahead of a node's next tick a graph member's message may be under the
/// simulated clock, whose feedback loop keeps nodes within a few ticks of each other.
/// (On wall-clock ticks nothing waits for markers, and a node restarted mid-run starts
/// again from 0 while its peers go on, so no window applies.)
pub const TICK_WINDOW: u64 = 1 << 20;

/// A wall-clock tick longer than this is logged.
const SLOW_TICK: Duration = Duration::from_millis(200);

/// Knobs of one node's run.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// How long a query from the node may wait for its reply.
    pub query_timeout: Duration,
    pub clock: Clock,
    /// Keep the node's memory in the robot's store (`memory/<node>`): restored when the
    /// node starts, saved at most this often when it changed. None in runs that start
    /// from nothing by design (episodes, benchmarks).
    pub memory_every: Option<Duration>,
}

impl Default for RunOptions {
    fn default() -> Self {
        Self {
            query_timeout: Duration::from_secs(10),
            clock: Clock::Simulated,
            memory_every: None,
        }
    }
}

/// What a node's run did, returned when it ends.
#[derive(Debug, Clone, Default)]
pub struct RunReport {
    pub node: String,
    pub ticks: u64,
    pub dropped_payloads: u64,
    pub dropped_per_key: BTreeMap<String, u64>,
    pub node_errors: u64,
}

enum Event {
    Sample {
        key: String,
        encoding: String,
        // The payload as zenoh holds it: decoded on the node's thread without a copy.
        payload: zenoh::bytes::ZBytes,
    },
    Query(Query),
    Alive {
        node: String,
        present: bool,
    },
}

/// A running node: stop it and collect its report.
pub struct NodeHandle {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<Result<RunReport>>>,
    pub name: String,
}

impl NodeHandle {
    pub fn stop_flag(&self) -> Arc<AtomicBool> {
        self.stop.clone()
    }

    pub fn is_finished(&self) -> bool {
        self.thread.as_ref().is_none_or(|t| t.is_finished())
    }

    /// Asks the node to stop and waits for its report.
    pub fn stop(mut self) -> Result<RunReport> {
        self.stop.store(true, Ordering::SeqCst);
        self.join_inner()
    }

    /// Waits for the node to end by itself (or by its stop flag).
    pub fn join(mut self) -> Result<RunReport> {
        self.join_inner()
    }

    fn join_inner(&mut self) -> Result<RunReport> {
        match self.thread.take() {
            Some(t) => t
                .join()
                .map_err(|_| anyhow!("node {} panicked", self.name))?,
            None => Err(anyhow!("node {} already joined", self.name)),
        }
    }
}

impl Drop for NodeHandle {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Starts `node` (which must be in `graph`) in its own session on its own thread.
/// `stop` ends it; `cmar peer` wires it to SIGINT/SIGTERM.
pub fn run_node(
    node: Box<dyn Node>,
    graph: Arc<Graph>,
    keys: Keys,
    config: zenoh::Config,
    options: RunOptions,
    stop: Arc<AtomicBool>,
) -> Result<NodeHandle> {
    let name = node.spec().name;
    let me = graph
        .index_of(&name)
        .ok_or_else(|| anyhow!("node {name} is not in the graph"))?;
    let session = zenoh::open(config)
        .wait()
        .map_err(|e| anyhow!("node {name}: opening zenoh session: {e}"))?;
    let stop2 = stop.clone();
    let name2 = name.clone();
    let thread = std::thread::Builder::new()
        .name(format!("cmar-{name}"))
        .spawn(move || {
            let result = Shell::new(node, graph, keys, session, me, options, stop2)
                .and_then(|shell| shell.run());
            if let Err(e) = &result {
                warn!(node = %name2, "stopped with an error: {e:#}");
            }
            result
        })?;
    Ok(NodeHandle {
        stop,
        thread: Some(thread),
        name,
    })
}

struct Shell {
    node: Box<dyn Node>,
    graph: Arc<Graph>,
    keys: Keys,
    session: Session,
    me: usize,
    name: String,
    options: RunOptions,
    stop: Arc<AtomicBool>,
    events: Receiver<Event>,
    publishers: BTreeMap<String, Publisher<'static>>,
    tick_publisher: Publisher<'static>,
    seqs: BTreeMap<String, u64>,
    rejects: RejectLog,
    scheduler: TickScheduler,
    pending_queries: Vec<(Query, Option<Msg>, Option<u64>)>,
    processed: Option<u64>,
    alive: BTreeMap<String, bool>,
    node_errors: u64,
    halted: bool,
    memory: Option<MemoryLink>,
    // Held for their lifetime: dropping them undeclares them.
    _subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
    _queryables: Vec<zenoh::query::Queryable<()>>,
    _liveliness: Vec<zenoh::pubsub::Subscriber<()>>,
    _token: zenoh::liveliness::LivelinessToken,
}

fn forward_sample(tx: Sender<Event>) -> impl Fn(zenoh::sample::Sample) + Send + Sync + 'static {
    move |sample| {
        let _ = tx.send(Event::Sample {
            key: sample.key_expr().as_str().to_string(),
            encoding: sample.encoding().to_string(),
            payload: sample.payload().clone(),
        });
    }
}

impl Shell {
    fn new(
        mut node: Box<dyn Node>,
        graph: Arc<Graph>,
        keys: Keys,
        session: Session,
        me: usize,
        options: RunOptions,
        stop: Arc<AtomicBool>,
    ) -> Result<Self> {
        let spec = graph.spec(me).clone();
        let name = spec.name.clone();
        let (tx, events) = channel();
        let z = |what: &str, key: &str, e: zenoh::Error| anyhow!("node {name}: {what} {key}: {e}");
        let mut subscribers = Vec::new();
        for key in &spec.subscribes {
            let sub = session
                .declare_subscriber(key.clone())
                .callback(forward_sample(tx.clone()))
                .wait()
                .map_err(|e| z("subscribing to", key, e))?;
            subscribers.push(sub);
        }
        // Tick markers of every node: the scheduler keeps those of upstreams.
        subscribers.push(
            session
                .declare_subscriber(keys.tick_all())
                .callback(forward_sample(tx.clone()))
                .wait()
                .map_err(|e| z("subscribing to", &keys.tick_all(), e))?,
        );
        let mut queryables = Vec::new();
        for key in &spec.queryables {
            let qtx = tx.clone();
            let q = session
                .declare_queryable(key.clone())
                .callback(move |query| {
                    let _ = qtx.send(Event::Query(query));
                })
                .wait()
                .map_err(|e| z("serving", key, e))?;
            queryables.push(q);
        }
        // Under the simulated clock nothing may be lost: every message is counted by a tick
        // marker and waited for. By the wall clock a put to a congested link (a laptop
        // whose Wi-Fi dropped) is dropped instead: blocking would hold up the router's
        // deliveries from this node to every other subscriber too, which stopped the
        // robot's own commands reaching its bridge during a cut link. What must arrive
        // is sent again (goals, statuses every tick, memories when they change).
        let congestion = match options.clock {
            Clock::Simulated => CongestionControl::Block,
            Clock::WallClock => CongestionControl::Drop,
        };
        let mut publishers = BTreeMap::new();
        for key in &spec.publishes {
            let priority = match options.clock {
                Clock::Simulated => Priority::Data,
                Clock::WallClock => wall_clock_priority(&keys, key),
            };
            let p = session
                .declare_publisher(key.clone())
                .congestion_control(congestion)
                .priority(priority)
                .wait()
                .map_err(|e| z("publishing on", key, e))?;
            publishers.insert(key.clone(), p);
        }
        let tick_key = keys.tick(&name)?;
        let tick_publisher = session
            .declare_publisher(tick_key.clone())
            .congestion_control(congestion)
            .wait()
            .map_err(|e| z("publishing on", &tick_key, e))?;
        let ltx = tx.clone();
        let lkeys = keys.clone();
        let liveliness = session
            .liveliness()
            .declare_subscriber(keys.alive_all())
            .history(true)
            .callback(move |sample| {
                if let Some(node) = lkeys.node_of(sample.key_expr().as_str(), "alive") {
                    let _ = ltx.send(Event::Alive {
                        node: node.to_string(),
                        present: sample.kind() == SampleKind::Put,
                    });
                }
            })
            .wait()
            .map_err(|e| z("watching liveliness of", &keys.alive_all(), e))?;
        let memory = match options.memory_every {
            Some(every) => MemoryLink::start(&session, &keys, &mut *node, every)?,
            None => None,
        };
        let alive_key = keys.alive(&name)?;
        // Declared last: once peers see the token, every subscription above is in place.
        let token = session
            .liveliness()
            .declare_token(alive_key.clone())
            .wait()
            .map_err(|e| z("declaring liveliness token", &alive_key, e))?;
        info!(node = %name, "up");
        let clock = options.clock;
        Ok(Self {
            node,
            graph,
            keys,
            session,
            me,
            name,
            options,
            stop,
            events,
            publishers,
            tick_publisher,
            seqs: BTreeMap::new(),
            rejects: RejectLog::default(),
            scheduler: TickScheduler::new(me, clock),
            pending_queries: Vec::new(),
            processed: None,
            alive: BTreeMap::new(),
            node_errors: 0,
            halted: false,
            memory,
            _subscribers: subscribers,
            _queryables: queryables,
            _liveliness: vec![liveliness],
            _token: token,
        })
    }

    /// A source starts only once every node it feeds directly is alive, so that none
    /// misses tick 0 (a node's token is declared after its subscriptions).
    fn consumers_alive(&self) -> bool {
        (0..self.graph.len())
            .filter(|&c| self.graph.upstreams(c).iter().any(|u| u.node == self.me))
            .all(|c| self.alive.get(&self.graph.spec(c).name) == Some(&true))
    }

    fn run(mut self) -> Result<RunReport> {
        let mut ticks = 0;
        let gate = self.graph.is_source(self.me);
        while !self.stop.load(Ordering::SeqCst) {
            if gate && ticks == 0 && !self.consumers_alive() {
                if let Ok(event) = self.events.recv_timeout(Duration::from_millis(20)) {
                    self.handle(event);
                }
                continue;
            }
            // Run every tick that is ready before blocking again.
            while !self.halted && self.scheduler.ready(&self.graph, self.node.is_idle()) {
                self.run_tick()?;
                ticks += 1;
            }
            self.serve_ready_queries();
            if let Some(memory) = self.memory.as_mut() {
                memory.poll(&self.session, &mut *self.node)?;
            }
            // A source paces itself (is_idle): poll it often; others wake on input.
            let wait = if self.graph.is_source(self.me) { 1 } else { 50 };
            match self.events.recv_timeout(Duration::from_millis(wait)) {
                Ok(event) => self.handle(event),
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => break,
            }
            // Drain what else has arrived without blocking.
            while let Ok(event) = self.events.try_recv() {
                self.handle(event);
            }
        }
        if let Some(memory) = self.memory.as_mut() {
            memory.flush(&mut *self.node);
        }
        info!(node = %self.name, ticks, dropped = self.rejects.total(), "down");
        let report = RunReport {
            node: self.name.clone(),
            ticks,
            dropped_payloads: self.rejects.total(),
            dropped_per_key: self.rejects.per_key().clone(),
            node_errors: self.node_errors,
        };
        let _ = self.session.close().wait();
        Ok(report)
    }

    fn handle(&mut self, event: Event) {
        match event {
            Event::Sample {
                key,
                encoding,
                payload,
            } => {
                let bytes = crate::wire::shared_payload(&payload);
                let Some(stamped) = self
                    .rejects
                    .decode(&self.name, &self.keys, &key, &encoding, &bytes)
                else {
                    return;
                };
                if let Err(reason) = self.plausible(&key, &stamped) {
                    self.rejects.reject(&self.name, &key, &reason);
                    return;
                }
                if !matches!(stamped.msg, Msg::TickDone(_))
                    && !self.scheduler.wants(&self.graph, &key)
                {
                    return;
                }
                self.scheduler.push(&self.graph, &key, stamped);
            }
            Event::Query(query) => self.accept_query(query),
            Event::Alive { node, present } => {
                debug!(node = %self.name, peer = %node, present, "liveliness");
                let was = self.alive.insert(node.clone(), present);
                let upstream = self
                    .graph
                    .index_of(&node)
                    .is_some_and(|i| self.graph.upstreams(self.me).iter().any(|u| u.node == i));
                let stopping = self.stop.load(Ordering::SeqCst);
                if upstream && was == Some(true) && !present && !stopping {
                    warn!(node = %self.name, upstream = %node, "upstream lost its liveliness");
                } else if upstream && present && was == Some(false) {
                    info!(node = %self.name, upstream = %node, "upstream is back");
                }
            }
        }
    }

    /// Envelope checks a schema cannot make: a tick marker speaks for the node its key
    /// names, and a graph member's tick lies within `TICK_WINDOW` of this node's. A forged
    /// far-future marker would otherwise tell the scheduler every earlier tick was lost.
    fn plausible(&self, key: &str, s: &Stamped) -> Result<(), String> {
        if let Msg::TickDone(done) = &s.msg {
            let named = self.keys.node_of(key, "tick");
            if named != Some(s.source.as_str()) || done.node != s.source {
                return Err(format!(
                    "tick marker from {:?} for node {:?} on another node's key",
                    s.source, done.node
                ));
            }
        }
        let next = self.scheduler.next_tick();
        let simulated = self.options.clock == Clock::Simulated;
        if simulated && self.graph.index_of(&s.source).is_some() && s.tick > next + TICK_WINDOW {
            return Err(format!(
                "tick {} is more than {TICK_WINDOW} ahead of this node's {next}",
                s.tick
            ));
        }
        Ok(())
    }

    fn accept_query(&mut self, query: Query) {
        let key = query.key_expr().as_str().to_string();
        let (request, required) = match (query.payload(), query.encoding()) {
            (Some(payload), Some(encoding)) => {
                let bytes = crate::wire::shared_payload(payload);
                match cmar_msgs::decode_shared(&encoding.to_string(), &bytes, None) {
                    Ok(s) => {
                        // Only graph members are held to a tick; others get the latest state.
                        // By the wall clock every node counts its own ticks, so a client's
                        // tick says nothing about this node's: waiting for it held
                        // actuation's path queries until mapping had run as many ticks
                        // as actuation had, a gap that grew over a search to seconds and
                        // then to timeouts. There the latest state is the answer.
                        let simulated = self.options.clock == Clock::Simulated;
                        let required = self
                            .graph
                            .index_of(&s.source)
                            .filter(|_| simulated)
                            .map(|_| s.tick);
                        (Some(s.msg), required)
                    }
                    Err(e) => {
                        self.rejects.reject(&self.name, &key, &e.to_string());
                        let _ = query.reply_err(format!("bad request on {key}: {e}")).wait();
                        return;
                    }
                }
            }
            _ => (None, None),
        };
        self.pending_queries.push((query, request, required));
    }

    fn serve_ready_queries(&mut self) {
        let processed = self.processed;
        let (ready, waiting): (Vec<_>, Vec<_>) = std::mem::take(&mut self.pending_queries)
            .into_iter()
            .partition(|(_, _, req)| match req {
                None => true,
                Some(t) => processed.is_some_and(|p| p >= *t),
            });
        self.pending_queries = waiting;
        for (query, request, _) in ready {
            let key = query.key_expr().as_str().to_string();
            match self.node.on_query(&key, request.as_ref(), processed) {
                Ok(reply) => {
                    let stamped = Stamped {
                        tick: processed.unwrap_or(0),
                        seq: 0,
                        source: self.name.clone(),
                        msg: reply,
                    };
                    match to_wire(&stamped) {
                        Ok((enc, bytes)) => {
                            let _ = query.reply(key, bytes).encoding(enc).wait();
                        }
                        Err(e) => {
                            let _ = query.reply_err(e.to_string()).wait();
                        }
                    }
                }
                Err(e) => {
                    self.node_errors += 1;
                    let _ = query.reply_err(e.to_string()).wait();
                }
            }
        }
    }

    fn run_tick(&mut self) -> Result<()> {
        let started = std::time::Instant::now();
        let (tick, inputs) = self.scheduler.take(&self.graph);
        let mut port = ZenohPort {
            session: &self.session,
            graph: &self.graph,
            me: self.me,
            name: &self.name,
            timeout: self.options.query_timeout,
        };
        let mut ctx = Ctx::new(tick, &mut port);
        for input in &inputs {
            if let Err(e) = self.node.on_input(input, &mut ctx) {
                self.node_errors += 1;
                warn!(node = %self.name, key = %input.key, tick, "input rejected: {e}");
            }
        }
        if let Err(e) = self.node.on_tick(&mut ctx) {
            self.node_errors += 1;
            warn!(node = %self.name, tick, "tick failed: {e}");
        }
        let stop = ctx.stop_requested();
        let outputs = ctx.take_outputs();
        let mut counts: BTreeMap<String, u32> = BTreeMap::new();
        for (key, msg) in outputs {
            let seq = self.seqs.entry(key.clone()).or_insert(0);
            let stamped = Stamped {
                tick,
                seq: *seq,
                source: self.name.clone(),
                msg,
            };
            *seq += 1;
            let Some(publisher) = self.publishers.get(&key) else {
                self.node_errors += 1;
                warn!(node = %self.name, key, "publishes on a key it did not declare; dropped");
                continue;
            };
            let (enc, bytes) = to_wire(&stamped)?;
            publisher
                .put(bytes)
                .encoding(enc)
                .wait()
                .map_err(|e| anyhow!("node {}: put on {key}: {e}", self.name))?;
            *counts.entry(key).or_insert(0) += 1;
        }
        let done = Stamped {
            tick,
            seq: tick,
            source: self.name.clone(),
            msg: Msg::TickDone(TickDone {
                node: self.name.clone(),
                counts: counts.into_iter().collect(),
            }),
        };
        let (enc, bytes) = to_wire(&done)?;
        self.tick_publisher
            .put(bytes)
            .encoding(enc)
            .wait()
            .map_err(|e| anyhow!("node {}: tick marker: {e}", self.name))?;
        self.processed = Some(tick);
        let took = started.elapsed();
        if self.options.clock == Clock::WallClock && took > SLOW_TICK {
            // By the wall clock a tick this long holds back whatever waits on the node's
            // outputs (the base controller drops a command older than 0.25 s).
            warn!(
                node = %self.name,
                tick,
                inputs = inputs.len(),
                "a tick took {:.2} s",
                took.as_secs_f64()
            );
        }
        debug!(node = %self.name, tick, "tick done");
        if stop {
            info!(node = %self.name, tick, "node asked to stop ticking");
            self.halted = true;
        }
        Ok(())
    }
}

/// By the wall clock the small messages that the base's safety and the search's progress
/// hang on go ahead of camera frames and maps. Zenoh queues each priority apart, so a
/// frame in transit (megabytes, many batches) cannot hold them up or, since puts drop
/// rather than block there, have them dropped while its batches fill the queue.
fn wall_clock_priority(keys: &Keys, key: &str) -> Priority {
    let control = [
        keys.odom(),
        keys.cmd_vel(),
        keys.goal(),
        keys.actuation_status(),
        keys.task_request(),
        keys.task_status(),
        keys.joints(),
        keys.head(),
        keys.articulate(),
        keys.estop(),
        keys.safety_status(),
    ];
    if control.iter().any(|k| k == key) {
        Priority::InteractiveHigh
    } else {
        Priority::Data
    }
}

struct ZenohPort<'a> {
    session: &'a Session,
    graph: &'a Graph,
    me: usize,
    name: &'a str,
    timeout: Duration,
}

impl QueryPort for ZenohPort<'_> {
    fn query(&mut self, key: &str, request: Option<Msg>, tick: u64) -> Result<Msg, QueryError> {
        let failed = |reason: String| QueryError::Failed {
            key: key.to_string(),
            reason,
        };
        let mut get = self.session.get(key).timeout(self.timeout);
        if let Some(req) = request {
            let stamped = Stamped {
                tick,
                seq: 0,
                source: self.name.to_string(),
                msg: req,
            };
            let (enc, bytes) = to_wire(&stamped).map_err(|e| failed(e.to_string()))?;
            get = get.payload(bytes).encoding(enc);
        }
        let replies = get.wait().map_err(|e| failed(e.to_string()))?;
        let reply = replies
            .recv()
            .map_err(|_| QueryError::Timeout(key.to_string()))?;
        match reply.result() {
            Ok(sample) => crate::wire::decode_sample(sample, None)
                .map(|s| s.msg)
                .map_err(|e| failed(e.to_string())),
            Err(e) => Err(failed(
                String::from_utf8_lossy(&e.payload().to_bytes()).into_owned(),
            )),
        }
    }

    fn required_tick(&self, key: &str, tick: u64) -> u64 {
        self.graph.required_tick(self.me, key, tick)
    }
}
