//! Faults across a real link between the robot and a laptop (issue faults a and b). Each
//! test makes a network namespace for the laptop: the robot's side (`cmar deploy robot`,
//! the ROS emulator on a real roscore, the example detector) runs here, its router on the
//! link's address; `cmar deploy laptop` runs inside the namespace, so its only way to the
//! robot is that link.
//!
//! - A cut: a veth pair whose laptop end goes down for 2 s while the base moves, several
//!   times in one search (`CMAR_LINK_CUTS`, default 3). The robot must brake by itself
//!   each time (the planner's status goes silent; actuation brakes and holds), stay
//!   still while the link is down, and the same search must end found once it is back.
//!   Each cut prints when the braking ramp began and when the base stood still.
//! - A narrow link: the veth pair shaped to `NARROW_KBIT` each way (`tc qdisc ... tbf`);
//!   the search must end found.
//! - Latency and loss: two TUN devices joined by the test's own forwarder, 100 ms each
//!   way and 2 % of the packets dropped each way; the search must end found.
//!
//! Needs root (ip netns, /dev/net/tun), roscore and the venv; without them it prints why
//! and passes, except under `CI=true`, where all must be there.

mod common;
mod netns;

use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use cmar_fetch_ros1::rosmaster::RosCore;
use cmar_msgs::{Keys, Msg};
use cmar_runtime::Observer;
use common::{cmar_cmd, log_tails, Background};

/// The narrow link's rate each way, kbit/s (`CMAR_LINK_KBIT` to try another).
const NARROW_KBIT: u32 = 500;

const NAMES: [&str; 7] = [
    "router", "router2", "robot", "sim-ros", "detector", "laptop", "task",
];

/// A running deployment across a link: the robot here, the laptop in `ns`, a search for
/// the remote asked from the robot's side (so a cut does not cut the operator off).
struct Deployment {
    dir: PathBuf,
    file: String,
    /// `cmar deploy router`, when the router runs on its own.
    router: Option<Background>,
    robot: Background,
    _helpers: (Background, Background),
    laptop: Background,
    task: Background,
    _core: RosCore,
    certs: PathBuf,
    endpoint: String,
}

