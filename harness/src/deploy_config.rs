//! The deployment file that `cmar deploy robot|laptop`, `cmar task` and `cmar status`
//! share (`config/deploy/fetch.toml`): one file for both machines, so the robot and the
//! laptop agree on the robot, the planner, the endpoints and the certificates. Unknown
//! fields are refused, and so is a deployment without certificates unless the command
//! was given `--insecure`.

use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context, Result};
use serde::Deserialize;

use crate::net::NetArgs;

/// The deployment file on a command line, and whether it may run without certificates
/// (shared by `cmar deploy`, `cmar task` and `cmar status`).
#[derive(clap::Args, Clone, Debug)]
pub struct DeployFile {
    /// The deployment file both machines share.
    #[arg(long, default_value = "config/deploy/fetch.toml")]
    pub config: PathBuf,
    /// Run without certificates (plain TCP, no authentication, no access control) when
    /// the file sets none.
    #[arg(long)]
    pub insecure: bool,
}

impl DeployFile {
    /// The file, parsed and checked, refused without certificates unless --insecure.
    pub fn load(&self) -> Result<DeployConfig> {
        let cfg = DeployConfig::load(&self.config)?;
        cfg.check_security(self.insecure, &self.config)?;
        Ok(cfg)
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DeployConfig {
    /// Algorithm parameters (TOML); `robot.id` names the keys.
    #[serde(default = "default_params")]
    pub params: PathBuf,
    /// Zenoh configuration directory (router.json5, robot-peer.json5, edge-peer.json5).
    #[serde(default = "default_zenoh_dir")]
    pub zenoh_dir: PathBuf,
    /// The `cmar certs` directory; each machine holds `ca.pem` and its own pair. Without
    /// it every role refuses to start unless given `--insecure`.
    pub certs: Option<PathBuf>,
    /// The search method the laptop's reasoning runs.
    #[serde(default = "default_planner")]
    pub planner: String,
    pub robot: RobotRole,
    pub laptop: LaptopRole,
}

/// The robot's side: its router and the nodes that touch the hardware.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotRole {
    /// Where the robot's router listens (`tls/0.0.0.0:7447`).
    pub listen: String,
    /// The hardware bridge's topic map.
    #[serde(default = "default_robot_config")]
    pub robot_config: PathBuf,
    /// The ROS master (overrides the topic map's `ros.master`).
    pub ros_master: Option<String>,
    /// The robot's memory store (redb): what every node learnt, kept across restarts.
    #[serde(default = "default_memory")]
    pub memory: PathBuf,
    /// The router runs as its own service (`cmar deploy router`) rather than inside
    /// `cmar deploy robot`: either can then restart without the other, and the nodes
    /// re-join a restarted router by themselves.
    #[serde(default)]
    pub separate_router: bool,
}

/// The laptop's side: reasoning, and optionally the LLM gateway.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LaptopRole {
    /// The robot's router as the laptop reaches it (`tls/fetch1.local:7447`).
    pub connect: String,
    /// Also serve the LLM gateway (`commonsense.backend = "gateway"`) as identity
    /// `gateway`, from this machine.
    #[serde(default)]
    pub gateway: bool,
}

fn default_params() -> PathBuf {
    "config/cmar.toml".into()
}
fn default_zenoh_dir() -> PathBuf {
    "config/zenoh".into()
}
fn default_planner() -> String {
    "cmar".into()
}
fn default_memory() -> PathBuf {
    "var/memory.redb".into()
}
fn default_robot_config() -> PathBuf {
    "config/robots/fetch-ros1.toml".into()
}

