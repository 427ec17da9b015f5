//! `cmar deploy robot|laptop`: the two machines of a deployment, from one deployment file
//! (`deploy_config`). The robot runs the router (TLS, access control), the hardware
//! bridge on its ROS master, perception, mapping and actuation; the laptop runs the
//! planner (and optionally the LLM gateway) as a client of the robot's router. Both
//! build the same graph, so each knows who feeds whom; each runs only its own nodes,
//! every node in its own zenoh session by the wall clock, until SIGINT/SIGTERM or until
//! one of its nodes stops. The robot's safety does not depend on the laptop: actuation
//! and the bridge stop the base when their inputs go stale.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use anyhow::{anyhow, bail, Result};
use cmar_fetch_ros1::{FetchRos1Config, FetchRos1Node, Shell};
use cmar_msgs::Keys;
use cmar_node::{Ctx, Input, Node, NodeError, NodeSpec, Params};
use cmar_runtime::{Clock, NodeHandle, RunOptions};
use zenoh::Wait;

use crate::deploy_config::{DeployConfig, DeployFile};
use crate::graphs;
use crate::memory_store::{self, MemoryStore};
use crate::secure::{GATEWAY, LAPTOP, ROBOT};

/// The node that runs the planner, on the laptop.
const REASONING: &str = "reasoning";

#[derive(clap::Subcommand, Debug)]
pub enum DeployCommand {
    /// On the robot: the router, the hardware bridge and every node but the planner.
    #[command(after_help = "Example: cmar deploy robot --config config/deploy/fetch.toml")]
    Robot(DeployFile),
    /// On the robot, as its own service: only the router (TLS, access control), for a
    /// file with `robot.separate_router = true`.
    #[command(after_help = "Example: cmar deploy router --config config/deploy/fetch.toml")]
    Router(DeployFile),
    /// On the laptop: the planner (and the LLM gateway when the file says so).
    #[command(after_help = "Example: cmar deploy laptop --config config/deploy/fetch.toml")]
    Laptop(DeployFile),
}

pub fn run(cmd: &DeployCommand) -> Result<()> {
    match cmd {
        DeployCommand::Robot(file) => robot(&file.load()?),
        DeployCommand::Router(file) => router(&file.load()?),
        DeployCommand::Laptop(file) => laptop(&file.load()?),
    }
}

/// Stands in for a node that runs on the other machine: its place in the graph, nothing
/// else (never started).
struct Elsewhere(NodeSpec);

impl Node for Elsewhere {
    fn spec(&self) -> NodeSpec {
        self.0.clone()
    }
    fn on_input(&mut self, _: &Input, _: &mut Ctx<'_>) -> Result<(), NodeError> {
        Ok(())
    }
    fn on_tick(&mut self, _: &mut Ctx<'_>) -> Result<(), NodeError> {
        Ok(())
    }
}

/// The deployment's graph behind `bridge`, the planner node running `planner` with
/// `reasoner` (the robot, which never runs it, builds it with greedy: same place).
fn deployment_nodes(
    keys: &Keys,
    params: &Params,
    method: &str,
    bridge: Box<dyn Node>,
    planner: &str,
    reasoner: Option<Arc<dyn cmar_commonsense::Reasoner>>,
    grounding: Option<Arc<dyn cmar_commonsense::Reasoner>>,
) -> Result<Vec<Box<dyn Node>>> {
    // The method's own parameters (its room segmentation) hold on both machines.
    let params = graphs::params_for(method, params);
    graphs::robot_nodes_behind(keys, &params, bridge, planner, reasoner, grounding)
}

/// The names of the deployment's nodes, in rank order.
pub fn graph_names(params: &Params, method: &str) -> Result<Vec<String>> {
    let keys = Keys::new(&params.robot.id)?;
    let bridge = Box::new(Elsewhere(FetchRos1Node::spec_for(&keys)));
    let nodes = deployment_nodes(&keys, params, method, bridge, "greedy", None, None)?;
    Ok(graphs::graph_of(&keys, &nodes)?.1)
}

