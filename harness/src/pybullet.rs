//! `cmar up --bridge pybullet`: one episode with the pybullet Fetch bridge
//! (`sim_bridge/pybullet`) in place of the headless sim. The Rust robot nodes run as in
//! `cmar episode --executor zenoh` (each in its own session, through an in-process
//! router), without the headless `SimNode`; the Python bridge runs as a separate process
//! connected to the same router, as the graph node `sim`, and the supervisor of
//! `episode.rs` resets it, watches liveliness and reads the metrics.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};
use cmar_msgs::Keys;
use cmar_node::{Graph, Params};
use cmar_runtime::RunOptions;
use cmar_sim::{Episode, NODE_NAME};

use crate::episode::{EpisodeArgs, Outcome};
use crate::graphs;
use crate::net::NetArgs;

/// Which simulator plays the bridge.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum BridgeKind {
    /// No episode: `cmar up` runs the graph as configured (the headless sim inside it).
    Headless,
    /// The pybullet Fetch bridge as a separate Python process.
    Pybullet,
    /// The hardware bridge: the Fetch's ROS 1 topics at `--ros-master` (docs/hardware.md).
    FetchRos1,
}

/// Bridge options of `cmar up` (flattened into its arguments next to the episode's).
#[derive(clap::Args, Clone, Debug)]
pub struct BridgeArgs {
    /// The simulator behind the robot's keys: the headless sim inside the graph, or the
    /// pybullet Fetch bridge as a separate Python process.
    #[arg(long, value_enum, default_value = "headless")]
    pub bridge: BridgeKind,
    /// Open the pybullet window (needs a display).
    #[arg(long)]
    pub gui: bool,
    /// The Python of the venv made by scripts/setup.sh (default: $CMAR_VENV/bin/python or
    /// .venv/bin/python).
    #[arg(long)]
    pub python: Option<PathBuf>,
    /// The bridge's Python package directory.
    #[arg(long, default_value = "sim_bridge/pybullet")]
    pub bridge_dir: PathBuf,
}

/// The bridge process; killed (after a SIGTERM grace period) when dropped.
struct BridgeProcess(Child);