impl DeployConfig {
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("reading the deployment file {}", path.display()))?;
        Self::from_toml(&text, &path.display().to_string())
    }

    /// Parses and checks a deployment file; `file` names it in errors.
    pub fn from_toml(text: &str, file: &str) -> Result<Self> {
        let c: Self =
            toml::from_str(text).map_err(|e| anyhow!("{file}: {}", e.to_string().trim_end()))?;
        for (field, endpoint) in [
            ("robot.listen", &c.robot.listen),
            ("laptop.connect", &c.laptop.connect),
        ] {
            let scheme = scheme_of(endpoint).ok_or_else(|| {
                anyhow!("{file}: {field} = {endpoint:?} is not PROTOCOL/HOST:PORT")
            })?;
            match (&c.certs, scheme) {
                (Some(_), "tls") | (None, "tcp") => {}
                (Some(_), other) => {
                    bail!("{file}: {field} = {endpoint:?} is {other}/, but certs is set: use tls/")
                }
                (None, other) => bail!(
                    "{file}: {field} = {endpoint:?} is {other}/ without certs; set certs and \
                     use tls/ (or tcp/ with --insecure)"
                ),
            }
        }
        Ok(c)
    }

    /// Refuses a deployment without certificates unless `insecure`; then warns.
    pub fn check_security(&self, insecure: bool, file: &Path) -> Result<()> {
        match (&self.certs, insecure) {
            (Some(_), _) => Ok(()),
            (None, true) => {
                eprintln!(
                    "WARNING: {} has no certs: plain TCP, no authentication, no access \
                     control; anyone on this network can drive the robot",
                    file.display()
                );
                Ok(())
            }
            (None, false) => bail!(
                "{} has no certs: the deployment would be plain TCP with no authentication. \
                 Make certificates (cmar certs init; cmar certs issue robot|laptop) and set \
                 certs, or pass --insecure to run without them",
                file.display()
            ),
        }
    }

    /// The network options of `identity` at `endpoint`.
    pub fn net(&self, endpoint: &str, identity: &str) -> NetArgs {
        NetArgs {
            params: self.params.clone(),
            zenoh_dir: self.zenoh_dir.clone(),
            endpoint: Some(endpoint.to_string()),
            certs: self.certs.clone(),
            identity: identity.to_string(),
            // A file without certificates got here through `check_security`, which
            // refused it unless --insecure.
            insecure: self.certs.is_none(),
        }
    }

    /// Where the robot's own nodes reach its router: the listen endpoint, with a wildcard
    /// host made `localhost` (which every certificate `cmar certs` issues is valid for).
    pub fn robot_local_endpoint(&self) -> String {
        local_endpoint(&self.robot.listen)
    }
}

fn scheme_of(endpoint: &str) -> Option<&str> {
    let (scheme, rest) = endpoint.split_once('/')?;
    rest.rsplit_once(':')?;
    Some(scheme)
}

fn local_endpoint(listen: &str) -> String {
    let Some((scheme, rest)) = listen.split_once('/') else {
        return listen.to_string();
    };
    match rest.rsplit_once(':') {
        Some(("0.0.0.0" | "[::]" | "::", port)) => {
            format!("{scheme}/localhost:{port}")
        }
        _ => listen.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SECURE: &str = r#"
certs = "certs"
[robot]
listen = "tls/0.0.0.0:7447"
[laptop]
connect = "tls/fetch1.local:7447"
"#;

    #[test]
    fn the_shipped_file_parses() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let c = DeployConfig::load(&root.join("config/deploy/fetch.toml")).unwrap();
        assert!(c.certs.is_some());
        assert_eq!(c.robot_local_endpoint(), "tls/localhost:7447");
    }

    #[test]
    fn defaults_fill_in_and_the_wildcard_listen_becomes_localhost() {
        let c = DeployConfig::from_toml(SECURE, "f.toml").unwrap();
        assert_eq!(c.planner, "cmar");
        assert_eq!(c.params, PathBuf::from("config/cmar.toml"));
        assert_eq!(c.robot_local_endpoint(), "tls/localhost:7447");
        assert!(!c.laptop.gateway);
        let n = c.net("tls/fetch1.local:7447", "laptop");
        assert_eq!(n.identity, "laptop");
        assert_eq!(n.certs, Some(PathBuf::from("certs")));
    }

    #[test]
    fn unknown_fields_and_mismatched_transports_are_refused_by_name() {
        let e = DeployConfig::from_toml(
            &SECURE.replace("[laptop]", "[laptop]\ngatway = true"),
            "f.toml",
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("f.toml") && e.contains("gatway"), "{e}");
        let e = DeployConfig::from_toml(&SECURE.replace("tls/0.0.0.0", "tcp/0.0.0.0"), "f.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("robot.listen") && e.contains("use tls/"), "{e}");
        let plain = SECURE.replace("certs = \"certs\"", "");
        let e = DeployConfig::from_toml(&plain, "f.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("without certs"), "{e}");
        let e =
            DeployConfig::from_toml(&SECURE.replace("tls/fetch1.local:7447", "fetch1"), "f.toml")
                .unwrap_err()
                .to_string();
        assert!(
            e.contains("laptop.connect") && e.contains("PROTOCOL/HOST:PORT"),
            "{e}"
        );
    }

    #[test]
    fn without_certs_only_insecure_runs() {
        let plain = SECURE
            .replace("certs = \"certs\"", "")
            .replace("tls/", "tcp/");
        let c = DeployConfig::from_toml(&plain, "f.toml").unwrap();
        let e = c
            .check_security(false, Path::new("f.toml"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("--insecure") && e.contains("cmar certs init"),
            "{e}"
        );
        c.check_security(true, Path::new("f.toml")).unwrap();
        let secure = DeployConfig::from_toml(SECURE, "f.toml").unwrap();
        secure.check_security(false, Path::new("f.toml")).unwrap();
    }
}
