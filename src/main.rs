//! `cmar`: the command line of the cmar robot runtime. Wiring only: every capability
//! lives in a library crate (runtime/, plugins/, sim_bridge/, harness/, bench/); this
//! crate parses the command and starts processes and nodes.

mod deploy;
mod scene_cmd;

use cmar_bench::hardware as bench_hw;
use cmar_bench::{commonsense as commonsense_cmd, eval as eval_cmd};
use cmar_bench::{fuzz as bench_fuzz, map as bench_map, render as bench_render};
use cmar_bench::{suites as bench, transport as bench_transport};
use cmar_harness::episode;
pub use cmar_harness::NetArgs;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// CMAR-search robot runtime: find objects in large, changing homes.
#[derive(Parser)]
#[command(name = "cmar", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a zenoh router (listening where config/zenoh/router.json5 says).
    #[command(after_help = "Example: cmar router --endpoint tcp/0.0.0.0:7447")]
    Router {
        #[command(flatten)]
        net: NetArgs,
    },
    /// Run one node of a graph as its own process, in its own zenoh session.
    #[command(
        after_help = "Example: cmar peer perception --graph robot --endpoint tcp/robot.local:7447"
    )]
    Peer(deploy::PeerArgs),
    /// Run every node of a graph, each in its own zenoh session, plus an in-process router.
    #[command(after_help = "Example: cmar up --graph robot --target mug --seed 1")]
    Up(deploy::UpArgs),
    /// Engage (or release) the hardware bridge's e-stop: the base stops until released.
    #[command(after_help = "Example: cmar estop --robot fetch --endpoint tcp/robot.local:7447")]
    Estop(deploy::EstopArgs),
    /// A robot and a laptop from one deployment file: `robot` on the robot (router,
    /// hardware bridge, perception, mapping, actuation), `laptop` on the laptop (planner).
    #[command(subcommand)]
    #[command(after_help = "Example: cmar deploy robot --config config/deploy/fetch.toml")]
    Deploy(cmar_harness::roles::DeployCommand),
    /// Send a deployed robot a task and follow it to its end.
    #[command(after_help = "Example: cmar task find the remote --config config/deploy/fetch.toml")]
    Task(cmar_harness::operator::TaskArgs),
    /// Which of a deployment's nodes are alive, the task and the base's safety status.
    #[command(after_help = "Example: cmar status --config config/deploy/fetch.toml")]
    Status(cmar_harness::operator::StatusArgs),
    /// Record every payload on a robot's keys (and the LLM keys) into an MCAP file.
    #[command(after_help = "Example: cmar record --out run.mcap --endpoint tcp/127.0.0.1:7447")]
    Record(cmar_harness::record::RecordArgs),
    /// Publish an MCAP recording again, at its pace or faster; robot commands left out.
    #[command(
        after_help = "Example: cmar replay run.mcap --rate max --endpoint tcp/127.0.0.1:7447"
    )]
    Replay(cmar_harness::replay::ReplayArgs),
    /// Show a robot live in the Foxglove app: camera, map, graph, F3DSG and decisions over
    /// the Foxglove WebSocket protocol, and optionally into an MCAP file.
    #[command(after_help = "Example: cmar view --port 8765 --endpoint tcp/127.0.0.1:7447")]
    View(cmar_harness::view::ViewArgs),
    /// What the robot's memory store keeps (show), or forget it (clear).
    #[command(subcommand)]
    #[command(after_help = "Example: cmar memory show --config config/deploy/fetch.toml")]
    Memory(cmar_harness::memory_cmd::MemoryCommand),
    /// The headless simulator behind the Fetch's ROS 1 topics, for `cmar up --bridge
    /// fetch-ros1` without a robot; ground truth on zenoh under `sim/**`.
    #[command(
        after_help = "Example: cmar sim-ros --ros-master http://localhost:11311 --endpoint tcp/127.0.0.1:7447 --target remote --seed 3"
    )]
    SimRos(cmar_harness::sim_ros::SimRosArgs),
    /// Run one object-search episode through the whole robot graph.
    #[command(
        after_help = "Example: cmar episode --planner cmar --target fork --seed 2 --render episode.png"
    )]
    Episode(episode::EpisodeArgs),
    /// Scene files.
    #[command(subcommand)]
    #[command(after_help = "Example: cmar scene validate config/scenes/fixture_house.json")]
    Scene(scene_cmd::SceneCommand),
    /// Episode files: seeded IOS / NTS / TR suites.
    #[command(subcommand)]
    #[command(
        after_help = "Example: cmar episodes gen --task ios --houses test --out /tmp/episodes"
    )]
    Episodes(scene_cmd::EpisodesCommand),
    /// The paper's evaluation tables on scene files.
    #[command(subcommand)]
    #[command(after_help = "Example: cmar eval rooms --houses test")]
    Eval(eval_cmd::EvalCommand),
    /// The deployment's certificates: a CA, and one certificate per identity (robot,
    /// laptop, gateway) for zenoh's TLS with mutual authentication.
    #[command(subcommand)]
    #[command(after_help = "Example: cmar certs issue laptop --dir certs")]
    Certs(cmar_harness::certs::CertsCommand),
    /// The contract document, docs/CONTRACT.md, from the code: every key, who publishes
    /// and subscribes, and every schema's fields; --check fails when it is stale.
    #[command(after_help = "Example: cmar contract --check")]
    Contract(cmar_harness::contract::ContractArgs),
    /// Benchmarks.
    #[command(subcommand)]
    #[command(after_help = "Example: cmar bench ios --houses train --episodes 5")]
    Bench(BenchCommand),
}

