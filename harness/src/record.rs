//! MCAP recording of a zenoh session: every payload on a robot's keys (and the LLM keys),
//! as it travelled, into a plain MCAP file (any MCAP reader opens it; the payloads need
//! cmar's codec). One channel per key expression, its message encoding the payload's zenoh
//! encoding string (`application/bincode;cmar.Odometry/2`); one schema record per cmar
//! schema and version, whose data names the body type and the contract version. The
//! contract's registry (every schema's fields in wire order) is attached, so a reader
//! needs nothing else to decode a message. Chunks are zstd-compressed and closed at least
//! once a second, so a recorder that is killed leaves a file readable up to its last
//! closed chunk.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::{anyhow, bail, Context, Result};
use cmar_msgs::codec::WireEncoding;
use cmar_msgs::Keys;
use zenoh::{Session, Wait};

/// A chunk is closed when it holds this much, or after [`FLUSH_EVERY`].
const CHUNK_BYTES: u64 = 4 << 20;
const FLUSH_EVERY: Duration = Duration::from_secs(1);
/// The MCAP profile: cmar's own payloads, not ROS or protobuf.
pub const PROFILE: &str = "cmar";
/// The schema records' encoding: the data is JSON naming the body type and the contract
/// version; the attached registry holds the fields.
pub const SCHEMA_ENCODING: &str = "cmar-contract";

/// What a recording holds, per key.
#[derive(Debug, Default, Clone, PartialEq, Eq)]
pub struct Counts {
    pub messages: BTreeMap<String, u64>,
    /// Payloads whose encoding string is not a cmar schema (recorded under no schema).
    pub foreign: u64,
    pub bytes: u64,
}

impl Counts {
    pub fn total(&self) -> u64 {
        self.messages.values().sum()
    }
}

struct State {
    writer: mcap::Writer<BufWriter<File>>,
    /// (key, encoding) -> channel id.
    channels: BTreeMap<(String, String), u16>,
    schemas: BTreeMap<String, u16>,
    sequence: BTreeMap<u16, u32>,
    counts: Counts,
    last_flush: Instant,
    error: Option<String>,
    contract_version: u32,
}

impl State {
    fn schema_id(&mut self, encoding: &str) -> Result<u16> {
        let Ok(enc) = WireEncoding::parse(encoding) else {
            self.counts.foreign += 1;
            return Ok(0);
        };
        let name = format!("{}/{}", enc.schema.name(), enc.version);
        if let Some(&id) = self.schemas.get(&name) {
            return Ok(id);
        }
        let data = serde_json::json!({
            "schema": name,
            "body": enc.schema.name().trim_start_matches("cmar."),
            "contract_version": self.contract_version,
            "fields": "attachment contract_registry.json",
        })
        .to_string();
        let id = self
            .writer
            .add_schema(&name, SCHEMA_ENCODING, data.as_bytes())?;
        self.schemas.insert(name, id);
        Ok(id)
    }

    fn channel_id(&mut self, key: &str, encoding: &str) -> Result<u16> {
        let k = (key.to_string(), encoding.to_string());
        if let Some(&id) = self.channels.get(&k) {
            return Ok(id);
        }
        let schema = self.schema_id(encoding)?;
        let id = self
            .writer
            .add_channel(schema, key, encoding, &BTreeMap::new())?;
        self.channels.insert(k, id);
        Ok(id)
    }

    fn write(&mut self, key: &str, encoding: &str, payload: &[u8]) -> Result<()> {
        let channel_id = self.channel_id(key, encoding)?;
        let seq = self.sequence.entry(channel_id).or_insert(0);
        *seq += 1;
        let now = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map(|d| d.as_nanos() as u64)
            .unwrap_or(0);
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: *seq,
            log_time: now,
            publish_time: now,
        };
        self.writer.write_to_known_channel(&header, payload)?;
        *self.counts.messages.entry(key.to_string()).or_insert(0) += 1;
        self.counts.bytes += payload.len() as u64;
        if self.last_flush.elapsed() >= FLUSH_EVERY {
            self.writer.flush()?;
            self.last_flush = Instant::now();
        }
        Ok(())
    }
}

