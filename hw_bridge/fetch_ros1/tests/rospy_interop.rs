//! The bridge against a real ROS 1 master (Debian's `roscore`) and a real rospy node
//! (`fake_fetch.py`): camera and odometry published by rospy come out as cmar frames and
//! odometry, the bridge's `/cmd_vel` reaches rospy within the limits, and the watchdog's
//! stops (commands stopped, e-stop) arrive as one zero Twist followed by silence.
//!
//! Without `roscore` on the PATH these tests print why and pass, except under `CI=true`,
//! where `scripts/setup.sh` has installed ROS and a missing master is a failure.

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use cmar_fetch_ros1::rosmaster::{self, RosCore};
use cmar_fetch_ros1::shell::ToRos;
use cmar_fetch_ros1::{FetchRos1Config, Shell};
use cmar_msgs::Msg;

struct Killed(Child);

impl Drop for Killed {
    fn drop(&mut self) {
        rosmaster::interrupt(&mut self.0, Duration::from_secs(10));
    }
}

/// A roscore, or None (with the reason printed) where ROS is missing.
fn roscore() -> Option<RosCore> {
    if !rosmaster::available() {
        assert!(
            std::env::var("CI").as_deref() != Ok("true"),
            "CI=true but roscore is not installed: scripts/setup.sh installs ros-core as root"
        );
        eprintln!("SKIPPED: roscore is not on the PATH (apt-get install ros-core python3-rospy)");
        return None;
    }
    Some(RosCore::start().expect("starting roscore"))
}

/// Lines the rospy node prints, on a channel.
fn fake_fetch(
    uri: &str,
    home: &Path,
    depth_encoding: &str,
    seconds: f64,
) -> (Killed, mpsc::Receiver<String>) {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fake_fetch.py");
    // Debian's interpreter: rospy lives in its dist-packages.
    let mut child = Command::new("/usr/bin/python3")
        .arg(script)
        .args(["64", "48", depth_encoding, &seconds.to_string()])
        .env("ROS_HOME", home)
        .env("ROS_MASTER_URI", uri)
        .env("ROS_IP", "127.0.0.1")
        .stdout(Stdio::piped())
        .spawn()
        .expect("starting fake_fetch.py");
    let out = child.stdout.take().expect("piped stdout");
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(out).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                return;
            }
        }
    });
    (Killed(child), rx)
}

use cmar_fetch_ros1::convert::unix_now;

/// Twists received by rospy: (unix time, linear, angular).
fn twists(lines: &mpsc::Receiver<String>) -> Vec<(f64, f64, f64)> {
    lines
        .try_iter()
        .filter_map(|l| {
            let mut it = l.strip_prefix("twist ")?.split(' ');
            let t = it.next()?.parse().ok()?;
            let v = it.next()?.parse().ok()?;
            let w = it.next()?.parse().ok()?;
            Some((t, v, w))
        })
        .collect()
}

/// Streams `cmd` to the bridge at 20 Hz for `secs`.
fn command_for(link: &cmar_fetch_ros1::Link, cmd: [f64; 2], secs: f64) {
    let end = Instant::now() + Duration::from_secs_f64(secs);
    while Instant::now() < end {
        link.send(ToRos::Command(cmd));
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn rospy_sensors_reach_the_bridge_and_its_commands_reach_rospy() {
    let Some(core) = roscore() else {
        return;
    };
    let (uri, home) = (core.uri().to_string(), core.home().to_path_buf());
    let (_fetch, lines) = fake_fetch(&uri, &home, "16UC1", 60.0);
    let ready = lines
        .recv_timeout(Duration::from_secs(30))
        .expect("fake_fetch.py started");
    assert_eq!(ready, "ready");

    let mut config = FetchRos1Config::default();
    config.ros.master = uri.clone();
    let (mut shell, link) = Shell::start(config).expect("the bridge joins the master");

    // Sensors: a frame and odometry within a few seconds.
    let deadline = Instant::now() + Duration::from_secs(15);
    let (mut frame, mut odom) = (None, None);
    while (frame.is_none() || odom.is_none()) && Instant::now() < deadline {
        for m in link.drain() {
            match m {
                Msg::CameraFrame(f) => frame = Some(f),
                Msg::Odometry(o) => odom = Some(o),
                _ => {}
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let frame = frame.expect("a camera frame from rospy's images");
    let odom = odom.expect("odometry from rospy's /odom");
    frame.check_shape().unwrap();
    assert_eq!((frame.intrinsics.width, frame.intrinsics.height), (64, 48));
    assert!((frame.depth.get(0).unwrap() - 1.5).abs() < 1e-3);
    // bgr8 blue on the left, red on the right, as RGB.
    assert_eq!(&frame.rgb[..3], &[0, 0, 255]);
    assert_eq!(&frame.rgb[frame.rgb.len() - 3..], &[255, 0, 0]);
    // No localisation: the odometry frame is the map, the camera 1 m above the base.
    let t = frame.camera_pose.translation;
    assert!((t[2] - 1.0).abs() < 1e-6, "camera at {t:?}");
    assert!(odom.pose.x > 0.0 && odom.linear == 0.1, "{odom:?}");

    // Commands: clamped to 1 m/s and ramped at 0.75 m/s^2.
    let _ = twists(&lines);
    command_for(&link, [3.0, 0.0], 1.0);
    std::thread::sleep(Duration::from_millis(100));
    let moving = twists(&lines);
    assert!(
        moving.len() >= 15,
        "only {} twists in a second at 20 Hz",
        moving.len()
    );
    assert!(moving
        .iter()
        .all(|(_, v, w)| *v >= 0.0 && *v <= 1.0 && *w == 0.0));
    assert!(
        moving[0].1 < 0.1,
        "the first command is not ramped: {:?}",
        moving[0]
    );
    assert!(moving.last().unwrap().1 > 0.5);

    // The command stream stops: one zero, then silence.
    let stopped_at = unix_now();
    std::thread::sleep(Duration::from_millis(800));
    let after = twists(&lines);
    let zeros: Vec<_> = after
        .iter()
        .filter(|(_, v, w)| *v == 0.0 && *w == 0.0)
        .collect();
    assert_eq!(zeros.len(), 1, "{after:?}");
    assert_eq!(
        after.last(),
        zeros.last().copied(),
        "nothing may follow the zero: {after:?}"
    );
    assert!(zeros[0].0 > stopped_at, "{after:?}");

    // The e-stop: commands keep coming, the base gets one zero and nothing else.
    command_for(&link, [0.5, 0.2], 0.5);
    link.send(ToRos::EStop(Some("test".into())));
    let estop_at = unix_now();
    command_for(&link, [0.5, 0.2], 0.8);
    let during = twists(&lines);
    let zero = during
        .iter()
        .position(|(t, v, w)| *t >= estop_at - 0.02 && *v == 0.0 && *w == 0.0)
        .unwrap_or_else(|| panic!("no zero after the e-stop: {during:?}"));
    assert_eq!(
        zero,
        during.len() - 1,
        "twists after the e-stop's zero: {during:?}"
    );
    let safety: Vec<_> = link
        .drain()
        .into_iter()
        .filter_map(|m| match m {
            Msg::Safety(s) => Some(s),
            _ => None,
        })
        .collect();
    assert!(
        safety
            .iter()
            .any(|s| s.stopped && s.reason == "e-stop engaged (test)"),
        "{safety:?}"
    );
    shell.stop();
}
