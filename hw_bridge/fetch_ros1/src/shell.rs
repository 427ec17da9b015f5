//! The ROS 1 shell: one roslibrust node on its own tokio runtime, the only code here that
//! does I/O. Tasks, each with one job: the camera (pair RGB and depth, add intrinsics and
//! the optical frame's pose, make a `CameraFrame`), odometry, the transform tree, the
//! open-container action client, the head and torso action clients with `/joint_states`,
//! and the watchdog that alone publishes `/cmd_vel`.
//! Results go to the cmar node through a `Link`; a bad ROS message is counted and logged
//! once per topic, never a panic.

use std::collections::{BTreeMap, VecDeque};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use anyhow::{anyhow, Context, Result};
use cmar_msgs::{Aabb3, ContainerView, HeadCommand, Intrinsics, Msg, Safety};
use roslibrust::ros1::{NodeHandle, Publisher, Subscriber};
use roslibrust::RosMessageType;
use tokio::sync::mpsc;
use tracing::{info, warn};

use crate::config::{FetchRos1Config, PoseSource};
use crate::convert;
use crate::head::{self, HeadJoints};
use crate::pairing::Pairer;
use crate::ros::{
    actionlib_msgs, cmar_msgs as ros_cmar, control_msgs, geometry_msgs, nav_msgs, sensor_msgs,
    std_msgs, tf2_msgs,
};
use crate::safety::{Inputs, Watchdog};
use crate::tf::TfTree;

/// How often the watchdog checks (the stop latency is the command timeout plus this).
const CHECK_EVERY: Duration = Duration::from_millis(5);
/// How long joining the ROS master may take.
const CONNECT_TIMEOUT: Duration = Duration::from_secs(10);
/// A torso this close to its target (m) needs no trajectory.
const TORSO_TOLERANCE: f64 = 0.005;
/// actionlib's GoalStatus SUCCEEDED.
const SUCCEEDED: u8 = 3;

/// Something the graph asks of the robot.
#[derive(Debug, Clone, PartialEq)]
pub enum ToRos {
    /// A base command (linear m/s, angular rad/s), before the bridge's limits.
    Command([f64; 2]),
    /// The e-stop engaged (by whom) or released (None).
    EStop(Option<String>),
    Open(OpenRequest),
    /// Where the head and torso should go.
    Head(HeadCommand),
}

/// An open request with what perception knows of the container.
#[derive(Debug, Clone, PartialEq)]
pub struct OpenRequest {
    pub instance: u32,
    pub category: String,
    pub bbox: Aabb3,
}

/// The node's end of the shell: messages to publish and requests to send.
#[derive(Clone)]
pub struct Link {
    inner: Arc<LinkInner>,
}

struct LinkInner {
    out: Mutex<VecDeque<Msg>>,
    to_ros: mpsc::UnboundedSender<ToRos>,
    failed: Mutex<Option<String>>,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // A panicked holder cannot leave these plain queues inconsistent.
    m.lock().unwrap_or_else(|e| e.into_inner())
}

impl Link {
    fn new() -> (Self, mpsc::UnboundedReceiver<ToRos>) {
        let (tx, rx) = mpsc::unbounded_channel();
        let link = Self {
            inner: Arc::new(LinkInner {
                out: Mutex::new(VecDeque::new()),
                to_ros: tx,
                failed: Mutex::new(None),
            }),
        };
        (link, rx)
    }

    pub fn send(&self, request: ToRos) {
        // The shell only goes away on shutdown; a request then has nowhere to go.
        let _ = self.inner.to_ros.send(request);
    }

    pub fn drain(&self) -> Vec<Msg> {
        lock(&self.inner.out).drain(..).collect()
    }

    pub fn has_output(&self) -> bool {
        !lock(&self.inner.out).is_empty()
    }

    /// Why the shell stopped working, if it did.
    pub fn failed(&self) -> Option<String> {
        lock(&self.inner.failed).clone()
    }

    fn push(&self, msg: Msg) {
        lock(&self.inner.out).push_back(msg);
    }

