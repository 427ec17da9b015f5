//! The secure deployment over real zenoh sessions on loopback: certificates from
//! `cmar certs` (a CA, robot, laptop), a router with TLS, mutual authentication and the
//! access-control rules of `cmar_harness::secure`, and clients of it. What each identity
//! may publish arrives; what it may not is dropped by the router; a client whose
//! certificate another CA signed cannot join at all.

mod common;

use std::path::Path;
use std::time::{Duration, Instant};

use cmar_harness::secure;
use zenoh::Wait;

fn open(config: zenoh::Config) -> zenoh::Session {
    zenoh::open(config).wait().expect("a zenoh session")
}

/// Puts `payload` on `key` from `from` every 50 ms until `sub` has a sample or `wait`
/// passes; returns what arrived.
fn delivered(
    from: &zenoh::Session,
    key: &str,
    sub: &zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
    wait: Duration,
) -> Option<Vec<u8>> {
    let until = Instant::now() + wait;
    while Instant::now() < until {
        from.put(key, "x").wait().expect("put");
        if let Ok(Some(s)) = sub.recv_timeout(Duration::from_millis(50)) {
            return Some(s.payload().to_bytes().to_vec());
        }
    }
    None
}

fn certs(dir: &Path, names: &[&str]) {
    cmar_harness::certs::init(dir).expect("the CA");
    for n in names {
        cmar_harness::certs::issue(dir, n, &[]).expect("a certificate");
    }
}

