//! `cmar bench hw`: the hardware bridge against a real roscore, with a roslibrust node
//! standing in for the Fetch's drivers. Three figures, on this machine:
//!
//! - camera latency: each RGB-D pair published at 640 x 480 and 15 Hz for `--seconds`,
//!   from the moment the robot side publishes it to the moment the bridge hands the
//!   finished `CameraFrame` to the node (TCPROS, decoding, pairing, tf and conversion);
//!   frames published and received, so drops show;
//! - stop latency: from the last command the graph sent to the zero Twist arriving at the
//!   robot side's `/cmd_vel` subscriber, over `--trials` trials; and again with the
//!   bridge as a zenoh node, its actuation peer killed and its session cut
//!   (`stop_trials`);
//! - conversion time per frame on one thread, at 640 x 480 and for the 160 x 120 stream;
//! - the robot side's CPU per frame on one core: bridge, perception and mapping on a
//!   house's tour at both sizes (`robot_cpu`).

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};
use cmar_fetch_ros1::ros::{geometry_msgs, nav_msgs, sensor_msgs, std_msgs, tf2_msgs};
use cmar_fetch_ros1::rosmaster::RosCore;
use cmar_fetch_ros1::shell::Counters;
use cmar_fetch_ros1::shell::{advertise, subscribe, ToRos};
use cmar_fetch_ros1::{convert, FetchRos1Config, Shell};
use cmar_msgs::{Msg, Pose3};
use roslibrust::ros1::NodeHandle;

use crate::stats::percentile;

#[derive(clap::Args, Debug)]
#[command(
    after_help = "Example: cmar bench hw --seconds 60 --trials 20 --out results/bench-hw.txt"
)]
pub struct HwBenchArgs {
    /// How long the camera streams (seconds).
    #[arg(long, default_value_t = 60.0)]
    pub seconds: f64,
    /// Stop-latency trials.
    #[arg(long, default_value_t = 20)]
    pub trials: usize,
    /// Also write the report to this file.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The house whose evaluation tour the robot-side CPU figures render.
    #[arg(long, default_value = "config/scenes/fixture_house.json")]
    pub scene: PathBuf,
    /// Algorithm parameters (TOML) of perception and mapping.
    #[arg(long, default_value = "config/cmar.toml")]
    pub params: PathBuf,
}

const W: u32 = 640;
const H: u32 = 480;

fn summary(mut v: Vec<f64>) -> String {
    v.sort_by(f64::total_cmp);
    format!(
        "p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms (n = {})",
        1e3 * percentile(&v, 0.5),
        1e3 * percentile(&v, 0.99),
        1e3 * v.last().copied().unwrap_or(f64::NAN),
        v.len()
    )
}

/// The k-th image pair: the index is written in the first three pixels (grey, so channel
/// order does not matter), the rest is a constant scene.
fn images(k: u32) -> (sensor_msgs::Image, sensor_msgs::Image) {
    let mut bgr = vec![90u8; (3 * W * H) as usize];
    for (i, b) in k.to_le_bytes()[..3].iter().enumerate() {
        bgr[3 * i..3 * i + 3].fill(*b);
    }
    let depth: Vec<u8> = 1500u16.to_le_bytes().repeat((W * H) as usize);
    let header = std_msgs::Header {
        frame_id: "head_camera_rgb_optical_frame".into(),
        ..Default::default()
    };
    let rgb = sensor_msgs::Image {
        header: header.clone(),
        width: W,
        height: H,
        encoding: "bgr8".into(),
        step: 3 * W,
        data: bgr,
        ..Default::default()
    };
    let depth = sensor_msgs::Image {
        header,
        width: W,
        height: H,
        encoding: "16UC1".into(),
        step: 2 * W,
        data: depth,
        ..Default::default()
    };
    (rgb, depth)
}

fn camera_info() -> sensor_msgs::CameraInfo {
    sensor_msgs::CameraInfo {
        width: W,
        height: H,
        K: [525.0, 0.0, 319.5, 0.0, 525.0, 239.5, 0.0, 0.0, 1.0],
        ..Default::default()
    }
}

