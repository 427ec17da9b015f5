//! `cmar sim-ros`: the headless simulator behind the Fetch's ROS 1 interface, so the
//! hardware bridge can be driven end to end without a robot. It joins a ROS master as
//! the robot's drivers would and speaks their topics and types (config
//! `config/robots/fetch-ros1.toml`): RGB (`rgb8`) and depth (`32FC1`) images with
//! camera_info, `/odom` and `/tf` (`odom -> base_link`, `base_link -> head_tilt_link`
//! from the head's joints, and the camera's mount on `/tf_static`), `/joint_states`,
//! `/cmd_vel` obeyed with the base controller's 0.25 s timeout, the head and torso
//! controllers' actions (`sim_ros_head`) and the open-container action served.
//!
//! What no ROS robot has goes to zenoh, on the robot's keys: the ground truth for metrics
//! on `sim/**` (the queryable `sim/ground_truth`, and each image's ground-truth detections
//! on `sim/head_camera/detections`, numbered with the image's header seq, for the example
//! detector to relay), and the close inspections of the simulator's observability rule
//! (what lies on a container once reached, inside it once open) on
//! `sensors/container_view`, standing in for the close look a real robot's camera gives.
//!
//! The simulator is the headless bridge itself (`SimNode`) in a one-node lockstep bus,
//! stepped in real time every `sim.dt` (10 Hz): each tick takes the latest `/cmd_vel` (or
//! a stop when it is older than 0.25 s) and the open goals. The camera renders by the
//! benchmark's rule (a frame per 0.25 m or 10 degrees of motion), so an episode through
//! ROS sees nearly the frames the same episode in the headless sim sees, and at least
//! every 0.5 s, which keeps the stream fresh for the bridge's 1 s staleness rule (the
//! headless sim renders nothing while the robot creeps or stands); while the robot stands
//! where the last frame was taken, the head where it was, that image is re-sent each tick
//! (it is still true). `--camera-every-tick` renders each moving tick instead. An image is published one tick after the instant it
//! shows, stamped with that instant, as a real camera's arrive late; the bridge poses it
//! from tf at its stamp.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{channel, Receiver, Sender};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};
use cmar_fetch_ros1::convert::{ros_time, unix_now};
use cmar_fetch_ros1::ros::{
    actionlib_msgs, cmar_msgs as ros_cmar, control_msgs, geometry_msgs, nav_msgs, sensor_msgs,
    std_msgs, tf2_msgs,
};
use cmar_fetch_ros1::shell::{advertise, subscribe};
use cmar_fetch_ros1::FetchRos1Config;
use cmar_msgs::{
    is_memory_stamp, ArticulateAction, CameraFrame, CmdVel, ContainerView, Detections, GroundTruth,
    HeadCommand, JointState, Keys, Msg, Pose2, Pose3,
};
use cmar_node::{Lockstep, Node, Params};
use cmar_runtime::Observer;
use cmar_sim::camera::Camera;
use cmar_sim::{Episode, SimNode};
use roslibrust::ros1::{NodeHandle, Publisher};
use tracing::{info, warn};
use zenoh::Wait;

use crate::sim_ros_head::{self as head, Controller, Controllers, HeadGoal};

/// The base controller drops a command older than this (REFERENCE §7).
const COMMAND_TIMEOUT_S: f64 = 0.25;
/// The camera renders at least this often (see `emulator_params`).
const FRAME_AT_LEAST_EVERY_S: f64 = 0.5;
/// actionlib's GoalStatus codes.
const SUCCEEDED: u8 = 3;
const ABORTED: u8 = 4;

/// `cmar sim-ros` options.
#[derive(clap::Args, Debug, Clone)]
pub struct SimRosArgs {
    /// Scene file (JSON); the episode is drawn from it with --target and --seed.
    #[arg(long, default_value = "config/scenes/fixture_house.json")]
    pub scene: std::path::PathBuf,
    #[arg(long, default_value = "mug")]
    pub target: String,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// An episode file instead of --scene/--target/--seed.
    #[arg(long)]
    pub episode: Option<std::path::PathBuf>,
    /// The ROS master to join (overrides the topic map's `ros.master`).
    #[arg(long)]
    pub ros_master: Option<String>,
    /// The topic map whose names the emulator serves (the bridge's).
    #[arg(long, default_value = "config/robots/fetch-ros1.toml")]
    pub robot_config: std::path::PathBuf,
    /// Render a frame every tick (10 Hz at the default `sim.dt`) instead of the
    /// benchmark's rule (a frame per 0.25 m or 10 degrees of motion).
    #[arg(long)]
    pub camera_every_tick: bool,
    #[command(flatten)]
    pub net: crate::net::NetArgs,
}