impl Deployment {
    fn start(ns: &str, robot_ip: &str, name: &str, separate_router: bool) -> Self {
        let python = common::ros_and_venv_python().expect("checked by the caller");
        let dir = std::env::temp_dir().join(format!("cmar-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let certs = common::issue_certs(&dir, Some(robot_ip));
        let certs_s = certs.display().to_string();
        let core = RosCore::start().expect("roscore");
        let endpoint = format!("tls/{robot_ip}:{}", common::free_port());
        let file = dir.join("deploy.toml");
        std::fs::write(
            &file,
            common::deploy_toml(
                &certs_s,
                &endpoint,
                core.uri(),
                &dir.join("memory.redb"),
                "",
                &format!("separate_router = {separate_router}\n"),
            ),
        )
        .unwrap();
        let file_s = file.display().to_string();
        let router = separate_router.then(|| Self::router(&file_s, &dir, "router"));
        let mut c = cmar_cmd();
        c.args(["deploy", "robot", "--config", &file_s]);
        let robot = Background::spawn(c, "robot", &dir);
        common::router_listening(&endpoint, &dir, &NAMES);
        let helpers = common::robot_helpers(&python, core.uri(), &endpoint, &certs_s, &dir);
        let mut c = Command::new("ip");
        c.current_dir(common::repo())
            .stdin(Stdio::null())
            .args(["netns", "exec", ns, env!("CARGO_BIN_EXE_cmar")])
            .args(["deploy", "laptop", "--config", &file_s]);
        let laptop = Background::spawn(c, "laptop", &dir);
        let mut c = cmar_cmd();
        c.args(["task", "remote", "--config", &file_s]).args([
            "--endpoint",
            &endpoint,
            "--timeout",
            "300",
        ]);
        c.stdout(std::fs::File::create(dir.join("task.out")).unwrap());
        let log = std::fs::File::create(dir.join("task.log")).unwrap();
        let task = Background::adopt(c.stdin(Stdio::null()).stderr(log).spawn().unwrap());
        Self {
            dir,
            file: file_s,
            router,
            robot,
            _helpers: helpers,
            laptop,
            task,
            _core: core,
            certs,
            endpoint,
        }
    }

    fn router(file: &str, dir: &std::path::Path, log: &'static str) -> Background {
        let mut c = cmar_cmd();
        c.args(["deploy", "router", "--config", file]);
        Background::spawn(c, log, dir)
    }

    /// Waits for the planner's first decision of the search.
    fn first_decision(&self) {
        let decided = || {
            std::fs::read_to_string(self.dir.join("task.log"))
                .unwrap_or_default()
                .lines()
                .any(|l| l.starts_with("  1: "))
        };
        assert!(
            common::eventually(Duration::from_secs(120), decided),
            "no first decision\n{}",
            self.logs()
        );
    }

    /// Whether `cmar status` sees all five nodes and the task running.
    fn all_back(&self) -> bool {
        let o = common::cmar_output(&[
            "status",
            "--config",
            &self.file,
            "--endpoint",
            &self.endpoint,
        ]);
        let out = String::from_utf8_lossy(&o.stdout);
        o.status.success() && out.contains("nodes: 5/5 alive") && out.contains("task: running")
    }

    fn logs(&self) -> String {
        log_tails(&self.dir, &NAMES)
    }

    /// Waits for the search to end; panics unless it ended found. Then stops both roles.
    fn ends_found(mut self, limit: Duration) -> String {
        let status = self.task.wait_for(limit);
        assert!(
            status == Some(true),
            "the search did not end found ({status:?})\n{}",
            self.logs()
        );
        let out = std::fs::read_to_string(self.dir.join("task.log")).unwrap_or_default();
        assert!(out.contains("cmar: find `remote`"), "{out}");
        let robot_log = std::fs::read_to_string(self.dir.join("robot.log")).unwrap_or_default();
        assert!(self.laptop.interrupt(), "{}", self.logs());
        assert!(self.robot.interrupt(), "{}", self.logs());
        if let Some(mut router) = self.router.take() {
            assert!(router.interrupt(), "{}", self.logs());
        }
        let end = std::fs::read_to_string(self.dir.join("task.out")).unwrap_or_default();
        eprintln!("{}", end.trim());
        let _ = std::fs::remove_dir_all(&self.dir);
        robot_log
    }
}

/// The variable `name` parsed, else `default`.
fn env_or<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name)
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

/// roscore and the venv; false (printing why) when they are missing outside CI.
fn can_run() -> bool {
    common::ros_and_venv_python().is_some()
}

fn skip_without_namespace() {
    let ci = std::env::var("CI").as_deref() == Ok("true");
    assert!(
        !ci,
        "CI=true but no network namespace could be made (run as root)"
    );
    eprintln!("SKIPPED: cannot make a network namespace (needs root, iproute2, /dev/net/tun)");
}

/// How hard the base is commanded: linear plus angular magnitude.
fn effort(m: &Msg) -> f64 {
    match m {
        Msg::CmdVel(c) => c.linear.abs() + c.angular.abs(),
        _ => 0.0,
    }
}

/// Of commands `(since the cut, effort)` while the link was down: when the final braking
/// ramp began (the first of the strictly falling run that ends at a standstill) and when
/// the base stood still; None when it never stood still.
fn braking(samples: &[(Duration, f64)]) -> Option<(Duration, Duration)> {
    let still = samples.iter().position(|&(_, v)| v < 1e-9)?;
    let mut start = still;
    while start > 0 && samples[start - 1].1 > samples[start].1 {
        start -= 1;
    }
    // The ramp's first command is the first one below what was commanded before it.
    let onset = samples[(start + 1).min(still)].0;
    Some((onset, samples[still].0))
}

#[test]
fn a_cut_laptop_link_stops_the_base_every_time_and_the_search_ends_found() {
    if !can_run() {
        return;
    }
    let _serial = common::serial();
    let Some(link) = netns::Veth::make() else {
        return skip_without_namespace();
    };
    let cuts: usize = env_or("CMAR_LINK_CUTS", 3);
    let run = Deployment::start(link.ns(), link.robot_ip(), "cut", false);
    // Watch the base's commands from the robot's side.
    let keys = Keys::new("fetch").unwrap();
    let watcher = Observer::open(
        cmar_harness::secure::client(&run.certs, "laptop", &run.endpoint).expect("watcher"),
        keys.clone(),
        "watcher",
    )
    .expect("the watcher joins");
    let (_sub, cmds) = watcher.subscribe(&keys.cmd_vel()).unwrap();
    let mut measured = Vec::new();
    for n in 0..cuts {
        // Until the base has been commanded to move for 10 commands in a row.
        let deadline = Instant::now() + Duration::from_secs(if n == 0 { 90 } else { 40 });
        let mut moving_for = 0;
        while moving_for < 10 && Instant::now() < deadline {
            if let Ok(i) = cmds.recv_timeout(Duration::from_secs(1)) {
                let moving = effort(&i.stamped.msg) > 0.05;
                moving_for = if moving { moving_for + 1 } else { 0 };
            }
        }
        if moving_for < 10 {
            // The search ended (or stands still) before this cut: what was cut is measured.
            assert!(n > 0, "the base never moved\n{}", run.logs());
            break;
        }
        while cmds.try_recv().is_ok() {}
        assert!(link.set_laptop_side(false), "cutting the link");
        let cut = Instant::now();
        let mut samples = Vec::new();
        while cut.elapsed() < Duration::from_secs(2) {
            if let Ok(i) = cmds.recv_timeout(Duration::from_millis(50)) {
                samples.push((cut.elapsed(), effort(&i.stamped.msg)));
            }
        }
        assert!(link.set_laptop_side(true), "restoring the link");
        let (onset, still) = braking(&samples).unwrap_or_else(|| {
            panic!(
                "cut {n}: the base did not stop within 2 s\n{samples:?}\n{}",
                run.logs()
            )
        });
        let after: f64 = samples
            .iter()
            .filter(|(t, _)| *t > still)
            .map(|(_, v)| *v)
            .fold(0.0, f64::max);
        assert!(
            after < 1e-9,
            "cut {n}: the base was commanded to move again ({after}) while the link was down"
        );
        eprintln!(
            "cut {n}: braking from {:.3} s, standstill at {:.3} s",
            onset.as_secs_f64(),
            still.as_secs_f64()
        );
        measured.push(onset.as_secs_f64());
    }
    measured.sort_by(f64::total_cmp);
    eprintln!(
        "{} cuts: braking began after {:.3} s at most, median {:.3} s",
        measured.len(),
        measured.last().copied().unwrap_or(f64::NAN),
        measured[measured.len() / 2]
    );
    run.ends_found(Duration::from_secs(300));
}

#[test]
fn a_search_over_100_ms_each_way_and_2_percent_loss_ends_found() {
    if !can_run() {
        return;
    }
    let _serial = common::serial();
    let Some(link) = netns::Lossy::make(Duration::from_millis(100), 0.02, 7) else {
        return skip_without_namespace();
    };
    let started = Instant::now();
    let run = Deployment::start(link.ns(), link.robot_ip(), "lossy", false);
    let robot_log = run.ends_found(Duration::from_secs(300));
    let holds = robot_log.matches("the planner is silent").count();
    let (sent, lost) = (
        link.counts
            .forwarded
            .load(std::sync::atomic::Ordering::Relaxed),
        link.counts
            .dropped
            .load(std::sync::atomic::Ordering::Relaxed),
    );
    eprintln!(
        "lossy link: {sent} packets through, {lost} dropped ({:.1} %), {holds} holds for a \
         silent planner, {:.1} s in all",
        100.0 * lost as f64 / (sent + lost).max(1) as f64,
        started.elapsed().as_secs_f64()
    );
    assert!(lost > 0, "the link dropped nothing");
}

#[test]
fn a_search_over_a_narrow_link_ends_found() {
    if !can_run() {
        return;
    }
    let _serial = common::serial();
    let Some(link) = netns::Veth::make() else {
        return skip_without_namespace();
    };
    let kbit: u32 = env_or("CMAR_LINK_KBIT", NARROW_KBIT);
    assert!(link.shape(kbit), "shaping the link with tc tbf");
    let started = Instant::now();
    let run = Deployment::start(link.ns(), link.robot_ip(), "narrow", false);
    let robot_log = run.ends_found(Duration::from_secs(300));
    let holds = robot_log.matches("the planner is silent").count();
    let [(to_laptop, lost_out), (to_robot, lost_in)] = link.shaped();
    eprintln!(
        "narrow link, {kbit} kbit/s each way: found in {:.1} s; {:.1} MB to the laptop and \
         {:.1} MB back, {lost_out} and {lost_in} packets dropped by the shapers; {holds} holds \
         for a silent planner",
        started.elapsed().as_secs_f64(),
        to_laptop as f64 / 1e6,
        to_robot as f64 / 1e6
    );
    assert!(to_laptop > 0, "nothing went through the shaper");
}

#[test]
fn a_router_killed_and_restarted_is_rejoined_by_every_peer_and_the_search_ends_found() {
    if !can_run() {
        return;
    }
    let _serial = common::serial();
    let Some(link) = netns::Veth::make() else {
        return skip_without_namespace();
    };
    let mut run = Deployment::start(link.ns(), link.robot_ip(), "router", true);
    run.first_decision();
    // SIGKILL, as a crash; back 2 s later on the same address.
    run.router.as_mut().expect("a separate router").kill();
    let killed = Instant::now();
    std::thread::sleep(Duration::from_secs(2));
    run.router = Some(Deployment::router(&run.file, &run.dir, "router2"));
    common::router_listening(&run.endpoint, &run.dir, &NAMES);
    let back = Instant::now();
    assert!(
        common::eventually(Duration::from_secs(60), || run.all_back()),
        "not every peer re-joined the restarted router\n{}",
        run.logs()
    );
    eprintln!(
        "router restarted {:.1} s after the kill; all five nodes and the task heard again \
         {:.1} s after that",
        back.duration_since(killed).as_secs_f64(),
        back.elapsed().as_secs_f64()
    );
    run.ends_found(Duration::from_secs(300));
}
