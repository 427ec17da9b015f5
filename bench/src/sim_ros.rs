//! `cmar bench sim-ros`: seeded episodes end to end through a real `roscore`, the ROS
//! emulator, the example detector and the hardware bridge, side by side with the same
//! episodes in the headless sim under lockstep, judged by the pybullet bridge's rule: the
//! same success and, when the headless episode succeeds, OI within 1 and DT within 30 %
//! (a failed episode's OI and DT only say where the stack gave up).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context, Result};
use cmar_harness::episode::{run_lockstep, Outcome};
use cmar_harness::sim_ros::{run_episode, RosEpisodeOptions};
use cmar_harness::NetArgs;
use cmar_sim::{Episode, Scene};

pub const OI_TOLERANCE: u32 = 1;
pub const DT_TOLERANCE: f64 = 0.30;

#[derive(clap::Args, Debug)]
#[command(
    after_help = "Example: cmar bench sim-ros --episodes remote/3,spoon/1,toothbrush/5 --out results/bench-sim-ros.txt"
)]
pub struct SimRosBenchArgs {
    /// Episodes of --scene as target/seed.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "remote/3,spoon/1,toothbrush/5"
    )]
    pub episodes: Vec<String>,
    #[arg(long, default_value = "config/scenes/fixture_house.json")]
    pub scene: PathBuf,
    #[arg(long, default_value = "greedy")]
    pub planner: String,
    /// The Python with eclipse-zenoh for the example detector (default: the venv's).
    #[arg(long)]
    pub python: Option<PathBuf>,
    /// Runs of each episode through ROS: by the wall clock they vary.
    #[arg(long, default_value_t = 1)]
    pub repeat: usize,
    /// Give up on one episode through ROS after this many seconds.
    #[arg(long, default_value_t = 600.0)]
    pub timeout: f64,
    /// Also write the report to this file.
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[command(flatten)]
    pub net: NetArgs,
}

/// Whether an episode through ROS agrees with the headless one.
pub fn agrees(headless: &Outcome, ros: &Outcome) -> bool {
    if ros.success != headless.success {
        return false;
    }
    if !headless.success {
        return true;
    }
    let dt = (ros.dt - headless.dt).abs() / headless.dt.max(1e-9);
    ros.oi.abs_diff(headless.oi) <= OI_TOLERANCE && dt <= DT_TOLERANCE
}

fn parse(spec: &str) -> Result<(String, u64)> {
    let (target, seed) = spec
        .split_once('/')
        .ok_or_else(|| anyhow!("episode `{spec}`: expected target/seed"))?;
    let seed = seed
        .parse()
        .with_context(|| format!("episode `{spec}`: the seed"))?;
    Ok((target.to_string(), seed))
}

fn row(name: &str, o: &Outcome) -> String {
    format!(
        "  {name:9} success {:5}  OI {:2}  DT {:6.2} m  SPL {:.3}  steps {:2}  wall {:6.1} s{}",
        o.success,
        o.oi,
        o.dt,
        o.spl,
        o.steps,
        o.wall_s,
        o.failure
            .as_ref()
            .map(|f| format!("  ({f})"))
            .unwrap_or_default()
    )
}

/// Where two runs' decisions part: the first step whose action differs.
pub fn divergence(headless: &[String], ros: &[String]) -> String {
    let same = headless.iter().zip(ros).take_while(|(a, b)| a == b).count();
    match (headless.get(same), ros.get(same)) {
        (None, None) => format!("  the same {same} decisions"),
        (a, b) => format!(
            "  the same first {same} decisions; then headless `{}`, ROS `{}`",
            a.map_or("(end)", String::as_str),
            b.map_or("(end)", String::as_str)
        ),
    }
}

pub fn run(args: &SimRosBenchArgs) -> Result<()> {
    let params = cmar_harness::net::load_params(&args.net.params)?;
    let python = args
        .python
        .clone()
        .unwrap_or_else(cmar_harness::pybullet::venv_python);
    if !python.is_file() {
        bail!(
            "{} is missing: run scripts/setup.sh or pass --python",
            python.display()
        );
    }
    let options = RosEpisodeOptions {
        planner: args.planner.clone(),
        python,
        camera_every_tick: false,
        timeout_s: args.timeout,
    };
    let mut report = format!(
        "# cmar bench sim-ros --planner {} --episodes {}   (embedded reasoner; {})\n\
         # headless: lockstep; ROS: roscore + cmar sim-ros + examples/detector + the fetch-ros1 bridge, wall clock\n",
        args.planner,
        args.episodes.join(","),
        Path::new(&args.scene).display()
    );
    let (mut agreed, mut runs) = (0, 0);
    for spec in &args.episodes {
        let (target, seed) = parse(spec)?;
        let scene = Scene::load(&args.scene)?;
        let episode = Episode::ios(scene, &target, seed, &params.fetch)?;
        let (headless, trace) = run_lockstep(&params, &episode, &args.planner, None, false)?;
        let mut block = format!("{spec}\n{}\n", row("headless", &headless));
        for run in 1..=args.repeat.max(1) {
            let run_ros = run_episode(episode.clone(), &params, &args.net, &options)
                .with_context(|| format!("{spec} through ROS"))?;
            let (ros, decisions) = (run_ros.outcome, run_ros.decisions);
            let ok = agrees(&headless, &ros);
            agreed += ok as usize;
            runs += 1;
            let dt = 100.0 * (ros.dt - headless.dt) / headless.dt.max(1e-9);
            writeln!(
                block,
                "{}  (DT {dt:+.1} %): {}",
                row(&format!("ROS #{run}"), &ros),
                if ok { "agrees" } else { "DISAGREES" }
            )?;
            writeln!(block, "{}", divergence(&trace.decisions, &decisions))?;
        }
        eprint!("{block}");
        report.push_str(&block);
    }
    writeln!(
        report,
        "{agreed} of {runs} runs agree (same success; OI within {OI_TOLERANCE} and DT within {:.0} % when the headless one succeeds)",
        100.0 * DT_TOLERANCE
    )?;
    println!("{report}");
    if let Some(out) = &args.out {
        std::fs::write(out, &report).with_context(|| format!("writing {}", out.display()))?;
    }
    Ok(())
}