/// The latest `/cmd_vel` and when it came, from the ROS side to the simulation loop.
type LatestCmd = Arc<Mutex<Option<(Instant, CmdVel)>>>;

/// An open goal: the actionlib id and the container.
struct OpenGoal {
    id: actionlib_msgs::GoalID,
    instance: u32,
}

/// The emulator's ROS publishers.
struct RosOut {
    rgb: Publisher<sensor_msgs::Image>,
    depth: Publisher<sensor_msgs::Image>,
    info: Publisher<sensor_msgs::CameraInfo>,
    odom: Publisher<nav_msgs::Odometry>,
    tf: Publisher<tf2_msgs::TFMessage>,
    /// Latched: lives as long as the emulator.
    _tf_static: Publisher<tf2_msgs::TFMessage>,
    result: Publisher<ros_cmar::OpenContainerActionResult>,
    joint_states: Publisher<sensor_msgs::JointState>,
    point_result: Publisher<control_msgs::PointHeadActionResult>,
    torso_result: Publisher<control_msgs::FollowJointTrajectoryActionResult>,
}

/// Counts of the head and torso goals the emulator ended: reached, and otherwise.
#[derive(Debug, Clone, Default)]
pub struct HeadResults {
    pub reached: Arc<std::sync::atomic::AtomicU64>,
    pub other: Arc<std::sync::atomic::AtomicU64>,
}

/// A running emulator: the simulation loop on its own thread, its ROS node on a small
/// tokio runtime, its zenoh session for the ground truth.
pub struct Emulator {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<Result<()>>>,
    ground_truth: Arc<Mutex<Option<GroundTruth>>>,
    head_results: HeadResults,
    _runtime: tokio::runtime::Runtime,
    _node: NodeHandle,
}

impl Emulator {
    /// Starts `episode` behind `config`'s topics on its ROS master, with the zenoh side on
    /// `net`'s router, ticking every `params.sim.dt` of wall time.
    pub fn start(
        episode: Episode,
        params: &Params,
        config: &FetchRos1Config,
        net: &crate::net::NetArgs,
        camera_every_tick: bool,
    ) -> Result<Self> {
        let params = emulator_params(params, camera_every_tick)?;
        let keys = Keys::new(&params.robot.id)?;
        let camera = Camera::new(&params.camera);
        let sim = SimNode::with_episode(params.clone(), episode)
            .map_err(|e| anyhow!("starting the episode: {e}"))?;
        let bus = Lockstep::new(vec![Box::new(sim) as Box<dyn Node>], &keys.sim_all())
            .map_err(|e| anyhow!("the simulator's bus: {e}"))?;

        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .enable_all()
            .thread_name("sim-ros")
            .build()
            .context("the emulator's tokio runtime")?;
        let master = config.ros.master.clone();
        let node = runtime
            .block_on(NodeHandle::new(&master, "fetch_emulator"))
            .map_err(|e| anyhow!("joining the ROS master at {master}: {e}"))?;
        let latest_cmd: LatestCmd = Arc::default();
        let (goal_tx, goal_rx) = channel();
        let (head_tx, head_rx) = channel();
        let out = runtime.block_on(ros_side(
            &node,
            config,
            &camera,
            latest_cmd.clone(),
            goal_tx,
            head_tx,
        ))?;
        let rest = params.camera.rest_head();
        let head_results = HeadResults::default();
        let observer = Observer::open(crate::net::edge_config(net)?, keys.clone(), "sim")?;
        let ground_truth: Arc<Mutex<Option<GroundTruth>>> = Arc::default();
        let queryable = serve_ground_truth(&observer, &keys, ground_truth.clone())?;
        let stop: Arc<AtomicBool> = Arc::default();
        let handle = runtime.handle().clone();
        let looped = Loop {
            bus,
            keys,
            config: config.clone(),
            dt: params.sim.dt,
            out,
            handle,
            latest_cmd,
            goals: goal_rx,
            observer,
            _queryable: queryable,
            ground_truth: ground_truth.clone(),
            stop: stop.clone(),
            image_seq: 0,
            last_image: None,
            due: false,
            head_goals: head_rx,
            controllers: Controllers::new(rest, &config.pose.base_frame),
            head_sent: rest,
            head_results: head_results.clone(),
            joints: camera.rest(),
            camera_origin: camera.pose_with(Pose2::new(0.0, 0.0, 0.0), &level(&camera)),
        };
        let thread = std::thread::Builder::new()
            .name("sim-ros".into())
            .spawn(move || looped.run())
            .context("starting the emulator thread")?;
        Ok(Self {
            stop,
            thread: Some(thread),
            ground_truth,
            head_results,
            _runtime: runtime,
            _node: node,
        })
    }

