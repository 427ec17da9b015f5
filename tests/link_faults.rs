//! The robot↔laptop link cut mid-search, across a real link: the test makes a network
//! namespace for the laptop and a veth pair to it. The robot's side (`cmar deploy
//! robot`, the ROS emulator on a real roscore, the example detector) runs here, its
//! router on the veth's address; `cmar deploy laptop` runs inside the namespace. Once
//! the base is moving, the laptop's end of the link goes down for 3 s: the robot must
//! stop the base by itself (the planner's status goes silent, actuation brakes and holds)
//! and stay stopped, and when the link is back the same search must end found.
//!
//! Needs root (ip netns), roscore and the venv; without them it prints why and passes,
//! except under `CI=true`, where all must be there. Not in the test command yet: in one
//! of three runs the search went on past 300 s after the link came back, and why is not
//! known; run it with `-- --ignored`.

mod common;

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use cmar_fetch_ros1::rosmaster::RosCore;
use cmar_msgs::{Keys, Msg};
use cmar_runtime::Observer;
use common::{cmar_cmd, cmar_output, log_tails, output_text, Background};

fn ip(args: &[&str]) -> bool {
    Command::new("ip")
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

/// A namespace with one end of a veth pair; removed on drop.
struct Link {
    ns: String,
    robot_if: String,
    laptop_if: String,
    robot_ip: String,
}

impl Link {
    fn make() -> Option<Self> {
        let id = std::process::id() % 10_000;
        let subnet = 1 + std::process::id() % 250;
        let l = Link {
            ns: format!("cmar-lap-{id}"),
            robot_if: format!("cmr{id}"),
            laptop_if: format!("cml{id}"),
            robot_ip: format!("10.231.{subnet}.1"),
        };
        let laptop_ip = format!("10.231.{subnet}.2/30");
        let robot_cidr = format!("{}/30", l.robot_ip);
        let ok = ip(&["netns", "add", &l.ns])
            && ip(&[
                "link",
                "add",
                &l.robot_if,
                "type",
                "veth",
                "peer",
                "name",
                &l.laptop_if,
            ])
            && ip(&["link", "set", &l.laptop_if, "netns", &l.ns])
            && ip(&["addr", "add", &robot_cidr, "dev", &l.robot_if])
            && ip(&["link", "set", &l.robot_if, "up"])
            && l.in_ns(&["addr", "add", &laptop_ip, "dev", &l.laptop_if])
            && l.in_ns(&["link", "set", &l.laptop_if, "up"])
            && l.in_ns(&["link", "set", "lo", "up"]);
        ok.then_some(l)
    }

    fn in_ns(&self, args: &[&str]) -> bool {
        let mut a = vec!["netns", "exec", &self.ns, "ip"];
        a.extend_from_slice(args);
        ip(&a)
    }

    fn set_laptop_side(&self, up: bool) -> bool {
        self.in_ns(&[
            "link",
            "set",
            &self.laptop_if,
            if up { "up" } else { "down" },
        ])
    }
}

impl Drop for Link {
    fn drop(&mut self) {
        ip(&["link", "del", &self.robot_if]);
        ip(&["netns", "del", &self.ns]);
    }
}

#[test]
#[ignore = "in 1 of 3 runs the search did not end within 300 s after the link came back; \
            cargo test --profile ci --test link_faults -- --ignored"]
fn a_cut_laptop_link_stops_the_base_and_the_search_ends_found_when_it_is_back() {
    let Some(python) = common::ros_and_venv_python() else {
        return;
    };
    let ci = std::env::var("CI").as_deref() == Ok("true");
    let _serial = common::serial();
    let Some(link) = Link::make() else {
        assert!(
            !ci,
            "CI=true but no network namespace could be made (run as root)"
        );
        eprintln!("SKIPPED: cannot make a network namespace (needs root and iproute2)");
        return;
    };
    let dir = std::env::temp_dir().join(format!("cmar-faults-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let certs = dir.join("certs");
    let certs_s = certs.display().to_string();
    for args in [
        vec!["certs", "init", "--dir", &certs_s],
        vec![
            "certs",
            "issue",
            "robot",
            "--dir",
            &certs_s,
            "--host",
            &link.robot_ip,
        ],
        vec!["certs", "issue", "laptop", "--dir", &certs_s],
    ] {
        let o = cmar_output(&args);
        assert!(o.status.success(), "{}", output_text(&o));
    }
    let core = RosCore::start().expect("roscore");
    let endpoint = format!("tls/{}:{}", link.robot_ip, common::free_port());
    let file = dir.join("deploy.toml");
    std::fs::write(
        &file,
        format!(
            "certs = \"{certs_s}\"\nplanner = \"cmar\"\n[robot]\nlisten = \"{endpoint}\"\n\
             ros_master = \"{}\"\n[laptop]\nconnect = \"{endpoint}\"\n",
            core.uri()
        ),
    )
    .unwrap();
    let file_s = file.display().to_string();
    let names = ["robot", "sim-ros", "detector", "laptop", "task"];
    let spawn = |args: &[&str], name: &'static str, dir: &Path| {
        let mut c = cmar_cmd();
        c.args(args);
        Background::spawn(c, name, dir)
    };
    let mut robot = spawn(&["deploy", "robot", "--config", &file_s], "robot", &dir);
    let router = endpoint.trim_start_matches("tls/").to_string();
    assert!(
        common::eventually(Duration::from_secs(30), || {
            std::net::TcpStream::connect(&router).is_ok()
        }),
        "the robot's router did not come up\n{}",
        log_tails(&dir, &names)
    );
    let _helpers = common::robot_helpers(&python, core.uri(), &endpoint, &certs_s, &dir);
    // The laptop's role inside its namespace: its only way to the robot is the veth.
    let mut laptop = Background::spawn(
        {
            let mut c = Command::new("ip");
            c.current_dir(common::repo())
                .stdin(Stdio::null())
                .args(["netns", "exec", &link.ns, env!("CARGO_BIN_EXE_cmar")])
                .args(["deploy", "laptop", "--config", &file_s]);
            c
        },
        "laptop",
        &dir,
    );
    // The operator on the robot's side, so the cut does not cut it off.
    let mut task = spawn(
        &[
            "task",
            "remote",
            "--config",
            &file_s,
            "--endpoint",
            &endpoint,
            "--timeout",
            "300",
        ],
        "task",
        &dir,
    );

    // Watch the base's commands as the laptop would, but from the robot's side.
    let keys = Keys::new("fetch").unwrap();
    let watcher = Observer::open(
        cmar_harness::secure::client(&certs, "laptop", &endpoint).expect("watcher config"),
        keys.clone(),
        "watcher",
    )
    .expect("the watcher joins");
    let (_sub, cmds) = watcher.subscribe(&keys.cmd_vel()).unwrap();
    let speed = |m: &Msg| match m {
        Msg::CmdVel(c) => c.linear.abs().max(c.angular.abs()),
        _ => 0.0,
    };
    let deadline = Instant::now() + Duration::from_secs(90);
    let mut moving_for = 0;
    while moving_for < 10 {
        assert!(
            Instant::now() < deadline,
            "the base never moved\n{}",
            log_tails(&dir, &names)
        );
        if let Ok(i) = cmds.recv_timeout(Duration::from_secs(1)) {
            moving_for = if speed(&i.stamped.msg) > 0.05 {
                moving_for + 1
            } else {
                0
            };
        }
    }

    let mut before = 0.0;
    while let Ok(i) = cmds.try_recv() {
        before = speed(&i.stamped.msg);
    }
    assert!(link.set_laptop_side(false), "cutting the link");
    let cut = Instant::now();
    let mut braking = None;
    let mut stopped = None;
    let mut moved_after_stop = 0.0f64;
    while cut.elapsed() < Duration::from_secs(3) {
        if let Ok(i) = cmds.recv_timeout(Duration::from_millis(100)) {
            let v = speed(&i.stamped.msg);
            if braking.is_none() && v < before - 1e-6 {
                braking = Some(cut.elapsed());
            }
            before = before.max(v);
            match stopped {
                None if v < 1e-9 => stopped = Some(cut.elapsed()),
                Some(_) => moved_after_stop = moved_after_stop.max(v),
                None => {}
            }
        }
    }
    assert!(link.set_laptop_side(true), "restoring the link");
    let stopped = stopped.unwrap_or_else(|| {
        panic!(
            "the base did not stop within 3 s of the cut\n{}",
            log_tails(&dir, &names)
        )
    });
    eprintln!(
        "link cut: the base's commands slowing after {braking:?}, at a standstill after {stopped:?}"
    );
    // The hold waits 0.5 s of silence, then brakes within the Fetch's deceleration limits.
    assert!(
        stopped < Duration::from_millis(2500),
        "stopped after {stopped:?}"
    );
    assert!(
        moved_after_stop < 1e-9,
        "the base moved again ({moved_after_stop}) while the link was down"
    );

    // Back: the same search goes on and ends found.
    let mut child = task.take_child();
    let status = common::wait_for(&mut child, Duration::from_secs(300));
    let out = std::fs::read_to_string(dir.join("task.log")).unwrap_or_default();
    assert!(
        status == Some(true),
        "the search did not end found after the link came back\n{}",
        log_tails(&dir, &names)
    );
    assert!(out.contains("cmar: find `remote`"), "{out}");
    assert!(laptop.interrupt(), "{}", log_tails(&dir, &names));
    assert!(robot.interrupt(), "{}", log_tails(&dir, &names));
    let _ = std::fs::remove_dir_all(&dir);
}
