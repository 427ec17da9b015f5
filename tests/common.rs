//! Shared helpers of the integration tests: free ports, zenoh configs on loopback, a lock
//! that keeps zenoh tests from starving two cores by running at once.

#![allow(dead_code)]

use std::net::TcpListener;
use std::path::PathBuf;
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