/// A running recording. Dropping it without [`Recorder::finish`] leaves the file readable
/// up to its last closed chunk, as a killed recorder does.
pub struct Recorder {
    state: Arc<Mutex<State>>,
    _subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
    path: PathBuf,
}

fn attachment(name: &str, media_type: &str, data: Vec<u8>) -> mcap::Attachment<'static> {
    mcap::Attachment {
        log_time: 0,
        create_time: 0,
        name: name.into(),
        media_type: media_type.into(),
        data: std::borrow::Cow::Owned(data),
    }
}

/// The contract version of a registry (`crate::contract::registry_json`).
pub fn contract_version(registry: &str) -> Result<u32> {
    serde_json::from_str::<serde_json::Value>(registry)?
        .get("contract_version")
        .and_then(|v| v.as_u64())
        .map(|v| v as u32)
        .ok_or_else(|| anyhow!("the contract registry has no contract_version"))
}

/// The attachment of `cmar episode --record` holding the parameters its nodes ran with,
/// which `cmar replay --into` re-runs a node with.
pub const PARAMS_ATTACHMENT: &str = "params.toml";
/// The attachment naming the method the episode ran (`--into` needs its graph).
pub const PLANNER_ATTACHMENT: &str = "planner.txt";

/// The key expressions `cmar record` takes by default: the robot's and the LLM gateway's.
pub fn default_keys(keys: &Keys) -> Vec<String> {
    vec![format!("{}/**", keys.root()), "cmar/llm/**".to_string()]
}

impl Recorder {
    /// Starts recording every sample on `exprs` that `session` sees into `path`.
    pub fn start(session: &Session, exprs: &[String], path: &Path, robot: &str) -> Result<Self> {
        if exprs.is_empty() {
            bail!("nothing to record: no key expression");
        }
        let file = File::create(path).with_context(|| format!("creating {}", path.display()))?;
        let mut writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .chunk_size(Some(CHUNK_BYTES))
            .profile(PROFILE)
            .create(BufWriter::new(file))
            .with_context(|| format!("starting the MCAP file {}", path.display()))?;
        let registry = crate::contract::registry_json()?;
        let contract_version = contract_version(&registry)?;
        let mut metadata = BTreeMap::new();
        metadata.insert("robot".to_string(), robot.to_string());
        metadata.insert("contract_version".to_string(), contract_version.to_string());
        metadata.insert("keys".to_string(), exprs.join(","));
        writer.write_metadata(&mcap::records::Metadata {
            name: "cmar".into(),
            metadata,
        })?;
        writer.attach(&attachment(
            "contract_registry.json",
            "application/json",
            registry.into_bytes(),
        ))?;
        let state = Arc::new(Mutex::new(State {
            writer,
            channels: BTreeMap::new(),
            schemas: BTreeMap::new(),
            sequence: BTreeMap::new(),
            counts: Counts::default(),
            last_flush: Instant::now(),
            error: None,
            contract_version,
        }));
        let mut subscribers = Vec::new();
        for expr in exprs {
            let st = state.clone();
            let sub = session
                .declare_subscriber(expr.as_str())
                .callback(move |sample| {
                    let key = sample.key_expr().as_str().to_string();
                    let encoding = sample.encoding().to_string();
                    let payload = sample.payload().to_bytes();
                    let mut s = st.lock().unwrap_or_else(|p| p.into_inner());
                    if s.error.is_none() {
                        if let Err(e) = s.write(&key, &encoding, &payload) {
                            s.error = Some(format!("{e:#}"));
                        }
                    }
                })
                .wait()
                .map_err(|e| anyhow!("subscribing to {expr}: {e}"))?;
            subscribers.push(sub);
        }
        Ok(Self {
            state,
            _subscribers: subscribers,
            path: path.to_path_buf(),
        })
    }