    fn fail(&self, reason: String) {
        lock(&self.inner.failed).get_or_insert(reason);
    }
}

/// Counts of what the shell received, dropped and sent, for the benchmark and the logs.
#[derive(Debug, Default)]
pub struct Counters {
    pub frames: AtomicU64,
    pub odometry: AtomicU64,
    pub bad_messages: AtomicU64,
    pub twists: AtomicU64,
    pub unpaired: AtomicU64,
    pub joint_states: AtomicU64,
    /// Head and torso goals sent, and those that ended other than succeeded.
    pub head_goals: AtomicU64,
    pub head_failures: AtomicU64,
}

impl Counters {
    /// One line for a log: what came in, what went out, what was refused.
    pub fn summary(&self) -> String {
        let n = |c: &AtomicU64| c.load(Ordering::Relaxed);
        format!(
            "bridge received {} frames, {} odometry and {} joint-state messages, sent {} Twists and {} head goals ({} not reached), dropped {} bad messages",
            n(&self.frames),
            n(&self.odometry),
            n(&self.joint_states),
            n(&self.twists),
            n(&self.head_goals),
            n(&self.head_failures),
            n(&self.bad_messages),
        )
    }
}

/// The running shell; dropping it (or `stop`) sends a zero Twist and leaves the ROS graph.
pub struct Shell {
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
    pub counters: Arc<Counters>,
}

impl Shell {
    /// Joins the ROS master and starts every task. Fails if the master does not answer.
    pub fn start(config: FetchRos1Config) -> Result<(Shell, Link)> {
        let (link, rx) = Link::new();
        let stop = Arc::new(AtomicBool::new(false));
        let counters = Arc::new(Counters::default());
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .thread_name("fetch-ros1")
            .build()
            .context("starting the ROS shell's runtime")?;
        let master = config.ros.master.clone();
        let nh = runtime
            .block_on(async {
                tokio::time::timeout(
                    CONNECT_TIMEOUT,
                    NodeHandle::new(&master, &config.ros.node_name),
                )
                .await
            })
            .map_err(|_| {
                anyhow!("the ROS master at {master} did not answer within {CONNECT_TIMEOUT:?}")
            })?
            .map_err(|e| anyhow!("joining the ROS master at {master}: {e}"))?;
        let tasks = Tasks {
            nh,
            config,
            link: link.clone(),
            stop: stop.clone(),
            counters: counters.clone(),
            clock: Clock::new(),
            tf: Arc::new(Mutex::new(TfTree::default())),
            inputs: Arc::new(Mutex::new(Inputs::default())),
            joints: Arc::new(Mutex::new(HeadJoints::default())),
        };
        runtime
            .block_on(tasks.clone().advertise_and_subscribe(rx))
            .context("setting up the ROS topics")?;
        let s = stop.clone();
        let thread = std::thread::Builder::new()
            .name("fetch-ros1-shell".into())
            .spawn(move || {
                runtime.block_on(async move {
                    while !s.load(Ordering::SeqCst) {
                        tokio::time::sleep(Duration::from_millis(20)).await;
                    }
                    // Let the watchdog send its last zero before the runtime goes.
                    tokio::time::sleep(Duration::from_millis(50)).await;
                });
                runtime.shutdown_timeout(Duration::from_millis(200));
            })
            .context("starting the ROS shell thread")?;
        Ok((
            Shell {
                stop,
                thread: Some(thread),
                counters,
            },
            link,
        ))
    }

    pub fn stop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for Shell {
    fn drop(&mut self) {
        self.stop();
    }
}

/// Monotonic seconds since the shell started, and the wall-clock offset of ROS stamps.
#[derive(Clone, Copy)]
struct Clock {
    start: Instant,
    unix_at_start: f64,
}

impl Clock {
    fn new() -> Self {
        Self {
            start: Instant::now(),
            unix_at_start: convert::unix_now(),
        }
    }

    fn now(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }

