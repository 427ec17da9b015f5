//! The node graphs the binary knows, built from parameters: `diag` (pulse, relay, sink)
//! and, with the robot plugins, `robot`. Every process of a deployment builds the same
//! graph, so each knows who feeds whom.

use anyhow::{bail, Result};
use cmar_actuation::ActuationNode;
use cmar_mapping::MappingNode;
use cmar_msgs::Keys;
use cmar_node::diag::{Pace, Pulse, Relay, Sink};
use cmar_node::{Node, Params};
use cmar_perception::PerceptionNode;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use cmar_node::Graph;
use cmar_runtime::{run_node, NodeHandle, RunOptions};

use cmar_commonsense::{Prior, PriorReasoner, Reasoner};
use cmar_node::params::RoomSegmentation;
use cmar_reasoning::{needs_reasoner, planner_by_name, PlannerNode};
use cmar_sim::{Episode, SimNode};

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum GraphKind {
    /// Diagnostic pipeline: pulse -> relay -> sink -> (echo) pulse.
    Diag,
    /// The robot: headless sim bridge, perception, mapping, reasoning, actuation.
    Robot,
}

/// Options of the diagnostic graph.
#[derive(clap::Args, Clone, Debug)]
pub struct DiagArgs {
    /// Pulses per second (0: as fast as the loop closes, simulated time).
    #[arg(long, default_value_t = 0.0)]
    pub rate: f64,
    /// Pulse payload size in bytes.
    #[arg(long, default_value_t = 64)]
    pub size: usize,
    /// Stop after this many pulses (0: run until stopped).
    #[arg(long, default_value_t = 0)]
    pub count: u64,
}

pub fn diag_nodes(keys: &Keys, args: &DiagArgs) -> Vec<Box<dyn Node>> {
    let pace = if args.rate > 0.0 {
        Pace::Every(std::time::Duration::from_secs_f64(1.0 / args.rate))
    } else {
        Pace::Lockstep
    };
    let limit = (args.count > 0).then_some(args.count);
    vec![
        Box::new(Pulse::new(keys.clone(), args.size, pace, limit, true)),
        Box::new(Relay::new(keys.clone())),
        Box::new(Sink::new(keys.clone())),
    ]
}

/// The robot graph in rank order. The bridge comes first (it owns the clock), then the
/// nodes in the order data flows through them within a tick.
/// The Reasoner of `commonsense.backend` when `planner` needs one. The gateway backend
/// reaches the edge peer through `net` (the robot-peer zenoh config).
pub fn reasoner_for(
    planner: &str,
    params: &Params,
    net: Option<&crate::net::NetArgs>,
) -> Result<Option<Arc<dyn Reasoner>>> {
    if !needs_reasoner(planner) {
        return Ok(None);
    }
    build_reasoner(params, net).map(Some)
}

/// The Reasoner of `commonsense.backend`, whatever the planner.
pub fn build_reasoner(
    params: &Params,
    net: Option<&crate::net::NetArgs>,
) -> Result<Arc<dyn Reasoner>> {
    let reasoner = backend_reasoner(params, net)?;
    let delay = params.commonsense.round_trip_s;
    Ok(if delay > 0.0 {
        Arc::new(cmar_commonsense::DelayedReasoner::new(
            reasoner,
            std::time::Duration::from_secs_f64(delay),
        ))
    } else {
        reasoner
    })
}

fn backend_reasoner(
    params: &Params,
    net: Option<&crate::net::NetArgs>,
) -> Result<Arc<dyn Reasoner>> {
    let cfg = &params.commonsense;
    let prior: Prior = cfg.prior.parse()?;
    if prior != Prior::Embedded {
        // The prior is the embedded backend's placement knowledge; an LLM has its own.
        if cfg.backend != "embedded" {
            bail!(
                "commonsense.prior = {prior} needs commonsense.backend = embedded (it is {})",
                cfg.backend
            );
        }
        let embedded = cmar_commonsense::load_embedded(cfg)?;
        let world = Arc::new(crate::world_prior::WorldPrior::procthor()?);
        return Ok(Arc::new(PriorReasoner::new(embedded, world, prior)));
    }
    let gateway = match (cfg.backend.as_str(), net) {
        ("gateway", Some(net)) => Some(crate::llm_gateway::robot_client(net, params)?),
        _ => None,
    };
    Ok(cmar_commonsense::from_params(cfg, gateway)?)
}

