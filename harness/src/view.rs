//! `cmar view`: a live window on a robot for the Foxglove app. It subscribes to the
//! robot's keys in a zenoh session of its own, turns each message into Foxglove's
//! well-known schemas (`view_convert`), and logs them to a Foxglove WebSocket server and,
//! with `--mcap`, to an MCAP file of the same channels for offline viewing.
//!
//! The zenoh callbacks only queue what arrives; one worker thread decodes and converts,
//! so a slow viewer never holds up the session's network threads. When the queue is full
//! the newest sample is dropped and counted: a viewer shows the latest state, it is not a
//! recorder (`cmar record` is).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TrySendError};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::{anyhow, Context as _, Result};
use cmar_msgs::{Bytes, Keys};
use cmar_runtime::wire::RejectLog;
use foxglove::messages::{
    CameraCalibration, FrameTransforms, Grid, Log, PosesInFrame, RawImage, SceneUpdate,
};
use foxglove::{Channel, Context, McapWriterHandle, WebSocketServerHandle};
use zenoh::{Session, Wait};

use crate::view_convert::{topics, Out, ViewState};

/// Samples waiting for the worker; beyond this the newest is dropped.
const QUEUE: usize = 512;

/// One channel per topic of `view_convert::topics`, advertised when the viewer starts so
/// a client can subscribe before the robot sends anything.
struct Channels {
    images: BTreeMap<&'static str, Channel<RawImage>>,
    calibration: Channel<CameraCalibration>,
    tf: Channel<FrameTransforms>,
    path: Channel<PosesInFrame>,
    bev: Channel<Grid>,
    scenes: BTreeMap<&'static str, Channel<SceneUpdate>>,
    logs: BTreeMap<&'static str, Channel<Log>>,
}

impl Channels {
    fn new(ctx: &Arc<Context>) -> Self {
        let images = [topics::RGB, topics::DEPTH]
            .into_iter()
            .map(|t| (t, ctx.channel_builder(t).build()))
            .collect();
        let scenes = [
            topics::GRAPH,
            topics::ROOMS,
            topics::FRONTIERS,
            topics::F3DSG,
            topics::OBJECTS,
            topics::GOAL,
        ]
        .into_iter()
        .map(|t| (t, ctx.channel_builder(t).build()))
        .collect();
        let logs = [topics::DECISIONS, topics::STATUS]
            .into_iter()
            .map(|t| (t, ctx.channel_builder(t).build()))
            .collect();
        Self {
            images,
            calibration: ctx.channel_builder(topics::CALIBRATION).build(),
            tf: ctx.channel_builder(topics::TF).build(),
            path: ctx.channel_builder(topics::PATH).build(),
            bev: ctx.channel_builder(topics::BEV).build(),
            scenes,
            logs,
        }
    }

    fn all_subscribed(&self) -> bool {
        self.images.values().all(|c| c.has_sinks())
            && self.calibration.has_sinks()
            && self.tf.has_sinks()
            && self.path.has_sinks()
            && self.bev.has_sinks()
            && self.scenes.values().all(|c| c.has_sinks())
            && self.logs.values().all(|c| c.has_sinks())
    }

    fn log(&self, out: &Out) {
        match out {
            Out::Image(t, m) => {
                if let Some(c) = self.images.get(t) {
                    c.log(m)
                }
            }
            Out::Calibration(m) => self.calibration.log(m),
            Out::Grid(m) => self.bev.log(m),
            Out::Scene(t, m) => {
                if let Some(c) = self.scenes.get(t) {
                    c.log(m)
                }
            }
            Out::Transforms(m) => self.tf.log(m),
            Out::Path(m) => self.path.log(m),
            Out::Log(t, m) => {
                if let Some(c) = self.logs.get(t) {
                    c.log(m)
                }
            }
        }
    }
}

/// Where the viewer serves and writes.
#[derive(Debug, Clone)]
pub struct ViewOptions {
    pub host: String,
    /// 0 picks a free port; [`Viewer::port`] says which.
    pub port: u16,
    pub mcap: Option<PathBuf>,
    /// Messages per second of wall time on the channels that replace their last message
    /// (images, grid, redrawn scenes, path); 0 for no limit.
    pub max_rate: f64,
}

