//! A seeded mutation fuzzer for every decoder of the contract (and any parser handed to
//! it): inputs start from well-formed messages (`samples`) and are bit-flipped,
//! truncated, extended, spliced, given forged length prefixes, or replaced by random
//! bytes. Each case is timed and run under `catch_unwind`, so a report counts panics and
//! the slowest decode; an abort (an allocation failure, say) ends the process, which is
//! why `cmar bench fuzz` runs each schema in a child process of its own.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::codec::{encode, Format};
use crate::keys::Schema;
use crate::samples;

/// What one fuzz run saw.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FuzzReport {
    pub name: String,
    pub cases: u64,
    /// Inputs that decoded and passed every invariant.
    pub accepted: u64,
    pub rejected: u64,
    pub panics: u64,
    /// The first panic's message and input length, to reproduce it.
    pub first_panic: Option<(String, usize)>,
    /// The slowest single case, in microseconds, and its input length.
    pub slowest_us: f64,
    pub slowest_len: usize,
    /// The largest time per KiB of input (µs/KiB; an input under a KiB counts as one),
    /// as first measured: one timing, so a preemption or a page fault can set it.
    pub worst_us_per_kib: f64,
    /// The same input decoded again 15 times: the median, the decoder's own cost.
    pub worst_us_per_kib_retimed: f64,
}

/// µs per KiB of `us` spent on `len` bytes (an input under a KiB counts as one).
fn per_kib(us: f64, len: usize) -> f64 {
    us / (len as f64 / 1024.0).max(1.0)
}

/// The median time of 15 more runs of `parse` on `input`, in µs.
fn retime(input: &[u8], parse: &impl Fn(&[u8]) -> bool) -> f64 {
    let mut times: Vec<f64> = (0..15)
        .map(|_| {
            let start = Instant::now();
            let _ = catch_unwind(AssertUnwindSafe(|| parse(input)));
            start.elapsed().as_secs_f64() * 1e6
        })
        .collect();
    times.sort_by(f64::total_cmp);
    times[times.len() / 2]
}

/// One mutation of `seed`.
pub fn mutate(rng: &mut impl Rng, seed: &[u8]) -> Vec<u8> {
    let mut b = seed.to_vec();
    match rng.gen_range(0..9) {
        0 => {
            for _ in 0..rng.gen_range(1..=8) {
                if !b.is_empty() {
                    let i = rng.gen_range(0..b.len());
                    b[i] ^= 1 << rng.gen_range(0..8);
                }
            }
        }
        1 => {
            const EDGES: [u8; 6] = [0, 1, 0x7f, 0x80, 0xfe, 0xff];
            for _ in 0..rng.gen_range(1..=4) {
                if !b.is_empty() {
                    let i = rng.gen_range(0..b.len());
                    b[i] = if rng.gen_bool(0.5) {
                        EDGES[rng.gen_range(0..EDGES.len())]
                    } else {
                        rng.gen()
                    };
                }
            }
        }
        // A forged length prefix: 8 bytes somewhere become a large count.
        2 if b.len() >= 8 => {
            let i = rng.gen_range(0..=b.len() - 8);
            let left = (b.len() - i) as u64;
            let v: u64 = match rng.gen_range(0..4) {
                0 => u64::MAX,
                1 => left + rng.gen_range(1..1024),
                2 => rng.gen_range(1u64 << 20..1 << 40),
                _ => rng.gen(),
            };
            b[i..i + 8].copy_from_slice(&v.to_le_bytes());
        }
        3 => {
            let n = rng.gen_range(0..=b.len());
            b.truncate(n);
        }
        4 => {
            for _ in 0..rng.gen_range(1..64) {
                b.push(rng.gen());
            }
        }
        5 if !b.is_empty() => {
            let from = rng.gen_range(0..b.len());
            let len = rng.gen_range(1..=(b.len() - from).min(64));
            let piece = b[from..from + len].to_vec();
            let at = rng.gen_range(0..=b.len());
            b.splice(at..at, piece);
        }
        6 if !b.is_empty() => {
            let from = rng.gen_range(0..b.len());
            let len = rng.gen_range(1..=(b.len() - from).min(64));
            b.drain(from..from + len);
        }
        7 => {
            let n = rng.gen_range(0..4096);
            b = (0..n).map(|_| rng.gen()).collect();
        }
        _ => {
            // Keep the envelope, randomise the body.
            let keep = b.len().min(27);
            b.truncate(keep);
            for _ in 0..rng.gen_range(0..512) {
                b.push(rng.gen());
            }
        }
    }
    b
}

/// Runs `cases` mutations of the seeds through `parse`, which returns whether it accepted.
pub fn run(
    name: &str,
    seeds: &[Vec<u8>],
    cases: u64,
    seed: u64,
    parse: impl Fn(&[u8]) -> bool,
) -> FuzzReport {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut report = FuzzReport {
        name: name.to_string(),
        ..FuzzReport::default()
    };
    let mut worst = Vec::new();
    for case in 0..cases {
        let input = if seeds.is_empty() {
            mutate(&mut rng, &[])
        } else {
            let s = &seeds[(case as usize) % seeds.len()];
            // A few cases run the seed as it is, so every run also checks acceptance.
            if case < seeds.len() as u64 {
                s.clone()
            } else {
                mutate(&mut rng, s)
            }
        };
        let start = Instant::now();
        let outcome = catch_unwind(AssertUnwindSafe(|| parse(&input)));
        let us = start.elapsed().as_secs_f64() * 1e6;
        report.cases += 1;
        match outcome {
            Ok(true) => report.accepted += 1,
            Ok(false) => report.rejected += 1,
            Err(p) => {
                report.panics += 1;
                if report.first_panic.is_none() {
                    let msg = p
                        .downcast_ref::<String>()
                        .cloned()
                        .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                        .unwrap_or_default();
                    report.first_panic = Some((msg, input.len()));
                }
            }
        }
        if us > report.slowest_us {
            report.slowest_us = us;
            report.slowest_len = input.len();
        }
        // Inputs under a KiB are held to the time a whole KiB may take.
        let this = per_kib(us, input.len());
        if this > report.worst_us_per_kib {
            report.worst_us_per_kib = this;
            worst = input;
        }
    }
    report.worst_us_per_kib_retimed = per_kib(retime(&worst, &parse), worst.len());
    report
}

/// Fuzzes the decoder of `schema` in `format`, from its sample and its broken variants.
pub fn run_schema(schema: Schema, format: Format, cases: u64, seed: u64) -> FuzzReport {
    let mut seeds = Vec::new();
    let base = samples::stamped(schema);
    let mut msgs = vec![base.msg.clone()];
    msgs.extend(samples::broken(schema).into_iter().map(|(m, _)| m));
    for msg in msgs {
        let s = crate::Stamped {
            msg,
            ..base.clone()
        };
        // Every sample encodes (serde_json writes a NaN as null, which then fails to decode).
        let (_, bytes) = encode(&s, format).expect("every sample encodes");
        seeds.push(bytes);
    }
    let encoding = crate::WireEncoding::new(format, schema).to_string();
    // The path nodes take: camera frames and blobs decode from a shared payload.
    run(&encoding, &seeds, cases, seed, |bytes| {
        let payload = [bytes::Bytes::copy_from_slice(bytes)];
        crate::shared::decode_shared(&encoding, &payload, Some(schema)).is_ok()
    })
}
