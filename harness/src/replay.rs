//! `cmar replay`: an MCAP file of `cmar record` published again, each message on its key
//! with its encoding, at the recorded pace (`--rate 1`), faster (`--rate 4`) or as fast as
//! the link takes it (`--rate max`). A file of another contract version is refused by
//! name before anything is sent, since its payloads would be misread. What would move a
//! robot (actuation commands, task requests, the e-stop) is left out unless asked for:
//! a log replayed onto a network with a robot on it must not drive that robot.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};
use mcap::read::Options::IgnoreEndMagic;
use zenoh::key_expr::KeyExpr;
use zenoh::qos::CongestionControl;
use zenoh::Wait;

/// Keys (below `cmar/<robot>/`) that command the robot: not replayed by default.
pub const COMMAND_KEYS: [&str; 6] = [
    "actuation/cmd_vel",
    "actuation/head",
    "actuation/articulate",
    "actuation/goal",
    "task/request",
    "safety/estop",
];

#[derive(clap::Args, Clone, Debug)]
pub struct ReplayArgs {
    /// The MCAP file (`cmar record`, `cmar episode --record`).
    pub file: PathBuf,
    /// Pace: 1 is as recorded, 2 twice as fast, `max` as fast as the link takes it.
    #[arg(long, default_value = "1")]
    pub rate: String,
    /// Key expressions to replay, comma-separated (default: every recorded key).
    #[arg(long, value_delimiter = ',')]
    pub keys: Vec<String>,
    /// Also replay the keys that command the robot (actuation commands, task requests,
    /// the e-stop).
    #[arg(long)]
    pub with_commands: bool,
    /// Publish nothing: re-run this node (one that sends no queries: perception,
    /// mapping) on the recorded inputs under lockstep and check that it reproduces its
    /// recorded outputs byte for byte. It runs with the parameters the recording carries
    /// (`cmar episode --record` attaches them), else with --params.
    #[arg(long, value_name = "NODE")]
    pub into: Option<String>,
    /// With --into: the method the recording ran (it picks the map's room segmentation
    /// for moma-llm-hydra); by default the one the recording names, else cmar.
    #[arg(long)]
    pub planner: Option<String>,
    #[command(flatten)]
    pub net: crate::net::NetArgs,
}

/// `--rate`: a speed-up factor, or `None` for as fast as possible.
pub fn parse_rate(s: &str) -> Result<Option<f64>> {
    if s == "max" {
        return Ok(None);
    }
    match s.parse::<f64>() {
        Ok(r) if r > 0.0 && r.is_finite() => Ok(Some(r)),
        _ => bail!("--rate {s}: expected a positive number or `max`"),
    }
}

/// Whether `topic` is one of the [`COMMAND_KEYS`] of any robot.
pub fn is_command(topic: &str) -> bool {
    let mut parts = topic.splitn(3, '/');
    matches!((parts.next(), parts.next(), parts.next()), (Some("cmar"), Some(_), Some(rest)) if COMMAND_KEYS.contains(&rest))
}

/// The `cmar` metadata record of a recording (robot, contract_version, keys), which the
/// recorder writes first, so a file cut short has it too; an error naming the file when
/// it has none (not a `cmar record` file).
pub fn recorded_metadata(bytes: &[u8], path: &Path) -> Result<BTreeMap<String, String>> {
    let meta = first_record(bytes, |record| match record {
        mcap::records::Record::Metadata(meta) if meta.name == "cmar" => Some(meta.metadata),
        _ => None,
    })
    .with_context(|| format!("{}: not an MCAP file", path.display()))?;
    meta.ok_or_else(|| {
        anyhow!(
            "{}: no cmar metadata record: not a `cmar record` file",
            path.display()
        )
    })
}

/// The data of the attachment `name`, when the recording has one (attachments come
/// after the messages they were written among; a cut file keeps those before the cut).
pub fn recorded_attachment(bytes: &[u8], name: &str) -> Result<Option<Vec<u8>>> {
    first_record(bytes, |record| match record {
        mcap::records::Record::Attachment { header, data, .. } if header.name == name => {
            Some(data.into_owned())
        }
        _ => None,
    })
}

