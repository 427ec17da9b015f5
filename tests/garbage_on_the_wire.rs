//! A hostile or broken peer on the robot's network: while a zenoh episode runs (the real
//! binary, its own router), another session puts random payloads on every key of the
//! contract and every node's tick key, each under that key's own valid encoding string
//! (and some under other schemas' and JSON's): random bytes of 0 B to 4 KiB, and samples
//! of the key's schema with a forged length prefix or cut short. Every node must stay up,
//! drop them, and the episode must end with the metrics of the same episode under
//! lockstep, where no network exists.

mod common;

use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use cmar_msgs::codec::{encode, Format};
use cmar_msgs::{samples, Keys, Schema, WireEncoding};
use common::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::Value;
use zenoh::Wait;

const NODES: [&str; 5] = ["sim", "perception", "mapping", "reasoning", "actuation"];
const METRICS: [&str; 7] = ["success", "spl", "oi", "dt", "steps", "ticks", "opened"];

/// A payload no decoder may accept, for a key whose contract names `schema`.
fn garbage(rng: &mut ChaCha8Rng, schema: Schema) -> (String, Vec<u8>) {
    let own = WireEncoding::new(Format::Bincode, schema).to_string();
    match rng.gen_range(0..10) {
        // Random bytes under the key's own encoding (and JSON's, and another schema's).
        0..=3 => {
            let n = rng.gen_range(0..=4096);
            (own, (0..n).map(|_| rng.gen()).collect())
        }
        4 => {
            let n = rng.gen_range(0..=4096);
            let json = WireEncoding::new(Format::Json, schema).to_string();
            (json, (0..n).map(|_| rng.gen()).collect())
        }
        5 => {
            let other = Schema::ALL[rng.gen_range(0..Schema::ALL.len())];
            let enc = WireEncoding::new(Format::Bincode, other).to_string();
            (enc, (0..rng.gen_range(0..512)).map(|_| rng.gen()).collect())
        }
        // A well-formed sample whose source length is forged past the payload's end.
        6..=7 => {
            let (_, mut b) = encode(&samples::stamped(schema), Format::Bincode).unwrap();
            let forged: u64 = if rng.gen_bool(0.5) {
                u64::MAX
            } else {
                b.len() as u64 + rng.gen_range(1..1 << 20)
            };
            b[16..24].copy_from_slice(&forged.to_le_bytes());
            (own, b)
        }
        // A well-formed sample cut short.
        _ => {
            let (_, mut b) = encode(&samples::stamped(schema), Format::Bincode).unwrap();
            b.truncate(rng.gen_range(0..b.len()));
            (own, b)
        }
    }
}

fn run_episode(args: &[&str]) -> (Value, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_cmar"))
        .current_dir(repo())
        .arg("episode")
        .args(args)
        .arg("--json")
        .stdin(Stdio::null())
        .output()
        .expect("cmar runs");
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(
        out.status.success(),
        "cmar episode {args:?} failed: {stderr}"
    );
    let v = serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("not JSON ({e}): {}", String::from_utf8_lossy(&out.stdout)));
    (v, stderr)
}

#[test]
fn random_payloads_on_every_key_change_nothing() {
    let _guard = serial();
    let base = ["--target", "fork", "--seed", "2", "--planner", "cmar"];
    let (clean, _) = run_episode(&[&base[..], &["--executor", "lockstep"]].concat());

    let port = free_port();
    let ep = endpoint(port);
    let done = Arc::new(AtomicBool::new(false));
    let sent = Arc::new(AtomicU64::new(0));
    let injector = {
        let (done, sent) = (done.clone(), sent.clone());
        std::thread::spawn(move || {
            let keys = Keys::new("fetch").unwrap();
            let mut targets = keys.topics();
            for node in NODES {
                targets.push((keys.tick(node).unwrap(), Schema::TickDone));
            }
            targets.push((keys.diag("pulse").unwrap(), Schema::Blob));
            // The router comes up with the episode: retry until it answers.
            let session = loop {
                if done.load(Ordering::SeqCst) {
                    return;
                }
                let mut c = zenoh::Config::default();
                c.insert_json5("mode", "\"client\"").unwrap();
                c.insert_json5("connect/endpoints", &format!("[\"{ep}\"]"))
                    .unwrap();
                c.insert_json5("scouting/multicast/enabled", "false")
                    .unwrap();
                if let Ok(s) = zenoh::open(c).wait() {
                    break s;
                }
                std::thread::sleep(Duration::from_millis(50));
            };
            let mut rng = ChaCha8Rng::seed_from_u64(22);
            // Bounded in count and time: ~500 puts a second for at most three minutes.
            let started = Instant::now();
            while !done.load(Ordering::SeqCst)
                && started.elapsed() < Duration::from_secs(180)
                && sent.load(Ordering::SeqCst) < 200_000
            {
                for _ in 0..10 {
                    let (key, schema) = &targets[rng.gen_range(0..targets.len())];
                    let (enc, bytes) = garbage(&mut rng, *schema);
                    if session
                        .put(key, bytes)
                        .encoding(enc.as_str())
                        .wait()
                        .is_ok()
                    {
                        sent.fetch_add(1, Ordering::SeqCst);
                    }
                }
                std::thread::sleep(Duration::from_millis(20));
            }
            let _ = session.close().wait();
        })
    };
    let endpoint_arg = endpoint(port);
    let (attacked, stderr) = run_episode(
        &[
            &base[..],
            &["--executor", "zenoh", "--endpoint", endpoint_arg.as_str()],
        ]
        .concat(),
    );
    done.store(true, Ordering::SeqCst);
    injector.join().unwrap();
    let sent = sent.load(Ordering::SeqCst);
    assert!(
        sent > 200,
        "only {sent} payloads were put during the episode"
    );
    for m in METRICS {
        assert_eq!(
            clean[m], attacked[m],
            "{m} differs under garbage: lockstep {clean} vs attacked zenoh {attacked}"
        );
    }
    // The garbage reached the nodes and was dropped (logged once per key), not ignored.
    assert!(stderr.contains("dropping payload"), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    println!("{sent} payloads put during the episode; metrics unchanged");
}