fn stamp_now() -> roslibrust::codegen::integral_types::Time {
    convert::ros_time(convert::unix_now())
}

fn count_failure<E>(result: Result<(), E>, failed: &AtomicU64) {
    if result.is_err() {
        failed.fetch_add(1, Ordering::Relaxed);
    }
}

/// The robot side: publishes camera, odometry and tf until `stop`, records when each
/// camera pair was published and every Twist that arrives.
struct FakeRobot {
    /// The robot side's ROS node: its publishers live as long as it does.
    _node: NodeHandle,
    /// Publishes that failed: any makes the figures meaningless.
    failed: Arc<AtomicU64>,
    published: Arc<Mutex<BTreeMap<u32, Instant>>>,
    twists: Arc<Mutex<Vec<(Instant, f64, f64)>>>,
    stop: Arc<AtomicBool>,
    pairs: Arc<AtomicU32>,
}

fn start_robot(runtime: &tokio::runtime::Runtime, master: &str) -> Result<FakeRobot> {
    let nh = runtime
        .block_on(NodeHandle::new(master, "cmar_bench_robot"))
        .map_err(|e| anyhow!("the robot side joining {master}: {e}"))?;
    let failed: Arc<AtomicU64> = Arc::default();
    let robot = FakeRobot {
        _node: nh.clone(),
        failed: failed.clone(),
        published: Arc::default(),
        twists: Arc::default(),
        stop: Arc::default(),
        pairs: Arc::default(),
    };
    let (published, twists, stop, pairs) = (
        robot.published.clone(),
        robot.twists.clone(),
        robot.stop.clone(),
        robot.pairs.clone(),
    );
    runtime
        .block_on(async {
            let rgb = advertise::<sensor_msgs::Image>(&nh, "/head_camera/rgb/image_raw", 2).await?;
            let depth =
                advertise::<sensor_msgs::Image>(&nh, "/head_camera/depth_registered/image_raw", 2)
                    .await?;
            let info = advertise::<sensor_msgs::CameraInfo>(&nh, "/head_camera/rgb/camera_info", 2)
                .await?;
            let odom = advertise::<nav_msgs::Odometry>(&nh, "/odom", 10).await?;
            // Latched, so not the shell's helper.
            let tf_static = nh
                .advertise::<tf2_msgs::TFMessage>("/tf_static", 1, true)
                .await
                .map_err(|e| anyhow!("advertising /tf_static: {e}"))?;
            let mut cmd = subscribe::<geometry_msgs::Twist>(&nh, "/cmd_vel", 100).await?;
            let mut optical = geometry_msgs::TransformStamped {
                child_frame_id: "head_camera_rgb_optical_frame".into(),
                ..Default::default()
            };
            optical.header.frame_id = "odom".into();
            optical.transform.translation.z = 1.0;
            optical.transform.rotation = geometry_msgs::Quaternion {
                x: -0.5,
                y: 0.5,
                z: -0.5,
                w: 0.5,
            };
            let statics = tf2_msgs::TFMessage {
                transforms: vec![optical],
            };
            tokio::spawn(async move {
                while let Some(Ok(t)) = cmd.next().await {
                    twists.lock().unwrap_or_else(|e| e.into_inner()).push((
                        Instant::now(),
                        t.linear.x,
                        t.angular.z,
                    ));
                }
            });
            let stop2 = stop.clone();
            let failed_odom = failed.clone();
            tokio::spawn(async move {
                // The latched static transform lives as long as its publisher: this task.
                count_failure(tf_static.publish(&statics).await, &failed_odom);
                let mut tick = tokio::time::interval(Duration::from_millis(20));
                while !stop2.load(Ordering::SeqCst) {
                    tick.tick().await;
                    let mut o = nav_msgs::Odometry::default();
                    o.header.stamp = stamp_now();
                    o.header.frame_id = "odom".into();
                    o.pose.pose.orientation.w = 1.0;
                    count_failure(odom.publish(&o).await, &failed_odom);
                }
            });
            let info_msg = camera_info();
            tokio::spawn(async move {
                let mut tick = tokio::time::interval(Duration::from_secs_f64(1.0 / 15.0));
                let mut n = 0u32;
                while !stop.load(Ordering::SeqCst) {
                    tick.tick().await;
                    let (mut a, mut b) = images(n);
                    let s = stamp_now();
                    a.header.stamp = s.clone();
                    b.header.stamp = s.clone();
                    let mut i = info_msg.clone();
                    i.header.stamp = s;
                    count_failure(info.publish(&i).await, &failed);
                    published
                        .lock()
                        .unwrap_or_else(|e| e.into_inner())
                        .insert(n, Instant::now());
                    count_failure(rgb.publish(&a).await, &failed);
                    count_failure(depth.publish(&b).await, &failed);
                    n += 1;
                    pairs.store(n, Ordering::SeqCst);
                }
            });
            Ok::<_, anyhow::Error>(())
        })
        .context("the robot side's topics")?;
    Ok(robot)
}