/// The parameters a method runs with: MoMa-LLM w/ Hydra maps with constriction-based
/// room segmentation; every other method with the configured one.
pub fn params_for(planner: &str, params: &Params) -> Params {
    let mut p = params.clone();
    if planner == "moma-llm-hydra" {
        p.map.segmentation = RoomSegmentation::Constriction;
    }
    p
}

pub fn robot_nodes(
    keys: &Keys,
    params: &Params,
    episode: Option<Episode>,
    planner: &str,
    reasoner: Option<Arc<dyn Reasoner>>,
) -> Result<Vec<Box<dyn Node>>> {
    let params = &params_for(planner, params);
    let reasoner = match reasoner {
        Some(r) => Some(r),
        None => reasoner_for(planner, params, None)?,
    };
    // An instruction is grounded by a Reasoner whatever the planner (question (f)).
    let instruction = episode.as_ref().is_some_and(|e| e.instruction.is_some());
    let grounding = match &reasoner {
        Some(r) => Some(r.clone()),
        None if instruction => Some(build_reasoner(params, None)?),
        None => None,
    };
    let sim = match episode {
        Some(ep) => SimNode::with_episode(params.clone(), ep)?,
        None => SimNode::new(params.clone())?,
    };
    robot_nodes_behind(keys, params, Box::new(sim), planner, reasoner, grounding)
}

/// The robot graph behind any bridge (the headless sim, the hardware bridge): the bridge
/// first, then perception, mapping, the planner and actuation.
pub fn robot_nodes_behind(
    keys: &Keys,
    params: &Params,
    bridge: Box<dyn Node>,
    planner: &str,
    reasoner: Option<Arc<dyn Reasoner>>,
    grounding: Option<Arc<dyn Reasoner>>,
) -> Result<Vec<Box<dyn Node>>> {
    let params = &params_for(planner, params);
    Ok(vec![
        bridge,
        Box::new(PerceptionNode::new(keys, params)),
        Box::new(MappingNode::new(keys, params)),
        Box::new(planner_node(keys, params, planner, reasoner, grounding)?),
        Box::new(ActuationNode::new(keys.clone(), params)),
    ])
}

fn planner_node(
    keys: &Keys,
    params: &Params,
    planner: &str,
    reasoner: Option<Arc<dyn Reasoner>>,
    grounding: Option<Arc<dyn Reasoner>>,
) -> Result<PlannerNode> {
    let node = PlannerNode::new(
        keys.clone(),
        params,
        planner_by_name(planner, params, reasoner)?,
    );
    Ok(match grounding {
        Some(r) => node.with_grounding(r),
        None => node,
    })
}

/// The schedule of `nodes` (in rank order) and their names.
pub fn graph_of(keys: &Keys, nodes: &[Box<dyn Node>]) -> Result<(Arc<Graph>, Vec<String>)> {
    let graph = Graph::new(nodes.iter().map(|n| n.spec()).collect(), &keys.sim_all())?;
    let names = graph.specs().iter().map(|s| s.name.clone()).collect();
    Ok((Arc::new(graph), names))
}

/// Runs every node in its own zenoh session, downstream nodes first so that nothing a
/// source publishes is missed.
pub fn start_all(
    nodes: Vec<Box<dyn Node>>,
    graph: &Arc<Graph>,
    keys: &Keys,
    net: &crate::net::NetArgs,
    options: &RunOptions,
    stop: &Arc<AtomicBool>,
) -> Result<Vec<NodeHandle>> {
    let mut handles = Vec::new();
    for node in nodes.into_iter().rev() {
        let config = crate::net::node_config(net, &node.spec().name)?;
        handles.push(run_node(
            node,
            graph.clone(),
            keys.clone(),
            config,
            options.clone(),
            stop.clone(),
        )?);
    }
    Ok(handles)
}

/// The graph of `kind`; the robot graph's planner runs `planner`, its reasoner (if the
/// method needs one) reaching an LLM gateway through `net`.
pub fn build(
    kind: GraphKind,
    params: &Params,
    diag: &DiagArgs,
    planner: &str,
    net: &crate::net::NetArgs,
) -> Result<(Keys, Vec<Box<dyn Node>>)> {
    let keys = Keys::new(&params.robot.id)?;
    let nodes = match kind {
        GraphKind::Diag => diag_nodes(&keys, diag),
        GraphKind::Robot => {
            let reasoner = reasoner_for(planner, params, Some(net))?;
            robot_nodes(&keys, params, None, planner, reasoner)?
        }
    };
    Ok((keys, nodes))
}
