//! `cmar bench record`: what `cmar record` keeps up with. A publisher in its own zenoh
//! session sends the head camera's RGB-D frames (rendered by the headless simulator at
//! 640 x 480 on the tour of a house, so the pixels compress like a real room's) at 15 Hz
//! through a router for `--seconds`; the recorder, in a session of its own, writes them
//! into an MCAP file. The file is then read back with the `mcap` crate and every message
//! counted: a message published and not in the file is a drop.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};
use cmar_harness::houses;
use cmar_harness::record::{describe, Recorder};
use cmar_msgs::{Keys, Msg, Pose2, Stamped};
use cmar_node::Params;
use cmar_runtime::wire::to_wire;
use cmar_sim::camera::{Camera, Geometry};
use cmar_sim::World;
use zenoh::qos::CongestionControl;
use zenoh::Wait;

use crate::eval::tour_poses;
use crate::transport::config;

#[derive(clap::Args, Debug)]
pub struct RecordBenchArgs {
    /// Seconds of streaming.
    #[arg(long, default_value_t = 60.0)]
    pub seconds: f64,
    /// Frames per second.
    #[arg(long, default_value_t = 15.0)]
    pub rate: f64,
    /// Image size, WIDTHxHEIGHT.
    #[arg(long, default_value = "640x480")]
    pub size: String,
    /// The house whose tour is rendered (a scene file or a house set of `cmar bench`).
    #[arg(long, default_value = "config/scenes/fixture_house.json")]
    pub house: String,
    /// The router's TCP port on 127.0.0.1.
    #[arg(long, default_value_t = 17520)]
    pub port: u16,
    /// The MCAP file written (and kept).
    #[arg(long, default_value = "target/bench-record.mcap")]
    pub mcap: PathBuf,
    /// Also write the report here.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

fn parse_size(s: &str) -> Result<(u32, u32)> {
    let (w, h) = s
        .split_once('x')
        .ok_or_else(|| anyhow!("--size {s}: expected WIDTHxHEIGHT"))?;
    Ok((
        w.parse().with_context(|| format!("--size {s}: width"))?,
        h.parse().with_context(|| format!("--size {s}: height"))?,
    ))
}

/// The frames streamed, in a loop: one per pose of the house's tour, at most 60.
fn frames(args: &RecordBenchArgs) -> Result<Vec<Arc<cmar_msgs::CameraFrame>>> {
    let mut params = Params::load(std::path::Path::new("config/cmar.toml"))?;
    let (w, h) = parse_size(&args.size)?;
    params.camera.width = w;
    params.camera.height = h;
    let scene = houses::resolve(std::slice::from_ref(&args.house), &params)?
        .into_iter()
        .next()
        .ok_or_else(|| anyhow!("--house {}: no scene", args.house))?;
    let world = World::new(scene, Pose2::default(), &params.fetch, &params.sim);
    let geo = Geometry::build(&world);
    let camera = Camera::new(&params.camera);
    let poses = tour_poses(&world);
    let step = (poses.len() / 60).max(1);
    Ok(poses
        .iter()
        .step_by(step)
        .take(60)
        .enumerate()
        .map(|(i, &p)| Arc::new(camera.render(&geo, p, i as u64, 0.0)))
        .collect())
}

/// Messages in an MCAP file, read back through its summary-free message stream (as a
/// reader of a file whose recorder was killed would).
fn messages_in(path: &std::path::Path) -> Result<u64> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    let mut n = 0;
    for m in mcap::MessageStream::new(&bytes)? {
        m.with_context(|| format!("reading {}", path.display()))?;
        n += 1;
    }
    Ok(n)
}

pub fn run(args: &RecordBenchArgs) -> Result<()> {
    if !(args.rate > 0.0 && args.seconds > 0.0) {
        bail!("--rate and --seconds must be positive");
    }
    let frames = frames(args)?;
    let keys = Keys::new("bench")?;
    let endpoint = format!("[\"tcp/127.0.0.1:{}\"]", args.port);
    let router = zenoh::open(config(&[
        ("mode", "\"router\""),
        ("listen/endpoints", &endpoint),
    ])?)
    .wait()
    .map_err(|e| anyhow!("opening the router: {e}"))?;
    let client = || config(&[("mode", "\"client\""), ("connect/endpoints", &endpoint)]);
    let recorder_session = zenoh::open(client()?)
        .wait()
        .map_err(|e| anyhow!("opening the recorder's session: {e}"))?;
    let robot = zenoh::open(client()?)
        .wait()
        .map_err(|e| anyhow!("opening the publisher's session: {e}"))?;
    if let Some(dir) = args.mcap.parent() {
        std::fs::create_dir_all(dir)?;
    }
    let recorder = Recorder::start(
        &recorder_session,
        &[format!("{}/**", keys.root())],
        &args.mcap,
        "bench",
    )?;
    let publisher = robot
        .declare_publisher(keys.head_camera_frame())
        .congestion_control(CongestionControl::Block)
        .wait()
        .map_err(|e| anyhow!("{e}"))?;
    // Let the subscription reach the router before the first frame.
    std::thread::sleep(Duration::from_millis(500));
    let period = Duration::from_secs_f64(1.0 / args.rate);
    let count = (args.seconds * args.rate).round() as u64;
    let started = Instant::now();
    let mut late = 0u64;
    for i in 0..count {
        let mut frame = (*frames[i as usize % frames.len()]).clone();
        frame.seq = i;
        frame.stamp = i as f64 / args.rate;
        let stamped = Stamped {
            tick: i,
            seq: i,
            source: "bench".into(),
            msg: Msg::CameraFrame(Arc::new(frame)),
        };
        let (encoding, payload) = to_wire(&stamped).map_err(|e| anyhow!("{e}"))?;
        publisher
            .put(payload)
            .encoding(encoding)
            .wait()
            .map_err(|e| anyhow!("{e}"))?;
        let due = period * (i as u32 + 1);
        match due.checked_sub(started.elapsed()) {
            Some(rest) => std::thread::sleep(rest),
            None => late += 1,
        }
    }
    let seconds = started.elapsed().as_secs_f64();
    // The last frames may still be in flight to the recorder.
    let deadline = Instant::now() + Duration::from_secs(5);
    while recorder.counts().total() < count && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(20));
    }
    let counts = recorder.finish()?;
    drop(publisher);
    drop(robot);
    drop(recorder_session);
    drop(router);
    let in_file = messages_in(&args.mcap)?;
    let file_mb = std::fs::metadata(&args.mcap)?.len() as f64 / 1e6;
    let (w, h) = parse_size(&args.size)?;
    let report = format!(
        "cmar bench record: {w} x {h} RGB-D frames at {} Hz for {seconds:.1} s through a router, \
         the recorder in its own session\n\
         published {count}, recorded {}, in the file {in_file}, dropped {}\n\
         payload {:.1} MB per minute; the zstd MCAP file {file_mb:.1} MB, {:.1} MB per minute\n\
         frames published late (the publisher behind its {:.1} ms period): {late}\n\
         {}\n",
        args.rate,
        counts.total(),
        count.saturating_sub(in_file),
        counts.bytes as f64 / 1e6 * 60.0 / seconds,
        file_mb * 60.0 / seconds,
        period.as_secs_f64() * 1e3,
        describe(&counts, &args.mcap, seconds),
    );
    print!("{report}");
    if let Some(out) = &args.out {
        std::fs::write(out, &report).with_context(|| format!("writing {}", out.display()))?;
    }
    if in_file != count {
        bail!("{} of {count} frames are not in the file", count - in_file);
    }
    Ok(())
}