/// How often a deployed node saves its memory when it changed.
const SAVE_MEMORY_EVERY: Duration = Duration::from_millis(500);

fn wall_clock() -> RunOptions {
    RunOptions {
        clock: Clock::WallClock,
        memory_every: Some(SAVE_MEMORY_EVERY),
        ..RunOptions::default()
    }
}

/// Waits for SIGINT/SIGTERM or for a node to stop by itself (an error: its thread ended
/// with the machine still up); then stops and joins every node.
fn supervise(handles: Vec<NodeHandle>, stop: &AtomicBool, role: &str) -> Result<()> {
    let mut died = None;
    while !stop.load(Ordering::SeqCst) && died.is_none() {
        died = handles
            .iter()
            .find(|h| h.is_finished())
            .map(|h| h.name.clone());
        std::thread::sleep(Duration::from_millis(100));
    }
    stop.store(true, Ordering::SeqCst);
    let mut errors = Vec::new();
    for h in handles {
        let name = h.name.clone();
        match h.join() {
            Ok(r) => eprintln!(
                "cmar deploy {role}: {name}: {} ticks, {} payloads dropped, {} node errors",
                r.ticks, r.dropped_payloads, r.node_errors
            ),
            Err(e) => errors.push(format!("{name}: {e:#}")),
        }
    }
    if let Some(name) = died {
        bail!(
            "node {name} stopped by itself; every node of this machine was stopped{}",
            if errors.is_empty() {
                String::new()
            } else {
                format!(" ({})", errors.join("; "))
            }
        );
    }
    if !errors.is_empty() {
        bail!("{}", errors.join("; "));
    }
    Ok(())
}

/// The robot's machine: its router on `robot.listen`, the hardware bridge, perception,
/// mapping and actuation, as identity `robot`.
pub fn robot(cfg: &DeployConfig) -> Result<()> {
    let params = crate::net::load_params(&cfg.params)?;
    // First: a store this build cannot read stops the robot before anything moves.
    let store = Arc::new(MemoryStore::open(&cfg.robot.memory)?);
    let mut config = FetchRos1Config::load(&cfg.robot.robot_config)?;
    if let Some(master) = &cfg.robot.ros_master {
        config.ros.master = master.clone();
    }
    let stop = crate::net::shutdown_flag()?;
    let router = if cfg.robot.separate_router {
        eprintln!(
            "cmar deploy robot: the router runs on its own (cmar deploy router) on {}",
            cfg.robot.listen
        );
        None
    } else {
        Some(open_router(cfg, "robot")?)
    };
    let net = cfg.net(&cfg.robot_local_endpoint(), ROBOT);
    let keys = Keys::new(&params.robot.id)?;
    let store_session = zenoh::open(crate::net::peer_config(&net)?)
        .wait()
        .map_err(|e| anyhow!("opening the memory store's session: {e}"))?;
    let served = memory_store::serve(&store_session, &keys, store.clone())?;
    eprintln!(
        "cmar deploy robot: memory store {} ({} nodes' memory kept)",
        store.path().display(),
        store.all()?.len()
    );
    let (mut shell, link) = Shell::start(config.clone())?;
    eprintln!(
        "cmar deploy robot: bridge joined the ROS master at {} as /{}",
        config.ros.master, config.ros.node_name
    );
    let bridge = Box::new(FetchRos1Node::new(&params.robot.id, link)?);
    let nodes = deployment_nodes(&keys, &params, &cfg.planner, bridge, "greedy", None, None)?;
    let (graph, _) = graphs::graph_of(&keys, &nodes)?;
    let mine: Vec<_> = nodes
        .into_iter()
        .filter(|n| n.spec().name != REASONING)
        .collect();
    let names: Vec<_> = mine.iter().map(|n| n.spec().name).collect();
    let handles = graphs::start_all(mine, &graph, &keys, &net, &wall_clock(), &stop)?;
    eprintln!(
        "cmar deploy robot: {} up; the planner runs on the laptop",
        names.join(", ")
    );
    let result = supervise(handles, &stop, "robot");
    shell.stop();
    eprintln!("cmar deploy robot: {}", shell.counters.summary());
    // The nodes have saved their last memory; then the store goes.
    std::thread::sleep(Duration::from_millis(200));
    drop(served);
    let _ = store_session.close().wait();
    if let Some(router) = router {
        router
            .close()
            .wait()
            .map_err(|e| anyhow!("closing the router: {e}"))?;
    }
    result
}