/// What the viewer has handled so far.
#[derive(Debug, Default, Clone, PartialEq, Eq)]
pub struct ViewCounts {
    pub received: u64,
    pub converted: u64,
    pub logged: u64,
    /// Dropped because the worker was behind.
    pub dropped: u64,
    /// Refused by the contract's decoder.
    pub rejected: u64,
}

struct Shared {
    received: AtomicU64,
    dropped: AtomicU64,
    converted: AtomicU64,
    logged: AtomicU64,
    rejected: AtomicU64,
}

type Item = (String, String, Vec<Bytes>);

/// A running viewer: the server, the optional MCAP file, the subscriptions and the worker.
pub struct Viewer {
    // Field order is drop order: the subscriptions stop first, then the worker drains.
    subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
    keys: Keys,
    queue: SyncSender<Item>,
    channels: Arc<Channels>,
    worker: Option<JoinHandle<()>>,
    stop: Arc<AtomicBool>,
    shared: Arc<Shared>,
    mcap: Option<(McapWriterHandle<BufWriter<File>>, PathBuf)>,
    server: Option<WebSocketServerHandle>,
    port: u16,
    _context: Arc<Context>,
    _runtime: tokio::runtime::Runtime,
}

impl Viewer {
    /// Starts the server (and the MCAP file) and advertises every channel; nothing
    /// arrives until [`Viewer::attach`].
    pub fn serve(keys: &Keys, options: &ViewOptions) -> Result<Self> {
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .thread_name("cmar-view")
            .on_thread_start(yield_to_the_robot)
            .enable_all()
            .build()
            .context("starting the viewer's runtime")?;
        let ctx = Context::new();
        let mcap = match &options.mcap {
            Some(path) => Some((
                ctx.mcap_writer()
                    .create_new_buffered_file(path)
                    .with_context(|| format!("creating {}", path.display()))?,
                path.clone(),
            )),
            None => None,
        };
        let server = ctx
            .websocket_server()
            .name(format!("cmar {}", keys.root()))
            .bind(options.host.clone(), options.port)
            .tokio_runtime(runtime.handle())
            .start_blocking()
            .map_err(|e| {
                anyhow!(
                    "starting the Foxglove server on {}:{}: {e}",
                    options.host,
                    options.port
                )
            })?;
        let port = server.port();
        let channels = Arc::new(Channels::new(&ctx));
        let shared = Arc::new(Shared {
            received: AtomicU64::new(0),
            dropped: AtomicU64::new(0),
            converted: AtomicU64::new(0),
            logged: AtomicU64::new(0),
            rejected: AtomicU64::new(0),
        });
        let (tx, rx) = sync_channel::<Item>(QUEUE);
        let stop = Arc::new(AtomicBool::new(false));
        let worker = {
            let (keys, shared, stop) = (keys.clone(), shared.clone(), stop.clone());
            let channels = channels.clone();
            let max_rate = options.max_rate;
            std::thread::Builder::new()
                .name("cmar-view-convert".into())
                .spawn(move || {
                    yield_to_the_robot();
                    convert_loop(rx, &keys, &channels, &shared, &stop, max_rate)
                })?
        };
        Ok(Self {
            keys: keys.clone(),
            queue: tx,
            channels,
            subscribers: Vec::new(),
            worker: Some(worker),
            stop,
            shared,
            mcap,
            server: Some(server),
            port,
            _context: ctx,
            _runtime: runtime,
        })
    }

    /// Subscribes, in `session`, to the robot's keys the view draws.
    pub fn attach(&mut self, session: &Session) -> Result<()> {
        for expr in drawn_keys(&self.keys) {
            let sub = subscribe(session, &expr, self.queue.clone(), self.shared.clone())?;
            self.subscribers.push(sub);
        }
        Ok(())
    }

    /// The port the Foxglove server listens on.
    pub fn port(&self) -> u16 {
        self.port
    }

