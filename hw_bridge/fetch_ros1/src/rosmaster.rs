//! A local `roscore` (Debian's ros-core) on a free loopback port, for the tests and the
//! benchmark: started in its own ROS_HOME, stopped with SIGINT (roslaunch then stops the
//! master and rosout it started), killed if it does not go.

use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};

pub struct RosCore {
    child: Child,
    uri: String,
    home: PathBuf,
}

/// Whether `roscore` is on the PATH.
pub fn available() -> bool {
    Command::new("sh")
        .args(["-c", "command -v roscore"])
        .output()
        .is_ok_and(|o| o.status.success())
}

impl RosCore {
    pub fn start() -> Result<Self> {
        if !available() {
            bail!("roscore is not on the PATH (as root: apt-get install ros-core python3-rospy)");
        }
        let port = TcpListener::bind("127.0.0.1:0")
            .and_then(|l| l.local_addr())
            .map(|a| a.port())
            .context("finding a free port for roscore")?;
        let home = std::env::temp_dir().join(format!("cmar-ros-{}-{port}", std::process::id()));
        std::fs::create_dir_all(&home)?;
        let uri = format!("http://127.0.0.1:{port}");
        let child = Command::new("roscore")
            .args(["-p", &port.to_string()])
            .env("ROS_HOME", &home)
            .env("ROS_MASTER_URI", &uri)
            .env("ROS_IP", "127.0.0.1")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .context("starting roscore")?;
        let core = Self { child, uri, home };
        let deadline = Instant::now() + Duration::from_secs(20);
        while TcpStream::connect(("127.0.0.1", port)).is_err() {
            if Instant::now() > deadline {
                bail!("roscore did not listen on {port} within 20 s");
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        Ok(core)
    }

    /// The master's URI, e.g. `http://127.0.0.1:41234`.
    pub fn uri(&self) -> &str {
        &self.uri
    }

    /// The ROS_HOME the master logs to; give it to every ROS process of the run.
    pub fn home(&self) -> &Path {
        &self.home
    }
}

/// Stops a ROS process the way a terminal would: SIGINT (roslaunch then stops what it
/// started, rospy shuts down cleanly), a kill if it has not gone within `grace`.
pub fn interrupt(child: &mut Child, grace: Duration) {
    let pid = child.id().to_string();
    let _ = Command::new("kill").args(["-INT", &pid]).status();
    let deadline = Instant::now() + grace;
    while Instant::now() < deadline {
        if let Ok(Some(_)) = child.try_wait() {
            return;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let _ = child.kill();
    let _ = child.wait();
}

impl Drop for RosCore {
    fn drop(&mut self) {
        interrupt(&mut self.child, Duration::from_secs(10));
        let _ = std::fs::remove_dir_all(&self.home);
    }
}
