//! The secure deployment's zenoh settings: TLS with mutual authentication and
//! user/password authentication from the files `cmar certs` makes, and the router's
//! access-control rules for the three identities (the certificates' common names, which
//! must match the user names). The router enforces the rules, so every process is
//! a client of it (peers linking directly would bypass them).
//!
//! | identity | may publish (put, delete) | may serve (queryable, reply) |
//! |---|---|---|
//! | `robot` | `sensors/**`, `perception/**`, `map/**`, `actuation/**`, `safety/**`, `sim/**`, `task/request`, `tick/**`, `diag/**` of its robot | `map/**`, `sim/**` |
//! | `laptop` | `reasoning/**`, `task/**`, `actuation/goal`, `safety/estop`, `tick/**`, `diag/**` | |
//! | `gateway` | `cmar/llm/**` | `cmar/llm/**` |
//!
//! The robot and the laptop may subscribe, query and declare liveliness under `cmar/**`,
//! and the router delivers to them whatever they subscribed to; the gateway sees only
//! `cmar/llm/**` (it never receives the robot's sensors). Everything else is denied. Two grants go beyond "the
//! robot publishes `actuation/**`, the laptop `task/**`": the laptop's reasoning sends
//! `actuation/goal` (a goal that the robot's actuation executes within its own limits;
//! the velocity, head and articulation keys stay the robot's), and a simulator bridge on
//! the robot announces its episode on `task/request` (and an emulator publishes its
//! ground truth under `sim/**`, for the example detector to relay).

use std::path::Path;

use anyhow::{anyhow, Result};
use serde_json::{json, Value};

/// The identities of a deployment, as their certificates name them.
pub const ROBOT: &str = "robot";
pub const LAPTOP: &str = "laptop";
pub const GATEWAY: &str = "gateway";

/// The identity a node has in the split deployment: reasoning runs on the laptop, the
/// rest of the graph on the robot. `cmar up --certs` gives each node its own, so one
/// machine runs under the same rules as robot and laptop do.
pub fn identity_of(node: &str) -> &'static str {
    match node {
        "reasoning" => LAPTOP,
        _ => ROBOT,
    }
}

/// The `access_control` section for robot `robot`.
pub fn access_control(robot: &str) -> Value {
    let rule = |id: &str, messages: &[&str], flows: &[&str], keys: Vec<String>| json!({"id": id, "messages": messages, "flows": flows, "permission": "allow", "key_exprs": keys});
    // Keys of this robot.
    let own = |keys: &[&str]| -> Vec<String> {
        keys.iter().map(|k| format!("cmar/{robot}/{k}")).collect()
    };
    let everything = || vec!["cmar/**".to_string()];
    let llm = || vec!["cmar/llm/**".to_string()];
    let (put, ingress) = (&["put", "delete"][..], &["ingress"][..]);
    let robot_keys = own(&[
        "sensors/**",
        "perception/**",
        "map/**",
        "actuation/**",
        "safety/**",
        "sim/**",
        "task/request",
        "tick/**",
        "diag/**",
        "memory/**",
    ]);
    let laptop_keys = own(&[
        "reasoning/**",
        "task/**",
        "actuation/goal",
        "safety/estop",
        "tick/**",
        "diag/**",
        "memory/reasoning",
    ]);
    let read = [
        "declare_subscriber",
        "query",
        "declare_liveliness_subscriber",
        "liveliness_query",
        "liveliness_token",
    ];
    json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": [
            rule("read", &read, &["ingress", "egress"], everything()),
            rule("deliver", &["put", "delete", "reply"], &["egress"], everything()),
            rule("gateway-read", &read, &["ingress", "egress"], llm()),
            rule("gateway-deliver", &["put", "delete", "reply"], &["egress"], llm()),
            rule("robot-publish", put, ingress, robot_keys),
            rule("robot-serve", &["declare_queryable", "reply"], ingress, own(&["map/**", "sim/**", "memory/**"])),
            rule("laptop-publish", put, ingress, laptop_keys),
            rule(
                "gateway-serve",
                &["put", "delete", "declare_queryable", "reply"],
                ingress,
                llm(),
            ),
        ],
        "subjects": [
            {"id": ROBOT, "cert_common_names": [ROBOT], "usernames": [ROBOT]},
            {"id": LAPTOP, "cert_common_names": [LAPTOP], "usernames": [LAPTOP]},
            {"id": GATEWAY, "cert_common_names": [GATEWAY], "usernames": [GATEWAY]},
        ],
        "policies": [
            {"rules": ["read", "deliver"], "subjects": [ROBOT, LAPTOP]},
            {"rules": ["gateway-read", "gateway-deliver"], "subjects": [GATEWAY]},
            {"rules": ["robot-publish", "robot-serve"], "subjects": [ROBOT]},
            {"rules": ["laptop-publish"], "subjects": [LAPTOP]},
            {"rules": ["gateway-serve"], "subjects": [GATEWAY]},
        ],
    })
}

