//! `cmar up --bridge fetch-ros1`: one search on whatever answers on the Fetch's ROS 1
//! topics (the robot in the lab, an emulator in the tests). The hardware bridge joins the
//! ROS master; it and the robot nodes run in their own zenoh sessions under the
//! wall-clock executor; a supervisor session sends the task and prints every status
//! until the search ends. There is no ground truth here: the result is what the planner
//! reports. `cmar estop` engages or releases the bridge's e-stop from any machine.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use anyhow::{anyhow, Result};
use cmar_fetch_ros1::{FetchRos1Config, FetchRos1Node, Shell};
use cmar_msgs::{Keys, Msg, Safety, TargetSpec, TaskKind, TaskRequest, TaskStatus};
use cmar_runtime::{Clock, Observer, RunOptions};

use crate::graphs;
use crate::net::NetArgs;

/// Options of the hardware bridge (flattened into `cmar up`).
#[derive(clap::Args, Clone, Debug)]
pub struct HardwareArgs {
    /// The ROS master of `--bridge fetch-ros1` (overrides the topic map's `ros.master`).
    #[arg(long)]
    pub ros_master: Option<String>,
    /// The topic map of `--bridge fetch-ros1`.
    #[arg(long, default_value = "config/robots/fetch-ros1.toml")]
    pub robot_config: PathBuf,
    /// Give up on the search after this many wall-clock seconds.
    #[arg(long, default_value_t = 600.0)]
    pub search_timeout: f64,
}

/// Runs one search for `target` with `planner` on the ROS robot.
pub fn run(net: &NetArgs, hw: &HardwareArgs, target: &str, planner: &str) -> Result<()> {
    let params = crate::net::load_params(&net.params)?;
    let mut config = FetchRos1Config::load(&hw.robot_config)?;
    if let Some(master) = &hw.ros_master {
        config.ros.master = master.clone();
    }
    let mut net = net.clone();
    if net.endpoint.is_none() {
        net.endpoint = Some(format!("tcp/127.0.0.1:{}", crate::net::free_port()?));
    }
    let _router = crate::net::open_router(&net)?;
    let stop = crate::net::shutdown_flag()?;
    search_on_ros(
        &net,
        &config,
        &params,
        target,
        planner,
        hw.search_timeout,
        &stop,
    )?;
    Ok(())
}

/// One search through the hardware bridge on `config`'s ROS master, the robot nodes in
/// their own sessions on `net`'s router (which the caller runs): the planner's last
/// status, terminal unless the search was interrupted or timed out (then an error).
pub fn search_on_ros(
    net: &NetArgs,
    config: &FetchRos1Config,
    params: &cmar_node::Params,
    target: &str,
    planner: &str,
    timeout_s: f64,
    stop: &Arc<AtomicBool>,
) -> Result<TaskStatus> {
    let keys = Keys::new(&params.robot.id)?;
    let (mut shell, link) = Shell::start(config.clone())?;
    eprintln!(
        "cmar up: bridge joined the ROS master at {} as /{}",
        config.ros.master, config.ros.node_name
    );
    let bridge = FetchRos1Node::new(&params.robot.id, link)?;
    let reasoner = graphs::reasoner_for(planner, params, Some(net))?;
    let nodes = graphs::robot_nodes_behind(
        &keys,
        params,
        Box::new(bridge),
        planner,
        reasoner.clone(),
        reasoner,
    )?;
    let (graph, names) = graphs::graph_of(&keys, &nodes)?;
    let options = RunOptions {
        clock: Clock::WallClock,
        ..RunOptions::default()
    };
    let handles = graphs::start_all(nodes, &graph, &keys, net, &options, stop)?;
    let result = search(net, &keys, &names, target, params, timeout_s, stop);
    stop.store(true, Ordering::SeqCst);
    for h in handles {
        h.join()?;
    }
    shell.stop();
    eprintln!("cmar up: {}", shell.counters.summary());
    result
}

fn search(
    net: &NetArgs,
    keys: &Keys,
    names: &[String],
    target: &str,
    params: &cmar_node::Params,
    timeout_s: f64,
    stop: &AtomicBool,
) -> Result<TaskStatus> {
    let observer = Observer::open(crate::net::edge_config(net)?, keys.clone(), "operator")?;
    crate::episode::wait_alive(&observer, names, Duration::from_secs(30))?;
    let request = TaskRequest {
        task: TaskKind::Ios,
        target: TargetSpec::Category(target.to_string()),
        step_limit: params.planner.step_limit,
    };
    crate::operator::follow_task(&observer, keys, request, timeout_s, stop)
}

/// `cmar estop`: engages (or with `release`, releases) the e-stop of `robot`'s bridge.
pub fn estop(net: &NetArgs, robot: &str, release: bool, reason: &str) -> Result<()> {
    let keys = Keys::new(robot)?;
    let observer = Observer::open(crate::net::edge_config(net)?, keys.clone(), "operator")?;
    // Repeated briefly so a bridge that is just re-joining hears it; the state is latched
    // in the bridge until released.
    for _ in 0..5 {
        observer
            .put(
                &keys.estop(),
                Msg::Safety(Safety {
                    stamp: 0.0,
                    stopped: !release,
                    reason: reason.to_string(),
                }),
            )
            .map_err(|e| anyhow!("publishing the e-stop: {e}"))?;
        std::thread::sleep(Duration::from_millis(50));
    }
    println!(
        "e-stop {} on {}",
        if release { "released" } else { "engaged" },
        keys.estop()
    );
    Ok(())
}
