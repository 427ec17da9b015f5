//! The spine's promises over real zenoh sessions: the same nodes give the same message
//! sequence under lockstep and under zenoh, and bad payloads are counted and dropped.

mod common;

use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::Duration;

use cmar_msgs::{codec, Blob, Format, Keys, Msg, Odometry, Stamped};
use cmar_node::diag::{read_pulse, Pace, Pulse, Relay, Sink};
use cmar_node::{Graph, Lockstep, Node};
use cmar_runtime::{run_node, Clock, Observer, RunOptions};
use common::*;
use zenoh::Wait;

const PULSES: u64 = 40;

fn nodes(keys: &Keys) -> Vec<Box<dyn Node>> {
    vec![
        Box::new(Pulse::new(
            keys.clone(),
            48,
            Pace::Lockstep,
            Some(PULSES),
            true,
        )),
        Box::new(Relay::new(keys.clone())),
        Box::new(Sink::new(keys.clone())),
    ]
}

/// (key, tick, seq, source, counter) of every relayed and echoed message.
type Trace = Vec<(String, u64, u64, String, u64)>;

fn record(trace: &mut Trace, key: &str, s: &Stamped) {
    if let Msg::Blob(b) = &s.msg {
        let (c, _) = read_pulse(&b.bytes).expect("a pulse payload");
        trace.push((key.to_string(), s.tick, s.seq, s.source.clone(), c));
    }
}

fn lockstep_trace(keys: &Keys) -> Trace {
    let mut bus = Lockstep::new(nodes(keys), &keys.sim_all()).unwrap();
    let tap = bus.tap(&keys.diag_all());
    for _ in 0..PULSES {
        bus.step();
    }
    let mut trace = Trace::new();
    for i in bus.drain_tap(tap) {
        if i.key != keys.diag("pulse").unwrap() {
            record(&mut trace, &i.key, &i.stamped);
        }
    }
    trace
}

#[test]
fn lockstep_and_zenoh_give_the_same_message_sequence() {
    let _guard = serial();
    let keys = Keys::new("pipe").unwrap();
    let expected = lockstep_trace(&keys);
    assert_eq!(expected.len() as u64, 2 * PULSES);

    let port = free_port();
    let _router = zenoh::open(router_config(port)).wait().unwrap();
    let observer = Observer::open(edge_config(port), keys.clone(), "test").unwrap();
    let (_s1, relayed) = observer.subscribe(&keys.diag("relay").unwrap()).unwrap();
    let (_s2, echoed) = observer.subscribe(&keys.diag("echo").unwrap()).unwrap();
    let ns = nodes(&keys);
    let graph =
        Arc::new(Graph::new(ns.iter().map(|n| n.spec()).collect(), &keys.sim_all()).unwrap());
    let stop = Arc::new(AtomicBool::new(false));
    let handles: Vec<_> = ns
        .into_iter()
        .rev()
        .map(|n| {
            run_node(
                n,
                graph.clone(),
                keys.clone(),
                node_config(port),
                RunOptions::default(),
                stop.clone(),
            )
            .unwrap()
        })
        .collect();
    let mut got = Trace::new();
    assert!(
        eventually(Duration::from_secs(30), || {
            while let Ok(i) = relayed.try_recv() {
                record(&mut got, &i.key, &i.stamped);
            }
            while let Ok(i) = echoed.try_recv() {
                record(&mut got, &i.key, &i.stamped);
            }
            got.len() >= expected.len()
        }),
        "only {} of {} messages arrived",
        got.len(),
        expected.len()
    );
    for h in handles {
        let report = h.stop().unwrap();
        assert_eq!(report.dropped_payloads, 0);
    }
    // The observer sees each key in publication order; compare in the lockstep order.
    let key = |t: &(String, u64, u64, String, u64)| (t.1, t.0.clone(), t.2);
    got.sort_by_key(key);
    let mut want = expected.clone();
    want.sort_by_key(key);
    assert_eq!(got, want);
}