    /// A ROS stamp as seconds of this run (the arrival time when the stamp is unset).
    fn stamp(&self, h: &std_msgs::Header) -> f64 {
        let s = convert::stamp(h);
        if s > 0.0 {
            s - self.unix_at_start
        } else {
            self.now()
        }
    }
}

#[derive(Clone)]
struct Tasks {
    nh: NodeHandle,
    config: FetchRos1Config,
    link: Link,
    stop: Arc<AtomicBool>,
    counters: Arc<Counters>,
    clock: Clock,
    tf: Arc<Mutex<TfTree>>,
    inputs: Arc<Mutex<Inputs>>,
    joints: Arc<Mutex<HeadJoints>>,
}

/// Logs a topic's first bad message and counts every one.
struct BadLog {
    counters: Arc<Counters>,
    seen: BTreeMap<String, u64>,
}

impl BadLog {
    fn new(counters: &Arc<Counters>) -> Self {
        Self {
            counters: counters.clone(),
            seen: BTreeMap::new(),
        }
    }

    fn bad(&mut self, topic: &str, problem: &str) {
        self.counters.bad_messages.fetch_add(1, Ordering::Relaxed);
        let n = self.seen.entry(topic.to_string()).or_insert(0);
        if *n == 0 {
            warn!(
                topic,
                "dropped a message: {problem} (further ones are counted)"
            );
        }
        *n += 1;
    }

    /// One `next()` of a subscriber on `topic`: `None` when the stream has ended,
    /// `Some(None)` for a message that did not decode (counted and logged).
    fn take<T, E: std::fmt::Display>(
        &mut self,
        next: Option<Result<T, E>>,
        topic: &str,
    ) -> Option<Option<T>> {
        match next? {
            Ok(t) => Some(Some(t)),
            Err(e) => {
                self.bad(topic, &e.to_string());
                Some(None)
            }
        }
    }

    /// The intrinsics of a camera_info on `topic`, or `None` (counted and logged).
    fn intrinsics(
        &mut self,
        info: Option<sensor_msgs::CameraInfo>,
        topic: &str,
    ) -> Option<Intrinsics> {
        convert::intrinsics(&info?)
            .map_err(|e| self.bad(topic, &e))
            .ok()
    }
}

/// Subscribes `topic`, the error naming it.
pub async fn subscribe<T: RosMessageType>(
    nh: &NodeHandle,
    topic: &str,
    queue: usize,
) -> Result<Subscriber<T>> {
    nh.subscribe::<T>(topic, queue)
        .await
        .map_err(|e| anyhow!("subscribing {topic}: {e}"))
}

/// Advertises `topic` (not latched), the error naming it.
pub async fn advertise<T: RosMessageType>(
    nh: &NodeHandle,
    topic: &str,
    queue: usize,
) -> Result<Publisher<T>> {
    nh.advertise::<T>(topic, queue, false)
        .await
        .map_err(|e| anyhow!("advertising {topic}: {e}"))
}

impl Tasks {
    async fn advertise_and_subscribe(self, rx: mpsc::UnboundedReceiver<ToRos>) -> Result<()> {
        let c = &self.config;
        let nh = &self.nh;
        let action = |topic: &str| format!("{}/{topic}", c.open.action);
        let twist = advertise::<geometry_msgs::Twist>(nh, &c.base.cmd_vel, 1).await?;
        let open_goal = advertise(nh, &action("goal"), 4).await?;
        let open_cancel = advertise(nh, &action("cancel"), 4).await?;
        let open_result = subscribe(nh, &action("result"), 4).await?;
        let rgb = subscribe(nh, &c.camera.rgb, 2).await?;
        let (depth_topic, depth_info_topic) = c.depth_topics();
        let depth = subscribe(nh, depth_topic, 2).await?;
        let rgb_info = subscribe(nh, &c.camera.rgb_info, 2).await?;
        let depth_info = match depth_info_topic {
            Some(t) => Some(subscribe(nh, t, 2).await?),
            None => None,
        };
        let odom = subscribe(nh, &c.pose.odom, 10).await?;
        let tf = subscribe(nh, &c.pose.tf, 50).await?;
        let tf_static = subscribe(nh, &c.pose.tf_static, 10).await?;
        let h = &c.head;
        let head_out = HeadActions {
            point_goal: advertise(nh, &format!("{}/goal", h.point_head), 4).await?,
            point_cancel: advertise(nh, &format!("{}/cancel", h.point_head), 4).await?,
            point_result: subscribe(nh, &format!("{}/result", h.point_head), 4).await?,
            torso_goal: advertise(nh, &format!("{}/goal", h.torso), 4).await?,
            torso_cancel: advertise(nh, &format!("{}/cancel", h.torso), 4).await?,
            torso_result: subscribe(nh, &format!("{}/result", h.torso), 4).await?,
        };
        let joint_states = subscribe(nh, &h.joint_states, 20).await?;
        let (head_tx, head_rx) = mpsc::unbounded_channel();
        info!(master = %c.ros.master, "ROS shell up as /{}", c.ros.node_name);

        tokio::spawn(self.clone().watchdog(twist));
        tokio::spawn(self.clone().transforms(tf, c.pose.tf.clone()));
        tokio::spawn(self.clone().transforms(tf_static, c.pose.tf_static.clone()));
        tokio::spawn(self.clone().odometry(odom));
        tokio::spawn(self.clone().camera(rgb, depth, rgb_info, depth_info));
        tokio::spawn(self.clone().joint_states(joint_states));
        tokio::spawn(self.clone().head(head_rx, head_out));
        tokio::spawn(
            self.clone()
                .requests(rx, head_tx, open_goal, open_cancel, open_result),
        );
        Ok(())
    }

