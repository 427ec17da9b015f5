//! The real `cmar` binary as separate OS processes: a router and two peers exchange
//! messages on loopback and recover from a router restart; bad config files are refused
//! with the field named and a non-zero exit.

mod common;

use std::process::{Child, Command, Stdio};
use std::time::Duration;

use cmar_msgs::Keys;
use cmar_runtime::Observer;
use common::*;

fn cmar() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_cmar"));
    c.current_dir(repo());
    c
}

struct Proc(Child);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn spawn(args: &[&str]) -> Proc {
    Proc(
        cmar()
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("the cmar binary starts"),
    )
}

fn terminate(p: &mut Proc) -> bool {
    // SIGTERM, then a clean exit is expected.
    let pid = p.0.id().to_string();
    let _ = Command::new("kill").args(["-TERM", &pid]).status();
    for _ in 0..100 {
        if let Ok(Some(status)) = p.0.try_wait() {
            return status.success();
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    false
}

#[test]
fn router_and_peers_as_processes_survive_a_router_restart() {
    let _guard = serial();
    let port = free_port();
    let ep = endpoint(port);
    let mut router = spawn(&["router", "--endpoint", &ep]);
    let peer_args = |node: &'static str| {
        vec![
            "peer",
            node,
            "--graph",
            "diag",
            "--clock",
            "wall",
            "--rate",
            "50",
            "--endpoint",
            ep.as_str(),
        ]
    };
    let mut relay = spawn(&peer_args("relay"));
    let mut pulse = spawn(&peer_args("pulse"));
    let keys = Keys::new("fetch").unwrap();
    let observer = Observer::open(edge_config(port), keys.clone(), "test").unwrap();
    let (_sub, relayed) = observer.subscribe(&keys.diag("relay").unwrap()).unwrap();
    let mut count = 0;
    assert!(
        eventually(Duration::from_secs(20), || {
            count += relayed.try_iter().count();
            count >= 20
        }),
        "pulses did not flow through the router ({count})"
    );

    // Kill the router hard, check the flow stops, bring it back on the same port.
    router.0.kill().unwrap();
    router.0.wait().unwrap();
    std::thread::sleep(Duration::from_millis(500));
    let _ = relayed.try_iter().count();
    std::thread::sleep(Duration::from_millis(500));
    assert_eq!(relayed.try_iter().count(), 0, "messages without a router");
    let mut router = spawn(&["router", "--endpoint", &ep]);
    let mut after = 0;
    assert!(
        eventually(Duration::from_secs(30), || {
            after += relayed.try_iter().count();
            after >= 20
        }),
        "traffic did not resume after the router restart ({after})"
    );
    assert!(
        terminate(&mut pulse),
        "pulse did not exit cleanly on SIGTERM"
    );
    assert!(
        terminate(&mut relay),
        "relay did not exit cleanly on SIGTERM"
    );
    assert!(
        terminate(&mut router),
        "router did not exit cleanly on SIGTERM"
    );
}

#[test]
fn a_malformed_config_is_refused_with_the_field_named() {
    let dir = std::env::temp_dir().join(format!("cmar-badcfg-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("cmar.toml");
    std::fs::write(&bad, "[cmar]\nalpha = 1.5\n").unwrap();
    let out = cmar()
        .args(["up", "--graph", "diag", "--count", "1", "--params"])
        .arg(&bad)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("cmar.alpha") && err.contains("cmar.toml"),
        "{err}"
    );

    std::fs::write(&bad, "[map]\nresolutoin = 0.05\n").unwrap();
    let out = cmar().args(["up", "--params"]).arg(&bad).output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("resolutoin"), "{err}");

    let zdir = dir.join("zenoh");
    std::fs::create_dir_all(&zdir).unwrap();
    std::fs::write(
        zdir.join("router.json5"),
        "{ mode: \"router\", listen: { endpoints: 7 } }",
    )
    .unwrap();
    let out = cmar()
        .args(["router", "--zenoh-dir"])
        .arg(&zdir)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("router.json5") && err.contains("endpoints"),
        "{err}"
    );

    // Plain TCP beyond loopback: refused without certificates unless --insecure.
    let out = cmar()
        .args(["router", "--endpoint", "tcp/0.0.0.0:7447"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("--certs") && err.contains("--insecure"),
        "{err}"
    );
}
