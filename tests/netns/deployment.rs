//! A robot and a laptop deployed across a link of `super`: `cmar deploy robot`, the ROS
//! emulator on a real roscore and the example detector here, the robot's router on the
//! link's address, `cmar deploy laptop` inside the laptop's namespace (its only way to
//! the robot is the link), and a search for the remote asked from the robot's side, so a
//! fault of the link does not cut the operator off.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use cmar_fetch_ros1::rosmaster::RosCore;
use cmar_msgs::Keys;
use cmar_node::Input;
use cmar_runtime::Observer;

use crate::common::{self, cmar_cmd, log_tails, Background};

pub const NAMES: [&str; 9] = [
    "router", "router2", "robot", "sim-ros", "detector", "laptop", "laptop2", "gateway", "task",
];

/// A subscriber (keep it) and what arrives on its key.
pub type Subscription = (
    zenoh::pubsub::Subscriber<()>,
    std::sync::mpsc::Receiver<Input>,
);

/// Starts a process once the robot's router listens: given the certificates' directory,
/// the router's endpoint and the log directory.
pub type Starter = Box<dyn FnOnce(&Path, &str, &Path) -> Background>;

/// What a deployment adds to the default.
#[derive(Default)]
pub struct Setup {
    /// The robot's router as its own service (`cmar deploy router`).
    pub separate_router: bool,
    /// Lines at the top of the deployment file (e.g. `params = "..."`).
    pub top: String,
    /// Started after the robot's side and before the laptop (e.g. an LLM gateway).
    pub before_laptop: Option<Starter>,
}

/// A running deployment across a link: the robot here, the laptop in `ns`, a search for
/// the remote asked from the robot's side (so a cut does not cut the operator off).
pub struct Deployment {
    pub dir: PathBuf,
    pub file: String,
    /// `cmar deploy router`, when the router runs on its own.
    pub router: Option<Background>,
    pub robot: Background,
    _helpers: (Background, Background),
    pub laptop: Background,
    /// What `Setup::before_laptop` started.
    pub extra: Option<Background>,
    ns: String,
    pub task: Background,
    _core: RosCore,
    pub certs: PathBuf,
    pub endpoint: String,
}

impl Deployment {
    pub fn start(ns: &str, robot_ip: &str, name: &str, separate_router: bool) -> Self {
        Self::start_with(
            ns,
            robot_ip,
            name,
            Setup {
                separate_router,
                ..Setup::default()
            },
        )
    }

    pub fn start_with(ns: &str, robot_ip: &str, name: &str, setup: Setup) -> Self {
        let Setup {
            separate_router,
            top,
            before_laptop,
        } = setup;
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
                &top,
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
        let extra = before_laptop.map(|f| f(&certs, &endpoint, &dir));
        let laptop = Self::laptop(ns, &file_s, &dir, "laptop");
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
            extra,
            ns: ns.to_string(),
            task,
            _core: core,
            certs,
            endpoint,
        }
    }

    /// `cmar deploy laptop` inside `ns`, logging to `dir/<log>.log`.
    fn laptop(ns: &str, file: &str, dir: &Path, log: &'static str) -> Background {
        let mut c = Command::new("ip");
        c.current_dir(common::repo())
            .stdin(Stdio::null())
            .args(["netns", "exec", ns, env!("CARGO_BIN_EXE_cmar")])
            .args(["deploy", "laptop", "--config", file]);
        Background::spawn(c, log, dir)
    }

    /// Kills the laptop (SIGKILL, as a crash) and starts a new one in its namespace,
    /// logging to `laptop2.log`.
    pub fn crash_laptop(&mut self) {
        self.laptop.kill();
        self.laptop = Self::laptop(&self.ns, &self.file, &self.dir, "laptop2");
    }

    pub fn router(file: &str, dir: &Path, log: &'static str) -> Background {
        let mut c = cmar_cmd();
        c.args(["deploy", "router", "--config", file]);
        Background::spawn(c, log, dir)
    }

    /// Follows `key` from the robot's side, as the laptop's identity: the subscriber
    /// (keep it) and what arrives.
    pub fn watch(&self, key: &str) -> (Observer, Subscription) {
        let keys = Keys::new("fetch").unwrap();
        let watcher = Observer::open(
            cmar_harness::secure::client(&self.certs, "laptop", &self.endpoint)
                .expect("the watcher's config"),
            keys,
            "watcher",
        )
        .expect("the watcher joins");
        let sub = watcher.subscribe(key).unwrap();
        (watcher, sub)
    }

    /// Waits for the planner's first decision of the search.
    pub fn first_decision(&self) {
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
    pub fn all_back(&self) -> bool {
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

    pub fn logs(&self) -> String {
        log_tails(&self.dir, &NAMES)
    }

    /// Waits for the search to end; panics unless it ended found. Then stops both roles.
    /// The robot's log.
    pub fn ends_found(mut self, limit: Duration) -> String {
        self.wait_found(limit);
        self.stop()
    }

    /// Waits for the search to end; panics unless it ended found. What `cmar task`
    /// printed on stdout.
    pub fn wait_found(&mut self, limit: Duration) -> String {
        let status = self.task.wait_for(limit);
        let end = std::fs::read_to_string(self.dir.join("task.out")).unwrap_or_default();
        assert!(
            status == Some(true) && end.contains("done: found"),
            "the search did not end found ({status:?}): {end}\n{}",
            self.logs()
        );
        let out = std::fs::read_to_string(self.dir.join("task.log")).unwrap_or_default();
        assert!(out.contains("cmar: find `remote`"), "{out}");
        eprintln!("{}", end.trim());
        end
    }

    /// Stops both roles (and the router), each of which must exit cleanly, and removes
    /// the directory. The robot's log.
    pub fn stop(mut self) -> String {
        let robot_log = std::fs::read_to_string(self.dir.join("robot.log")).unwrap_or_default();
        assert!(self.laptop.interrupt(), "{}", self.logs());
        assert!(self.robot.interrupt(), "{}", self.logs());
        if let Some(mut router) = self.router.take() {
            assert!(router.interrupt(), "{}", self.logs());
        }
        let _ = std::fs::remove_dir_all(&self.dir);
        robot_log
    }
}

/// The tests' serial lock and a veth link for a deployment across it; None, printing
/// why, without roscore and the venv or without root (an error under `CI=true`).
pub fn veth_or_skip() -> Option<(std::sync::MutexGuard<'static, ()>, super::Veth)> {
    if !can_run() {
        return None;
    }
    let serial = common::serial();
    let Some(link) = super::Veth::make() else {
        skip_without_namespace();
        return None;
    };
    Some((serial, link))
}

/// roscore and the venv; false (printing why) when they are missing outside CI.
pub fn can_run() -> bool {
    common::ros_and_venv_python().is_some()
}

pub fn skip_without_namespace() {
    let ci = std::env::var("CI").as_deref() == Ok("true");
    assert!(
        !ci,
        "CI=true but no network namespace could be made (run as root)"
    );
    eprintln!("SKIPPED: cannot make a network namespace (needs root, iproute2, /dev/net/tun)");
}