    /// The one publisher of `/cmd_vel`.
    async fn watchdog(self, twist: Publisher<geometry_msgs::Twist>) {
        let mut dog = Watchdog::new(&self.config.base, &self.config.safety);
        let mut tick = tokio::time::interval(CHECK_EVERY);
        tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        let mut said: Option<Option<String>> = None;
        loop {
            tick.tick().await;
            let now = self.clock.now();
            let stopping = self.stop.load(Ordering::SeqCst);
            let out = {
                let mut inputs = lock(&self.inputs).clone();
                if stopping {
                    inputs.estop = Some("the bridge is shutting down".into());
                }
                dog.step(now, &inputs)
            };
            if let Some(v) = out {
                match twist.publish(&convert::twist(v)).await {
                    Ok(()) => {
                        self.counters.twists.fetch_add(1, Ordering::Relaxed);
                    }
                    Err(e) => warn!("publishing {}: {e}", self.config.base.cmd_vel),
                }
            }
            let hold = dog.holding();
            let cause = hold.as_ref().map(|h| h.cause());
            if said.as_ref() != Some(&cause) {
                let holding = hold.map(|h| h.to_string());
                match &holding {
                    Some(why) => info!("base held: {why}"),
                    None => info!("base released: commands flow"),
                }
                self.link.push(Msg::Safety(Safety {
                    stamp: now,
                    stopped: holding.is_some(),
                    reason: holding.unwrap_or_default(),
                }));
                said = Some(cause);
            }
            if stopping {
                return;
            }
        }
    }

    async fn transforms(self, mut sub: Subscriber<tf2_msgs::TFMessage>, topic: String) {
        let mut bad = BadLog::new(&self.counters);
        while let Some(got) = bad.take(sub.next().await, &topic) {
            let Some(msg) = got else {
                continue;
            };
            let mut tree = lock(&self.tf);
            for t in &msg.transforms {
                let (tr, q) = (&t.transform.translation, &t.transform.rotation);
                if let Err(e) = tree.set(
                    &t.header.frame_id,
                    &t.child_frame_id,
                    [tr.x, tr.y, tr.z],
                    [q.x, q.y, q.z, q.w],
                    self.clock.stamp(&t.header),
                ) {
                    bad.bad(&topic, &e.to_string());
                }
            }
        }
    }

    /// The map frame to publish in: the configured map frame when tf connects it, else
    /// the odometry frame (no localisation running: odometry is the map).
    fn world_frame(&self, tree: &TfTree) -> String {
        let p = &self.config.pose;
        if tree.has(&p.odom_frame) || p.source == PoseSource::Tf {
            p.map_frame.clone()
        } else {
            p.odom_frame.clone()
        }
    }

