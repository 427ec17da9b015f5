//! A robot and a laptop deployed from one file, as separate `cmar` processes over TLS
//! with the router's access control: `cmar deploy robot` (router, hardware bridge on a
//! real roscore, perception, mapping, actuation), the ROS emulator and the example
//! detector on the robot's side, `cmar deploy laptop` (the CMAR planner), then
//! `cmar task remote` must end "done: found" and `cmar status` must see the five nodes
//! and the task; SIGINT stops both roles cleanly. A file without certificates is
//! refused unless `--insecure`.
//!
//! `cmar memory show` lists what the robot's memory store keeps, from the running
//! deployment and offline, and `cmar memory clear` discards it. The laptop's crash and
//! restart, which takes that memory back, is tested across a real link in
//! `tests/link_faults.rs`.
//!
//! Without `roscore` or the venv's Python this prints why and passes, except under
//! `CI=true`, where both must be there (`scripts/setup.sh` installs them).

mod common;

use std::fs::File;
use std::path::Path;
use std::time::Duration;

use cmar_fetch_ros1::rosmaster::RosCore;
use common::{
    cmar_cmd as cmar, cmar_output as run, log_tails as logs, output_text as text,
    Background as Proc,
};

#[test]
fn a_robot_and_a_laptop_from_one_file_find_the_remote_over_tls() {
    let Some(python) = common::ros_and_venv_python() else {
        return;
    };
    let _serial = common::serial();
    let dir = std::env::temp_dir().join(format!("cmar-deploy-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let certs = common::issue_certs(&dir, None);
    let certs_s = certs.display().to_string();
    let core = RosCore::start().expect("roscore");
    let endpoint = format!("tls/localhost:{}", common::free_port());
    let file = dir.join("deploy.toml");
    let memory = dir.join("var/memory.redb");
    let deploy = common::deploy_toml(&certs_s, &endpoint, core.uri(), &memory, "", "");
    std::fs::write(&file, &deploy).unwrap();
    let file_s = file.display().to_string();

    // The same file without certificates: refused unless --insecure.
    let plain = dir.join("plain.toml");
    std::fs::write(
        &plain,
        deploy
            .replace(&format!("certs = \"{certs_s}\"\n"), "")
            .replace("tls/", "tcp/"),
    )
    .unwrap();
    let o = run(&["deploy", "robot", "--config", &plain.display().to_string()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("no certs") && err.contains("--insecure"),
        "{}",
        text(&o)
    );

    let names = ["robot", "sim-ros", "detector", "laptop", "task"];
    let mut robot = Proc::spawn(
        {
            let mut c = cmar();
            c.args(["deploy", "robot", "--config", &file_s]);
            c
        },
        "robot",
        &dir,
    );
    let _helpers = common::robot_helpers(&python, core.uri(), &endpoint, &certs_s, &dir);
    let mut laptop = Proc::spawn(
        {
            let mut c = cmar();
            c.args(["deploy", "laptop", "--config", &file_s]);
            c
        },
        "laptop",
        &dir,
    );

    // The operator, as the laptop: waits for the five nodes, sends the task, follows it
    // (its decisions on stderr, the end on stdout).
    let mut task = {
        let mut c = cmar();
        c.args(["task", "find", "the", "remote", "--config", &file_s])
            .args(["--timeout", "300"])
            .stdout(File::create(dir.join("task.out")).unwrap());
        let log = File::create(dir.join("task.log")).unwrap();
        Proc::adopt(c.stderr(log).spawn().expect("cmar task runs"))
    };
    // Mid-search, once the first decision after the look-around is out: the operator's
    // status.
    let decided = |dir: &Path| {
        std::fs::read_to_string(dir.join("task.log"))
            .unwrap_or_default()
            .lines()
            .any(|l| l.starts_with("  1: "))
    };
    let started = std::time::Instant::now();
    while !decided(&dir) && started.elapsed() < Duration::from_secs(120) {
        std::thread::sleep(Duration::from_millis(100));
    }
    assert!(decided(&dir), "no first decision\n{}", logs(&dir, &names));
    let o = run(&["status", "--config", &file_s]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success()
            && out.contains("nodes: 5/5 alive")
            && out.contains("task: running")
            && out.contains("detector"),
        "{}\n{}",
        text(&o),
        logs(&dir, &names)
    );
    eprintln!("{}", out.trim());
    let out = common::task_ends_found(&mut task, &dir, &names);
    eprintln!("{}", out.trim());

    let o = run(&["memory", "show", "--config", &file_s]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success()
            && out.contains("reasoning")
            && out.contains("instances")
            && out.contains("m² explored"),
        "{}",
        text(&o)
    );
    eprintln!("{}", out.trim());

    // Clean stops: the laptop first (the robot holds on), then the robot.
    assert!(laptop.interrupt(), "{}", logs(&dir, &names));
    assert!(robot.interrupt(), "{}", logs(&dir, &names));
    let robot_log = std::fs::read_to_string(dir.join("robot.log")).unwrap();
    assert!(
        robot_log.contains("TLS, mutual authentication, access control"),
        "{robot_log}"
    );
    // With the robot stopped: the file itself, then forgotten.
    let o = run(&["memory", "show", "--offline", "--config", &file_s]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success() && out.contains("reasoning") && out.contains("Done"),
        "{}",
        text(&o)
    );
    let o = run(&["memory", "clear", "--config", &file_s]);
    assert!(o.status.success() && !memory.exists(), "{}", text(&o));
    let o = run(&["memory", "show", "--offline", "--config", &file_s]);
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("nothing saved"),
        "{}",
        text(&o)
    );
    let _ = std::fs::remove_dir_all(&dir);
}
