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
    /// Router endpoint, replacing the configured one (e.g. tcp/127.0.0.1:7447, or
    /// tls/robot.local:7447 with --certs).
    #[arg(long)]
    pub endpoint: Option<String>,
    /// Directory of `cmar certs` files: zenoh over TLS with mutual authentication as
    /// --identity, and on the router the deployment's access-control rules.
    #[arg(long)]
    pub certs: Option<PathBuf>,
    /// This process's identity among --certs: robot, laptop or gateway.
    #[arg(long, default_value = "robot")]
    pub identity: String,
}

impl NetArgs {
    /// The configs in `zenoh_dir`, `endpoint` unset, no certificates.
    pub fn plain(params: PathBuf, zenoh_dir: PathBuf) -> Self {
        Self {
            params,
            zenoh_dir,
            endpoint: None,
            certs: None,
            identity: crate::secure::ROBOT.into(),
        }
    }

    /// TLS (and for a router the access-control rules) when --certs is given.
    fn secure(&self, mut c: zenoh::Config, router: bool) -> Result<zenoh::Config> {
        let Some(dir) = &self.certs else {
            return Ok(c);
        };
        crate::secure::authenticate(&mut c, dir, &self.identity, router)?;
        if router {
            let robot = load_params(&self.params)?.robot.id;
            crate::secure::insert(
                &mut c,
                "access_control",
                &crate::secure::access_control(&robot),
            )?;
        }
        Ok(c)
    }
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
    net.secure(
        load_zenoh_config(
            &net.zenoh_dir.join("router.json5"),
            &endpoint_override("listen/endpoints", &net.endpoint),
        )?,
        true,
    )
}

pub fn peer_config(net: &NetArgs) -> Result<zenoh::Config> {
    net.secure(
        load_zenoh_config(
            &net.zenoh_dir.join("robot-peer.json5"),
            &endpoint_override("connect/endpoints", &net.endpoint),
        )?,
        false,
    )
}

/// A node's robot-peer config; with --certs the node connects as its deployment
/// identity (`secure::identity_of`), whatever --identity says.
pub fn node_config(net: &NetArgs, node: &str) -> Result<zenoh::Config> {
    let net = NetArgs {
        identity: crate::secure::identity_of(node).into(),
        ..net.clone()
    };
    peer_config(&net)
}

pub fn edge_config(net: &NetArgs) -> Result<zenoh::Config> {
    net.secure(
        load_zenoh_config(
            &net.zenoh_dir.join("edge-peer.json5"),
            &endpoint_override("connect/endpoints", &net.endpoint),
        )?,
        false,
    )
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
