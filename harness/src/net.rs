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
    /// Without --certs, allow plain TCP to or from an address other than loopback: no
    /// authentication and no access control, so anyone on that network could drive the
    /// robot. Warned when used.
    #[arg(long)]
    pub insecure: bool,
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
            insecure: false,
        }
    }

    /// TLS (and for a router the access-control rules) when --certs is given.
    fn secure(&self, mut c: zenoh::Config, router: bool) -> Result<zenoh::Config> {
        let Some(dir) = &self.certs else {
            plain_only_on_loopback(&c, self.insecure)?;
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

/// Without certificates a session may listen or connect on loopback only: a plain
/// router on the robot's Wi-Fi address would take commands from anyone on that network.
/// `insecure` lets it, with a warning.
fn plain_only_on_loopback(c: &zenoh::Config, insecure: bool) -> Result<()> {
    let json = |key: &str| -> Result<serde_json::Value> {
        let text = c.get_json(key).map_err(|e| anyhow!("{key}: {e}"))?;
        serde_json::from_str(&text).map_err(|e| anyhow!("{key}: {e}"))
    };
    let mode = json("mode")?;
    let mode = mode.as_str().unwrap_or("peer");
    // A client only connects; what zenoh would listen on in another mode is moot.
    let keys: &[&str] = if mode == "client" {
        &["connect/endpoints"]
    } else {
        &["listen/endpoints", "connect/endpoints"]
    };
    let mut exposed = Vec::new();
    for key in keys {
        let value = json(key)?;
        // Endpoints may be given per mode ({"router": [...], "peer": [...]}).
        let value = value.get(mode).unwrap_or(&value);
        let mut endpoints = Vec::new();
        strings_in(value, &mut endpoints);
        exposed.extend(endpoints.into_iter().filter(|e| !on_loopback(e)));
    }
    if exposed.is_empty() {
        return Ok(());
    }
    let list = exposed.join(", ");
    if insecure {
        eprintln!(
            "WARNING: {list} without --certs: plain TCP, no authentication, no access \
             control; anyone on that network can drive the robot"
        );
        return Ok(());
    }
    Err(anyhow!(
        "{list} is not on loopback, and without --certs it would be plain TCP with no \
         authentication: anyone on that network could drive the robot. Make certificates \
         (cmar certs init; cmar certs issue robot|laptop) and pass --certs DIR with a tls/ \
         endpoint, or pass --insecure to run without them"
    ))
}

/// Every string in a JSON value (an endpoint list, or one per mode).
fn strings_in(v: &serde_json::Value, out: &mut Vec<String>) {
    match v {
        serde_json::Value::String(s) => out.push(s.clone()),
        serde_json::Value::Array(a) => a.iter().for_each(|v| strings_in(v, out)),
        serde_json::Value::Object(o) => o.values().for_each(|v| strings_in(v, out)),
        _ => {}
    }
}

/// Whether a zenoh endpoint (`proto/host:port[?..][#..]`) names a loopback host.
fn on_loopback(endpoint: &str) -> bool {
    let address = endpoint.split(['?', '#']).next().unwrap_or(endpoint);
    let Some((_, address)) = address.split_once('/') else {
        return false;
    };
    let host = address.rsplit_once(':').map_or(address, |(h, _)| h);
    let host = host.trim_start_matches('[').trim_end_matches(']');
    host == "localhost"
        || host
            .parse::<std::net::IpAddr>()
            .is_ok_and(|ip| ip.is_loopback())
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn loopback_endpoints_are_told_from_the_rest() {
        for e in [
            "tcp/127.0.0.1:7447",
            "tcp/localhost:7447",
            "tcp/[::1]:7447",
            "tcp/127.0.0.2:7447#iface=lo",
        ] {
            assert!(on_loopback(e), "{e}");
        }
        for e in [
            "tcp/0.0.0.0:7447",
            "tcp/192.168.1.20:7447",
            "tcp/[::]:7447",
            "tcp/fetch1.local:7447",
            "garbage",
        ] {
            assert!(!on_loopback(e), "{e}");
        }
    }

    fn net(endpoint: &str, insecure: bool) -> NetArgs {
        let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        NetArgs {
            endpoint: Some(endpoint.into()),
            insecure,
            ..NetArgs::plain(repo.join("config/cmar.toml"), repo.join("config/zenoh"))
        }
    }

    #[test]
    fn plain_tcp_beyond_loopback_needs_certs_or_insecure() {
        let err = router_config(&net("tcp/0.0.0.0:7447", false))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("tcp/0.0.0.0:7447")
                && err.contains("--certs")
                && err.contains("--insecure"),
            "{err}"
        );
        let err = peer_config(&net("tcp/192.168.1.20:7447", false))
            .unwrap_err()
            .to_string();
        assert!(err.contains("192.168.1.20"), "{err}");
        assert!(router_config(&net("tcp/0.0.0.0:7447", true)).is_ok());
        assert!(router_config(&net("tcp/127.0.0.1:7447", false)).is_ok());
        assert!(edge_config(&net("tcp/localhost:7447", false)).is_ok());
    }
}