#[test]
fn tls_with_mutual_authentication_and_access_control_between_robot_and_laptop() {
    let _serial = common::serial();
    let tmp = std::env::temp_dir().join(format!("cmar-secure-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    let (ours, theirs) = (tmp.join("ours"), tmp.join("theirs"));
    certs(&ours, &["robot", "laptop", "gateway"]);
    certs(&theirs, &["laptop"]);
    // A second issue of a name never overwrites the first.
    let again = cmar_harness::certs::issue(&ours, "robot", &[]).unwrap_err();
    assert!(
        format!("{again:#}").contains("refusing to overwrite"),
        "{again:#}"
    );

    let endpoint = format!("tls/localhost:{}", common::free_port());
    let _router = open(secure::router(&ours, "robot", &endpoint, "fetch").expect("router config"));
    let robot = open(secure::client(&ours, "robot", &endpoint).expect("robot config"));
    let laptop = open(secure::client(&ours, "laptop", &endpoint).expect("laptop config"));

    let wait = Duration::from_secs(5);
    // The robot's sensors reach the laptop, the laptop's task reaches the robot.
    let odom = laptop
        .declare_subscriber("cmar/fetch/sensors/odom")
        .wait()
        .unwrap();
    assert!(
        delivered(&robot, "cmar/fetch/sensors/odom", &odom, wait).is_some(),
        "the robot's odometry did not reach the laptop"
    );
    let task = robot
        .declare_subscriber("cmar/fetch/task/request")
        .wait()
        .unwrap();
    assert!(
        delivered(&laptop, "cmar/fetch/task/request", &task, wait).is_some(),
        "the laptop's task did not reach the robot"
    );
    // The laptop's reasoning sends goals; it may not drive the base itself, nor the
    // robot plan for the laptop.
    let goal = robot
        .declare_subscriber("cmar/fetch/actuation/goal")
        .wait()
        .unwrap();
    assert!(
        delivered(&laptop, "cmar/fetch/actuation/goal", &goal, wait).is_some(),
        "the laptop's actuation goal did not reach the robot"
    );
    let cmd = robot
        .declare_subscriber("cmar/fetch/actuation/cmd_vel")
        .wait()
        .unwrap();
    assert!(
        delivered(
            &laptop,
            "cmar/fetch/actuation/cmd_vel",
            &cmd,
            Duration::from_millis(800)
        )
        .is_none(),
        "the router let the laptop command the base"
    );
    let plan = laptop
        .declare_subscriber("cmar/fetch/reasoning/plan")
        .wait()
        .unwrap();
    assert!(
        delivered(
            &robot,
            "cmar/fetch/reasoning/plan",
            &plan,
            Duration::from_millis(800)
        )
        .is_none(),
        "the router let the robot publish a plan"
    );
    // The laptop keeps its planner's memory in the robot's store, and no other node's.
    let planner_memory = robot
        .declare_subscriber("cmar/fetch/memory/reasoning")
        .wait()
        .unwrap();
    assert!(
        delivered(
            &laptop,
            "cmar/fetch/memory/reasoning",
            &planner_memory,
            wait
        )
        .is_some(),
        "the laptop could not save its planner's memory"
    );
    let perception_memory = robot
        .declare_subscriber("cmar/fetch/memory/perception")
        .wait()
        .unwrap();
    assert!(
        delivered(
            &laptop,
            "cmar/fetch/memory/perception",
            &perception_memory,
            Duration::from_millis(800)
        )
        .is_none(),
        "the router let the laptop overwrite perception's memory"
    );
    // The gateway, a valid identity, receives nothing of the robot's: only cmar/llm/**.
    let gateway = open(secure::client(&ours, "gateway", &endpoint).expect("gateway config"));
    let spy = gateway
        .declare_subscriber("cmar/fetch/sensors/**")
        .wait()
        .unwrap();
    assert!(
        delivered(
            &robot,
            "cmar/fetch/sensors/odom",
            &spy,
            Duration::from_millis(800)
        )
        .is_none(),
        "the gateway received the robot's sensors"
    );
    let chat = gateway
        .declare_subscriber("cmar/llm/edge/chat")
        .wait()
        .unwrap();
    assert!(
        delivered(
            &laptop,
            "cmar/llm/edge/chat",
            &chat,
            Duration::from_millis(800)
        )
        .is_none(),
        "the laptop put on the gateway's keys"
    );
    let asked = laptop
        .declare_subscriber("cmar/llm/edge/answer")
        .wait()
        .unwrap();
    assert!(
        delivered(&gateway, "cmar/llm/edge/answer", &asked, wait).is_some(),
        "the gateway's own keys did not reach the laptop"
    );
    // Another robot's keys are nobody's here.
    let other = laptop
        .declare_subscriber("cmar/other/sensors/odom")
        .wait()
        .unwrap();
    assert!(
        delivered(
            &robot,
            "cmar/other/sensors/odom",
            &other,
            Duration::from_millis(800)
        )
        .is_none(),
        "the robot published under another robot's keys"
    );

    let refused = |mut c: zenoh::Config| {
        secure::insert(&mut c, "connect/timeout_ms", &serde_json::json!(2000)).unwrap();
        secure::insert(&mut c, "connect/exit_on_failure", &serde_json::json!(true)).unwrap();
        zenoh::open(c).wait().is_err()
    };
    // A laptop certified by another CA is refused at the TLS handshake.
    let stranger = secure::client(&theirs, "laptop", &endpoint).expect("stranger config");
    assert!(
        refused(stranger),
        "a certificate of another CA joined the router"
    );
    // Our CA's laptop with a wrong password, or with none, is refused by the router's
    // user/password dictionary.
    let mut wrong = secure::client(&ours, "laptop", &endpoint).unwrap();
    secure::insert(
        &mut wrong,
        "transport/auth/usrpwd/password",
        &serde_json::json!("not-the-password"),
    )
    .unwrap();
    assert!(refused(wrong), "a wrong password joined the router");
    let mut none = zenoh::Config::default();
    secure::insert(&mut none, "mode", &serde_json::json!("client")).unwrap();
    secure::insert(
        &mut none,
        "connect/endpoints",
        &serde_json::json!([endpoint]),
    )
    .unwrap();
    secure::insert(
        &mut none,
        "scouting/multicast/enabled",
        &serde_json::json!(false),
    )
    .unwrap();
    secure::insert(
        &mut none,
        "transport/link/tls",
        &secure::tls(&ours, "laptop").unwrap(),
    )
    .unwrap();
    assert!(
        refused(none),
        "a client without a password joined the router"
    );
    // Without the identity's files the config is refused, naming what is missing.
    let e = secure::client(&theirs, "robot", &endpoint).unwrap_err();
    assert!(e.to_string().contains("robot.pem is missing"), "{e}");
    let _ = std::fs::remove_dir_all(&tmp);
}

/// The search graph as `cmar up --certs` runs it: certificates made by the `cmar certs`
/// commands, every node a TLS client of the router as its deployment identity (reasoning
/// as the laptop, the rest as the robot) under the access-control rules. The episode
/// ends exactly as under the lockstep executor: the rules let through everything the
/// graph needs.
#[test]
fn a_search_episode_runs_under_tls_and_access_control_as_it_does_in_lockstep() {
    let _serial = common::serial();
    let cmar = |args: &[&str]| {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_cmar"))
            .current_dir(common::repo())
            .args(args)
            .output()
            .expect("cmar runs");
        assert!(
            out.status.success(),
            "cmar {args:?} failed:\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8_lossy(&out.stdout).to_string()
    };
    let dir = std::env::temp_dir().join(format!("cmar-secure-up-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let d = dir.to_str().expect("a UTF-8 temp dir");
    cmar(&["certs", "init", "--dir", d]);
    cmar(&["certs", "issue", "robot", "--dir", d]);
    cmar(&["certs", "issue", "laptop", "--dir", d]);
    let endpoint = format!("tls/localhost:{}", common::free_port());
    let secured = cmar(&[
        "up",
        "--target",
        "sock",
        "--seed",
        "1",
        "--certs",
        d,
        "--endpoint",
        &endpoint,
    ]);
    let lockstep = cmar(&["episode", "--target", "sock", "--seed", "1"]);
    let metrics = |s: &str| {
        let line = s
            .lines()
            .find(|l| l.starts_with("success"))
            .unwrap_or_else(|| panic!("no metrics in {s}"))
            .to_string();
        // Everything but the wall time.
        line.split("  wall").next().unwrap_or_default().to_string()
    };
    assert!(metrics(&secured).starts_with("success true"), "{secured}");
    assert_eq!(metrics(&secured), metrics(&lockstep));
    let _ = std::fs::remove_dir_all(&dir);
}