/// The `transport/link/tls` section for identity `name` with `dir`'s certificates: its
/// key and certificate both to listen and to connect, the CA to verify the other side,
/// and mutual authentication.
pub fn tls(dir: &Path, name: &str) -> Result<Value> {
    let file = |f: String| -> Result<String> {
        let p = dir.join(&f);
        if !p.is_file() {
            return Err(anyhow!(
                "{} is missing (cmar certs init / cmar certs issue {name} --dir {})",
                p.display(),
                dir.display()
            ));
        }
        Ok(p.display().to_string())
    };
    let (cert, key) = (file(format!("{name}.pem"))?, file(format!("{name}.key"))?);
    Ok(json!({
        "root_ca_certificate": file("ca.pem".into())?,
        "listen_private_key": key,
        "listen_certificate": cert,
        "connect_private_key": key,
        "connect_certificate": cert,
        "enable_mtls": true,
        "verify_name_on_connect": true,
    }))
}

/// The `transport/auth/usrpwd` section: identity `name`'s user and password from
/// `dir/NAME.password`, and for a router the dictionary of every identity
/// (`dir/users.txt`), which makes the router refuse a client without them. The
/// password is a second factor beside the certificate: the access-control subjects
/// require both the common name and the user name.
pub fn usrpwd(dir: &Path, name: &str, router: bool) -> Result<Value> {
    let path = dir.join(format!("{name}.password"));
    let password = std::fs::read_to_string(&path).map_err(|e| {
        anyhow!(
            "{}: {e} (cmar certs issue {name} --dir {} writes it)",
            path.display(),
            dir.display()
        )
    })?;
    let password = password.trim();
    if password.is_empty() {
        return Err(anyhow!("{} is empty", path.display()));
    }
    let mut section = json!({"user": name, "password": password});
    if router {
        let users = dir.join(crate::certs::USERS);
        if !users.is_file() {
            return Err(anyhow!(
                "{} is missing (cmar certs issue writes it)",
                users.display()
            ));
        }
        section["dictionary_file"] = json!(users.display().to_string());
    }
    Ok(section)
}

/// TLS and user/password authentication of identity `name` into `config`.
pub fn authenticate(
    config: &mut zenoh::Config,
    dir: &Path,
    name: &str,
    router: bool,
) -> Result<()> {
    insert(config, "transport/link/tls", &tls(dir, name)?)?;
    insert(config, "transport/auth/usrpwd", &usrpwd(dir, name, router)?)
}

/// Puts `section` at `key` of `config`.
pub fn insert(config: &mut zenoh::Config, key: &str, section: &Value) -> Result<()> {
    config
        .insert_json5(key, &section.to_string())
        .map_err(|e| anyhow!("zenoh config {key}: {e}"))
}

/// A router listening on `endpoint` (a `tls/HOST:PORT`) as `name`, enforcing the rules of
/// robot `robot`.
pub fn router(dir: &Path, name: &str, endpoint: &str, robot: &str) -> Result<zenoh::Config> {
    let mut c = zenoh::Config::default();
    insert(&mut c, "mode", &json!("router"))?;
    insert(&mut c, "listen/endpoints", &json!([endpoint]))?;
    insert(&mut c, "scouting/multicast/enabled", &json!(false))?;
    authenticate(&mut c, dir, name, true)?;
    insert(&mut c, "access_control", &access_control(robot))?;
    Ok(c)
}

/// A client of the router at `endpoint` as identity `name`.
pub fn client(dir: &Path, name: &str, endpoint: &str) -> Result<zenoh::Config> {
    let mut c = zenoh::Config::default();
    insert(&mut c, "mode", &json!("client"))?;
    insert(&mut c, "connect/endpoints", &json!([endpoint]))?;
    insert(&mut c, "scouting/multicast/enabled", &json!(false))?;
    authenticate(&mut c, dir, name, false)?;
    Ok(c)
}