#[derive(Subcommand)]
enum BenchCommand {
    /// Table III: interactive object search, every method on the same seeded episodes.
    #[command(
        after_help = "Example: cmar bench ios --houses test --episodes 25 --methods all --jobs 2 --out results/ios-test"
    )]
    Ios(bench::BenchArgs),
    /// Table IV: search for a new object in a known house, per memory level.
    #[command(
        after_help = "Example: cmar bench nts --houses test --episodes 15 --levels 1,2,3 --methods greedy,moma-llm,cmar"
    )]
    Nts(bench::BenchArgs),
    /// Table V: re-find a relocated object, per memory level.
    #[command(
        after_help = "Example: cmar bench tr --houses test --episodes 15 --levels 1,2,3 --methods greedy,moma-llm,cmar"
    )]
    Tr(bench::BenchArgs),
    /// Two runs of one suite side by side: identical rows and paired differences per method.
    #[command(
        after_help = "Example: cmar bench compare results/camera-protocol/baseline results/camera-protocol/frames-half"
    )]
    Compare(cmar_bench::compare::CompareArgs),
    /// Joins the shards of one suite (`--shard K/N` runs) into the unsharded run's files.
    #[command(
        after_help = "Example: cmar bench merge /tmp/ios-1 /tmp/ios-2 --out results/ios-test"
    )]
    Merge(cmar_bench::shard::MergeArgs),
    /// Zenoh transport: latency and throughput of raw zenoh and of the cmar executor.
    #[command(after_help = "Example: cmar bench transport --messages 800")]
    Transport(bench_transport::TransportArgs),
    /// Mapping: one frame's BEV update, Voronoi rebuild, rooms and frontiers, against the
    /// Python reference.
    #[command(after_help = "Example: cmar bench map --no-python")]
    Map(bench_map::MapBenchArgs),
    /// Head camera: frame time on each house's tour, and a checksum of the frames.
    #[command(after_help = "Example: cmar bench render --houses test")]
    Render(bench_render::RenderBenchArgs),
    /// Commonsense: embedding latency and receptacle ranking accuracy.
    #[command(after_help = "Example: cmar bench commonsense --phrases 200")]
    Commonsense(commonsense_cmd::CommonsenseArgs),
    /// Decoders and parsers under seeded mutations: panics, aborts, the slowest decode.
    Fuzz(bench_fuzz::FuzzArgs),
    /// The Fetch ROS 1 bridge against a local roscore: camera latency, stop latency,
    /// conversion time per frame.
    Hw(bench_hw::HwBenchArgs),
    /// Seeded episodes through roscore, the ROS emulator and the hardware bridge, side by
    /// side with the headless sim.
    SimRos(cmar_bench::sim_ros::SimRosBenchArgs),
    /// MCAP recording: a 15 Hz 640 x 480 RGB-D stream through a router into `cmar record`'s
    /// recorder, read back and counted.
    #[command(
        after_help = "Example: cmar bench record --seconds 60 --out results/bench-record.txt"
    )]
    Record(cmar_bench::record::RecordBenchArgs),
    /// The Foxglove viewer's cost: the same zenoh episode plain and with `cmar view`'s
    /// viewer and a subscribed WebSocket client, in alternating pairs.
    #[command(after_help = "Example: cmar bench view --pairs 10 --out results/bench-view.txt")]
    View(cmar_bench::view::ViewBenchArgs),
    /// A stand-in actuation peer for `cmar bench hw`: a constant command at 10 Hz on
    /// `actuation/cmd_vel` until killed.
    #[command(hide = true)]
    Pulse(cmar_bench::stop_trials::PulseArgs),
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| {
                tracing_subscriber::EnvFilter::new("warn,cmar_runtime::memory=info")
            }),
        )
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    // Checks a command line without running it (the README's commands are tested so).
    if std::env::var_os("CMAR_PARSE_ONLY").is_some() {
        return ExitCode::SUCCESS;
    }
    let result = match cli.command {
        Command::Router { net } => deploy::router(&net),
        Command::Peer(args) => deploy::peer(&args),
        Command::Up(args) => deploy::up(&args),
        Command::Estop(args) => deploy::estop(&args),
        Command::Deploy(cmd) => cmar_harness::roles::run(&cmd),
        Command::Task(args) => cmar_harness::operator::task(&args),
        Command::Status(args) => cmar_harness::operator::status(&args),
        Command::Record(args) => cmar_harness::record::run(&args),
        Command::Replay(args) => cmar_harness::replay::run(&args),
        Command::View(args) => cmar_harness::view::run(&args),
        Command::Memory(cmd) => cmar_harness::memory_cmd::run(&cmd),
        Command::SimRos(args) => cmar_harness::sim_ros::run(&args),
        Command::Episode(args) => episode::run(&args),
        Command::Scene(cmd) => scene_cmd::run(&cmd),
        Command::Episodes(cmd) => scene_cmd::run_episodes(&cmd),
        Command::Eval(cmd) => eval_cmd::run(&cmd),
        Command::Certs(cmd) => cmar_harness::certs::run(&cmd),
        Command::Contract(args) => cmar_harness::contract::run(&args),
        Command::Bench(BenchCommand::Transport(args)) => bench_transport::run(&args),
        Command::Bench(BenchCommand::Ios(args)) => bench::run(cmar_sim::Task::Ios, &args),
        Command::Bench(BenchCommand::Nts(args)) => bench::run(cmar_sim::Task::Nts, &args),
        Command::Bench(BenchCommand::Tr(args)) => bench::run(cmar_sim::Task::Tr, &args),
        Command::Bench(BenchCommand::Compare(args)) => cmar_bench::compare::run(&args),
        Command::Bench(BenchCommand::Merge(args)) => cmar_bench::shard::merge(&args),
        Command::Bench(BenchCommand::Map(args)) => bench_map::run(&args),
        Command::Bench(BenchCommand::Render(args)) => bench_render::run(&args),
        Command::Bench(BenchCommand::Commonsense(args)) => commonsense_cmd::run(&args),
        Command::Bench(BenchCommand::Fuzz(args)) => bench_fuzz::run(&args),
        Command::Bench(BenchCommand::Hw(args)) => bench_hw::run(&args),
        Command::Bench(BenchCommand::Record(args)) => cmar_bench::record::run(&args),
        Command::Bench(BenchCommand::View(args)) => cmar_bench::view::run(&args),
        Command::Bench(BenchCommand::SimRos(args)) => cmar_bench::sim_ros::run(&args),
        Command::Bench(BenchCommand::Pulse(args)) => cmar_bench::stop_trials::pulse(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