    /// Waits until every channel has a subscriber (a Foxglove client subscribed to all,
    /// or the MCAP file), at most `limit`; false when the time ran out.
    pub fn wait_subscribed(&self, limit: Duration) -> bool {
        let until = Instant::now() + limit;
        while !self.channels.all_subscribed() {
            if Instant::now() >= until {
                return false;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        true
    }

    /// Connected Foxglove clients.
    pub fn clients(&self) -> usize {
        self.server.as_ref().map_or(0, |s| s.client_count())
    }

    pub fn counts(&self) -> ViewCounts {
        let s = &self.shared;
        ViewCounts {
            received: s.received.load(Ordering::Relaxed),
            converted: s.converted.load(Ordering::Relaxed),
            logged: s.logged.load(Ordering::Relaxed),
            dropped: s.dropped.load(Ordering::Relaxed),
            rejected: s.rejected.load(Ordering::Relaxed),
        }
    }

    /// Stops listening, lets the worker convert what is queued, closes the MCAP file and
    /// the server.
    pub fn finish(mut self) -> Result<ViewCounts> {
        for s in self.subscribers.drain(..) {
            let _ = s.undeclare().wait();
        }
        self.stop.store(true, Ordering::SeqCst);
        if let Some(w) = self.worker.take() {
            w.join()
                .map_err(|_| anyhow!("the viewer's worker panicked"))?;
        }
        if let Some((writer, path)) = self.mcap.take() {
            writer
                .close()
                .map_err(|e| anyhow!("closing {}: {e}", path.display()))?;
        }
        if let Some(server) = self.server.take() {
            server.stop().wait_blocking();
        }
        Ok(self.counts())
    }
}

/// The keys whose messages `ViewState::update` draws. The others (ticks, velocity
/// commands, detection masks, memory) are not subscribed, so the router does not send
/// the viewer what it would throw away.
pub fn drawn_keys(keys: &Keys) -> Vec<String> {
    vec![
        keys.head_camera_frame(),
        keys.odom(),
        keys.objects(),
        keys.bev(),
        keys.topology(),
        keys.plan(),
        keys.f3dsg(),
        keys.goal(),
        keys.actuation_status(),
        keys.task_request(),
        keys.task_status(),
        keys.estop(),
        keys.safety_status(),
    ]
}

fn subscribe(
    session: &Session,
    expr: &str,
    tx: SyncSender<Item>,
    shared: Arc<Shared>,
) -> Result<zenoh::pubsub::Subscriber<()>> {
    session
        .declare_subscriber(expr)
        .callback(move |sample| {
            shared.received.fetch_add(1, Ordering::Relaxed);
            let item = (
                sample.key_expr().as_str().to_string(),
                sample.encoding().to_string(),
                cmar_runtime::wire::shared_payload(sample.payload()),
            );
            match tx.try_send(item) {
                Ok(()) => {}
                Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => {
                    shared.dropped.fetch_add(1, Ordering::Relaxed);
                }
            }
        })
        .wait()
        .map_err(|e| anyhow!("subscribing to {expr}: {e}"))
}

/// Lowers the calling thread's scheduling priority (nice 10), so that on a loaded
/// machine the robot's nodes run first and the viewer takes the idle time. Best effort:
/// where it is refused, the thread keeps its priority.
fn yield_to_the_robot() {
    #[cfg(target_os = "linux")]
    // SAFETY: setpriority and gettid read no memory of ours; a thread id is a valid
    // PRIO_PROCESS target on Linux, where it names that one thread.
    unsafe {
        let _ = libc::setpriority(libc::PRIO_PROCESS, libc::gettid() as libc::id_t, 10);
    }
}

fn convert_loop(
    rx: Receiver<Item>,
    keys: &Keys,
    channels: &Channels,
    shared: &Shared,
    stop: &AtomicBool,
    max_rate: f64,
) {
    let mut state = ViewState::new();
    let mut rejects = RejectLog::default();
    let mut throttle = Throttle::new(max_rate);
    let prefix = format!("{}/", keys.root());
    let log = |outs: Vec<Out>| {
        for out in &outs {
            channels.log(out);
        }
        shared
            .logged
            .fetch_add(outs.len() as u64, Ordering::Relaxed);
    };
    loop {
        let item = match rx.recv_timeout(Duration::from_millis(10)) {
            Ok(item) => item,
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) if !stop.load(Ordering::SeqCst) => {
                log(throttle.due(Instant::now()));
                continue;
            }
            Err(_) => break,
        };
        let (key, encoding, bytes) = item;
        let Some(stamped) = rejects.decode("view", keys, &key, &encoding, &bytes) else {
            shared.rejected.store(rejects.total(), Ordering::Relaxed);
            continue;
        };
        let suffix = key.strip_prefix(&prefix).unwrap_or(&key);
        let outs = state.update(suffix, &stamped.msg);
        shared.converted.fetch_add(1, Ordering::Relaxed);
        let now = Instant::now();
        let mut now_due = throttle.offer(outs, now);
        now_due.extend(throttle.due(now));
        log(now_due);
    }
    // What the limit held back is the latest state: it is shown before the end.
    log(throttle.flush());
}

/// The channels whose messages each replace the last (images, the grid, the scenes
/// redrawn whole, the path): at most `max_rate` a second of wall time, the latest one
/// kept back and sent when its turn comes. A robot's camera runs at 15 Hz; an episode
/// under the zenoh executor runs many times faster than real time, and a person watching
/// sees no more than the latest frame either way. Logs, transforms, object updates, the
/// F3DSG and goals pass untouched.
struct Throttle {
    interval: Option<Duration>,
    last: BTreeMap<&'static str, Instant>,
    pending: BTreeMap<&'static str, Out>,
}

impl Throttle {
    const LIMITED: [&'static str; 8] = [
        topics::RGB,
        topics::DEPTH,
        topics::CALIBRATION,
        topics::BEV,
        topics::GRAPH,
        topics::ROOMS,
        topics::FRONTIERS,
        topics::PATH,
    ];

