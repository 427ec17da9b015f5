//! Where a process finds its parameters and its zenoh: the `--params`, `--zenoh-dir` and
//! `--endpoint` options every networked command shares, and the router, robot-peer and
//! edge-peer configs they select.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use anyhow::{anyhow, Context, Result};
use cmar_node::Params;
use cmar_runtime::load_zenoh_config;
use zenoh::Wait;

/// Options shared by the commands that open zenoh sessions.
#[derive(clap::Args, Clone, Debug)]
pub struct NetArgs {
    /// Algorithm parameters (TOML).
    #[arg(long, default_value = "config/cmar.toml")]
    pub params: PathBuf,
    /// Zenoh configuration directory (router.json5, robot-peer.json5, edge-peer.json5).
    #[arg(long, default_value = "config/zenoh")]
    pub zenoh_dir: PathBuf,
    /// Router endpoint, replacing the configured one (e.g. tcp/127.0.0.1:7447).
    #[arg(long)]
    pub endpoint: Option<String>,
}

pub fn load_params(path: &Path) -> Result<Params> {
    Ok(Params::load(path)?)
}

fn endpoint_override(key: &str, endpoint: &Option<String>) -> Vec<(String, String)> {
    endpoint
        .iter()
        .map(|e| (key.to_string(), format!("[\"{e}\"]")))
        .collect()
}

pub fn router_config(net: &NetArgs) -> Result<zenoh::Config> {
    Ok(load_zenoh_config(
        &net.zenoh_dir.join("router.json5"),
        &endpoint_override("listen/endpoints", &net.endpoint),
    )?)
}

pub fn peer_config(net: &NetArgs) -> Result<zenoh::Config> {
    Ok(load_zenoh_config(
        &net.zenoh_dir.join("robot-peer.json5"),
        &endpoint_override("connect/endpoints", &net.endpoint),
    )?)
}

pub fn edge_config(net: &NetArgs) -> Result<zenoh::Config> {
    Ok(load_zenoh_config(
        &net.zenoh_dir.join("edge-peer.json5"),
        &endpoint_override("connect/endpoints", &net.endpoint),
    )?)
}

pub fn open_router(net: &NetArgs) -> Result<zenoh::Session> {
    zenoh::open(router_config(net)?)
        .wait()
        .map_err(|e| anyhow!("starting the router: {e}"))
}

/// A free TCP port on loopback.
pub fn free_port() -> Result<u16> {
    Ok(std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port())
}

/// A flag set by SIGINT or SIGTERM (the handler is installed once per process).
pub fn shutdown_flag() -> Result<Arc<AtomicBool>> {
    let flag = Arc::new(AtomicBool::new(false));
    let f = flag.clone();
    ctrlc::set_handler(move || f.store(true, Ordering::SeqCst))
        .context("installing the SIGINT/SIGTERM handler")?;
    Ok(flag)
}
