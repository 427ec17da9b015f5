//! `cmar bench view`: what a Foxglove viewer costs a running episode. The same zenoh
//! episode runs in pairs, once plain and once with `cmar view`'s viewer attached and a
//! WebSocket client (tokio-tungstenite, speaking the Foxglove protocol) subscribed to
//! every channel, reading everything it is sent. The pair's order alternates, so drift
//! in the machine's speed falls on both sides alike; the report gives the medians, the
//! median of the paired ratios and what the client received.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};
use clap::Parser;
use cmar_harness::episode::{load_episode, run_zenoh, EpisodeArgs};
use futures_util::{SinkExt, StreamExt};
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::Message;

#[derive(clap::Args, Debug)]
pub struct ViewBenchArgs {
    /// Pairs of runs (plain, viewed).
    #[arg(long, default_value_t = 10)]
    pub pairs: usize,
    #[arg(long, default_value = "config/scenes/fixture_house.json")]
    pub scene: String,
    #[arg(long, default_value = "mug")]
    pub target: String,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    #[arg(long, default_value = "cmar")]
    pub planner: String,
    /// Also write the report here.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

#[derive(Parser)]
struct Episode {
    #[command(flatten)]
    args: EpisodeArgs,
}

/// What the client got in one viewed run.
#[derive(Debug, Default, Clone, Copy)]
struct Received {
    channels: usize,
    messages: u64,
    bytes: u64,
}

pub fn run(args: &ViewBenchArgs) -> Result<()> {
    if args.pairs == 0 {
        bail!("--pairs must be at least 1");
    }
    let base = |extra: &[String]| -> Result<EpisodeArgs> {
        let mut argv: Vec<String> = [
            "episode",
            "--executor",
            "zenoh",
            "--scene",
            &args.scene,
            "--target",
            &args.target,
            "--planner",
            &args.planner,
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        argv.extend(["--seed".into(), args.seed.to_string()]);
        argv.extend_from_slice(extra);
        Ok(Episode::try_parse_from(argv)?.args)
    };
    let plain_args = base(&[])?;
    let params = cmar_harness::net::load_params(&plain_args.net.params)?;
    let episode = load_episode(&plain_args, &params)?;
    let (mut plain, mut viewed, mut got) = (Vec::new(), Vec::new(), Vec::new());
    let mut outcome_line = String::new();
    for pair in 0..args.pairs {
        let viewed_first = pair % 2 == 1;
        for run_viewed in [viewed_first, !viewed_first] {
            if run_viewed {
                let port = cmar_harness::net::free_port()?;
                let stop = Arc::new(AtomicBool::new(false));
                let client = spawn_client(port, stop.clone());
                let a = base(&[
                    "--view".into(),
                    port.to_string(),
                    "--view-wait".into(),
                    "30".into(),
                ])?;
                let o = run_zenoh(&a, &params, &episode)?;
                stop.store(true, Ordering::SeqCst);
                let r = client
                    .join()
                    .map_err(|_| anyhow!("the Foxglove client panicked"))??;
                if r.messages == 0 {
                    bail!("the Foxglove client received nothing in pair {pair}");
                }
                viewed.push(o.wall_s);
                got.push(r);
                outcome_line = o.line();
            } else {
                let o = run_zenoh(&plain_args, &params, &episode)?;
                plain.push(o.wall_s);
            }
        }
        eprintln!(
            "pair {}/{}: plain {:.2} s, viewed {:.2} s",
            pair + 1,
            args.pairs,
            plain[pair],
            viewed[pair]
        );
    }
    let ratios: Vec<f64> = plain.iter().zip(&viewed).map(|(p, v)| v / p).collect();
    let interval = crate::stats::bootstrap(&ratios, 0);
    let mb: Vec<f64> = got.iter().map(|r| r.bytes as f64 / 1e6).collect();
    let msgs: Vec<f64> = got.iter().map(|r| r.messages as f64).collect();
    let report = format!(
        "cmar bench view: {} with {} (seed {}), zenoh executor, {} pairs in alternating order; \
         the viewer at its default limit, {} Hz on the camera, grid, scene-redraw and path channels\n\
         last viewed run: {}\n\
         wall time, plain:  median {:.3} s (min {:.3}, max {:.3})\n\
         wall time, viewed: median {:.3} s (min {:.3}, max {:.3})\n\
         viewed / plain, paired: median {:.3} ({:+.1} %), mean {:.3} (95 % bootstrap interval {:.3} to {:.3}), min {:.3}, max {:.3}\n\
         the client, per viewed run: {} channels subscribed, median {:.0} messages, {:.1} MB\n\
         machine: {} cores\n",
        args.target,
        args.planner,
        args.seed,
        args.pairs,
        cmar_harness::view::DEFAULT_MAX_RATE,
        outcome_line,
        median(&plain),
        min(&plain),
        max(&plain),
        median(&viewed),
        min(&viewed),
        max(&viewed),
        median(&ratios),
        100.0 * (median(&ratios) - 1.0),
        crate::stats::mean(&ratios),
        interval.0,
        interval.1,
        min(&ratios),
        max(&ratios),
        got.first().map_or(0, |r| r.channels),
        median(&msgs),
        median(&mb),
        std::thread::available_parallelism().map_or(0, |n| n.get()),
    );
    print!("{report}");
    if let Some(path) = &args.out {
        std::fs::write(path, &report).with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(|a, b| a.total_cmp(b));
    let n = s.len();
    if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    }
}

fn min(v: &[f64]) -> f64 {
    v.iter().copied().fold(f64::INFINITY, f64::min)
}

fn max(v: &[f64]) -> f64 {
    v.iter().copied().fold(f64::NEG_INFINITY, f64::max)
}

/// A Foxglove client on a thread of its own: connects (retrying until the viewer is up),
/// subscribes to every advertised channel, and reads until `stop`.
fn spawn_client(port: u16, stop: Arc<AtomicBool>) -> JoinHandle<Result<Received>> {
    std::thread::spawn(move || {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()?;
        rt.block_on(client(port, stop))
    })
}

async fn client(port: u16, stop: Arc<AtomicBool>) -> Result<Received> {
    let deadline = Instant::now() + Duration::from_secs(30);
    let mut ws = loop {
        let mut request = format!("ws://127.0.0.1:{port}").into_client_request()?;
        request
            .headers_mut()
            .insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse()?);
        match tokio_tungstenite::connect_async(request).await {
            Ok((ws, _)) => break ws,
            Err(e) if Instant::now() > deadline => {
                bail!("connecting to the viewer on port {port}: {e}")
            }
            Err(_) => tokio::time::sleep(Duration::from_millis(20)).await,
        }
    };
    let mut got = Received::default();
    let mut subscribed = false;
    let mut channels = Vec::new();
    while !stop.load(Ordering::SeqCst) {
        let next = tokio::time::timeout(Duration::from_millis(100), ws.next()).await;
        let Ok(next) = next else {
            if !subscribed && !channels.is_empty() {
                // Every channel is advertised at once when the viewer starts.
                let subs: Vec<_> = channels
                    .iter()
                    .enumerate()
                    .map(|(i, id)| serde_json::json!({"id": i + 1, "channelId": id}))
                    .collect();
                let msg = serde_json::json!({"op": "subscribe", "subscriptions": subs});
                ws.send(Message::text(msg.to_string())).await?;
                got.channels = channels.len();
                subscribed = true;
            }
            continue;
        };
        match next {
            Some(Ok(Message::Text(t))) => {
                let v: serde_json::Value = serde_json::from_str(t.as_str())?;
                if v["op"] == "advertise" {
                    for ch in v["channels"].as_array().into_iter().flatten() {
                        if let Some(id) = ch["id"].as_u64() {
                            channels.push(id);
                        }
                    }
                }
            }
            Some(Ok(Message::Binary(b))) if b.first() == Some(&1) => {
                got.messages += 1;
                got.bytes += b.len() as u64;
            }
            Some(Ok(_)) => {}
            Some(Err(e)) => bail!("reading from the viewer: {e}"),
            None => break,
        }
    }
    let _ = ws.close(None).await;
    Ok(got)
}