    async fn odometry(self, mut sub: Subscriber<nav_msgs::Odometry>) {
        let topic = self.config.pose.odom.clone();
        let mut bad = BadLog::new(&self.counters);
        while let Some(got) = bad.take(sub.next().await, &topic) {
            let Some(msg) = got else {
                continue;
            };
            let stamp = self.clock.stamp(&msg.header);
            let p = &self.config.pose;
            let result = {
                let tree = lock(&self.tf);
                match p.source {
                    PoseSource::Odom => {
                        let map_from_odom = tree.lookup(&p.map_frame, &p.odom_frame).ok();
                        convert::odometry(&msg, map_from_odom.as_ref().map(|(m, _)| m), stamp)
                    }
                    PoseSource::Tf => tree
                        .lookup(&p.map_frame, &p.base_frame)
                        .map_err(|e| e.to_string())
                        .and_then(|(pose, _)| {
                            let mut o = convert::odometry(&msg, None, stamp)?;
                            o.pose = convert::pose2(&pose);
                            Ok(o)
                        }),
                }
            };
            match result {
                Ok(o) => {
                    lock(&self.inputs).odom = Some(self.clock.now());
                    self.counters.odometry.fetch_add(1, Ordering::Relaxed);
                    self.link.push(Msg::Odometry(o));
                }
                Err(e) => bad.bad(&topic, &e),
            }
        }
    }

    async fn camera(
        self,
        mut rgb: Subscriber<sensor_msgs::Image>,
        mut depth: Subscriber<sensor_msgs::Image>,
        mut rgb_info: Subscriber<sensor_msgs::CameraInfo>,
        mut depth_info: Option<Subscriber<sensor_msgs::CameraInfo>>,
    ) {
        let c = self.config.camera.clone();
        let (depth_topic, depth_info_topic) = self.config.depth_topics();
        let (depth_topic, depth_info_topic) = (
            depth_topic.to_string(),
            depth_info_topic.unwrap_or_default().to_string(),
        );
        let mut bad = BadLog::new(&self.counters);
        let mut pairer: Pairer<sensor_msgs::Image, sensor_msgs::Image> = Pairer::new(c.pair_slop_s);
        let mut k_rgb: Option<Intrinsics> = None;
        let mut k_depth: Option<Intrinsics> = None;
        let wants_depth_info = depth_info.is_some();
        loop {
            let pair = tokio::select! {
                m = rgb.next() => {
                    let img = bad.take(m, &c.rgb);
                    let Some(img) = img else { return };
                    img.and_then(|img| pairer.push_left(self.clock.stamp(&img.header), img))
                },
                m = depth.next() => {
                    let img = bad.take(m, &depth_topic);
                    let Some(img) = img else { return };
                    img.and_then(|img| pairer.push_right(self.clock.stamp(&img.header), img))
                },
                m = rgb_info.next() => {
                    let Some(info) = bad.take(m, &c.rgb_info) else { return };
                    if let Some(k) = bad.intrinsics(info, &c.rgb_info) {
                        k_rgb = Some(k);
                    }
                    None
                },
                m = next_info(&mut depth_info) => {
                    let Some(info) = bad.take(m, &depth_info_topic) else { return };
                    if let Some(k) = bad.intrinsics(info, &depth_info_topic) {
                        k_depth = Some(k);
                    }
                    None
                },
            };
            self.counters
                .unpaired
                .store(pairer.dropped(), Ordering::Relaxed);
            let Some((stamp, rgb_img, depth_img)) = pair else {
                continue;
            };
            let Some(k) = k_rgb else {
                bad.bad(&c.rgb_info, "no camera_info yet: frame dropped");
                continue;
            };
            if wants_depth_info && k_depth.is_none() {
                bad.bad(&depth_info_topic, "no camera_info yet: frame dropped");
                continue;
            }
            let pose = {
                let tree = lock(&self.tf);
                let world = self.world_frame(&tree);
                // Where the camera was when the image was taken, not where it is now.
                tree.lookup_at(&world, &c.optical_frame, stamp)
            };
            let pose = match pose {
                Ok((p, _)) => convert::pose3(&p),
                Err(e) => {
                    bad.bad(&c.optical_frame, &format!("camera pose: {e}"));
                    continue;
                }
            };
            // The frame's number is the camera driver's own (the RGB header's seq): a
            // detector that reads the ROS image topic names the same frame as one that
            // reads cmar's.
            let seq = u64::from(rgb_img.header.seq);
            match convert::camera_frame(seq, stamp, &rgb_img, &depth_img, k, k_depth, pose) {
                Ok(frame) => {
                    lock(&self.inputs).camera = Some(self.clock.now());
                    self.counters.frames.fetch_add(1, Ordering::Relaxed);
                    self.link.push(Msg::CameraFrame(Arc::new(frame)));
                }
                Err(e) => bad.bad(&c.rgb, &e.to_string()),
            }
        }
    }

