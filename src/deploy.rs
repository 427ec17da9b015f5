//! `cmar router`, `cmar peer` and `cmar up`: deploying a graph over zenoh, one session per
//! node, with clean shutdown on SIGINT/SIGTERM.

use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Result};
use cmar_runtime::{run_node, Clock, Observer, RunOptions};
use zenoh::Wait;

use cmar_harness::graphs::{self, DiagArgs, GraphKind};
use cmar_harness::net::{edge_config, load_params, open_router, peer_config, shutdown_flag};
use cmar_harness::NetArgs;

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum ClockArg {
    /// The bridge's simulated clock: reproducible, every edge waited for.
    Simulated,
    /// Wall-clock ticks (hardware): feedback edges are not waited for.
    Wall,
}

impl From<ClockArg> for Clock {
    fn from(c: ClockArg) -> Self {
        match c {
            ClockArg::Simulated => Clock::Simulated,
            ClockArg::Wall => Clock::WallClock,
        }
    }
}

#[derive(clap::Args, Debug)]
pub struct PeerArgs {
    /// The node to run, or `llm-gateway` (the edge peer serving `cmar/llm/<name>/chat`).
    pub node: String,
    /// Gateway name of `llm-gateway` (default: commonsense.gateway_name).
    #[arg(long)]
    pub name: Option<String>,
    /// The graph the node belongs to.
    #[arg(long, value_enum, default_value = "diag")]
    pub graph: GraphKind,
    /// The method the robot graph's `reasoning` node runs (as `cmar episode --planner`).
    #[arg(long, default_value = "cmar")]
    pub planner: String,
    #[arg(long, value_enum, default_value = "simulated")]
    pub clock: ClockArg,
    #[command(flatten)]
    pub net: NetArgs,
    #[command(flatten)]
    pub diag: DiagArgs,
}

#[derive(clap::Args, Debug)]
pub struct UpArgs {
    /// `robot` runs one search episode with every node in its own session (the episode
    /// options below); `diag` runs the diagnostic pulse pipeline.
    #[arg(long, value_enum, default_value = "robot")]
    pub graph: GraphKind,
    #[arg(long, value_enum, default_value = "simulated")]
    pub clock: ClockArg,
    /// Give up after this many seconds (diag).
    #[arg(long, default_value_t = 120.0)]
    pub timeout: f64,
    #[command(flatten)]
    pub diag: DiagArgs,
    #[command(flatten)]
    pub episode: cmar_harness::episode::EpisodeArgs,
    #[command(flatten)]
    pub bridge: cmar_harness::pybullet::BridgeArgs,
    #[command(flatten)]
    pub hardware: cmar_harness::hardware::HardwareArgs,
}

#[derive(clap::Args, Debug)]
pub struct EstopArgs {
    /// The robot whose bridge is stopped (the <robot> chunk of its keys).
    #[arg(long, default_value = "fetch")]
    pub robot: String,
    /// Release the e-stop instead of engaging it.
    #[arg(long)]
    pub release: bool,
    /// Who or why, shown in the bridge's safety status.
    #[arg(long, default_value = "operator")]
    pub reason: String,
    #[command(flatten)]
    pub net: NetArgs,
}

pub fn estop(args: &EstopArgs) -> Result<()> {
    cmar_harness::hardware::estop(&args.net, &args.robot, args.release, &args.reason)
}

pub fn router(net: &NetArgs) -> Result<()> {
    let stop = shutdown_flag()?;
    let session = open_router(net)?;
    eprintln!("cmar router {} up", session.zid());
    while !stop.load(Ordering::SeqCst) {
        std::thread::sleep(Duration::from_millis(50));
    }
    session
        .close()
        .wait()
        .map_err(|e| anyhow!("closing the router: {e}"))?;
    eprintln!("cmar router down");
    Ok(())
}

pub fn peer(args: &PeerArgs) -> Result<()> {
    if args.node == "llm-gateway" {
        return cmar_harness::llm_gateway::serve(&args.net, args.name.as_deref());
    }
    let params = load_params(&args.net.params)?;
    let stop = shutdown_flag()?;
    // Every node runs with the method's parameters (its room segmentation); only the
    // planner node needs the method itself, and its reasoner.
    let params = graphs::params_for(&args.planner, &params);
    let planner = if args.node == "reasoning" {
        args.planner.as_str()
    } else {
        "greedy"
    };
    let (keys, nodes) = graphs::build(args.graph, &params, &args.diag, planner, &args.net)?;
    let (graph, names) = graphs::graph_of(&keys, &nodes)?;
    let node = nodes
        .into_iter()
        .find(|n| n.spec().name == args.node)
        .ok_or_else(|| {
            anyhow!(
                "no node `{}` in this graph (nodes: {})",
                args.node,
                names.join(", ")
            )
        })?;
    let options = RunOptions {
        clock: args.clock.into(),
        ..RunOptions::default()
    };
    let handle = run_node(node, graph, keys, peer_config(&args.net)?, options, stop)?;
    let report = handle.join()?;
    eprintln!(
        "cmar peer {}: {} ticks, {} payloads dropped, {} node errors",
        report.node, report.ticks, report.dropped_payloads, report.node_errors
    );
    Ok(())
}

pub fn up(args: &UpArgs) -> Result<()> {
    if args.bridge.bridge == cmar_harness::pybullet::BridgeKind::FetchRos1 {
        let e = &args.episode;
        return cmar_harness::hardware::run(&e.net, &args.hardware, &e.target, &e.planner);
    }
    if args.bridge.bridge == cmar_harness::pybullet::BridgeKind::Pybullet {
        return cmar_harness::pybullet::run(&args.episode, &args.bridge);
    }
    if args.graph == GraphKind::Robot {
        return cmar_harness::episode::run_with(
            &args.episode,
            cmar_harness::episode::Executor::Zenoh,
        );
    }
    let net = &args.episode.net;
    let params = load_params(&net.params)?;
    let stop = shutdown_flag()?;
    let _router = open_router(net)?;
    let (keys, nodes) = graphs::build(args.graph, &params, &args.diag, "greedy", net)?;
    let (graph, _) = graphs::graph_of(&keys, &nodes)?;
    let observer = Observer::open(edge_config(net)?, keys.clone(), "console")?;
    let (_sub, relayed) = observer.subscribe(&keys.diag("relay")?)?;
    let options = RunOptions {
        clock: args.clock.into(),
        ..RunOptions::default()
    };
    let handles = graphs::start_all(nodes, &graph, &keys, net, &options, &stop)?;
    let started = Instant::now();
    let deadline = started + Duration::from_secs_f64(args.timeout);
    let mut count = 0u64;
    while !stop.load(Ordering::SeqCst) && Instant::now() < deadline {
        while relayed.try_recv().is_ok() {
            count += 1;
        }
        if args.diag.count > 0 && count >= args.diag.count {
            break;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let elapsed = started.elapsed().as_secs_f64();
    stop.store(true, Ordering::SeqCst);
    let mut dropped = 0;
    for h in handles {
        dropped += h.join()?.dropped_payloads;
    }
    println!(
        "diag: {count} pulses relayed in {elapsed:.2} s ({:.0}/s), {dropped} payloads dropped",
        count as f64 / elapsed.max(1e-9)
    );
    if args.diag.count > 0 && count < args.diag.count {
        bail!("only {count} of {} pulses came through", args.diag.count);
    }
    Ok(())
}
