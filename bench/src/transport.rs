//! `cmar bench transport`: one-way latency (p50/p99) and throughput of 64 B and 1 MiB
//! payloads, peer-to-peer and through a router, for a raw zenoh publisher/subscriber
//! pair and for two cmar nodes under the zenoh executor, in the same run; then a
//! 1 MiB × 30 Hz stream through the router, counting losses.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{anyhow, Result};
use cmar_msgs::{Blob, Keys, Msg, Stamped};
use cmar_node::diag::{now_micros, pulse_payload, read_pulse, Pace, Pulse};
use cmar_node::{Ctx, Graph, Input, Node, NodeError, NodeSpec, Role};
use cmar_runtime::wire::{shared_payload, to_wire};
use cmar_runtime::{run_node, Clock, RunOptions};
use zenoh::qos::CongestionControl;
use zenoh::Wait;

#[derive(clap::Args, Debug)]
pub struct TransportArgs {
    /// Messages per latency measurement.
    #[arg(long, default_value_t = 400)]
    pub messages: u64,
    /// First TCP port to use (one per measurement, consecutive).
    #[arg(long, default_value_t = 17470)]
    pub port: u16,
    /// Rounds of every measurement, interleaved; each path's samples are pooled over
    /// the rounds, so a slow spell of the machine weighs on every path alike.
    #[arg(long, default_value_t = 3)]
    pub rounds: u32,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum Topology {
    PeerToPeer,
    Router,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum Path {
    Raw,
    /// Raw zenoh, the payload handed from the callback to a thread of its own, as the
    /// executor hands every sample to its node's thread: what that hop alone costs.
    RawHop,
    /// As `RawHop`, the payload encoded and decoded by cmar's codec as a node's are:
    /// with the hop, all that the executor adds but its scheduling.
    RawCodec,
    /// The executor on the bridge's simulated clock: tick markers are waited for.
    CmarSim,
    /// The executor on wall-clock ticks, as on hardware.
    CmarWall,
}

/// A zenoh config with scouting off and `json` inserted.
pub(crate) fn config(json: &[(&str, &str)]) -> Result<zenoh::Config> {
    let mut c = zenoh::Config::default();
    c.insert_json5("scouting/multicast/enabled", "false")
        .map_err(|e| anyhow!("{e}"))?;
    c.insert_json5("scouting/gossip/enabled", "false")
        .map_err(|e| anyhow!("{e}"))?;
    for (k, v) in json {
        c.insert_json5(k, v).map_err(|e| anyhow!("{k}: {e}"))?;
    }
    Ok(c)
}

/// Configs of (publisher side, subscriber side, router if any) on `port`.
fn configs(
    topo: Topology,
    port: u16,
) -> Result<(zenoh::Config, zenoh::Config, Option<zenoh::Config>)> {
    let ep = format!("[\"tcp/127.0.0.1:{port}\"]");
    Ok(match topo {
        Topology::PeerToPeer => (
            config(&[("mode", "\"peer\""), ("listen/endpoints", &ep)])?,
            config(&[
                ("mode", "\"peer\""),
                ("connect/endpoints", &ep),
                ("listen/endpoints", "[]"),
            ])?,
            None,
        ),
        Topology::Router => (
            config(&[("mode", "\"client\""), ("connect/endpoints", &ep)])?,
            config(&[("mode", "\"client\""), ("connect/endpoints", &ep)])?,
            Some(config(&[
                ("mode", "\"router\""),
                ("listen/endpoints", &ep),
            ])?),
        ),
    })
}

#[derive(Default, Clone)]
struct Samples {
    latencies_us: Vec<u64>,
    received: u64,
    first: Option<Instant>,
    last: Option<Instant>,
    bytes: u64,
}

impl Samples {
    fn record(&mut self, bytes: &[u8]) {
        if let Some((_, sent)) = read_pulse(bytes) {
            self.latencies_us.push(now_micros().saturating_sub(sent));
        }
        let now = Instant::now();
        self.first.get_or_insert(now);
        self.last = Some(now);
        self.received += 1;
        self.bytes += bytes.len() as u64;
    }
}

fn percentile(sorted: &[u64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i] as f64
}

/// Probe node: records every pulse it receives.
struct Probe {
    keys: Keys,
    samples: Arc<Mutex<Samples>>,
}

impl Node for Probe {
    fn spec(&self) -> NodeSpec {
        NodeSpec::new("probe", Role::Robot).subscribe(self.keys.diag("pulse").expect("valid"))
    }
    fn on_input(&mut self, input: &Input, _: &mut Ctx<'_>) -> Result<(), NodeError> {
        if let Msg::Blob(b) = input.msg() {
            if let Ok(mut s) = self.samples.lock() {
                s.record(&b.bytes);
            }
        }
        Ok(())
    }
    fn on_tick(&mut self, _: &mut Ctx<'_>) -> Result<(), NodeError> {
        Ok(())
    }
}

struct Run {
    sent: u64,
    samples: Samples,
}

impl Run {
    /// Seconds from the first message received to the last.
    fn span(&self) -> f64 {
        match (self.samples.first, self.samples.last) {
            (Some(a), Some(b)) => (b - a).as_secs_f64(),
            _ => 0.0,
        }
    }
}

/// A path's runs over the rounds, pooled.
#[derive(Default)]
struct Pooled {
    sent: u64,
    received: u64,
    bytes: u64,
    span: f64,
    latencies_us: Vec<u64>,
}

impl Pooled {
    fn add(&mut self, run: &Run) {
        self.sent += run.sent;
        self.received += run.samples.received;
        self.bytes += run.samples.bytes;
        self.span += run.span();
        self.latencies_us.extend(&run.samples.latencies_us);
    }
}

fn run_raw(
    topo: Topology,
    port: u16,
    size: usize,
    count: u64,
    period: Duration,
    path: Path,
) -> Result<Run> {
    let hop = path != Path::Raw;
    let codec = path == Path::RawCodec;
    let (pub_cfg, sub_cfg, router_cfg) = configs(topo, port)?;
    let _router = router_cfg
        .map(|c| zenoh::open(c).wait().map_err(|e| anyhow!("router: {e}")))
        .transpose()?;
    let a = zenoh::open(pub_cfg).wait().map_err(|e| anyhow!("{e}"))?;
    let b = zenoh::open(sub_cfg).wait().map_err(|e| anyhow!("{e}"))?;
    let samples = Arc::new(Mutex::new(Samples::default()));
    let s2 = samples.clone();
    let record = move |payload: &zenoh::bytes::ZBytes, encoding: &str| {
        let Ok(mut s) = s2.lock() else {
            return;
        };
        if !codec {
            s.record(&payload.to_bytes());
        } else if let Ok(Stamped {
            msg: Msg::Blob(b), ..
        }) = cmar_msgs::decode_shared(encoding, &shared_payload(payload), None)
        {
            s.record(&b.bytes);
        }
    };
    // What the executor's callback hands its node's thread: key, encoding and payload.
    type Handed = (String, String, zenoh::bytes::ZBytes);
    let (tx, rx) = std::sync::mpsc::channel::<Handed>();
    let receiver = hop.then(|| {
        let record = record.clone();
        std::thread::spawn(move || {
            while let Ok((_key, encoding, payload)) = rx.recv() {
                record(&payload, &encoding);
            }
        })
    });
    let sub = b
        .declare_subscriber("bench/raw")
        .callback(move |sample| {
            if hop {
                let _ = tx.send((
                    sample.key_expr().as_str().to_string(),
                    sample.encoding().to_string(),
                    sample.payload().clone(),
                ));
            } else {
                record(sample.payload(), "");
            }
        })
        .wait()
        .map_err(|e| anyhow!("{e}"))?;
    let publisher = a
        .declare_publisher("bench/raw")
        .congestion_control(CongestionControl::Block)
        .wait()
        .map_err(|e| anyhow!("{e}"))?;
    std::thread::sleep(Duration::from_millis(300));
    for i in 0..count {
        let t = Instant::now();
        let bytes = pulse_payload(i, size);
        let (payload, encoding) = if codec {
            let stamped = Stamped {
                tick: i,
                seq: i,
                source: "pulse".into(),
                msg: Msg::Blob(Blob {
                    bytes: bytes.into(),
                }),
            };
            let (encoding, payload) = to_wire(&stamped).map_err(|e| anyhow!("{e}"))?;
            (payload, encoding)
        } else {
            (
                zenoh::bytes::ZBytes::from(bytes),
                zenoh::bytes::Encoding::from("application/octet-stream"),
            )
        };
        publisher
            .put(payload)
            .encoding(encoding)
            .wait()
            .map_err(|e| anyhow!("{e}"))?;
        if let Some(rest) = period.checked_sub(t.elapsed()) {
            std::thread::sleep(rest);
        }
    }
    wait_for(&samples, count);
    let samples = samples.lock().map_err(|_| anyhow!("poisoned"))?.clone();
    // Undeclaring the subscriber drops the sender and ends the receiving thread.
    drop(sub);
    if let Some(h) = receiver {
        let _ = h.join();
    }
    Ok(Run {
        sent: count,
        samples,
    })
}

fn wait_for(samples: &Arc<Mutex<Samples>>, count: u64) {
    let deadline = Instant::now() + Duration::from_secs(5);
    while Instant::now() < deadline {
        if samples.lock().map(|s| s.received >= count).unwrap_or(true) {
            return;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn run_cmar(
    topo: Topology,
    port: u16,
    size: usize,
    count: u64,
    period: Duration,
    clock: Clock,
) -> Result<Run> {
    let (pub_cfg, sub_cfg, router_cfg) = configs(topo, port)?;
    let _router = router_cfg
        .map(|c| zenoh::open(c).wait().map_err(|e| anyhow!("router: {e}")))
        .transpose()?;
    let keys = Keys::new("bench")?;
    let samples = Arc::new(Mutex::new(Samples::default()));
    let pace = if period.is_zero() {
        Pace::Lockstep
    } else {
        Pace::Every(period)
    };
    let pulse = Pulse::new(keys.clone(), size, pace, Some(count), false);
    let probe = Probe {
        keys: keys.clone(),
        samples: samples.clone(),
    };
    let graph = Arc::new(Graph::new(
        vec![pulse.spec(), probe.spec()],
        &keys.sim_all(),
    )?);
    let stop = Arc::new(AtomicBool::new(false));
    let options = RunOptions {
        clock,
        ..RunOptions::default()
    };
    // The probe first: the pulse waits for every node's liveliness before tick 0.
    let probe_h = run_node(
        Box::new(probe),
        graph.clone(),
        keys.clone(),
        sub_cfg,
        options.clone(),
        stop.clone(),
    )?;
    let pulse_h = run_node(Box::new(pulse), graph, keys, pub_cfg, options, stop.clone())?;
    wait_for(&samples, count);
    stop.store(true, Ordering::SeqCst);
    pulse_h.join()?;
    probe_h.join()?;
    let samples = samples.lock().map_err(|_| anyhow!("poisoned"))?.clone();
    Ok(Run {
        sent: count,
        samples,
    })
}

struct Row {
    label: String,
    p50: f64,
    p99: f64,
    rate: f64,
    mbps: f64,
    lost: u64,
}

fn row(label: String, run: &Pooled) -> Row {
    let mut l = run.latencies_us.clone();
    l.sort_unstable();
    let span = run.span.max(1e-9);
    Row {
        label,
        p50: percentile(&l, 0.5),
        p99: percentile(&l, 0.99),
        rate: run.received as f64 / span,
        mbps: run.bytes as f64 / span / 1e6,
        lost: run.sent.saturating_sub(run.received),
    }
}

pub fn run(args: &TransportArgs) -> Result<()> {
    const PATHS: [Path; 5] = [
        Path::Raw,
        Path::RawHop,
        Path::RawCodec,
        Path::CmarWall,
        Path::CmarSim,
    ];
    let mut port = args.port;
    let mut pooled: BTreeMap<(usize, Topology, Path), Pooled> = BTreeMap::new();
    for _ in 0..args.rounds.max(1) {
        for (size, count, period) in [
            (64usize, args.messages, Duration::from_millis(2)),
            (
                1 << 20,
                (args.messages / 8).max(20),
                Duration::from_millis(33),
            ),
        ] {
            for topo in [Topology::PeerToPeer, Topology::Router] {
                for path in PATHS {
                    port += 1;
                    let r = match path {
                        Path::Raw | Path::RawHop | Path::RawCodec => {
                            run_raw(topo, port, size, count, period, path)?
                        }
                        Path::CmarWall => {
                            run_cmar(topo, port, size, count, period, Clock::WallClock)?
                        }
                        Path::CmarSim => {
                            run_cmar(topo, port, size, count, period, Clock::Simulated)?
                        }
                    };
                    pooled.entry((size, topo, path)).or_default().add(&r);
                }
            }
        }
    }
    let mut rows = Vec::new();
    let mut p50 = BTreeMap::new();
    for (&(size, topo, path), run) in &pooled {
        let label = format!(
            "{:>7} {:<12} {:<17}",
            if size == 64 { "64 B" } else { "1 MiB" },
            match topo {
                Topology::PeerToPeer => "peer-to-peer",
                Topology::Router => "router",
            },
            match path {
                Path::Raw => "raw zenoh",
                Path::RawHop => "raw + thread hop",
                Path::RawCodec => "raw + hop + codec",
                Path::CmarWall => "cmar wall-clock",
                Path::CmarSim => "cmar sim-clock",
            }
        );
        let rw = row(label, run);
        p50.insert((size, topo == Topology::Router, path), rw.p50);
        rows.push(rw);
    }
    println!(
        "{} rounds, interleaved; each row pools its path's samples over them",
        args.rounds.max(1)
    );
    println!("one-way latency, paced streams (64 B at 500 Hz, 1 MiB at 30 Hz)");
    println!(
        "{:<39} {:>10} {:>10} {:>10} {:>9} {:>6}",
        "payload path", "p50 µs", "p99 µs", "msg/s", "MB/s", "lost"
    );
    for r in &rows {
        println!(
            "{:<39} {:>10.0} {:>10.0} {:>10.0} {:>9.1} {:>6}",
            r.label, r.p50, r.p99, r.rate, r.mbps, r.lost
        );
    }
    println!();
    for size in [64usize, 1 << 20] {
        for router in [false, true] {
            let raw = p50[&(size, router, Path::Raw)];
            let wall = p50[&(size, router, Path::CmarWall)];
            let sim = p50[&(size, router, Path::CmarSim)];
            let hop = p50[&(size, router, Path::RawHop)];
            let codec = p50[&(size, router, Path::RawCodec)];
            let pct = |x: f64| 100.0 * (x - raw) / raw;
            println!(
                "p50 overhead over raw zenoh, {} {}: wall-clock {:+.1} %, sim-clock {:+.1} %; a thread hop alone {:+.1} %, with the codec {:+.1} %",
                if size == 64 { "64 B" } else { "1 MiB" },
                if router { "router" } else { "peer-to-peer" },
                pct(wall),
                pct(sim),
                pct(hop),
                pct(codec)
            );
        }
    }
    // The 30 Hz camera-stream goal: 1 MiB frames through the router, zero loss.
    port += 1;
    let frames = 90;
    let r = run_cmar(
        Topology::Router,
        port,
        1 << 20,
        frames,
        Duration::from_millis(33),
        Clock::Simulated,
    )?;
    let lost = frames - r.samples.received.min(frames);
    println!("1 MiB × 30 Hz through the router, cmar executor: {} of {frames} frames arrived, {lost} lost", r.samples.received);
    Ok(())
}
