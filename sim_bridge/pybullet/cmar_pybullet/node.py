"""The bridge as a zenoh graph node named `sim` (role Bridge, rank 0), speaking the zenoh
executor's protocol (`runtime/zenoh/src/executor.rs`, `scheduler.rs`) so that the Rust
nodes cannot tell it from the headless `SimNode`:

- subscribers on its input keys and on every `tick/*` marker, queryables on
  `sim/control` and `sim/ground_truth`, publishers on its output keys, a liveliness
  subscriber on `alive/*`, and its own token `alive/sim` declared last;
- tick 0 waits until every consumer (a node that subscribes to one of its outputs) is
  alive, so none misses it;
- tick k > 0 runs once each upstream (a graph node that publishes on a key the bridge
  subscribes to; all such edges are delayed for rank 0) has announced `TickDone(k-1)` and
  as many of its messages as the marker counts on the bridge's keys have arrived, or a
  later marker shows tick k-1 is as complete as it will be;
- the outputs of tick k (each camera frame with its ground-truth `Detections` on
  `sensors/head_camera/detections`: see `SimCore.on_tick`) are published with per-key
  sequence numbers, then `TickDone{node: "sim", counts}` (keys in byte order, as a
  BTreeMap iterates) on `tick/sim` with seq = tick;
- a query from a graph member stamped with tick t is answered once tick t has run; other
  queries at once. Replies are bincode with the schema in the encoding.

Payloads are read and written by the contract's codec (`cmar.wire`), keys come from
`cmar.keys`. The session is its own rather than a `cmar.node.Node`'s: the clock's owner
declares its token after everything else, blocks rather than drops when congested, and
decodes on the main thread. Callbacks only enqueue; all logic runs on the main thread
(zenoh's Python callbacks run on zenoh's threads).
"""

from __future__ import annotations

import logging
import queue

import zenoh
from cmar.wire import Stamped, WireError, contract

from .sim import NODE_NAME, SimCore

log = logging.getLogger("cmar.pybullet")

# The robot graph (`src/graphs.rs`): who feeds the bridge and whom it feeds. The Rust
# launcher passes them explicitly (from its `Graph`); these defaults match `cmar up`.
DEFAULT_UPSTREAMS = ("reasoning", "actuation")
DEFAULT_CONSUMERS = ("perception", "mapping", "reasoning", "actuation")
DEFAULT_MEMBERS = ("sim", "perception", "mapping", "reasoning", "actuation")


class Scheduler:
    """`TickScheduler` for a source node whose upstreams are all delayed edges."""

    def __init__(self, upstreams, subscribed):
        self.upstreams = list(upstreams)
        self.subscribed = set(subscribed)
        self.next = 0
        self.announced = {}
        self.received = {}
        self.latest = {}
        self.pending = []  # (source or None, key, stamped)

    def push(self, key, msg: Stamped, members):
        src = msg.source if msg.source in members else None
        if msg.schema == "cmar.TickDone":
            if src is not None:
                n = sum(c for k, c in msg.body["counts"] if k in self.subscribed)
                self.announced[(src, msg.tick)] = n
                self.latest[src] = max(self.latest.get(src, msg.tick), msg.tick)
            return
        if src == NODE_NAME:
            return
        if src is not None:
            self.received[(src, msg.tick)] = self.received.get((src, msg.tick), 0) + 1
        self.pending.append((src, key, msg))

    def ready(self, idle: bool) -> bool:
        if idle:
            return False
        if self.next == 0:
            return True
        t = self.next - 1
        for u in self.upstreams:
            n = self.announced.get((u, t))
            complete = n is not None and self.received.get((u, t), 0) >= n
            if not (complete or self.latest.get(u, -1) > t):
                return False
        return True

    def take(self):
        tick = self.next
        limit = tick - 1
        now, later = [], []
        for src, key, msg in self.pending:
            if src is None or src not in self.upstreams:
                now.append((key, msg))
            elif tick > 0 and msg.tick <= limit:
                now.append((key, msg))
            else:
                later.append((src, key, msg))
        self.pending = later
        # Rust orders by (tick, key, seq); key as a byte string.
        now.sort(key=lambda km: (km[1].tick, km[0].encode(), km[1].seq))
        self.next += 1
        keep = self.next - 1
        self.announced = {k: v for k, v in self.announced.items() if k[1] >= keep}
        self.received = {k: v for k, v in self.received.items() if k[1] >= keep}
        return tick, now