    /// How many head and torso goals reached their target, and how many ended otherwise.
    pub fn head_results(&self) -> (u64, u64) {
        (
            self.head_results.reached.load(Ordering::SeqCst),
            self.head_results.other.load(Ordering::SeqCst),
        )
    }

    /// The simulator's ground truth after its latest tick.
    pub fn ground_truth(&self) -> Option<GroundTruth> {
        lock(&self.ground_truth).clone()
    }

    /// Stops the loop; its error, if it failed.
    pub fn stop(&mut self) -> Result<()> {
        self.stop.store(true, Ordering::SeqCst);
        match self.thread.take() {
            Some(t) => t
                .join()
                .map_err(|_| anyhow!("the emulator thread panicked"))?,
            None => Ok(()),
        }
    }
}

impl Drop for Emulator {
    fn drop(&mut self) {
        let _ = self.stop();
    }
}

/// The simulator's parameters for the emulator: the benchmark's, or with a frame
/// rendered on every moving tick.
fn emulator_params(params: &Params, camera_every_tick: bool) -> Result<Params> {
    let mut p = params.clone();
    // A frame at least this often, moving or not: the bridge stops the base when the
    // camera is silent for 1 s.
    p.camera.render_every_s = FRAME_AT_LEAST_EVERY_S;
    if camera_every_tick {
        // Positive (the parameters require it) but below any motion.
        p.camera.render_every_m = 1e-6;
        p.camera.render_every_deg = 1e-4;
    }
    p.validate()
        .map_err(|e| anyhow!("emulator parameters: {e}"))?;
    Ok(p)
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

fn header(frame: &str, stamp: f64, seq: u32) -> std_msgs::Header {
    std_msgs::Header {
        seq,
        stamp: ros_time(stamp),
        frame_id: frame.to_string(),
    }
}

fn transform(
    parent: &str,
    child: &str,
    stamp: f64,
    pose: &Pose3,
) -> geometry_msgs::TransformStamped {
    let [x, y, z] = pose.translation;
    let [qx, qy, qz, qw] = pose.rotation;
    geometry_msgs::TransformStamped {
        header: header(parent, stamp, 0),
        child_frame_id: child.to_string(),
        transform: geometry_msgs::Transform {
            translation: geometry_msgs::Vector3 { x, y, z },
            rotation: geometry_msgs::Quaternion {
                x: qx,
                y: qy,
                z: qz,
                w: qw,
            },
        },
    }
}

fn same_joints(a: &JointState, b: &JointState) -> bool {
    (a.pan, a.tilt, a.torso) == (b.pan, b.tilt, b.torso)
}

/// The head level and straight, the torso down: the camera's mount alone.
fn level(camera: &Camera) -> JointState {
    JointState {
        pan: 0.0,
        tilt: 0.0,
        torso: 0.0,
        ..camera.rest()
    }
}

/// The base on the floor as a 3-D pose.
fn base_pose(p: Pose2) -> Pose3 {
    let (s, c) = (0.5 * p.yaw).sin_cos();
    Pose3 {
        translation: [p.x, p.y, 0.0],
        rotation: [0.0, 0.0, s, c],
    }
}

/// Advertises and subscribes everything; the subscribers feed `latest_cmd` and `goals`.
async fn ros_side(
    nh: &NodeHandle,
    config: &FetchRos1Config,
    camera: &Camera,
    latest_cmd: LatestCmd,
    goals: Sender<OpenGoal>,
    head_goals: Sender<HeadGoal>,
) -> Result<RosOut> {
    let c = config;
    let action = |topic: &str| format!("{}/{topic}", c.open.action);
    let out = RosOut {
        rgb: advertise(nh, &c.camera.rgb, 2).await?,
        depth: advertise(nh, &c.camera.depth, 2).await?,
        info: advertise(nh, &c.camera.rgb_info, 2).await?,
        odom: advertise(nh, &c.pose.odom, 10).await?,
        tf: advertise(nh, &c.pose.tf, 20).await?,
        _tf_static: nh
            .advertise(&c.pose.tf_static, 1, true)
            .await
            .map_err(|e| anyhow!("advertising {}: {e}", c.pose.tf_static))?,
        result: advertise(nh, &action("result"), 4).await?,
        joint_states: advertise(nh, &c.head.joint_states, 10).await?,
        point_result: advertise(nh, &format!("{}/result", c.head.point_head), 4).await?,
        torso_result: advertise(nh, &format!("{}/result", c.head.torso), 4).await?,
    };
    head::subscribe_goals(nh, &c.head, head_goals).await?;
    // The camera's mount: the optical frame in the tilt link, from the camera model with
    // the head level and the robot at the origin (the link sits at the camera).
    let mut mount = camera.pose_with(Pose2::new(0.0, 0.0, 0.0), &level(camera));
    mount.translation = [0.0; 3];
    let mount = transform(head::TILT_LINK, &c.camera.optical_frame, unix_now(), &mount);
    out._tf_static
        .publish(&tf2_msgs::TFMessage {
            transforms: vec![mount],
        })
        .await
        .map_err(|e| anyhow!("publishing {}: {e}", c.pose.tf_static))?;

    let mut cmd = subscribe::<geometry_msgs::Twist>(nh, &c.base.cmd_vel, 10).await?;
    tokio::spawn(async move {
        while let Some(got) = cmd.next().await {
            match got {
                Ok(t) => {
                    *lock(&latest_cmd) = Some((
                        Instant::now(),
                        CmdVel {
                            linear: t.linear.x,
                            angular: t.angular.z,
                        },
                    ))
                }
                Err(e) => warn!("a bad /cmd_vel message: {e}"),
            }
        }
    });
    let goal_topic = action("goal");
    let mut goal = subscribe::<ros_cmar::OpenContainerActionGoal>(nh, &goal_topic, 4).await?;
    tokio::spawn(async move {
        while let Some(got) = goal.next().await {
            match got {
                Ok(g) => {
                    let open = OpenGoal {
                        id: g.goal_id,
                        instance: g.goal.instance,
                    };
                    if goals.send(open).is_err() {
                        return;
                    }
                }
                Err(e) => warn!("a bad open goal: {e}"),
            }
        }
    });
    Ok(out)
}

/// Serves `sim/ground_truth` from the latest tick's figures.
fn serve_ground_truth(
    observer: &Observer,
    keys: &Keys,
    latest: Arc<Mutex<Option<GroundTruth>>>,
) -> Result<zenoh::query::Queryable<()>> {
    let key = keys.ground_truth();
    let reply_key = key.clone();
    observer
        .session()
        .declare_queryable(&key)
        .callback(move |query| {
            let gt = lock(&latest).clone();
            let result = match gt {
                Some(gt) => {
                    let stamped = cmar_msgs::Stamped {
                        tick: gt.tick,
                        seq: 0,
                        source: "sim".into(),
                        msg: Msg::GroundTruth(gt),
                    };
                    match cmar_msgs::codec::encode(&stamped, cmar_msgs::Format::Bincode) {
                        Ok((enc, bytes)) => query
                            .reply(&reply_key, bytes)
                            .encoding(enc.to_string())
                            .wait(),
                        Err(e) => query.reply_err(e.to_string()).wait(),
                    }
                }
                None => query.reply_err("no tick has run yet").wait(),
            };
            if let Err(e) = result {
                warn!("answering a ground-truth query: {e}");
            }
        })
        .wait()
        .map_err(|e| anyhow!("serving {key}: {e}"))
}

/// The last image rendered, re-sent while the robot stands where it was taken.
struct Image {
    frame: Arc<CameraFrame>,
    detections: Arc<Detections>,
    /// The instant it shows (unix seconds).
    stamp: f64,
    /// The base's pose and the head's joints when it was rendered.
    pose: Pose2,
    joints: JointState,
}

struct Loop {
    bus: Lockstep,
    keys: Keys,
    config: FetchRos1Config,
    dt: f64,
    out: RosOut,
    handle: tokio::runtime::Handle,
    latest_cmd: LatestCmd,
    goals: Receiver<OpenGoal>,
    observer: Observer,
    _queryable: zenoh::query::Queryable<()>,
    ground_truth: Arc<Mutex<Option<GroundTruth>>>,
    stop: Arc<AtomicBool>,
    image_seq: u32,
    last_image: Option<Image>,
    /// `last_image` shows the tick just run and goes out at the next.
    due: bool,
    head_goals: Receiver<HeadGoal>,
    controllers: Controllers,
    /// The head target last given to the simulator, and its joints after the last tick.
    head_sent: HeadCommand,
    head_results: HeadResults,
    joints: JointState,
    /// The camera in base_link with the head level and the torso down.
    camera_origin: Pose3,
}

impl Loop {
    fn run(mut self) -> Result<()> {
        let k = self.keys.clone();
        let taps = (
            self.bus.tap(&k.odom()),
            self.bus.tap(&k.head_camera_frame()),
            self.bus.tap(&k.head_camera_detections()),
            self.bus.tap(&k.container_view()),
            self.bus.tap(&k.joints()),
        );
        let (_status_sub, statuses) = self.observer.subscribe(&k.task_status())?;
        let period = Duration::from_secs_f64(self.dt);
        let mut next = Instant::now();
        info!(dt = self.dt, "emulator running");
        while !self.stop.load(Ordering::SeqCst) {
            next += period;
            let now = unix_now();
            // An image shows the instant of the tick before: publish it now, late, as a
            // real camera's arrives.
            self.publish_image()?;

            let cmd = match *lock(&self.latest_cmd) {
                Some((at, c)) if at.elapsed().as_secs_f64() <= COMMAND_TIMEOUT_S => c,
                _ => CmdVel::default(),
            };
            self.bus.inject(&k.cmd_vel(), Msg::CmdVel(cmd));
            let goals: Vec<OpenGoal> = self.goals.try_iter().collect();
            for g in &goals {
                self.bus.inject(
                    &k.articulate(),
                    Msg::Articulate(cmar_msgs::Articulate {
                        instance: g.instance,
                        action: ArticulateAction::Open,
                    }),
                );
            }
            while let Ok(input) = statuses.try_recv() {
                self.bus.inject(&k.task_status(), input.stamped.msg);
            }
            let head_goals: Vec<HeadGoal> = self.head_goals.try_iter().collect();
            for g in head_goals {
                for o in self.controllers.goal(g, &self.joints) {
                    self.answer_head(o)?;
                }
            }
            let target = self.controllers.target();
            if target != self.head_sent {
                self.head_sent = target;
                self.bus.inject(&k.head(), Msg::HeadCommand(target));
            }
            self.bus.step();
            for input in self.bus.drain_tap(taps.4) {
                if let Msg::JointState(j) = input.msg() {
                    self.joints = *j;
                }
            }
            let js = head::joint_state_msg(&self.joints, &self.config.head, header("", now, 0));
            self.publish(&self.out.joint_states, &js, &self.config.head.joint_states)?;
            for o in self.controllers.reached(&self.joints) {
                self.answer_head(o)?;
            }

            let mut pose = None;
            for input in self.bus.drain_tap(taps.0) {
                if let Msg::Odometry(o) = input.msg() {
                    self.publish_odometry(o, now)?;
                    pose = Some(o.pose);
                }
            }
            let frames = self.bus.drain_tap(taps.1);
            let detections = self.bus.drain_tap(taps.2);
            for (f, d) in frames.iter().zip(&detections) {
                if let (Msg::CameraFrame(frame), Msg::Detections(dets), Some(pose)) =
                    (f.msg(), d.msg(), pose)
                {
                    if !is_memory_stamp(frame.stamp) {
                        self.last_image = Some(Image {
                            frame: frame.clone(),
                            detections: dets.clone(),
                            stamp: now,
                            pose,
                            joints: self.joints,
                        });
                        self.due = true;
                    }
                }
            }
            if frames.is_empty() {
                // No new frame. Standing where the last was taken, the head where it
                // was, the camera sees the same image again at this instant; moving, it
                // has nothing true to send until the simulator renders the next.
                if let (Some(img), Some(pose)) = (self.last_image.as_mut(), pose) {
                    if img.pose == pose && same_joints(&img.joints, &self.joints) {
                        img.stamp = now;
                        self.due = true;
                    }
                }
            }
            let views: Vec<ContainerView> = self
                .bus
                .drain_tap(taps.3)
                .into_iter()
                .filter_map(|i| match i.stamped.msg {
                    Msg::ContainerView(v) => Some(v),
                    _ => None,
                })
                .collect();
            for g in goals {
                let opened = views.iter().any(|v| v.container == g.instance && v.opened);
                self.answer(g, opened)?;
            }
            for v in views {
                self.observer
                    .put(&k.container_view(), Msg::ContainerView(v))?;
            }
            match self.bus.query(&k.ground_truth(), None) {
                Ok(Msg::GroundTruth(gt)) => *lock(&self.ground_truth) = Some(gt),
                Ok(other) => bail!("the simulator's ground truth came as {}", other.schema()),
                Err(e) => bail!("the simulator's ground truth: {e}"),
            }
            let wait = next.saturating_duration_since(Instant::now());
            if wait.is_zero() {
                // Behind: do not try to catch up in a burst.
                next = Instant::now();
            }
            std::thread::sleep(wait);
        }
        Ok(())
    }

    fn publish<T: roslibrust::RosMessageType>(
        &self,
        publisher: &Publisher<T>,
        msg: &T,
        topic: &str,
    ) -> Result<()> {
        self.handle
            .block_on(publisher.publish(msg))
            .map_err(|e| anyhow!("publishing {topic}: {e}"))
    }

    fn publish_odometry(&self, o: &cmar_msgs::Odometry, stamp: f64) -> Result<()> {
        let p = &self.config.pose;
        let base = base_pose(o.pose);
        let tilt = head::tilt_link(&self.camera_origin, &self.joints);
        let tf = tf2_msgs::TFMessage {
            transforms: vec![
                transform(&p.odom_frame, &p.base_frame, stamp, &base),
                transform(&p.base_frame, head::TILT_LINK, stamp, &tilt),
            ],
        };
        self.publish(&self.out.tf, &tf, &p.tf)?;
        let t = &tf.transforms[0].transform;
        let mut msg = nav_msgs::Odometry {
            header: header(&p.odom_frame, stamp, 0),
            child_frame_id: p.base_frame.clone(),
            ..Default::default()
        };
        msg.pose.pose.position = geometry_msgs::Point {
            x: t.translation.x,
            y: t.translation.y,
            z: 0.0,
        };
        msg.pose.pose.orientation = t.rotation.clone();
        msg.twist.twist.linear.x = o.linear;
        msg.twist.twist.angular.z = o.angular;
        self.publish(&self.out.odom, &msg, &p.odom)
    }

    /// The latest image as the Fetch's drivers send it, and its ground truth on zenoh.
    fn publish_image(&mut self) -> Result<()> {
        if !std::mem::take(&mut self.due) {
            return Ok(());
        }
        let Some(img) = self.last_image.as_ref() else {
            return Ok(());
        };
        let c = &self.config.camera;
        let f = &img.frame;
        let k = f.intrinsics;
        let seq = self.image_seq;
        self.image_seq = self.image_seq.wrapping_add(1);
        let h = header(&c.optical_frame, img.stamp, seq);
        let depth: Vec<u8> = f.depth.iter().flat_map(|d| d.to_le_bytes()).collect();
        let rgb = sensor_msgs::Image {
            header: h.clone(),
            width: k.width,
            height: k.height,
            encoding: "rgb8".into(),
            is_bigendian: 0,
            step: 3 * k.width,
            data: f.rgb.to_vec(),
        };
        let depth = sensor_msgs::Image {
            header: h.clone(),
            width: k.width,
            height: k.height,
            encoding: "32FC1".into(),
            is_bigendian: 0,
            step: 4 * k.width,
            data: depth,
        };
        let info = sensor_msgs::CameraInfo {
            header: h,
            width: k.width,
            height: k.height,
            K: [k.fx, 0.0, k.cx - 0.5, 0.0, k.fy, k.cy - 0.5, 0.0, 0.0, 1.0],
            ..Default::default()
        };
        // The ground truth first: the relay holds it until the frame comes.
        let mut truth = (*img.detections).clone();
        truth.seq = u64::from(seq);
        truth.stamp = img.stamp;
        self.observer.put(
            &self.keys.sim_detections(),
            Msg::Detections(Arc::new(truth)),
        )?;
        self.publish(&self.out.info, &info, &c.rgb_info)?;
        self.publish(&self.out.rgb, &rgb, &c.rgb)?;
        self.publish(&self.out.depth, &depth, &c.depth)
    }

    /// A head or torso goal's result.
    fn answer_head(&self, o: head::Outcome) -> Result<()> {
        let counter = if o.status == 3 {
            &self.head_results.reached
        } else {
            &self.head_results.other
        };
        counter.fetch_add(1, Ordering::SeqCst);
        let h = header("", unix_now(), 0);
        let status = actionlib_msgs::GoalStatus {
            goal_id: o.id,
            status: o.status,
            text: o.text.clone(),
        };
        match o.controller {
            Controller::Head => {
                let msg = control_msgs::PointHeadActionResult {
                    header: h,
                    status,
                    result: Default::default(),
                };
                let topic = format!("{}/result", self.config.head.point_head);
                self.publish(&self.out.point_result, &msg, &topic)
            }
            Controller::Torso => {
                let ok = o.status == 3;
                let msg = control_msgs::FollowJointTrajectoryActionResult {
                    header: h,
                    status,
                    result: control_msgs::FollowJointTrajectoryResult {
                        error_code: if ok { 0 } else { -1 },
                        error_string: if ok { String::new() } else { o.text },
                    },
                };
                let topic = format!("{}/result", self.config.head.torso);
                self.publish(&self.out.torso_result, &msg, &topic)
            }
        }
    }

    fn answer(&self, goal: OpenGoal, opened: bool) -> Result<()> {
        let status = if opened { SUCCEEDED } else { ABORTED };
        let message = if opened {
            "opened".to_string()
        } else {
            format!(
                "the simulator refused to open {} (out of reach, not articulated or already open)",
                goal.instance
            )
        };
        let msg = ros_cmar::OpenContainerActionResult {
            header: header("", unix_now(), 0),
            status: actionlib_msgs::GoalStatus {
                goal_id: goal.id,
                status,
                text: message.clone(),
            },
            result: ros_cmar::OpenContainerResult { opened, message },
        };
        let topic = format!("{}/result", self.config.open.action);
        self.publish(&self.out.result, &msg, &topic)
    }
}

/// Runs `cmar sim-ros` until interrupted.
pub fn run(args: &SimRosArgs) -> Result<()> {
    let params = crate::net::load_params(&args.net.params)?;
    let episode = match &args.episode {
        Some(path) => Episode::load(path)?,
        None => Episode::ios(
            cmar_sim::Scene::load(&args.scene)?,
            &args.target,
            args.seed,
            &params.fetch,
        )?,
    };
    let mut config = FetchRos1Config::load(&args.robot_config)?;
    if let Some(master) = &args.ros_master {
        config.ros.master = master.clone();
    }
    let stop = crate::net::shutdown_flag()?;
    eprintln!(
        "cmar sim-ros: {} on {}, ROS master {}; ground truth on {}",
        crate::episode::asked(&episode),
        args.scene.display(),
        config.ros.master,
        Keys::new(&params.robot.id)?.sim_all()
    );
    let mut emulator =
        Emulator::start(episode, &params, &config, &args.net, args.camera_every_tick)?;
    while !stop.load(Ordering::SeqCst) {
        std::thread::sleep(Duration::from_millis(100));
    }
    emulator.stop()?;
    if let Some(gt) = emulator.ground_truth() {
        println!("{}", serde_json::to_string(&gt)?);
    }
    Ok(())
}

/// The ROS side of one end-to-end episode: what answers the bridge's topics and who turns
/// the emulator's ground truth into detections.
#[derive(Debug, Clone)]
pub struct RosEpisodeOptions {
    pub planner: String,
    /// The Python with `eclipse-zenoh` that runs `examples/detector/detector.py`.
    pub python: std::path::PathBuf,
    pub camera_every_tick: bool,
    /// Give up after this many wall-clock seconds.
    pub timeout_s: f64,
}

/// One episode end to end through ROS: a fresh `roscore`, the emulator behind it, the
/// example detector relaying the emulator's ground truth, and `cmar up --bridge
/// fetch-ros1`'s graph (bridge, perception, mapping, planner, actuation) searching for
/// the episode's target by the wall clock. The metrics come from the emulator's ground
/// truth, as the headless episodes' do.
pub fn run_episode(
    episode: Episode,
    params: &Params,
    net: &crate::net::NetArgs,
    options: &RosEpisodeOptions,
) -> Result<RosEpisode> {
    let started = Instant::now();
    let core = cmar_fetch_ros1::rosmaster::RosCore::start()?;
    let mut config = FetchRos1Config::load(std::path::Path::new("config/robots/fetch-ros1.toml"))?;
    config.ros.master = core.uri().to_string();
    let mut net = net.clone();
    let endpoint = format!("tcp/127.0.0.1:{}", crate::net::free_port()?);
    net.endpoint = Some(endpoint.clone());
    let _router = crate::net::open_router(&net)?;
    let target = episode.target.clone();
    let mut emulator = Emulator::start(episode, params, &config, &net, options.camera_every_tick)?;
    let mut detector = Detector::spawn(&options.python, &params.robot.id, &endpoint)?;
    // The planner's decisions, for comparing runs step by step.
    let keys = Keys::new(&params.robot.id)?;
    let watcher = Observer::open(crate::net::edge_config(&net)?, keys.clone(), "watcher")?;
    let (_plans_sub, plans) = watcher.subscribe(&keys.plan())?;
    let stop: Arc<AtomicBool> = Arc::default();
    let status = crate::hardware::search_on_ros(
        &net,
        &config,
        params,
        &target,
        &options.planner,
        options.timeout_s,
        &stop,
    );
    // The planner's final status reaches the emulator over zenoh: give it a few ticks to
    // freeze the ground truth before reading it.
    std::thread::sleep(Duration::from_millis(300));
    let gt = emulator.ground_truth();
    let head_goals = emulator.head_results();
    emulator.stop()?;
    detector.stop()?;
    let status = status?;
    let gt = gt.ok_or_else(|| anyhow!("the emulator ran no tick"))?;
    let decisions = plans
        .try_iter()
        .filter_map(|i| match &i.stamped.msg {
            Msg::PlanDecision(d) => Some(crate::episode::decision_line(d)),
            _ => None,
        })
        .collect();
    Ok(RosEpisode {
        outcome: crate::episode::outcome(&status, &gt, started.elapsed().as_secs_f64()),
        decisions,
        head_goals,
    })
}

/// What one episode through ROS gave.
#[derive(Debug, Clone)]
pub struct RosEpisode {
    pub outcome: crate::episode::Outcome,
    /// The planner's decisions, one line each.
    pub decisions: Vec<String>,
    /// Head and torso goals the emulator's controllers reached, and ended otherwise.
    pub head_goals: (u64, u64),
}

/// The example detector as a child process.
struct Detector {
    child: Option<std::process::Child>,
}

impl Detector {
    fn spawn(python: &std::path::Path, robot: &str, endpoint: &str) -> Result<Self> {
        let child = std::process::Command::new(python)
            .args([
                "examples/detector/detector.py",
                "--robot",
                robot,
                "--connect",
                endpoint,
            ])
            .args(["--log", "warning"])
            .stdin(std::process::Stdio::null())
            .spawn()
            .with_context(|| format!("starting the example detector with {}", python.display()))?;
        Ok(Self { child: Some(child) })
    }

    /// SIGINT, as a terminal would: the detector closes its session and says what it did.
    fn stop(&mut self) -> Result<()> {
        if let Some(mut child) = self.child.take() {
            cmar_fetch_ros1::rosmaster::interrupt(&mut child, Duration::from_secs(5));
        }
        Ok(())
    }
}

impl Drop for Detector {
    fn drop(&mut self) {
        let _ = self.stop();
    }
}