impl BridgeProcess {
    /// Asks the bridge to stop (SIGTERM) and waits up to `grace`, then kills it.
    fn shut_down(&mut self, grace: Duration) {
        if matches!(self.0.try_wait(), Ok(Some(_))) {
            return;
        }
        let _ = Command::new("kill")
            .args(["-TERM", &self.0.id().to_string()])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status();
        let deadline = Instant::now() + grace;
        while Instant::now() < deadline {
            if matches!(self.0.try_wait(), Ok(Some(_))) {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

impl Drop for BridgeProcess {
    fn drop(&mut self) {
        self.shut_down(Duration::from_secs(3));
    }
}

fn python(args: &BridgeArgs) -> PathBuf {
    args.python.clone().unwrap_or_else(venv_python)
}

/// The Python of the venv `scripts/setup.sh` makes: `$CMAR_VENV/bin/python`, else
/// `.venv/bin/python` (relative to the repo root the commands run from).
pub fn venv_python() -> PathBuf {
    std::env::var_os("CMAR_VENV")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(".venv"))
        .join("bin/python")
}

/// The bridge's neighbours in `graph`: who feeds it, whom it feeds, every member.
struct Neighbours {
    upstreams: Vec<String>,
    consumers: Vec<String>,
    members: Vec<String>,
}

fn neighbours(graph: &Graph) -> Result<Neighbours> {
    let me = graph
        .index_of(NODE_NAME)
        .ok_or_else(|| anyhow!("the robot graph has no `{NODE_NAME}` node"))?;
    let name = |i: usize| graph.spec(i).name.clone();
    Ok(Neighbours {
        upstreams: graph.upstreams(me).iter().map(|u| name(u.node)).collect(),
        consumers: (0..graph.len())
            .filter(|&c| graph.upstreams(c).iter().any(|u| u.node == me))
            .map(name)
            .collect(),
        members: (0..graph.len()).map(name).collect(),
    })
}

fn spawn_bridge(
    args: &BridgeArgs,
    net: &NetArgs,
    endpoint: &str,
    n: &Neighbours,
) -> Result<BridgeProcess> {
    let python = python(args);
    if !python.exists() {
        bail!(
            "{} not found: run scripts/setup.sh to create the venv with pybullet",
            python.display()
        );
    }
    let dir = std::fs::canonicalize(&args.bridge_dir)
        .with_context(|| format!("the bridge package at {}", args.bridge_dir.display()))?;
    let mut cmd = Command::new(&python);
    cmd.arg("-m")
        .arg("cmar_pybullet")
        .arg("--params")
        .arg(&net.params)
        .arg("--zenoh-config")
        .arg(net.zenoh_dir.join("robot-peer.json5"))
        .arg("--endpoint")
        .arg(endpoint)
        .arg("--upstreams")
        .arg(n.upstreams.join(","))
        .arg("--consumers")
        .arg(n.consumers.join(","))
        .arg("--members")
        .arg(n.members.join(","))
        .env(
            "PYTHONPATH",
            join_path(&dir, std::env::var_os("PYTHONPATH")),
        )
        .stdin(Stdio::null())
        // pybullet prints its C-level loader warnings on stdout: keep ours clean.
        .stdout(Stdio::null())
        .stderr(Stdio::inherit());
    if args.gui {
        cmd.arg("--gui");
    }
    let child = cmd
        .spawn()
        .with_context(|| format!("starting the pybullet bridge with {}", python.display()))?;
    Ok(BridgeProcess(child))
}

fn join_path(first: &Path, rest: Option<std::ffi::OsString>) -> std::ffi::OsString {
    let mut out = first.as_os_str().to_owned();
    if let Some(rest) = rest.filter(|r| !r.is_empty()) {
        out.push(":");
        out.push(rest);
    }
    out
}

/// Runs `episode` with the pybullet bridge and returns the paper's metrics, as
/// `episode::run_zenoh` does with the headless sim. The bridge process's id is reported
/// through `on_spawn` (a fault test kills it mid-episode).
pub fn run_pybullet(
    args: &EpisodeArgs,
    bridge_args: &BridgeArgs,
    params: &Params,
    episode: &Episode,
    on_spawn: &mut dyn FnMut(u32),
) -> Result<Outcome> {
    let started = Instant::now();
    let mut net = args.net.clone();
    if net.endpoint.is_none() {
        net.endpoint = Some(format!("tcp/127.0.0.1:{}", crate::net::free_port()?));
    }
    let endpoint = net.endpoint.clone().unwrap_or_default();
    let _router = crate::net::open_router(&net)?;
    let keys = Keys::new(&params.robot.id)?;
    // The whole robot graph, the sim included, so every node knows who feeds whom; the
    // headless SimNode itself is not run: the Python process is `sim`.
    let nodes = graphs::robot_nodes(
        &keys,
        params,
        None,
        &args.planner,
        graphs::reasoner_for(&args.planner, params, Some(&args.net))?,
    )?;
    let (graph, names) = graphs::graph_of(&keys, &nodes)?;
    let mut bridge = spawn_bridge(bridge_args, &net, &endpoint, &neighbours(&graph)?)?;
    on_spawn(bridge.0.id());
    let stop = Arc::new(AtomicBool::new(false));
    let nodes = nodes
        .into_iter()
        .filter(|n| n.spec().name != NODE_NAME)
        .collect();
    let handles = graphs::start_all(nodes, &graph, &keys, &net, &RunOptions::default(), &stop)?;
    let result = crate::episode::supervise(&net, &keys, &names, episode, params, started);
    stop.store(true, Ordering::SeqCst);
    for h in handles {
        h.join()?;
    }
    bridge.shut_down(Duration::from_secs(5));
    result
}

/// `cmar up --bridge pybullet ...`: draws or loads the episode, runs it with the pybullet
/// bridge and prints its metrics like `cmar episode`.
pub fn run(args: &EpisodeArgs, bridge_args: &BridgeArgs) -> Result<()> {
    let params = crate::net::load_params(&args.net.params)?;
    let episode = crate::episode::load_episode(args, &params)?;
    let outcome = run_pybullet(args, bridge_args, &params, &episode, &mut |_| {})?;
    if args.json {
        println!("{}", serde_json::to_string(&outcome)?);
    } else {
        println!(
            "{} {} from ({:.2}, {:.2}) with {} over the pybullet bridge",
            episode.scene.name,
            crate::episode::asked(&episode),
            episode.start.x,
            episode.start.y,
            args.planner
        );
        println!("{}", outcome.line());
    }
    Ok(())
}