    /// Commands, e-stops and opens from the graph; open goals and their results.
    async fn requests(
        self,
        mut rx: mpsc::UnboundedReceiver<ToRos>,
        head: mpsc::UnboundedSender<HeadCommand>,
        goal: Publisher<ros_cmar::OpenContainerActionGoal>,
        cancel: Publisher<actionlib_msgs::GoalID>,
        mut result: Subscriber<ros_cmar::OpenContainerActionResult>,
    ) {
        let open = self.config.open.clone();
        let result_topic = format!("{}/result", open.action);
        let mut bad = BadLog::new(&self.counters);
        // goal id -> (instance, deadline)
        let mut pending: BTreeMap<String, (u32, f64)> = BTreeMap::new();
        let mut goals = 0u64;
        let mut sweep = tokio::time::interval(Duration::from_millis(100));
        loop {
            tokio::select! {
                r = rx.recv() => match r {
                    Some(ToRos::Command(v)) => {
                        lock(&self.inputs).command = Some((self.clock.now(), v));
                    }
                    Some(ToRos::EStop(by)) => {
                        lock(&self.inputs).estop = by;
                    }
                    Some(ToRos::Head(cmd)) => {
                        // The head task lives as long as this one.
                        let _ = head.send(cmd);
                    }
                    Some(ToRos::Open(req)) => {
                        goals += 1;
                        let id = format!("cmar-open-{}-{goals}", req.instance);
                        let msg = open_goal(&id, &req);
                        match goal.publish(&msg).await {
                            Ok(()) => {
                                pending.insert(id, (req.instance, self.clock.now() + open.timeout_s));
                            }
                            Err(e) => {
                                warn!("sending the open goal for {}: {e}", req.instance);
                                self.opened(req.instance, false);
                            }
                        }
                    }
                    None => {
                        self.link.fail("the node's end of the link closed".into());
                        return;
                    }
                },
                m = result.next() => match bad.take(m, &result_topic) {
                    Some(Some(r)) => {
                        if let Some((instance, _)) = pending.remove(&r.status.goal_id.id) {
                            // 3 = SUCCEEDED; anything else, or a skill that says it did
                            // not open it, is a failure: never assumed open.
                            let ok = r.status.status == 3 && r.result.opened;
                            if !ok {
                                info!(instance, status = r.status.status, "open failed: {}", r.result.message);
                            }
                            self.opened(instance, ok);
                        }
                    }
                    Some(None) => {}
                    None => return,
                },
                _ = sweep.tick() => {
                    let now = self.clock.now();
                    let late: Vec<String> = pending.iter().filter(|(_, (_, d))| *d < now).map(|(id, _)| id.clone()).collect();
                    for id in late {
                        if let Some((instance, _)) = pending.remove(&id) {
                            warn!(instance, "open timed out after {} s: cancelled", open.timeout_s);
                            let goal = actionlib_msgs::GoalID { id, ..Default::default() };
                            if let Err(e) = cancel.publish(&goal).await {
                                warn!(instance, "cancelling the open goal: {e}");
                            }
                            self.opened(instance, false);
                        }
                    }
                }
            }
        }
    }

