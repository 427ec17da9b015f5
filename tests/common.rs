//! Shared helpers of the integration tests: free ports, zenoh configs on loopback, a lock
//! that keeps zenoh tests from starving two cores by running at once.

#![allow(dead_code)]

use std::fs::File;
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::{Mutex, MutexGuard};
use std::time::{Duration, Instant};

static SERIAL: Mutex<()> = Mutex::new(());

/// Holds the lock for the rest of a test.
pub fn serial() -> MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

pub fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free loopback port")
}

pub fn endpoint(port: u16) -> String {
    format!("tcp/127.0.0.1:{port}")
}

pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

pub fn zenoh_config(file: &str, key: &str, port: u16) -> zenoh::Config {
    cmar_runtime::load_zenoh_config(
        &repo().join("config/zenoh").join(file),
        &[(key.to_string(), format!("[\"{}\"]", endpoint(port)))],
    )
    .expect("the repo's zenoh configs load")
}

pub fn router_config(port: u16) -> zenoh::Config {
    zenoh_config("router.json5", "listen/endpoints", port)
}

pub fn node_config(port: u16) -> zenoh::Config {
    zenoh_config("robot-peer.json5", "connect/endpoints", port)
}

pub fn edge_config(port: u16) -> zenoh::Config {
    zenoh_config("edge-peer.json5", "connect/endpoints", port)
}

/// Polls `f` until it returns true or `timeout` passes.
pub fn eventually(timeout: Duration, mut f: impl FnMut() -> bool) -> bool {
    let deadline = Instant::now() + timeout;
    while Instant::now() < deadline {
        if f() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    f()
}

/// The venv's Python when `roscore` and the venv are both there; else None, after saying
/// why. Under `CI=true` both must be there (`scripts/setup.sh` installs them).
pub fn ros_and_venv_python() -> Option<PathBuf> {
    // An absolute `$CMAR_VENV` stays as it is; the default is under the repo root.
    let python = repo().join(cmar_harness::pybullet::venv_python());
    let ci = std::env::var("CI").as_deref() == Ok("true");
    if !cmar_fetch_ros1::rosmaster::available() {
        assert!(
            !ci,
            "CI=true but roscore is not installed: scripts/setup.sh installs ros-core as root"
        );
        eprintln!("SKIPPED: roscore is not on the PATH (apt-get install ros-core)");
        return None;
    }
    if !python.is_file() {
        assert!(
            !ci,
            "CI=true but {} is missing: scripts/setup.sh makes the venv",
            python.display()
        );
        eprintln!(
            "SKIPPED: {} is missing (run scripts/setup.sh)",
            python.display()
        );
        return None;
    }
    Some(python)
}

// Processes of the `cmar` binary (and others) for the multi-process tests.

pub fn cmar_cmd() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_cmar"));
    c.current_dir(repo()).stdin(Stdio::null());
    c
}

pub fn cmar_output(args: &[&str]) -> Output {
    cmar_cmd().args(args).output().expect("cmar runs")
}

/// A long-running process whose stderr goes to `dir/<name>.log`; SIGINT on drop.
pub struct Background {
    child: Option<Child>,
}

impl Background {
    pub fn spawn(mut command: Command, name: &'static str, dir: &Path) -> Self {
        let log = File::create(dir.join(format!("{name}.log"))).expect("a log file");
        let child = command
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .unwrap_or_else(|e| panic!("starting {name}: {e}"));
        Self { child: Some(child) }
    }

    /// The process itself, to wait for it.
    pub fn take_child(&mut self) -> Child {
        self.child.take().expect("running")
    }

    /// A process spawned with its own output redirections.
    pub fn adopt(child: Child) -> Self {
        Self { child: Some(child) }
    }

    /// Whether the process has not exited yet.
    pub fn is_running(&mut self) -> bool {
        self.child
            .as_mut()
            .is_some_and(|c| matches!(c.try_wait(), Ok(None)))
    }

    /// SIGKILL, as a crash: nothing is saved or closed.
    pub fn kill(&mut self) {
        let mut child = self.child.take().expect("running");
        let _ = child.kill();
        let _ = child.wait();
    }

    /// Waits up to `limit` for the process to end by itself; its exit status, or None
    /// (still running).
    pub fn wait_for(&mut self, limit: Duration) -> Option<bool> {
        let child = self.child.as_mut().expect("running");
        let deadline = Instant::now() + limit;
        while Instant::now() < deadline {
            if let Ok(Some(status)) = child.try_wait() {
                self.child = None;
                return Some(status.success());
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        None
    }

    /// SIGINT, then its exit status (killed after 15 s).
    pub fn interrupt(&mut self) -> bool {
        let mut child = self.child.take().expect("running");
        cmar_fetch_ros1::rosmaster::interrupt(&mut child, Duration::from_secs(15));
        child.wait().is_ok_and(|s| s.success())
    }
}

impl Drop for Background {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            cmar_fetch_ros1::rosmaster::interrupt(&mut c, Duration::from_secs(5));
        }
    }
}