/// The first record in file order that `pick` takes. A cut file ends in a partial record:
/// what came before it is all there is.
fn first_record<T>(
    bytes: &[u8],
    mut pick: impl FnMut(mcap::records::Record<'_>) -> Option<T>,
) -> Result<Option<T>> {
    let records = mcap::read::LinearReader::new_with_options(bytes, IgnoreEndMagic.into())?;
    for record in records {
        let Ok(record) = record else { break };
        if let Some(found) = pick(record) {
            return Ok(Some(found));
        }
    }
    Ok(None)
}

/// The contract version a recording was made under.
pub fn recorded_contract_version(bytes: &[u8], path: &Path) -> Result<u32> {
    let meta = recorded_metadata(bytes, path)?;
    let v = meta.get("contract_version").ok_or_else(|| {
        anyhow!(
            "{}: the cmar metadata has no contract_version",
            path.display()
        )
    })?;
    v.parse()
        .with_context(|| format!("{}: contract_version {v:?} is not a number", path.display()))
}

/// The contract version this build speaks.
pub fn current_contract_version() -> Result<u32> {
    crate::record::contract_version(&crate::contract::registry_json()?)
}

pub fn run(args: &ReplayArgs) -> Result<()> {
    let rate = parse_rate(&args.rate)?;
    let bytes =
        std::fs::read(&args.file).with_context(|| format!("reading {}", args.file.display()))?;
    let recorded = recorded_contract_version(&bytes, &args.file)?;
    let current = current_contract_version()?;
    if recorded != current {
        bail!(
            "{} was recorded under contract version {recorded}; this cmar speaks version \
             {current}, whose payloads differ: replay it with the cmar it was recorded with",
            args.file.display()
        );
    }
    if let Some(node) = &args.into {
        let robot = recorded_metadata(&bytes, &args.file)?
            .get("robot")
            .cloned()
            .ok_or_else(|| anyhow!("{}: the cmar metadata names no robot", args.file.display()))?;
        let report = into_node(args, &bytes, &robot, node)?;
        println!("{}", report.line(node));
        return Ok(());
    }
    let filters = args
        .keys
        .iter()
        .map(|k| KeyExpr::try_from(k.clone()).map_err(|e| anyhow!("--keys {k}: {e}")))
        .collect::<Result<Vec<_>>>()?;
    let session = zenoh::open(crate::net::edge_config(&args.net)?)
        .wait()
        .map_err(|e| anyhow!("opening the replay's zenoh session: {e}"))?;
    let stop = crate::net::shutdown_flag()?;
    let mut publishers = BTreeMap::new();
    let (mut sent, mut skipped_commands) = (0u64, 0u64);
    let mut first_log: Option<u64> = None;
    let started = Instant::now();
    let mut cut = None;
    for message in mcap::MessageStream::new_with_options(&bytes, IgnoreEndMagic.into())? {
        if stop.load(std::sync::atomic::Ordering::SeqCst) {
            break;
        }
        let message = match message {
            Ok(m) => m,
            Err(e) => {
                cut = Some(e);
                break;
            }
        };
        let topic = message.channel.topic.as_str();
        if !filters.is_empty()
            && !filters
                .iter()
                .any(|f| KeyExpr::try_from(topic).is_ok_and(|t| f.intersects(&t)))
        {
            continue;
        }
        if !args.with_commands && is_command(topic) {
            skipped_commands += 1;
            continue;
        }
        if let Some(rate) = rate {
            let t0 = *first_log.get_or_insert(message.log_time);
            let due = Duration::from_nanos(message.log_time.saturating_sub(t0)).div_f64(rate);
            if let Some(rest) = due.checked_sub(started.elapsed()) {
                std::thread::sleep(rest);
            }
        }
        let key = (topic.to_string(), message.channel.message_encoding.clone());
        if !publishers.contains_key(&key) {
            let publisher = session
                .declare_publisher(topic.to_string())
                .encoding(message.channel.message_encoding.as_str())
                .congestion_control(CongestionControl::Block)
                .wait()
                .map_err(|e| anyhow!("declaring a publisher on {topic}: {e}"))?;
            publishers.insert(key.clone(), publisher);
        }
        publishers[&key]
            .put(message.data.into_owned())
            .wait()
            .map_err(|e| anyhow!("publishing on {topic}: {e}"))?;
        sent += 1;
    }
    // A put returns once the sample is queued, not sent: give the queue a moment before
    // the session closes, or the last (largest) samples of a fast replay are lost.
    let keys = publishers_done(&mut publishers);
    std::thread::sleep(Duration::from_millis(500));
    session
        .close()
        .wait()
        .map_err(|e| anyhow!("closing the replay's session: {e}"))?;
    if let Some(e) = cut {
        eprintln!(
            "{}: the file ends in an unreadable record ({e}); replayed what came before",
            args.file.display()
        );
    }
    println!(
        "replayed {sent} messages on {keys} keys in {:.1} s{}",
        started.elapsed().as_secs_f64(),
        if skipped_commands > 0 {
            format!("; {skipped_commands} robot commands left out (--with-commands sends them)")
        } else {
            String::new()
        }
    );
    Ok(())
}

/// Re-runs `node` of the recording's robot graph on the recording (`--into`). Only a
/// node that sends no queries can be: a recording holds no replies, and the bridge's
/// outputs come from a world, not from its inputs.
fn into_node(
    args: &ReplayArgs,
    bytes: &[u8],
    robot: &str,
    node: &str,
) -> Result<crate::resimulate::Reproduced> {
    let recorded = |name: &str| -> Result<Option<String>> {
        recorded_attachment(bytes, name)?
            .map(|data| {
                String::from_utf8(data)
                    .with_context(|| format!("{}: {name} is not UTF-8", args.file.display()))
            })
            .transpose()
    };
    let planner = match (&args.planner, recorded(crate::record::PLANNER_ATTACHMENT)?) {
        (Some(p), _) => p.clone(),
        (None, Some(p)) => p,
        (None, None) => "cmar".to_string(),
    };
    let base = match recorded(crate::record::PARAMS_ATTACHMENT)? {
        Some(text) => {
            let source = format!(
                "{} ({})",
                args.file.display(),
                crate::record::PARAMS_ATTACHMENT
            );
            eprintln!("--into {node}: with the parameters recorded in {source}");
            cmar_node::Params::from_toml(&text, &source)?
        }
        None => crate::net::load_params(&args.net.params)?,
    };
    let params = crate::graphs::params_for(&planner, &base);
    let keys = cmar_msgs::Keys::new(robot)?;
    let bridge = Box::new(cmar_sim::SimNode::new(params.clone())?);
    let nodes = crate::graphs::robot_nodes_behind(&keys, &params, bridge, "greedy", None, None)?;
    let graph = cmar_node::Graph::new(nodes.iter().map(|n| n.spec()).collect(), &keys.sim_all())?;
    let replayable: Vec<String> = nodes
        .iter()
        .skip(1)
        .map(|n| n.spec())
        .filter(|s| s.queries.is_empty())
        .map(|s| s.name)
        .collect();
    let Some(spec) = nodes.iter().map(|n| n.spec()).find(|s| s.name == node) else {
        bail!(
            "--into {node}: no such node; a recording can re-run {}",
            replayable.join(", ")
        );
    };
    if !replayable.contains(&spec.name) {
        let why = if spec.queries.is_empty() {
            "it is the bridge, whose outputs come from a world".to_string()
        } else {
            format!(
                "it queries {}, whose replies a recording does not hold",
                spec.queries.join(", ")
            )
        };
        bail!(
            "--into {node}: {why}; a recording can re-run {}",
            replayable.join(", ")
        );
    }
    let node = nodes
        .into_iter()
        .find(|n| n.spec().name == node)
        .ok_or_else(|| anyhow!("--into {node}: no such node in the robot graph"))?;
    let mut recording = Vec::new();
    for (i, message) in
        mcap::MessageStream::new_with_options(bytes, IgnoreEndMagic.into())?.enumerate()
    {
        let Ok(message) = message else { break };
        let key = message.channel.topic.clone();
        let encoding = message.channel.message_encoding.clone();
        let Ok(stamped) = cmar_msgs::decode(&encoding, &message.data, None) else {
            // Not a cmar payload (another tool's key under the same prefix): not an input.
            tracing::debug!("message {i} on {key} does not decode as {encoding}");
            continue;
        };
        recording.push(crate::resimulate::Recorded {
            key,
            payload: message.data.into_owned(),
            stamped,
        });
    }
    crate::resimulate::resimulate(node, &graph, recording)
}

/// Undeclares every publisher; the number of keys they published on.
fn publishers_done(
    publishers: &mut BTreeMap<(String, String), zenoh::pubsub::Publisher<'static>>,
) -> usize {
    let keys = publishers
        .keys()
        .map(|(k, _)| k.clone())
        .collect::<std::collections::BTreeSet<_>>()
        .len();
    for (_, p) in std::mem::take(publishers) {
        let _ = p.undeclare().wait();
    }
    keys
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn commands_are_known_by_their_key() {
        assert!(is_command("cmar/fetch/actuation/cmd_vel"));
        assert!(is_command("cmar/r2/safety/estop"));
        assert!(!is_command("cmar/fetch/actuation/status"));
        assert!(!is_command("cmar/fetch/sensors/odom"));
        assert!(!is_command("cmar/llm/edge/chat"));
    }

    #[test]
    fn rates() {
        assert_eq!(parse_rate("max").unwrap(), None);
        assert_eq!(parse_rate("2").unwrap(), Some(2.0));
        for bad in ["0", "-1", "fast", "inf"] {
            assert!(parse_rate(bad).is_err(), "{bad}");
        }
    }
}