    /// Adds an attachment (say, the parameters the nodes run with) to the file.
    pub fn attach(&self, name: &str, media_type: &str, data: Vec<u8>) -> Result<()> {
        let mut s = self.state.lock().unwrap_or_else(|p| p.into_inner());
        s.writer.attach(&attachment(name, media_type, data))?;
        Ok(())
    }

    /// What has been recorded so far.
    pub fn counts(&self) -> Counts {
        self.state
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .counts
            .clone()
    }

    /// Stops listening and writes the summary section (indexes, statistics).
    pub fn finish(self) -> Result<Counts> {
        let Self {
            state,
            _subscribers,
            path,
        } = self;
        for s in _subscribers {
            let _ = s.undeclare().wait();
        }
        let mut s = state.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(e) = s.error.take() {
            bail!("recording into {}: {e}", path.display());
        }
        s.writer
            .finish()
            .with_context(|| format!("finishing {}", path.display()))?;
        Ok(s.counts.clone())
    }
}

/// A one-line account of a recording for the operator.
pub fn describe(counts: &Counts, path: &Path, seconds: f64) -> String {
    let mb = counts.bytes as f64 / 1e6;
    format!(
        "recorded {} messages on {} keys ({:.1} MB, {:.1} MB per minute) into {}{}",
        counts.total(),
        counts.messages.len(),
        mb,
        if seconds > 0.0 {
            mb * 60.0 / seconds
        } else {
            0.0
        },
        path.display(),
        if counts.foreign > 0 {
            format!("; {} of them under no cmar schema", counts.foreign)
        } else {
            String::new()
        }
    )
}

/// `cmar record`: what to record, from which router, for how long.
#[derive(clap::Args, Clone, Debug)]
pub struct RecordArgs {
    /// The MCAP file to write.
    #[arg(long)]
    pub out: PathBuf,
    /// The robot id whose keys to record (default: robot.id of --params).
    #[arg(long)]
    pub robot: Option<String>,
    /// Key expressions, comma-separated (default: cmar/<robot>/** and cmar/llm/**).
    /// Queries and their replies are not samples and are not recorded.
    #[arg(long, value_delimiter = ',')]
    pub keys: Vec<String>,
    /// Stop after this many seconds (default: at Ctrl-C).
    #[arg(long)]
    pub seconds: Option<f64>,
    #[command(flatten)]
    pub net: crate::net::NetArgs,
}

pub fn run(args: &RecordArgs) -> Result<()> {
    let params = crate::net::load_params(&args.net.params)?;
    let robot = args.robot.clone().unwrap_or(params.robot.id.clone());
    let keys = Keys::new(&robot)?;
    let exprs = if args.keys.is_empty() {
        default_keys(&keys)
    } else {
        args.keys.clone()
    };
    let session = zenoh::open(crate::net::edge_config(&args.net)?)
        .wait()
        .map_err(|e| anyhow!("opening the recorder's zenoh session: {e}"))?;
    let recorder = Recorder::start(&session, &exprs, &args.out, &robot)?;
    let stop = crate::net::shutdown_flag()?;
    eprintln!(
        "recording {} into {} (Ctrl-C to stop)",
        exprs.join(", "),
        args.out.display()
    );
    let started = Instant::now();
    let until = args.seconds.map(Duration::from_secs_f64);
    while !stop.load(std::sync::atomic::Ordering::SeqCst)
        && until.is_none_or(|u| started.elapsed() < u)
    {
        std::thread::sleep(Duration::from_millis(50));
    }
    let counts = recorder.finish()?;
    println!(
        "{}",
        describe(&counts, &args.out, started.elapsed().as_secs_f64())
    );
    Ok(())
}