    fn new(max_rate: f64) -> Self {
        Self {
            interval: (max_rate.is_finite() && max_rate > 0.0)
                .then(|| Duration::from_secs_f64(1.0 / max_rate)),
            last: BTreeMap::new(),
            pending: BTreeMap::new(),
        }
    }

    /// What of `outs` goes out now; the rest waits, replacing what waited on its topic.
    fn offer(&mut self, outs: Vec<Out>, now: Instant) -> Vec<Out> {
        let Some(interval) = self.interval else {
            return outs;
        };
        let mut go = Vec::new();
        for out in outs {
            let topic = out.topic();
            if !Self::LIMITED.contains(&topic) {
                go.push(out);
            } else if self.last.get(topic).is_none_or(|t| now - *t >= interval) {
                self.last.insert(topic, now);
                self.pending.remove(topic);
                go.push(out);
            } else {
                self.pending.insert(topic, out);
            }
        }
        go
    }

    /// The waiting messages whose turn has come.
    fn due(&mut self, now: Instant) -> Vec<Out> {
        let Some(interval) = self.interval else {
            return Vec::new();
        };
        let ready: Vec<&'static str> = self
            .pending
            .keys()
            .filter(|t| self.last.get(*t).is_none_or(|l| now - *l >= interval))
            .copied()
            .collect();
        ready
            .into_iter()
            .filter_map(|t| {
                self.last.insert(t, now);
                self.pending.remove(t)
            })
            .collect()
    }

