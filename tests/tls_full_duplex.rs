//! A TLS link carries traffic both ways at once without breaking: a router and two
//! clients (robot and laptop, mutual authentication and the deployment's access rules),
//! each client publishing as fast as its link takes while it receives the other's, for
//! a few seconds. No transport may close on the way: a closed one shows as a liveliness
//! token deleted (and would log zenoh_transport's "TX task failed: handshake not
//! complete"). zenoh 1.10.2's TLS link let its reading and writing tasks share one
//! rustls state and broke that way within seconds under such load; vendor/README.md
//! says how the patched link keeps them apart.

mod common;

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use cmar_harness::secure;
use zenoh::sample::SampleKind;
use zenoh::Wait;

/// How long both directions are loaded (`CMAR_DUPLEX_SECS` to soak longer).
fn load_for() -> Duration {
    let secs = std::env::var("CMAR_DUPLEX_SECS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(6);
    Duration::from_secs(secs)
}

fn open(config: zenoh::Config) -> zenoh::Session {
    zenoh::open(config).wait().expect("a zenoh session")
}

#[test]
fn a_tls_link_loaded_both_ways_at_once_never_closes() {
    let _serial = common::serial();
    let dir = std::env::temp_dir().join(format!("cmar-duplex-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    cmar_harness::certs::init(&dir).expect("the CA");
    for name in ["robot", "laptop"] {
        cmar_harness::certs::issue(&dir, name, &[]).expect("a certificate");
    }
    let endpoint = format!("tls/localhost:{}", common::free_port());
    let _router = open(secure::router(&dir, "robot", &endpoint, "fetch").expect("router"));
    let robot = open(secure::client(&dir, "robot", &endpoint).expect("robot"));
    let laptop = open(secure::client(&dir, "laptop", &endpoint).expect("laptop"));
    let watcher = open(secure::client(&dir, "robot", &endpoint).expect("watcher"));

    // Every token deleted is a transport that closed.
    let (present, deleted) = (Arc::new(AtomicUsize::new(0)), Arc::new(AtomicUsize::new(0)));
    let (p, d) = (present.clone(), deleted.clone());
    let _alive = watcher
        .liveliness()
        .declare_subscriber("cmar/fetch/alive/*")
        .history(true)
        .callback(move |s| {
            let counter = if s.kind() == SampleKind::Put { &p } else { &d };
            counter.fetch_add(1, Ordering::SeqCst);
        })
        .wait()
        .unwrap();
    let _robot_token = robot
        .liveliness()
        .declare_token("cmar/fetch/alive/robot")
        .wait()
        .unwrap();
    let _laptop_token = laptop
        .liveliness()
        .declare_token("cmar/fetch/alive/laptop")
        .wait()
        .unwrap();
    assert!(
        common::eventually(Duration::from_secs(10), || present.load(Ordering::SeqCst)
            >= 2),
        "the tokens were not seen"
    );

    let counter = |session: &zenoh::Session, key: &str| {
        let n = Arc::new(AtomicUsize::new(0));
        let m = n.clone();
        let sub = session
            .declare_subscriber(key)
            .callback(move |_| {
                m.fetch_add(1, Ordering::Relaxed);
            })
            .wait()
            .unwrap();
        (sub, n)
    };
    // Each client receives the other's stream while it sends its own.
    let (_at_laptop, to_laptop) = counter(&laptop, "cmar/fetch/sensors/duplex");
    let (_at_robot, to_robot) = counter(&robot, "cmar/fetch/reasoning/duplex");
    let until = Instant::now() + load_for();
    let sender = |session: zenoh::Session, key: &'static str, size: usize| {
        std::thread::spawn(move || {
            let publisher = session.declare_publisher(key).wait().unwrap();
            let mut sizes = [size, 64, size / 4].into_iter().cycle();
            let mut sent = 0usize;
            while Instant::now() < until {
                let payload = vec![sent as u8; sizes.next().unwrap()];
                publisher.put(payload).wait().expect("put");
                sent += 1;
            }
            sent
        })
    };
    let robot_sends = sender(robot.clone(), "cmar/fetch/sensors/duplex", 200_000);
    let laptop_sends = sender(laptop.clone(), "cmar/fetch/reasoning/duplex", 50_000);
    let (robot_sent, laptop_sent) = (robot_sends.join().unwrap(), laptop_sends.join().unwrap());
    std::thread::sleep(Duration::from_millis(500));
    let (got_laptop, got_robot) = (
        to_laptop.load(Ordering::Relaxed),
        to_robot.load(Ordering::Relaxed),
    );
    eprintln!(
        "{:.0} s: the robot put {robot_sent} and the laptop received {got_laptop}; the \
         laptop put {laptop_sent} and the robot received {got_robot} (congested puts are \
         dropped); tokens deleted: {}",
        load_for().as_secs_f64(),
        deleted.load(Ordering::SeqCst)
    );
    assert_eq!(
        deleted.load(Ordering::SeqCst),
        0,
        "a transport closed under full-duplex load"
    );
    assert!(
        got_laptop > 100 && got_robot > 100,
        "too little went through"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