pub fn run(args: &HwBenchArgs) -> Result<()> {
    if args.trials == 0 || !args.seconds.is_finite() || args.seconds <= 0.0 {
        bail!("--trials and --seconds must be positive");
    }
    let core = RosCore::start()?;
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .context("the robot side's runtime")?;
    let robot = start_robot(&runtime, core.uri())?;
    let mut config = FetchRos1Config::default();
    config.ros.master = core.uri().to_string();
    let (mut shell, link) = Shell::start(config)?;

    // Camera latency. The window opens at the first frame the bridge delivers, so the
    // set-up of the ROS connections is not counted as drops; it closes after
    // `--seconds`, and frames published before it closed are still waited for briefly.
    let frame_index = |m: Msg| match m {
        Msg::CameraFrame(f) => Some(u32::from_le_bytes([f.rgb[0], f.rgb[3], f.rgb[6], 0])),
        _ => None,
    };
    let warmup = Instant::now();
    let first = loop {
        if let Some(k) = link.drain().into_iter().find_map(frame_index) {
            break k;
        }
        if warmup.elapsed() > Duration::from_secs(20) {
            bail!("no camera frame from the bridge within 20 s");
        }
        std::thread::sleep(Duration::from_millis(1));
    };
    let counts = |c: &Counters| {
        (
            c.unpaired.load(Ordering::Relaxed),
            c.bad_messages.load(Ordering::Relaxed),
        )
    };
    let before = counts(&shell.counters);
    let started = Instant::now();
    let mut latencies = Vec::new();
    let mut last = None;
    let mut grace = None;
    loop {
        if last.is_none() && started.elapsed().as_secs_f64() >= args.seconds {
            last = Some(robot.pairs.load(Ordering::SeqCst));
            grace = Some(Instant::now() + Duration::from_millis(200));
        }
        if grace.is_some_and(|g| Instant::now() > g) {
            break;
        }
        for k in link.drain().into_iter().filter_map(frame_index) {
            let now = Instant::now();
            let in_window = k > first && last.is_none_or(|l| k < l);
            let at = robot
                .published
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .get(&k)
                .copied();
            if let (true, Some(at)) = (in_window, at) {
                latencies.push(now.duration_since(at).as_secs_f64());
            }
        }
        std::thread::sleep(Duration::from_micros(500));
    }
    let after = counts(&shell.counters);
    // Pairs first + 1 ..= last - 1 were published inside the window.
    let published = last.unwrap_or(first + 1).saturating_sub(first + 1) as u64;
    let received = latencies.len() as u64;
    let (unpaired, bad) = (after.0 - before.0, after.1 - before.1);
    let (warm_unpaired, warm_bad) = before;

    // Stop latency: commands for half a second, then none.
    let mut stops = Vec::new();
    for _ in 0..args.trials {
        let t0 = Instant::now();
        let mut last_sent = t0;
        while t0.elapsed() < Duration::from_millis(500) {
            link.send(ToRos::Command([0.3, 0.0]));
            last_sent = Instant::now();
            std::thread::sleep(Duration::from_millis(50));
            let _ = link.drain();
        }
        let deadline = Instant::now() + Duration::from_secs(2);
        let zero = loop {
            let found = robot
                .twists
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .iter()
                .find(|(t, v, w)| *t > last_sent && *v == 0.0 && *w == 0.0)
                .map(|(t, _, _)| *t);
            if let Some(t) = found {
                break t;
            }
            if Instant::now() > deadline {
                bail!("no zero Twist within 2 s of the last command");
            }
            std::thread::sleep(Duration::from_millis(1));
        };
        stops.push(zero.duration_since(last_sent).as_secs_f64());
        std::thread::sleep(Duration::from_millis(200));
    }
    shell.stop();
    // The same through zenoh: the actuation peer killed, the session cut.
    let mut zenoh_config = FetchRos1Config::default();
    zenoh_config.ros.master = core.uri().to_string();
    let peers = crate::stop_trials::run(&zenoh_config, &robot.twists, args.trials)?;
    robot.stop.store(true, Ordering::SeqCst);
    let failed = robot.failed.load(Ordering::Relaxed);
    if failed > 0 {
        bail!(
            "the robot side failed {failed} publishes: the figures would not say what they claim"
        );
    }

    // Conversion time per frame, one thread.
    let (rgb, depth) = images(7);
    let k = convert::intrinsics(&camera_info()).map_err(|e| anyhow!(e))?;
    let small = sensor_msgs::Image {
        width: 160,
        height: 120,
        encoding: "16UC1".into(),
        step: 320,
        data: 1500u16.to_le_bytes().repeat(160 * 120),
        ..Default::default()
    };
    let per_frame = |d: &sensor_msgs::Image| -> Result<f64> {
        let n = 100;
        let t = Instant::now();
        for i in 0..n {
            let f = convert::camera_frame(i, 0.0, &rgb, d, k, None, Pose3::default())?;
            std::hint::black_box(f);
        }
        Ok(t.elapsed().as_secs_f64() / n as f64)
    };
    let full = per_frame(&depth)?;
    let down = per_frame(&small)?;

    // The robot side's CPU per frame on one core, on a house's tour.
    let params = cmar_node::Params::load(&args.params)?;
    let mut cpu = String::new();
    for (w, h) in [(640, 480), (160, 120)] {
        let scene = cmar_sim::Scene::load(&args.scene)?;
        let figures = crate::robot_cpu::measure(&params, scene, w, h)?;
        cpu.push_str(&format!("robot side on one core, {}\n", figures.line()));
    }

    let report = format!(
        "cmar bench hw: the Fetch ROS 1 bridge against a local roscore ({})\n\
         camera 640 x 480 RGB-D at 15 Hz for {:.0} s: {published} pairs published, {received} frames received\n\
         dropped by the bridge in that window: {unpaired} images unpaired, {bad} messages refused; before its first frame (connection set-up): {warm_unpaired} unpaired, {warm_bad} refused\n\
         camera latency (publish -> CameraFrame in the bridge): {}\n\
         stop latency (last command -> zero Twist at /cmd_vel): {}\n\
         stop latency, the bridge a zenoh node, its actuation peer killed (SIGKILL): {}\n\
         stop latency, the bridge a zenoh node, its session cut (the router closed): {}\n\
         conversion per frame, one thread: {:.2} ms at 640 x 480, {:.2} ms for the 160 x 120 stream\n\
         {cpu}",
        core.uri(),
        args.seconds,
        summary(latencies),
        summary(stops),
        summary(peers.killed),
        summary(peers.cut),
        1e3 * full,
        1e3 * down,
    );
    print!("{report}");
    if let Some(out) = &args.out {
        std::fs::write(out, &report).with_context(|| format!("writing {}", out.display()))?;
    }
    drop(runtime);
    Ok(())
}
