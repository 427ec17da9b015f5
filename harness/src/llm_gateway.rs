//! `cmar peer llm-gateway`: the edge peer serving `cmar/llm/<name>/chat` with the
//! OpenAI-compatible backend behind it and the liveliness token `cmar/llm/<name>/alive`,
//! until SIGINT/SIGTERM. Also the robot side's client of that service.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use anyhow::Result;
use cmar_commonsense::{gateway_handler, OpenAiReasoner, Reasoner};
use cmar_msgs::keys::{llm_alive, llm_chat};
use cmar_node::Params;
use cmar_runtime::service::{Service, ServiceClient};

use crate::net::NetArgs;

/// Serves until SIGINT/SIGTERM; `name` overrides `commonsense.gateway_name`.
pub fn serve(net: &NetArgs, name: Option<&str>) -> Result<()> {
    serve_until(net, name, &*crate::net::shutdown_flag()?)
}

/// Serves until `stop` is set.
pub fn serve_until(net: &NetArgs, name: Option<&str>, stop: &AtomicBool) -> Result<()> {
    let params = Params::load(&net.params)?;
    let cfg = params.commonsense;
    let name = name.unwrap_or(&cfg.gateway_name).to_string();
    let llm = Arc::new(OpenAiReasoner::new(&cfg, None)?);
    let key = llm_chat(&name)?;
    let config = crate::net::edge_config(net)?;
    let service = Service::open(
        config,
        &key,
        &llm_alive(&name)?,
        gateway_handler(llm.clone()),
    )?;
    eprintln!(
        "cmar llm-gateway up: {key} -> {} at {} (replay: {})",
        cfg.llm_model, cfg.llm_base_url, cfg.replay
    );
    while !stop.load(Ordering::SeqCst) {
        std::thread::sleep(Duration::from_millis(50));
    }
    service.close()?;
    let a = llm.accounting();
    eprintln!(
        "cmar llm-gateway down: {} calls, {} retries, {} re-asks, {} replayed, {}+{} tokens",
        a.calls, a.retries, a.reasks, a.replay_hits, a.prompt_tokens, a.completion_tokens
    );
    Ok(())
}

/// The robot's client of `cmar/llm/<gateway_name>/chat` (robot-peer zenoh config), for
/// `cmar_commonsense::from_params` with `backend = "gateway"`.
pub fn robot_client(net: &NetArgs, params: &Params) -> Result<ServiceClient> {
    let name = &params.commonsense.gateway_name;
    Ok(ServiceClient::open(
        crate::net::peer_config(net)?,
        &llm_chat(name)?,
        &llm_alive(name)?,
    )?)
}