    /// `/joint_states` to cmar's `JointState`, at most `head.joint_states_rate_hz`.
    async fn joint_states(self, mut sub: Subscriber<sensor_msgs::JointState>) {
        let c = self.config.head.clone();
        let mut bad = BadLog::new(&self.counters);
        let every = 1.0 / c.joint_states_rate_hz;
        let mut last_sent = f64::NEG_INFINITY;
        while let Some(got) = bad.take(sub.next().await, &c.joint_states) {
            let Some(msg) = got else {
                continue;
            };
            let state = {
                let mut joints = lock(&self.joints);
                match joints.update(&msg, &c) {
                    Ok(true) => joints.state(self.clock.stamp(&msg.header)),
                    Ok(false) => None,
                    Err(e) => {
                        bad.bad(&c.joint_states, &e);
                        None
                    }
                }
            };
            let now = self.clock.now();
            if let Some(state) = state {
                if now - last_sent >= every {
                    last_sent = now;
                    self.counters.joint_states.fetch_add(1, Ordering::Relaxed);
                    self.link.push(Msg::JointState(state));
                }
            }
        }
    }

    /// Head commands from the graph as goals of the head and torso controllers: the torso
    /// first when it must move (the head's aim depends on its height), then the head.
    /// A newer command replaces an older one (the controllers preempt); a goal that ends
    /// other than succeeded, or not within `head.timeout_s`, is logged and counted: the
    /// joint states, not the results, tell actuation where the head is.
    async fn head(self, mut rx: mpsc::UnboundedReceiver<HeadCommand>, mut out: HeadActions) {
        let c = self.config.head.clone();
        let frame = self.config.pose.base_frame.clone();
        let mut bad = BadLog::new(&self.counters);
        let mut last: Option<HeadCommand> = None;
        let mut goals = 0u64;
        // The torso goal in flight and the head command that waits for it.
        let mut torso_wait: Option<(String, HeadCommand, f64)> = None;
        let mut head_wait: Option<(String, f64)> = None;
        let mut sweep = tokio::time::interval(Duration::from_millis(100));
        loop {
            let aim = tokio::select! {
                r = rx.recv() => {
                    let Some(cmd) = r else { return };
                    let cmd = cmd.clamped();
                    if last == Some(cmd) {
                        continue;
                    }
                    last = Some(cmd);
                    let torso_now = lock(&self.joints).torso();
                    let needs_torso = torso_now.is_none_or(|t| (t - cmd.torso).abs() > TORSO_TOLERANCE);
                    if needs_torso {
                        goals += 1;
                        let id = format!("cmar-torso-{goals}");
                        let goal = head::torso_goal(&id, torso_now.unwrap_or(0.0), cmd.torso, &c, convert::unix_now());
                        self.counters.head_goals.fetch_add(1, Ordering::Relaxed);
                        if let Err(e) = out.torso_goal.publish(&goal).await {
                            warn!("sending the torso goal: {e}");
                            Some(cmd)
                        } else {
                            torso_wait = Some((id, cmd, self.clock.now() + c.timeout_s));
                            None
                        }
                    } else {
                        torso_wait = None;
                        Some(cmd)
                    }
                },
                m = out.torso_result.next() => {
                    let Some(got) = bad.take(m, &c.torso) else { return };
                    let Some(r) = got else { continue };
                    match &torso_wait {
                        Some((id, cmd, _)) if *id == r.status.goal_id.id => {
                            if r.status.status != SUCCEEDED || r.result.error_code != 0 {
                                self.counters.head_failures.fetch_add(1, Ordering::Relaxed);
                                warn!(status = r.status.status, code = r.result.error_code, "the torso goal failed: {} {}", r.status.text, r.result.error_string);
                            }
                            let cmd = *cmd;
                            torso_wait = None;
                            Some(cmd)
                        }
                        _ => None,
                    }
                },
                m = out.point_result.next() => {
                    let Some(got) = bad.take(m, &c.point_head) else { return };
                    let Some(r) = got else { continue };
                    if head_wait.as_ref().is_some_and(|(id, _)| *id == r.status.goal_id.id) {
                        if r.status.status != SUCCEEDED {
                            self.counters.head_failures.fetch_add(1, Ordering::Relaxed);
                            warn!(status = r.status.status, "the head goal failed: {}", r.status.text);
                        }
                        head_wait = None;
                    }
                    None
                },
                _ = sweep.tick() => {
                    let now = self.clock.now();
                    let mut aim = None;
                    if let Some((id, cmd, deadline)) = torso_wait.clone() {
                        if deadline < now {
                            warn!("the torso goal had no result in {} s: cancelled, the head goes on", c.timeout_s);
                            self.counters.head_failures.fetch_add(1, Ordering::Relaxed);
                            let _ = out.torso_cancel.publish(&actionlib_msgs::GoalID { id, ..Default::default() }).await;
                            torso_wait = None;
                            aim = Some(cmd);
                        }
                    }
                    if let Some((id, deadline)) = head_wait.clone() {
                        if deadline < now {
                            warn!("the head goal had no result in {} s: cancelled", c.timeout_s);
                            self.counters.head_failures.fetch_add(1, Ordering::Relaxed);
                            let _ = out.point_cancel.publish(&actionlib_msgs::GoalID { id, ..Default::default() }).await;
                            head_wait = None;
                        }
                    }
                    aim
                },
            };
            if let Some(cmd) = aim {
                goals += 1;
                let id = format!("cmar-head-{goals}");
                let goal = head::point_head_goal(&id, &cmd, &c, &frame, convert::unix_now());
                self.counters.head_goals.fetch_add(1, Ordering::Relaxed);
                match out.point_goal.publish(&goal).await {
                    Ok(()) => head_wait = Some((id, self.clock.now() + c.timeout_s)),
                    Err(e) => warn!("sending the head goal: {e}"),
                }
            }
        }
    }