/// The last lines of each named process's log.
pub fn log_tails(dir: &Path, procs: &[&str]) -> String {
    procs
        .iter()
        .map(|p| {
            let text = std::fs::read_to_string(dir.join(format!("{p}.log"))).unwrap_or_default();
            let tail: Vec<_> = text.lines().rev().take(30).collect();
            let tail: Vec<_> = tail.into_iter().rev().collect();
            format!("--- {p} ---\n{}", tail.join("\n"))
        })
        .collect::<Vec<_>>()
        .join("\n")
}

pub fn output_text(o: &Output) -> String {
    format!(
        "status {}\nstdout:\n{}\nstderr:\n{}",
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// Waits up to `timeout` for `child` to exit: whether it succeeded, or None (then killed).
pub fn wait_for(child: &mut Child, timeout: Duration) -> Option<bool> {
    let deadline = Instant::now() + timeout;
    while Instant::now() < deadline {
        if let Ok(Some(status)) = child.try_wait() {
            return Some(status.success());
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    let _ = child.kill();
    let _ = child.wait();
    None
}

/// The robot's side of a deployment test besides `cmar deploy robot`: the ROS emulator
/// (remote, seed 2) on `ros_master` and the example detector, both as `robot` over TLS.
pub fn robot_helpers(
    python: &Path,
    ros_master: &str,
    endpoint: &str,
    certs: &str,
    dir: &Path,
) -> (Background, Background) {
    let mut emulator = cmar_cmd();
    emulator
        .args([
            "sim-ros",
            "--ros-master",
            ros_master,
            "--endpoint",
            endpoint,
        ])
        .args(["--certs", certs, "--identity", "robot"])
        .args(["--target", "remote", "--seed", "2"]);
    let mut detector = Command::new(python);
    detector
        .current_dir(repo())
        .stdin(Stdio::null())
        .args(["examples/detector/detector.py", "--robot", "fetch"])
        .args([
            "--connect",
            endpoint,
            "--certs",
            certs,
            "--identity",
            "robot",
        ])
        .args(["--log", "warning"]);
    (
        Background::spawn(emulator, "sim-ros", dir),
        Background::spawn(detector, "detector", dir),
    )
}

/// A CA and the robot's, laptop's and gateway's certificates in `dir/certs` (`cmar certs`), the
/// robot's valid for `robot_host` too when given.
pub fn issue_certs(dir: &Path, robot_host: Option<&str>) -> PathBuf {
    let certs = dir.join("certs");
    let certs_s = certs.display().to_string();
    let mut robot = vec!["certs", "issue", "robot", "--dir", &certs_s];
    if let Some(host) = robot_host {
        robot.extend(["--host", host]);
    }
    for args in [
        vec!["certs", "init", "--dir", &certs_s],
        robot,
        vec!["certs", "issue", "laptop", "--dir", &certs_s],
        vec!["certs", "issue", "gateway", "--dir", &certs_s],
    ] {
        let o = cmar_output(&args);
        assert!(o.status.success(), "{}", output_text(&o));
    }
    certs
}

/// Waits up to 320 s for the `cmar task` in `task` to end; panics (with the logs of
/// `names` in `dir`) unless it ended "done: found". Returns what it printed on stdout
/// (`dir/task.out`).
pub fn task_ends_found(task: &mut Background, dir: &Path, names: &[&str]) -> String {
    let ended = task.wait_for(Duration::from_secs(320));
    let out = std::fs::read_to_string(dir.join("task.out")).unwrap_or_default();
    assert!(
        ended == Some(true) && out.contains("done: found"),
        "task ended {ended:?}: {out}\n{}",
        log_tails(dir, names)
    );
    out
}

/// The deployment file both roles read: certificates from `certs`, the CMAR planner, the
/// robot's router on `endpoint` with ROS master `ros_master` and its memory store at
/// `memory`, the laptop connecting to `endpoint`. `top` lines (e.g. `params = "..."`)
/// come first, `robot` lines go into `[robot]`.
pub fn deploy_toml(
    certs: &str,
    endpoint: &str,
    ros_master: &str,
    memory: &Path,
    top: &str,
    robot: &str,
) -> String {
    format!(
        "{top}certs = \"{certs}\"\nplanner = \"cmar\"\n[robot]\nlisten = \"{endpoint}\"\n\
         ros_master = \"{ros_master}\"\nmemory = \"{}\"\n{robot}[laptop]\nconnect = \"{endpoint}\"\n",
        memory.display()
    )
}

/// Waits up to 30 s for the router on `endpoint` (`tls/HOST:PORT`) to accept connections;
/// panics with the logs of `names` in `dir` if it does not.
pub fn router_listening(endpoint: &str, dir: &Path, names: &[&str]) {
    let router = endpoint.trim_start_matches("tls/").to_string();
    assert!(
        eventually(Duration::from_secs(30), || {
            std::net::TcpStream::connect(&router).is_ok()
        }),
        "the robot's router did not come up\n{}",
        log_tails(dir, names)
    );
}