    fn flush(&mut self) -> Vec<Out> {
        std::mem::take(&mut self.pending).into_values().collect()
    }
}

/// `cmar view`: which robot, where to serve, and an optional MCAP file.
#[derive(clap::Args, Clone, Debug)]
pub struct ViewArgs {
    /// The robot id whose keys to show (default: robot.id of --params).
    #[arg(long)]
    pub robot: Option<String>,
    /// Address the Foxglove WebSocket server binds (0.0.0.0 to reach it from another
    /// machine).
    #[arg(long, default_value = "127.0.0.1")]
    pub host: String,
    /// Port of the Foxglove WebSocket server (0 picks a free one).
    #[arg(long, default_value_t = 8765)]
    pub port: u16,
    /// Also write the Foxglove channels into this MCAP file, for offline viewing.
    #[arg(long, value_name = "FILE")]
    pub mcap: Option<PathBuf>,
    /// At most this many messages a second on the camera, grid, graph, room, frontier
    /// and path channels, the latest kept (0: every one, as fast as the robot sends).
    #[arg(long, default_value_t = DEFAULT_MAX_RATE)]
    pub max_rate: f64,
    /// Stop after this many seconds (default: at Ctrl-C).
    #[arg(long)]
    pub seconds: Option<f64>,
    #[command(flatten)]
    pub net: crate::net::NetArgs,
}

/// The Fetch head camera's rate.
pub const DEFAULT_MAX_RATE: f64 = 15.0;

/// The edge peer's zenoh config, retrying a missing router at least every 250 ms: a
/// viewer started before the robot catches it within a quarter second of its start.
fn viewer_config(net: &crate::net::NetArgs) -> Result<zenoh::Config> {
    let mut config = crate::net::edge_config(net)?;
    config
        .insert_json5(
            "connect/retry",
            "{ period_init_ms: 100, period_max_ms: 250, period_increase_factor: 2 }",
        )
        .map_err(|e| anyhow!("setting the viewer's retry period: {e}"))?;
    Ok(config)
}

/// A one-line account of a viewing for the operator.
pub fn describe(counts: &ViewCounts, mcap: Option<&Path>) -> String {
    format!(
        "viewed {} messages ({} converted into {} Foxglove messages, {} dropped behind, {} refused){}",
        counts.received,
        counts.converted,
        counts.logged,
        counts.dropped,
        counts.rejected,
        mcap.map(|p| format!("; channels written to {}", p.display()))
            .unwrap_or_default()
    )
}

pub fn run(args: &ViewArgs) -> Result<()> {
    let params = crate::net::load_params(&args.net.params)?;
    let robot = args.robot.clone().unwrap_or(params.robot.id.clone());
    let keys = Keys::new(&robot)?;
    let stop = crate::net::shutdown_flag()?;
    let mut viewer = Viewer::serve(
        &keys,
        &ViewOptions {
            host: args.host.clone(),
            port: args.port,
            mcap: args.mcap.clone(),
            max_rate: args.max_rate,
        },
    )?;
    // The one line a script waits for: the port is known and every channel advertised.
    eprintln!(
        "Foxglove WebSocket server on ws://{}:{} showing {} (Ctrl-C to stop)",
        args.host,
        viewer.port(),
        keys.root()
    );
    // Opening waits for the router, on a thread of its own so that Ctrl-C still ends the
    // wait. The server is up meanwhile: Foxglove connects and subscribes before the robot
    // starts.
    let config = viewer_config(&args.net)?;
    let (opened_tx, opened) = std::sync::mpsc::channel();
    std::thread::Builder::new()
        .name("cmar-view-open".into())
        .spawn(move || {
            let _ = opened_tx.send(zenoh::open(config).wait());
        })?;
    let started = Instant::now();
    let until = args.seconds.map(Duration::from_secs_f64);
    let mut session = None;
    while !stop.load(Ordering::SeqCst) && until.is_none_or(|u| started.elapsed() < u) {
        if session.is_none() {
            if let Ok(s) = opened.try_recv() {
                let s = s.map_err(|e| anyhow!("opening the viewer's zenoh session: {e}"))?;
                viewer.attach(&s)?;
                session = Some(s);
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let counts = viewer.finish()?;
    println!("{}", describe(&counts, args.mcap.as_deref()));
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use foxglove::messages::Log;

    fn image() -> Out {
        Out::Image(topics::RGB, RawImage::default())
    }

    fn log() -> Out {
        Out::Log(topics::DECISIONS, Log::default())
    }

    #[test]
    fn the_throttle_keeps_the_latest_and_lets_logs_through() {
        let t0 = Instant::now();
        let ms = |n: u64| t0 + Duration::from_millis(n);
        let mut th = Throttle::new(10.0);
        assert_eq!(th.offer(vec![image(), log()], ms(0)).len(), 2);
        // Within 100 ms a second image waits; the log goes.
        assert_eq!(th.offer(vec![image(), log()], ms(30)), vec![log()]);
        let newer = Out::Image(
            topics::RGB,
            RawImage {
                width: 7,
                ..Default::default()
            },
        );
        assert!(th.offer(vec![newer.clone()], ms(60)).is_empty());
        assert!(th.due(ms(90)).is_empty());
        assert_eq!(
            th.due(ms(100)),
            vec![newer],
            "the latest, when its turn comes"
        );
        assert!(th.due(ms(300)).is_empty(), "nothing twice");
        assert!(th.offer(vec![image()], ms(150)).is_empty());
        assert_eq!(th.flush(), vec![image()]);
    }

    #[test]
    fn no_limit_passes_everything() {
        let mut th = Throttle::new(0.0);
        let now = Instant::now();
        assert_eq!(th.offer(vec![image(), image()], now).len(), 2);
        assert!(th.due(now).is_empty() && th.flush().is_empty());
    }
}