    /// Reports an open's outcome: a container view saying whether it is open. What is
    /// inside comes from the camera and the detector, not from here.
    fn opened(&self, instance: u32, opened: bool) {
        self.link.push(Msg::ContainerView(ContainerView {
            stamp: self.clock.now(),
            container: instance,
            opened,
            objects: Vec::new(),
        }));
    }
}

/// The head and torso controllers' action topics.
struct HeadActions {
    point_goal: Publisher<control_msgs::PointHeadActionGoal>,
    point_cancel: Publisher<actionlib_msgs::GoalID>,
    point_result: Subscriber<control_msgs::PointHeadActionResult>,
    torso_goal: Publisher<control_msgs::FollowJointTrajectoryActionGoal>,
    torso_cancel: Publisher<actionlib_msgs::GoalID>,
    torso_result: Subscriber<control_msgs::FollowJointTrajectoryActionResult>,
}

fn open_goal(id: &str, req: &OpenRequest) -> ros_cmar::OpenContainerActionGoal {
    let (c, size) = if req.bbox.is_empty() {
        ([0.0; 3], [0.0; 3])
    } else {
        let c = req.bbox.centre();
        let s = [
            req.bbox.max[0] - req.bbox.min[0],
            req.bbox.max[1] - req.bbox.min[1],
            req.bbox.max[2] - req.bbox.min[2],
        ];
        (c, s)
    };
    ros_cmar::OpenContainerActionGoal {
        goal_id: actionlib_msgs::GoalID {
            id: id.to_string(),
            ..Default::default()
        },
        goal: ros_cmar::OpenContainerGoal {
            instance: req.instance,
            category: req.category.clone(),
            center: geometry_msgs::Point {
                x: c[0],
                y: c[1],
                z: c[2],
            },
            size: geometry_msgs::Vector3 {
                x: size[0],
                y: size[1],
                z: size[2],
            },
        },
        ..Default::default()
    }
}

async fn next_info(
    sub: &mut Option<Subscriber<sensor_msgs::CameraInfo>>,
) -> Option<Result<sensor_msgs::CameraInfo, String>> {
    match sub {
        Some(s) => s.next().await.map(|r| r.map_err(|e| e.to_string())),
        None => std::future::pending().await,
    }
}