class BridgeNode:
    def __init__(self, core: SimCore, config: zenoh.Config, upstreams=DEFAULT_UPSTREAMS,
                 consumers=DEFAULT_CONSUMERS, members=DEFAULT_MEMBERS):
        self.core = core
        self.keys = core.keys
        self.contract = contract()
        self.members = set(members) | {NODE_NAME}
        self.consumers = list(consumers)
        self.events: queue.Queue = queue.Queue()
        self.scheduler = Scheduler(upstreams, self.keys.subscribes())
        self.seqs = {}
        self.alive = {}
        self.pending_queries = []
        self.processed = None
        self.halted = False
        self.dropped = 0
        self.ticks = 0
        self.session = zenoh.open(config)
        s, k = self.session, self.keys
        put = lambda sample: self.events.put(("sample", str(sample.key_expr), str(sample.encoding), sample.payload.to_bytes()))
        self._subs = [s.declare_subscriber(key, put) for key in k.subscribes()]
        self._subs.append(s.declare_subscriber(k.tick_all, put))
        self._queryables = [
            s.declare_queryable(key, lambda q: self.events.put(("query", q)))
            for key in (k.sim_control, k.ground_truth)
        ]
        block = zenoh.CongestionControl.BLOCK
        self._pubs = {key: s.declare_publisher(key, congestion_control=block) for key in k.publishes()}
        self._tick_pub = s.declare_publisher(k.tick(NODE_NAME), congestion_control=block)

        def alive(sample):
            key = str(sample.key_expr)
            prefix = f"{k.root}/alive/"
            if key.startswith(prefix):
                self.events.put(("alive", key[len(prefix):], sample.kind == zenoh.SampleKind.PUT))

        self._live = s.liveliness().declare_subscriber(k.alive_all, alive, history=True)
        # Declared last: once peers see the token, every subscription above is in place.
        self._token = s.liveliness().declare_token(k.alive(NODE_NAME))
        log.info("sim (pybullet) up")

    def consumers_alive(self):
        return all(self.alive.get(c) for c in self.consumers)

    def run(self, stop) -> None:
        """Runs until `stop()` is true."""
        while not stop():
            if self.ticks == 0 and not self.consumers_alive():
                self._wait(0.02)
                continue
            while not self.halted and self.scheduler.ready(self.core.is_idle()):
                self.run_tick()
                self.ticks += 1
            self.serve_ready_queries()
            self._wait(0.001)

    def _wait(self, timeout):
        try:
            self.handle(self.events.get(timeout=timeout))
        except queue.Empty:
            return
        while True:
            try:
                self.handle(self.events.get_nowait())
            except queue.Empty:
                return

    def handle(self, event):
        kind = event[0]
        if kind == "sample":
            _, key, encoding, payload = event
            try:
                msg = self.contract.decode(encoding, payload, expected=self.keys.schema_of(key))
            except WireError as e:
                if self.dropped == 0:
                    log.warning("dropping payload on %s: %s (further drops are counted)", key, e)
                self.dropped += 1
                return
            if msg.schema != "cmar.TickDone" and key not in self.keys.subscribes():
                return
            self.scheduler.push(key, msg, self.members)
        elif kind == "query":
            self.accept_query(event[1])
        elif kind == "alive":
            _, node, present = event
            was = self.alive.get(node)
            self.alive[node] = present
            if was and not present and node in self.scheduler.upstreams:
                log.warning("upstream %s lost its liveliness", node)

    def accept_query(self, query):
        request, required = None, None
        payload = query.payload
        if payload is not None and query.encoding is not None:
            try:
                expected = self.keys.request_schema(str(query.key_expr))
                request = self.contract.decode(str(query.encoding), payload.to_bytes(), expected)
            except (WireError, KeyError) as e:
                query.reply_err(f"bad request on {query.key_expr}: {e}")
                query.drop()
                return
            if request.source in self.members:
                required = request.tick
        self.pending_queries.append((query, request, required))

    def serve_ready_queries(self):
        waiting = []
        for query, request, required in self.pending_queries:
            if required is not None and (self.processed is None or self.processed < required):
                waiting.append((query, request, required))
                continue
            key = str(query.key_expr)
            try:
                schema, body = self.core.on_query(key, request)
                enc, data = self.contract.encode(Stamped(schema, self.processed or 0, 0, NODE_NAME, body))
                query.reply(key, data, encoding=enc)
            except Exception as e:  # an error reply, never a dead bridge
                log.warning("query on %s failed: %s", key, e)
                query.reply_err(str(e))
            query.drop()
        self.pending_queries = waiting

    def run_tick(self):
        tick, inputs = self.scheduler.take()
        for key, msg in inputs:
            try:
                self.core.on_input(key, msg.schema, msg.body)
            except ValueError as e:
                log.warning("tick %d: input on %s rejected: %s", tick, key, e)
        outputs, stop = self.core.on_tick()
        counts = {}
        for key, schema, body in outputs:
            seq = self.seqs.get(key, 0)
            self.seqs[key] = seq + 1
            enc, data = self.contract.encode(Stamped(schema, tick, seq, NODE_NAME, body))
            self._pubs[key].put(data, encoding=enc)
            counts[key] = counts.get(key, 0) + 1
        done = {"node": NODE_NAME, "counts": sorted(counts.items(), key=lambda kv: kv[0].encode())}
        enc, data = self.contract.encode(Stamped("cmar.TickDone", tick, tick, NODE_NAME, done))
        self._tick_pub.put(data, encoding=enc)
        self.processed = tick
        if stop:
            log.info("tick %d: the episode reached its tick limit", tick)
            self.halted = True

    def close(self):
        try:
            self._token.undeclare()
        except zenoh.ZError:
            pass
        self.session.close()