/// The robot's router on `robot.listen` (TLS, mutual authentication and the access
/// rules when the file has certificates); `role` names the command in what it prints.
fn open_router(cfg: &DeployConfig, role: &str) -> Result<zenoh::Session> {
    let router = crate::net::open_router(&cfg.net(&cfg.robot.listen, ROBOT))?;
    eprintln!(
        "cmar deploy {role}: router {} on {}{}",
        router.zid(),
        cfg.robot.listen,
        if cfg.certs.is_some() {
            " (TLS, mutual authentication, access control)"
        } else {
            ""
        }
    );
    Ok(router)
}

/// The robot's router alone, until SIGINT or SIGTERM.
pub fn router(cfg: &DeployConfig) -> Result<()> {
    let stop = crate::net::shutdown_flag()?;
    let router = open_router(cfg, "router")?;
    while !stop.load(std::sync::atomic::Ordering::SeqCst) {
        std::thread::sleep(Duration::from_millis(100));
    }
    router
        .close()
        .wait()
        .map_err(|e| anyhow!("closing the router: {e}"))
}

/// The laptop: the planner with the file's method, as identity `laptop`, connected to
/// `laptop.connect`; with `laptop.gateway` also the LLM gateway as identity `gateway`.
pub fn laptop(cfg: &DeployConfig) -> Result<()> {
    let params = graphs::params_for(&cfg.planner, &crate::net::load_params(&cfg.params)?);
    let stop = crate::net::shutdown_flag()?;
    let gateway = if cfg.laptop.gateway {
        let net = cfg.net(&cfg.laptop.connect, GATEWAY);
        let stop = stop.clone();
        Some(std::thread::spawn(move || {
            crate::llm_gateway::serve_until(&net, None, &stop)
        }))
    } else {
        None
    };
    let net = cfg.net(&cfg.laptop.connect, LAPTOP);
    let keys = Keys::new(&params.robot.id)?;
    let reasoner = graphs::reasoner_for(&cfg.planner, &params, Some(&net))?;
    // A task given as an instruction is grounded by a reasoner whatever the planner.
    let grounding = match &reasoner {
        Some(r) => r.clone(),
        None => graphs::build_reasoner(&params, Some(&net))?,
    };
    let bridge = Box::new(Elsewhere(FetchRos1Node::spec_for(&keys)));
    let nodes = deployment_nodes(
        &keys,
        &params,
        &cfg.planner,
        bridge,
        &cfg.planner,
        reasoner,
        Some(grounding),
    )?;
    let (graph, _) = graphs::graph_of(&keys, &nodes)?;
    let mine: Vec<_> = nodes
        .into_iter()
        .filter(|n| n.spec().name == REASONING)
        .collect();
    let handles = graphs::start_all(mine, &graph, &keys, &net, &wall_clock(), &stop)?;
    eprintln!(
        "cmar deploy laptop: {REASONING} ({}) up, connected to {}",
        cfg.planner, cfg.laptop.connect
    );
    let result = supervise(handles, &stop, "laptop");
    if let Some(g) = gateway {
        stop.store(true, Ordering::SeqCst);
        g.join()
            .map_err(|_| anyhow!("the LLM gateway thread panicked"))??;
    }
    result
}
