//! `cmar memory show|clear`: the operator's view of the robot's memory store. `show`
//! asks the running deployment (from either machine) or, with `--offline`, reads the
//! robot's file; `clear` discards the file, or one node's memory in it, on the robot
//! with the deployment stopped (a running store holds the file's lock).

use std::time::{Duration, SystemTime, UNIX_EPOCH};

use anyhow::{anyhow, bail, Result};
use cmar_mapping::MapMemory;
use cmar_msgs::{Keys, NodeMemory};
use cmar_perception::ObjectMemory;
use cmar_reasoning::node::PlannerMemory;
use cmar_runtime::memory::node_memory;
use zenoh::Wait;

use crate::deploy_config::DeployFile;
use crate::memory_store::MemoryStore;
use crate::operator::DeployTarget;

#[derive(clap::Subcommand, Debug)]
pub enum MemoryCommand {
    /// What the robot keeps, node by node: asked of the running deployment, or read
    /// from the robot's file with --offline.
    #[command(after_help = "Example: cmar memory show --config config/deploy/fetch.toml")]
    Show(ShowArgs),
    /// Forget what the robot learnt (all of it, or one node's with --node): on the
    /// robot, with `cmar deploy robot` stopped.
    #[command(after_help = "Example: cmar memory clear --config config/deploy/fetch.toml")]
    Clear(ClearArgs),
}

#[derive(clap::Args, Clone, Debug)]
pub struct ShowArgs {
    /// Read the file named by the deployment's robot.memory instead of asking the
    /// running deployment (on the robot, with it stopped).
    #[arg(long)]
    pub offline: bool,
    #[command(flatten)]
    pub deploy: DeployTarget,
}

#[derive(clap::Args, Clone, Debug)]
pub struct ClearArgs {
    /// Forget only this node's memory (reasoning, perception, mapping).
    #[arg(long)]
    pub node: Option<String>,
    #[command(flatten)]
    pub file: DeployFile,
}

pub fn run(cmd: &MemoryCommand) -> Result<()> {
    match cmd {
        MemoryCommand::Show(args) => show(args),
        MemoryCommand::Clear(args) => clear(args),
    }
}

fn show(args: &ShowArgs) -> Result<()> {
    let (cfg, net) = args.deploy.open()?;
    let params = crate::net::load_params(&cfg.params)?;
    let keys = Keys::new(&params.robot.id)?;
    let (from, memories) = if args.offline {
        let store = MemoryStore::open(&cfg.robot.memory)?;
        (store.path().display().to_string(), store.all()?)
    } else {
        let endpoint = net.endpoint.clone().unwrap_or_default();
        (endpoint, ask(&net, &keys)?)
    };
    println!("memory of {} ({from}):", params.robot.id);
    if memories.is_empty() {
        println!("  nothing saved");
    }
    let now_ms = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as u64);
    for m in &memories {
        let age = now_ms.saturating_sub(m.saved_unix_ms) as f64 / 1000.0;
        println!(
            "  {:<12} v{} {:>9} bytes, saved {age:.0} s ago: {}",
            m.node,
            m.version,
            m.bytes.len(),
            describe(m)
        );
    }
    Ok(())
}

/// Every node's memory, asked of the store serving the deployment.
fn ask(net: &crate::net::NetArgs, keys: &Keys) -> Result<Vec<NodeMemory>> {
    let session = zenoh::open(crate::net::edge_config(net)?)
        .wait()
        .map_err(|e| anyhow!("opening a zenoh session: {e}"))?;
    let replies = session
        .get(keys.memory_all())
        .timeout(Duration::from_secs(5))
        .wait()
        .map_err(|e| anyhow!("asking {}: {e}", keys.memory_all()))?;
    let mut memories = Vec::new();
    let mut answered = false;
    while let Ok(reply) = replies.recv() {
        answered = true;
        let sample = reply.result().map_err(|e| {
            anyhow!(
                "the memory store: {}",
                String::from_utf8_lossy(&e.payload().to_bytes())
            )
        })?;
        memories.push(node_memory(sample).map_err(|e| anyhow!("the memory store: {e}"))?);
    }
    let _ = session.close().wait();
    if !answered {
        bail!(
            "no memory store answered on {} (is cmar deploy robot running? --offline reads \
             its file)",
            keys.memory_all()
        );
    }
    memories.sort_by(|a, b| a.node.cmp(&b.node));
    Ok(memories)
}

/// What a node's memory holds, read by the node's own decoder.
pub fn describe(m: &NodeMemory) -> String {
    let read = match m.node.as_str() {
        "reasoning" => PlannerMemory::decode(m.version, &m.bytes).map(|p| p.summary()),
        "perception" => ObjectMemory::decode(m.version, &m.bytes).map(|o| o.summary()),
        "mapping" => MapMemory::decode(m.version, &m.bytes).map(|g| g.summary()),
        _ => Ok(String::from("(no reader for this node)")),
    };
    read.unwrap_or_else(|e| format!("UNREADABLE: {e}"))
}

fn clear(args: &ClearArgs) -> Result<()> {
    let cfg = args.file.load()?;
    let path = &cfg.robot.memory;
    match &args.node {
        Some(node) => {
            let store = MemoryStore::open(path)?;
            if store.forget(node)? {
                println!("forgot the memory of {node} in {}", path.display());
            } else {
                println!("{} holds no memory of {node}", path.display());
            }
        }
        None => {
            if MemoryStore::discard(path)? {
                println!("discarded {}", path.display());
            } else {
                println!("{} holds nothing", path.display());
            }
        }
    }
    Ok(())
}