#[test]
fn garbage_and_wrong_schema_payloads_are_counted_and_dropped() {
    let _guard = serial();
    let keys = Keys::new("junk").unwrap();
    let port = free_port();
    let _router = zenoh::open(router_config(port)).wait().unwrap();
    let observer = Observer::open(edge_config(port), keys.clone(), "fuzzer").unwrap();
    let (_sub, relayed) = observer.subscribe(&keys.diag("relay").unwrap()).unwrap();
    let ns: Vec<Box<dyn Node>> = vec![
        Box::new(Pulse::new(
            keys.clone(),
            48,
            Pace::Every(Duration::from_secs(3600)),
            None,
            true,
        )),
        Box::new(Relay::new(keys.clone())),
        Box::new(Sink::new(keys.clone())),
    ];
    let graph =
        Arc::new(Graph::new(ns.iter().map(|n| n.spec()).collect(), &keys.sim_all()).unwrap());
    let stop = Arc::new(AtomicBool::new(false));
    let options = RunOptions {
        clock: Clock::WallClock,
        ..RunOptions::default()
    };
    let handles: Vec<_> = ns
        .into_iter()
        .rev()
        .map(|n| {
            run_node(
                n,
                graph.clone(),
                keys.clone(),
                node_config(port),
                options.clone(),
                stop.clone(),
            )
            .unwrap()
        })
        .collect();
    assert!(eventually(Duration::from_secs(10), || {
        observer
            .alive_nodes(Duration::from_millis(500))
            .unwrap()
            .len()
            == 3
    }));
    let wrong = Stamped {
        tick: 0,
        seq: 0,
        source: "fuzzer".into(),
        msg: Msg::Odometry(Odometry::default()),
    };
    let (wrong_enc, wrong_bytes) = codec::encode(&wrong, Format::Bincode).unwrap();
    // Every key some node subscribes to: pulse <- echo, relay <- pulse, sink <- relay.
    for name in ["echo", "pulse", "relay"] {
        let key = keys.diag(name).unwrap();
        observer
            .put_raw(&key, "application/bincode;cmar.Blob/1", vec![0xde, 0xad])
            .unwrap();
        observer
            .put_raw(&key, "text/plain", b"hello".to_vec())
            .unwrap();
        observer
            .put_raw(&key, &wrong_enc.to_string(), wrong_bytes.clone())
            .unwrap();
    }
    // A tick marker that speaks for another node (every node listens to all markers).
    let forged = Stamped {
        tick: u64::MAX / 2,
        seq: 0,
        source: "fuzzer".into(),
        msg: Msg::TickDone(cmar_msgs::TickDone {
            node: "relay".into(),
            counts: Vec::new(),
        }),
    };
    let (forged_enc, forged_bytes) = codec::encode(&forged, Format::Bincode).unwrap();
    observer
        .put_raw(
            &keys.tick("relay").unwrap(),
            &forged_enc.to_string(),
            forged_bytes,
        )
        .unwrap();
    // A good pulse, in JSON as a non-Rust peer would send it, still goes through.
    let good = Msg::Blob(Blob {
        bytes: cmar_node::diag::pulse_payload(7, 16).into(),
    });
    observer
        .put_json(&keys.diag("pulse").unwrap(), good)
        .unwrap();
    let mut counters = Vec::new();
    assert!(
        eventually(Duration::from_secs(10), || {
            while let Ok(i) = relayed.try_recv() {
                if let Msg::Blob(b) = i.msg() {
                    counters.push(read_pulse(&b.bytes).unwrap().0);
                }
            }
            counters.contains(&22)
        }),
        "the relay stopped relaying: {counters:?}"
    );
    assert_eq!(
        observer
            .alive_nodes(Duration::from_millis(500))
            .unwrap()
            .len(),
        3,
        "a node died"
    );
    let mut dropped = 0;
    for h in handles {
        let r = h.stop().unwrap();
        if r.node != "pulse" {
            assert_eq!(r.dropped_payloads, 4, "{}: {:?}", r.node, r.dropped_per_key);
        }
        dropped += r.dropped_payloads;
    }
    assert_eq!(dropped, 12);
}
